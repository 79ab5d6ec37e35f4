r"""Symbolic pieces of the transcription: link points, the singularity surrogate, clearance.

Everything here is a CasADi SX :class:`casadi.Function`, built once per hand or surface
and called with MX arguments inside :class:`casadi.Opti` (``.map`` over the knots).

**Singularity margin (exact, smooth).**  For a finger Jacobian :math:`J_i` (3 x n_i) let
:math:`M = J_i J_i^T - \varepsilon^2 I_3`, a symmetric 3 x 3 matrix with real
eigenvalues :math:`\sigma_k^2 - \varepsilon^2`.  The characteristic polynomial
:math:`\det(\lambda I - M) = \lambda^3 - e_1\lambda^2 + e_2\lambda - e_3` has only real
roots, so by Descartes' rule all of them are :math:`\ge 0` iff

.. math:: e_1 = \operatorname{tr} M \ge 0,\quad
          e_2 = \tfrac12\big((\operatorname{tr} M)^2 - \operatorname{tr} M^2\big) \ge 0,\quad
          e_3 = \det M \ge 0 .

Hence :math:`\{e_1, e_2, e_3 \ge 0\} = \{\sigma_{\min}(J_i) \ge \varepsilon\}` exactly
(not a conservative bound like :math:`\det J \ge \varepsilon^3`), and the three
functions are polynomials in the entries of :math:`J_i`: smooth in q.
:func:`singularity_function` returns them; the re-check uses Pinocchio's SVD.

**Clearance.**  Link points are the joint origins and points along each link segment
(from the symbolic forward kinematics of every joint frame, transcribed from the
Pinocchio model like :class:`~stratopt.kinematics.symbolic.SymbolicHand`), leaving out
points that do not move with q (the finger bases) and the distal ``tip_exclusion`` of
the last link (the fingertip touches the object by design; the same zone is left out of
the URDF's collision geometry).  Their clearance is the first-order (Sampson) distance
:math:`d(p) = H(p)/\lVert\nabla H(p)\rVert` of the smooth implicit function
:math:`H` = ``surface.implicit_expr(p, smooth=True)``: exact sign, equal to the distance
to first order at the surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stratopt.kinematics.symbolic import (
    _joint_motion,  # the same joint transcription as SymbolicHand
)

__all__ = [
    "LinkPoints",
    "clearance_function",
    "link_points",
    "offset_function",
    "point_function",
    "singularity_function",
]


@dataclass(frozen=True)
class LinkPoints:
    """Points on the links of every finger as a CasADi function of q.

    Attributes
    ----------
    function : casadi.Function
        ``q (nq,) -> X (3, L)``: palm-frame positions [length].
    finger : ndarray of int, shape (L,)
        1-based finger of each point.
    label : tuple of str
        E.g. ``"finger2 link2 @0.45"`` (fraction along the link from its joint).
    radius : ndarray, shape (L,)
        Radius of the collision geometry around each point [length]: the largest sphere
        or cylinder of the URDF's collision model whose centre or axis passes through
        the point (0 when the model has none).
    """

    function: ca.Function
    finger: np.ndarray
    label: tuple
    radius: np.ndarray = None  # type: ignore[assignment]

    @property
    def n_points(self) -> int:
        """L, the number of points."""
        return int(self.finger.size)


def link_points(hand, fractions=(0.5, 1.0), tip_exclusion: float = 0.1, min_motion: float = 1e-9) -> LinkPoints:
    """Points along every finger's links as a function of q (see the module docstring).

    Parameters
    ----------
    hand : Hand
    fractions : sequence of float in (0, 1]
        Where to put points along each link segment (1.0 is the next joint). On the
        distal link the fractions apply to its first ``length - tip_exclusion``.
    tip_exclusion : float
        Length of the distal link next to the fingertip left out [length].
    min_motion : float
        Points whose position does not depend on q (within this, on 16 seeded random
        configurations) are dropped.
    """
    model = hand.model
    q = ca.SX.sym("q", model.nq)
    pts, fingers, labels = [], [], []
    for f in hand.fingers:
        R, p = ca.SX.eye(3), ca.SX.zeros(3, 1)
        origins = []
        for j in f.joint_ids:
            M = model.jointPlacements[j]
            p = p + ca.mtimes(R, ca.SX(np.array(M.translation)))
            R = ca.mtimes(R, ca.SX(np.array(M.rotation)))
            origins.append(p)
            Rq, pq = _joint_motion(model.joints[j], q[model.joints[j].idx_q])
            p = p + ca.mtimes(R, pq)
            R = ca.mtimes(R, Rq)
        Mf = model.frames[f.frame_id].placement
        tip = p + ca.mtimes(R, ca.SX(np.array(Mf.translation)))
        chain = origins + [tip]
        fo = ca.Function("o", [q], chain)
        q0 = hand.neutral()
        nums = [np.array(x).reshape(3) for x in fo(q0)]
        for k in range(len(chain) - 1):
            a, b = chain[k], chain[k + 1]
            length = float(np.linalg.norm(nums[k + 1] - nums[k]))
            if length < 1e-9:
                continue
            distal = k == len(chain) - 2
            keep = length - tip_exclusion if distal else length
            if keep <= 1e-9:
                continue
            for s in fractions:
                t = float(s) * keep / length
                pts.append(a + t * (b - a))
                fingers.append(f.index)
                labels.append(f"finger{f.index} link{k + 1} @{t:.2f}")
    X = ca.horzcat(*pts) if pts else ca.SX.zeros(3, 0)
    fun = ca.Function("link_points", [q], [X], ["q"], ["X"])
    # drop points that do not move with q (e.g. a joint origin at the finger base)
    rng = np.random.default_rng(7)
    samples = [np.array(fun(rng.uniform(hand.lower, hand.upper))) for _ in range(16)]
    moving = np.max(np.ptp(np.stack(samples), axis=0), axis=0) > min_motion
    idx = [k for k in range(len(pts)) if moving[k]]
    X = ca.horzcat(*[pts[k] for k in idx]) if idx else ca.SX.zeros(3, 0)
    fun = ca.Function("link_points", [q], [X], ["q"], ["X"])
    radius = _collision_radii(hand, np.array(fun(hand.neutral()), dtype=float).reshape(3, -1))
    return LinkPoints(fun, np.array([fingers[k] for k in idx], dtype=int), tuple(labels[k] for k in idx), radius)


def _collision_radii(hand, X: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Radius of the collision geometry through each palm-frame point X[:, j] at the hand's neutral q."""
    out = np.zeros(X.shape[1])
    if not getattr(hand, "urdf", None):
        return out
    import pinocchio as pin

    try:
        gm = pin.buildGeomFromUrdfString(hand.model, hand.urdf, pin.GeometryType.COLLISION,
                                         package_dirs=list(hand.package_dirs) or None)
    except Exception:  # noqa: BLE001 - no collision model: no radii
        return out
    data, gdata = hand.model.createData(), gm.createData()
    pin.forwardKinematics(hand.model, data, hand.neutral())
    pin.updateGeometryPlacements(hand.model, data, gm, gdata)
    for go, M in zip(gm.geometryObjects, gdata.oMg):
        shape = go.geometry
        r = getattr(shape, "radius", None)
        if r is None:
            continue
        half = float(getattr(shape, "halfLength", 0.0))
        a = M.translation - half * M.rotation[:, 2]
        b = M.translation + half * M.rotation[:, 2]
        ab = b - a
        for j in range(X.shape[1]):
            t = 0.0 if half == 0 else float(np.clip((X[:, j] - a) @ ab / (ab @ ab), 0.0, 1.0))
            if np.linalg.norm(a + t * ab - X[:, j]) <= tol * 1e3:
                out[j] = max(out[j], float(r))
    return out


def singularity_function(sym_hand) -> ca.Function:
    r"""``(q (nq,), eps (F,)) -> E (3F,)``: :math:`(e_1, e_2, e_3)` of :math:`J_iJ_i^T - \varepsilon_i^2 I` per finger.

    All three are :math:`\ge 0` iff :math:`\sigma_{\min}(J_i) \ge \varepsilon_i` (module docstring).
    """
    F = len(sym_hand.tip_jacobians)
    eps = ca.SX.sym("eps", F)
    out = []
    for i, J in enumerate(sym_hand.tip_jacobians):
        M = ca.mtimes(J, J.T) - eps[i] ** 2 * ca.SX.eye(3)
        tr = ca.trace(M)
        e2 = 0.5 * (tr**2 - ca.trace(ca.mtimes(M, M)))
        out += [tr, e2, ca.det(M)]
    return ca.Function("singularity", [sym_hand.q, eps], [ca.vertcat(*out)], ["q", "eps"], ["E"])


def clearance_function(surface) -> ca.Function:
    r"""``p_object (3,) -> d``: Sampson distance :math:`H/\lVert\nabla H\rVert` of the smooth implicit function."""
    p = ca.SX.sym("p", 3)
    H = surface.implicit_expr(p, smooth=True)
    g = ca.gradient(H, p)
    return ca.Function("clearance", [p], [H / ca.sqrt(ca.dot(g, g) + 1e-12)], ["p"], ["d"])


def offset_function(surface) -> ca.Function:
    r"""``(u, v, z) -> c(u, v) + z n(u, v)`` (object frame, eq. 29 before the pose)."""
    u, v, z = surface.sym_u, surface.sym_v, surface.sym_z
    w = ca.vertcat(u, v, z)
    return ca.Function("offset", [w], [surface.sym_point + z * surface.sym_normal], ["uvz"], ["p"])


def point_function(surface) -> ca.Function:
    r"""``(u, v) -> c(u, v)`` (object frame, eq. 1 for the egg)."""
    u, v = surface.sym_u, surface.sym_v
    return ca.Function("point", [ca.vertcat(u, v)], [surface.sym_point], ["uv"], ["c"])
