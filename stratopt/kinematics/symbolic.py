r"""Fingertip kinematics as CasADi SX expressions, transcribed from a Pinocchio model.

``pinocchio.casadi`` is not part of the pip wheels of ``pin``, so the symbolic
kinematics are built here from the model itself: for every joint on a finger's chain
the constant ``model.jointPlacements[j]`` and the joint's motion (rotation about its
axis for revolute joints, translation along it for prismatic ones), then the
fingertip frame's ``placement``:

.. math:: {}^oM_{f} = \prod_{j \in \text{chain}} \big(M^{\text{placement}}_j\, M_j(q_j)\big)\; M^{\text{frame}}_f.

The Jacobians are CasADi's exact symbolic derivatives of the positions, so they are
the ``LOCAL_WORLD_ALIGNED`` linear Jacobians Pinocchio computes.  A test holds both
against Pinocchio (1e-12 over 1000 seeded configurations).

The functions are SX-based ``casadi.Function`` objects; call them with MX arguments
inside ``casadi.Opti``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stratopt.errors import UnsupportedModelError

__all__ = ["SymbolicHand"]

_AXES = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}


def _rotation(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues' formula for a unit axis."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    K = ca.SX(np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]))
    return ca.SX.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


def _joint_motion(jmodel, qj: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(R, p) of a 1-DoF joint's motion for the joint variable ``qj``."""
    name = jmodel.shortname()
    zero = ca.SX.zeros(3, 1)
    if name.startswith("JointModelR") and name[-1] in _AXES and len(name) == len("JointModelRX"):
        return _rotation(np.array(_AXES[name[-1]]), qj), zero
    if name == "JointModelRevoluteUnaligned":
        return _rotation(np.array(jmodel.extract().axis), qj), zero
    if name.startswith("JointModelP") and name[-1] in _AXES and len(name) == len("JointModelPX"):
        return ca.SX.eye(3), ca.SX(np.array(_AXES[name[-1]])) * qj
    if name == "JointModelPrismaticUnaligned":
        return ca.SX.eye(3), ca.SX(np.array(jmodel.extract().axis)) * qj
    raise UnsupportedModelError(
        f"joint type {name} is not supported by the symbolic transcription; allowed: "
        "JointModelRX/RY/RZ, JointModelRevoluteUnaligned, JointModelPX/PY/PZ, JointModelPrismaticUnaligned"
    )


class SymbolicHand:
    """CasADi SX fingertip positions and Jacobians of a :class:`~stratopt.kinematics.hand.Hand`.

    Attributes
    ----------
    q : casadi.SX, shape (nq, 1)
        The configuration symbol.
    tip_positions : list of casadi.SX, each (3, 1)
        Palm-frame fingertip positions.
    tip_jacobians : list of casadi.SX, each (3, n_i)
        Linear Jacobians over each finger's own joints (``LOCAL_WORLD_ALIGNED``).
    fingertips : casadi.Function
        ``q (nq,) -> P (3, F)``, column k the fingertip of finger k+1.
    jacobians : casadi.Function
        ``q -> (J_1, ..., J_F)`` with J_k of shape (3, n_k).
    """

    def __init__(self, hand):
        model = hand.model
        self.hand = hand
        self.q = ca.SX.sym("q", model.nq)
        self.tip_positions: list[ca.SX] = []
        self.tip_jacobians: list[ca.SX] = []
        for f in hand.fingers:
            R, p = ca.SX.eye(3), ca.SX.zeros(3, 1)
            for j in f.joint_ids:
                M = model.jointPlacements[j]
                Rm, pm = ca.SX(np.array(M.rotation)), ca.SX(np.array(M.translation))
                p = p + ca.mtimes(R, pm)
                R = ca.mtimes(R, Rm)
                jm = model.joints[j]
                Rq, pq = _joint_motion(jm, self.q[jm.idx_q])
                p = p + ca.mtimes(R, pq)
                R = ca.mtimes(R, Rq)
            Mf = model.frames[f.frame_id].placement
            p = p + ca.mtimes(R, ca.SX(np.array(Mf.translation)))
            self.tip_positions.append(p)
            self.tip_jacobians.append(ca.jacobian(p, self.q[[int(k) for k in f.idx_q]]))
        self.fingertips = ca.Function("fingertips", [self.q], [ca.horzcat(*self.tip_positions)], ["q"], ["P"])
        self.jacobians = ca.Function(
            "jacobians", [self.q], self.tip_jacobians, ["q"], [f"J{f.index}" for f in hand.fingers]
        )

    def fingertip_positions(self, q) -> np.ndarray:
        """Numeric evaluation, shape (F, 3) (same layout as :meth:`Hand.fingertip_positions`)."""
        return np.array(self.fingertips(np.asarray(q, dtype=float)), dtype=float).T

    def fingertip_jacobians(self, q) -> list[np.ndarray]:
        """Numeric evaluation, list of (3, n_i)."""
        out = self.jacobians(np.asarray(q, dtype=float))
        if not isinstance(out, (list, tuple)):
            out = [out]
        return [np.array(J, dtype=float) for J in out]
