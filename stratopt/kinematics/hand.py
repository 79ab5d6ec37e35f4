r"""Fingertip kinematics of a multi-fingered hand over a Pinocchio model.

A :class:`Hand` sees any ``pin.Model`` through its fingertip frames: it finds each
finger's joints by walking from the fingertip frame to the root, and offers

* fingertip positions in the palm (world) frame, shape (F, 3);
* 3 x n_i linear Jacobians in ``LOCAL_WORLD_ALIGNED`` (eq. 2 of [HLP]_);
* every IK branch of a 3-joint finger, and a damped least-squares IK for any finger
  (redundant fingers resolved toward mid-range in the null space);
* sigma_min of every finger Jacobian and joint-limit margins;
* the input transforms eqs. (10), (20), (22) (palm-frame fictitious inputs) and
  eqs. (30), (32) (fitted coordinates, in :mod:`stratopt.kinematics.fitted_map`).

Frames: the Pinocchio world frame *is* the palm frame K_p.  ``q`` is the full
configuration of the model (for the paper's hand, finger 1 joints 1-3 first).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from stratopt.errors import (
    FrameNotFoundError,
    IKError,
    InvalidInputError,
    SingularConfigurationError,
    UnsupportedModelError,
)

__all__ = ["Hand", "Finger", "DEFAULT_SINGULAR_TOL"]

#: sigma_min [length/rad] below which a finger Jacobian counts as singular when inverted.
DEFAULT_SINGULAR_TOL = 1e-3


@dataclass(frozen=True)
class Finger:
    """One finger of a :class:`Hand`.

    Attributes
    ----------
    index : int
        1-based finger number.
    tip_frame : str
        Pinocchio frame name of the fingertip.
    joint_names : tuple of str
        The finger's joints from the palm outwards.
    idx_q : ndarray of int, shape (n_i,)
        Positions of those joints in ``q``.
    idx_v : ndarray of int, shape (n_i,)
        Positions of those joints in the velocity vector (equal to idx_q for revolute joints).
    revolute : ndarray of bool, shape (n_i,)
        Which joints are revolute (their angle is defined modulo 2 pi).
    """

    index: int
    tip_frame: str
    frame_id: int
    joint_names: tuple[str, ...]
    joint_ids: tuple[int, ...]
    idx_q: np.ndarray
    idx_v: np.ndarray
    revolute: np.ndarray

    @property
    def n_joints(self) -> int:
        """Number of joints n_i of the finger."""
        return len(self.joint_names)


class Hand:
    """Fingertip kinematics of a hand given as a Pinocchio model.

    Parameters
    ----------
    model : pinocchio.Model
        The hand; its world frame is the palm frame.
    fingertip_frames : sequence of str
        One frame per finger, in finger order.
    urdf : str, optional
        The URDF text the model was built from (kept so a Plan can carry it).
    name : str, optional

    Raises
    ------
    FrameNotFoundError
        If a fingertip frame is not in the model (the message lists the frames).
    UnsupportedModelError
        If a finger joint is not a 1-DoF joint, or two fingers share a joint.
    """

    def __init__(self, model: pin.Model, fingertip_frames: Sequence[str], *, urdf: str | None = None,
                 name: str = "", package_dirs: Sequence[str] | None = None):
        self.model = model
        self.data = model.createData()
        self.urdf = urdf
        self.name = name or model.name
        self.package_dirs = tuple(str(p) for p in (package_dirs or ()))
        frames = [f.name for f in model.frames]
        fingers = []
        used: set[int] = set()
        if len(fingertip_frames) == 0:
            raise InvalidInputError("a Hand needs at least one fingertip frame")
        for i, fname in enumerate(fingertip_frames, start=1):
            if not model.existFrame(fname):
                raise FrameNotFoundError(fname, frames, "frame")
            fid = model.getFrameId(fname)
            jid = model.frames[fid].parentJoint
            chain = []
            while jid > 0:
                chain.append(jid)
                jid = model.parents[jid]
            chain.reverse()
            if not chain:
                raise UnsupportedModelError(f"fingertip frame {fname!r} is not moved by any joint")
            for j in chain:
                if model.joints[j].nq != 1 or model.joints[j].nv != 1:
                    raise UnsupportedModelError(
                        f"joint {model.names[j]!r} ({model.joints[j].shortname()}) of finger {i} is not a 1-DoF joint; "
                        "fingers must be chains of revolute or prismatic joints"
                    )
                if j in used:
                    raise UnsupportedModelError(f"joint {model.names[j]!r} is shared by two fingers")
            used.update(chain)
            fingers.append(
                Finger(
                    index=i,
                    tip_frame=fname,
                    frame_id=fid,
                    joint_names=tuple(model.names[j] for j in chain),
                    joint_ids=tuple(chain),
                    idx_q=np.array([model.joints[j].idx_q for j in chain], dtype=int),
                    idx_v=np.array([model.joints[j].idx_v for j in chain], dtype=int),
                    revolute=np.array([model.joints[j].shortname().startswith("JointModelR") for j in chain]),
                )
            )
        self.fingers: tuple[Finger, ...] = tuple(fingers)
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)

    # ----------------------------------------------------------- construction
    @classmethod
    def from_urdf_string(cls, urdf: str, fingertip_frames: Sequence[str], name: str = "",
                         package_dirs: Sequence[str] | None = None) -> Hand:
        """Build from URDF text (Pinocchio's parser)."""
        try:
            model = pin.buildModelFromXML(urdf)
        except Exception as err:  # Pinocchio raises RuntimeError/ValueError on bad XML
            raise InvalidInputError(f"Pinocchio could not parse the URDF: {str(err).splitlines()[0] if str(err) else err}") from err
        return cls(model, fingertip_frames, urdf=urdf, name=name, package_dirs=package_dirs)

    @classmethod
    def from_urdf_file(cls, path: str | Path, fingertip_frames: Sequence[str], name: str = "",
                       package_dirs: Sequence[str] | None = None) -> Hand:
        """Build from a URDF file."""
        p = Path(path)
        if not p.is_file():
            raise InvalidInputError(f"URDF file {str(p)!r} does not exist")
        return cls.from_urdf_string(p.read_text(), fingertip_frames, name=name, package_dirs=package_dirs)

    @classmethod
    def paper(cls, **spec_kwargs) -> Hand:
        """The hand of section 2 of [HLP]_ (generated URDF, see :mod:`hand_models.paper_hand`)."""
        from hand_models.paper_hand import PAPER_TIP_FRAMES, paper_hand_urdf

        return cls.from_urdf_string(paper_hand_urdf(**spec_kwargs), PAPER_TIP_FRAMES, name="paper")

    @classmethod
    def allegro(cls, side: str = "right") -> Hand:
        """The Allegro hand from example-robot-data (index, middle, ring, thumb)."""
        from hand_models.allegro import ALLEGRO_TIP_FRAMES, allegro_package_dir, allegro_urdf_path

        return cls.from_urdf_file(allegro_urdf_path(side), ALLEGRO_TIP_FRAMES, name=f"allegro_{side}",
                                  package_dirs=[str(allegro_package_dir(side))])

    # ------------------------------------------------------------ properties
    @property
    def n_fingers(self) -> int:
        """Number of fingers F."""
        return len(self.fingers)

    @property
    def nq(self) -> int:
        """Size of the configuration vector."""
        return self.model.nq

    @property
    def fingertip_frames(self) -> tuple[str, ...]:
        """Fingertip frame names in finger order."""
        return tuple(f.tip_frame for f in self.fingers)

    @property
    def tip_radii(self) -> np.ndarray:
        r"""Radius :math:`\rho_i` [length] of each fingertip, shape (F,).

        Read from the URDF's **collision** geometry: a sphere attached to the
        fingertip frame's link and centred on the fingertip frame (the Allegro hand:
        0.012 m on every ``link_*_tip``).  A finger without one has :math:`\rho_i = 0`
        (point contact, as in the paper: the paper's generated hand has its tip
        sphere as visual geometry only).  A hand built without URDF text has 0.
        In contact the fingertip frame (the sphere's centre) is :math:`\rho_i` from
        the object along its normal.
        """
        if not hasattr(self, "_tip_radii"):
            self._tip_radii = self._read_tip_radii()
        return self._tip_radii.copy()

    @property
    def tip_radius(self) -> float:
        """The common fingertip radius [length] of :attr:`tip_radii`.

        Raises
        ------
        UnsupportedModelError
            If the fingers have different radii (the planners take one radius).
        """
        r = self.tip_radii
        if np.ptp(r) > 1e-12:
            raise UnsupportedModelError(
                f"the fingertips of hand {self.name!r} have different radii {np.round(r, 6).tolist()}; "
                "the planners need one fingertip radius (pass tip_radius= explicitly)"
            )
        return float(r[0])

    def _read_tip_radii(self) -> np.ndarray:
        out = np.zeros(self.n_fingers)
        if not self.urdf:
            return out
        import coal

        try:
            gm = pin.buildGeomFromUrdfString(self.model, self.urdf, pin.GeometryType.COLLISION,
                                             package_dirs=list(self.package_dirs))
        except Exception as err:  # Pinocchio: RuntimeError/ValueError on missing meshes
            raise InvalidInputError(f"cannot read the collision geometry of hand {self.name!r} to find its "
                                    f"fingertip radii: {str(err).splitlines()[0] if str(err) else err}") from err
        for k, f in enumerate(self.fingers):
            frame = self.model.frames[f.frame_id]
            for g in gm.geometryObjects:
                if g.parentJoint != frame.parentJoint or not isinstance(g.geometry, coal.Sphere):
                    continue
                # centred on the tip frame: both placements are relative to the parent joint
                offset = (frame.placement.inverse() * g.placement).translation
                if np.linalg.norm(offset) < 1e-9:
                    out[k] = max(out[k], float(g.geometry.radius))
        return out

    def finger(self, i: int) -> Finger:
        """Finger ``i`` (1-based)."""
        if not isinstance(i, (int, np.integer)) or not 1 <= i <= self.n_fingers:
            raise InvalidInputError(f"finger index {i!r} out of range; allowed 1..{self.n_fingers}")
        return self.fingers[int(i) - 1]

    def neutral(self) -> np.ndarray:
        """Joint mid-range configuration, shape (nq,)."""
        return 0.5 * (self.lower + self.upper)

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.nq,):
            raise InvalidInputError(f"q has {q.size} entries; this hand has nq = {self.nq}")
        if not np.all(np.isfinite(q)):
            raise InvalidInputError("q must be finite")
        return q

    # ------------------------------------------------------- forward kinematics
    def fingertip_positions(self, q) -> np.ndarray:
        """Palm-frame fingertip positions p_pf_i, shape (F, 3)."""
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, q)
        out = np.empty((self.n_fingers, 3))
        for k, f in enumerate(self.fingers):
            out[k] = pin.updateFramePlacement(self.model, self.data, f.frame_id).translation
        return out

    def fingertip_jacobians(self, q) -> list[np.ndarray]:
        """Linear Jacobians J^v_pf_i of eq. (2), LOCAL_WORLD_ALIGNED, each (3, n_i) over the finger's own joints."""
        q = self._q(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        out = []
        for f in self.fingers:
            J = pin.getFrameJacobian(self.model, self.data, f.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            out.append(np.array(J[:3, f.idx_v]))
        return out

    def kinematics(self, q) -> tuple[np.ndarray, list[np.ndarray]]:
        """Fingertip positions (F, 3) and Jacobians [(3, n_i)] from one Pinocchio pass."""
        J = self.fingertip_jacobians(q)
        p = np.array([self.data.oMf[f.frame_id].translation for f in self.fingers])
        return p, J

    def sigma_min(self, q) -> np.ndarray:
        """Smallest singular value of each finger's 3 x n_i linear Jacobian, shape (F,)."""
        return np.array([np.linalg.svd(J, compute_uv=False)[-1] for J in self.fingertip_jacobians(q)])

    def joint_limit_margins(self, q) -> np.ndarray:
        """min(q - lower, upper - q) per joint [rad], shape (nq,); negative means outside the limits."""
        q = self._q(q)
        return np.minimum(q - self.lower, self.upper - q)

    def check_nonsingular(self, q, tol: float = DEFAULT_SINGULAR_TOL, fingers: Sequence[int] | None = None) -> np.ndarray:
        """Raise :class:`SingularConfigurationError` naming the first finger with sigma_min < ``tol``."""
        s = self.sigma_min(q)
        for k in fingers if fingers is not None else range(1, self.n_fingers + 1):
            if s[k - 1] < tol:
                raise SingularConfigurationError(k, float(s[k - 1]), tol)
        return s

    # -------------------------------------------------------- input transforms
    def joint_rates_from_tip_velocities(self, q, tip_velocities, *, tol: float = DEFAULT_SINGULAR_TOL,
                                        q_null_rate=None) -> np.ndarray:
        r"""Joint rates from palm-frame fingertip velocities: :math:`\dot q_i = (J^v_{pf_i})^{-1} v_{pf_i}`.

        The block-diagonal inverse of eqs. (10), (20), (22), (30), (32).  For a
        redundant finger (n_i > 3) the minimum-norm solution plus the null-space
        projection of ``q_null_rate`` (shape (nq,), optional).

        Parameters
        ----------
        q : array_like, shape (nq,)
        tip_velocities : array_like, shape (F, 3)
            Palm-frame fingertip velocities.

        Returns
        -------
        ndarray, shape (nq,)

        Raises
        ------
        SingularConfigurationError
            If a finger's sigma_min is below ``tol`` (the message names the finger).
        """
        v = np.asarray(tip_velocities, dtype=float)
        if v.shape != (self.n_fingers, 3):
            raise InvalidInputError(f"tip velocities must have shape ({self.n_fingers}, 3), got {v.shape}")
        Js = self.fingertip_jacobians(q)
        qd = np.zeros(self.model.nv)
        for f, J, vi in zip(self.fingers, Js, v):
            U, s, Vt = np.linalg.svd(J, full_matrices=True)
            if s[-1] < tol:
                raise SingularConfigurationError(f.index, float(s[-1]), tol)
            qi = Vt[: len(s)].T @ ((U.T @ vi) / s)
            if q_null_rate is not None and J.shape[1] > 3:
                N = Vt[len(s):].T
                qi = qi + N @ (N.T @ np.asarray(q_null_rate, dtype=float)[f.idx_v])
            qd[f.idx_v] = qi
        return qd

    def joint_rates_object_motion(self, q, p_palm_object, v_o, w_o, free_tip_velocities=None,
                                  *, tol: float = DEFAULT_SINGULAR_TOL) -> np.ndarray:
        r"""Eqs. (10)/(20) (all fingers in contact) and (22) (some fingers free).

        Fingers in contact follow the object: :math:`v_{pf_i} = v_o + \omega_o \times (p_{pf_i} - p_o)`
        (eq. 5 with the object origin ``p_palm_object``; the paper takes it at the palm
        origin).  A free finger ``k`` follows ``free_tip_velocities[k]`` (palm frame).

        Parameters
        ----------
        q : (nq,)
        p_palm_object : (3,) object origin in the palm frame.
        v_o, w_o : (3,) object linear and angular velocity, palm frame [length/s], [rad/s].
        free_tip_velocities : dict {finger (1-based): (3,)} , optional

        Returns
        -------
        ndarray, shape (nq,)
        """
        p = self.fingertip_positions(q)
        v = np.asarray(v_o, dtype=float).reshape(3) + np.cross(np.asarray(w_o, dtype=float).reshape(3),
                                                                 p - np.asarray(p_palm_object, dtype=float).reshape(3))
        for k, vk in (free_tip_velocities or {}).items():
            self.finger(k)
            v[k - 1] = np.asarray(vk, dtype=float).reshape(3)
        return self.joint_rates_from_tip_velocities(q, v, tol=tol)

    # --------------------------------------------------------------------- IK
    def _finger_position(self, f: Finger, q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, f.frame_id).translation.copy()

    def _finger_jacobian(self, f: Finger, q: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, f.frame_id)
        J = pin.getFrameJacobian(self.model, self.data, f.frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(J[:3, f.idx_v])

    def solve_finger_ik(self, i: int, p_palm, q_start, *, tol: float = 1e-12, max_iter: int = 100,
                        respect_limits: bool = True, damping: float = 1e-9, null_target=None,
                        wrap: bool = True, null_gain: float = 0.5) -> np.ndarray:
        """Damped Newton IK of finger ``i`` to the palm-frame point ``p_palm`` from ``q_start`` (nq,).

        Only finger ``i``'s joints change.  Redundant fingers move in the null space
        toward ``null_target`` (default: joint mid-range) with gain ``null_gain`` while
        the residual exceeds 1e-6 (0 turns it off: pure Gauss-Newton).  With ``wrap`` a revolute
        angle outside its limits is replaced by its copy +-2 pi inside them (right for
        enumerating IK branches, wrong for continuing a trajectory, where it would hide
        a limit crossing).  Returns the full q (nq,).

        Raises
        ------
        IKError
            If no solution within ``tol`` [length] (and within the limits, if asked) is found.
        """
        f = self.finger(i)
        q = self._q(q_start).copy()
        target = np.asarray(p_palm, dtype=float).reshape(3)
        null_target = self.neutral() if null_target is None else np.asarray(null_target, dtype=float)
        lo, hi = self.lower[f.idx_q], self.upper[f.idx_q]
        r = self._finger_position(f, q) - target
        for _ in range(max_iter):
            n0 = np.linalg.norm(r)
            if n0 < tol:
                break
            J = self._finger_jacobian(f, q)
            JJt = J @ J.T + damping * np.eye(3)
            dq = -J.T @ np.linalg.solve(JJt, r)
            if J.shape[1] > 3 and n0 > 1e-6 and null_gain > 0:
                # posture term in the null space; dropped for the final Newton polish,
                # where its second-order effect would stall convergence
                N = np.eye(J.shape[1]) - J.T @ np.linalg.solve(JJt, J)
                dq = dq + null_gain * N @ (null_target[f.idx_q] - q[f.idx_q])
            step = 1.0
            while True:  # backtracking on the residual norm (FK only)
                q_try = q.copy()
                q_try[f.idx_q] += step * dq
                r_try = self._finger_position(f, q_try) - target
                if np.linalg.norm(r_try) < n0 or step < 1e-4:
                    break
                step *= 0.5
            q, r = q_try, r_try
        # a revolute angle outside its limits may have a copy q +- 2 pi inside them
        for k, (iq, rev) in enumerate(zip(f.idx_q, f.revolute)):
            if rev and wrap:
                for shift in (-2 * np.pi, 2 * np.pi):
                    if not lo[k] <= q[iq] <= hi[k] and lo[k] <= q[iq] + shift <= hi[k]:
                        q[iq] += shift
        if np.linalg.norm(r) >= tol * 10:
            raise IKError(f"finger {i}: no IK solution reaching {target} (residual {np.linalg.norm(r):.2e}) from the given start")
        if respect_limits and (np.any(q[f.idx_q] < lo - 1e-12) or np.any(q[f.idx_q] > hi + 1e-12)):
            raise IKError(f"finger {i}: IK solution {q[f.idx_q]} violates the joint limits [{lo}, {hi}]")
        return q

    def ik_branches(self, i: int, p_palm, *, seeds_per_joint: int = 5, tol: float = 1e-12,
                    dedup_tol: float = 1e-6) -> list[np.ndarray]:
        """Every IK solution of the 3-joint finger ``i`` for the palm-frame target, within the joint limits.

        Multi-start damped Newton from a grid of ``seeds_per_joint**3`` starts across
        the limits; solutions equal within ``dedup_tol`` [rad] are merged.  Returned
        as the finger's joint vectors (3,), sorted lexicographically.

        Raises
        ------
        InvalidInputError
            For a redundant finger (n_i != 3): its solutions form a continuum; use
            :meth:`solve_finger_ik`.
        IKError
            If the target is out of reach (no solution from any start).
        """
        f = self.finger(i)
        if f.n_joints != 3:
            raise InvalidInputError(
                f"finger {i} has {f.n_joints} joints; ik_branches enumerates the finite branches of 3-joint fingers only "
                "(use solve_finger_ik for a redundant finger)"
            )
        target = np.asarray(p_palm, dtype=float).reshape(3)
        lo, hi = self.lower[f.idx_q], self.upper[f.idx_q]
        grids = [np.linspace(a, b, seeds_per_joint + 2)[1:-1] for a, b in zip(lo, hi)]
        base = self.neutral()
        sols: list[np.ndarray] = []
        for s0 in grids[0]:
            for s1 in grids[1]:
                for s2 in grids[2]:
                    q0 = base.copy()
                    q0[f.idx_q] = (s0, s1, s2)
                    try:
                        q = self.solve_finger_ik(i, target, q0, tol=tol, max_iter=60)
                    except IKError:
                        continue
                    qi = q[f.idx_q]
                    if not any(np.max(np.abs(qi - s)) < dedup_tol for s in sols):
                        sols.append(qi)
        if not sols:
            raise IKError(f"finger {i}: target {target} is out of reach (no IK solution within the joint limits)")
        return sorted(sols, key=lambda s: tuple(np.round(s, 9)))

    def set_finger(self, q, i: int, q_finger) -> np.ndarray:
        """Copy of ``q`` with finger ``i``'s joints set to ``q_finger`` (n_i,)."""
        q = self._q(q).copy()
        f = self.finger(i)
        qf = np.asarray(q_finger, dtype=float).reshape(-1)
        if qf.shape != (f.n_joints,):
            raise InvalidInputError(f"finger {i} has {f.n_joints} joints, got {qf.size} values")
        q[f.idx_q] = qf
        return q

    def describe(self) -> str:
        """A short text description: fingers, joints, limits."""
        lines = [f"hand {self.name!r}: {self.n_fingers} fingers, nq = {self.nq}"]
        for f in self.fingers:
            lims = ", ".join(f"[{self.lower[k]:.3f}, {self.upper[k]:.3f}]" for k in f.idx_q)
            lines.append(f"  finger {f.index}: tip {f.tip_frame}; joints {', '.join(f.joint_names)}; limits {lims}")
        return "\n".join(lines)

