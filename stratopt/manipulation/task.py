r"""The reorientation task and its subsegments (Algorithm 3, steps 1–5 of [HLP]_).

A :class:`ReorientationTask` rotates the object about a palm-frame ``axis`` by
``angle_deg`` with its position fixed.  :func:`generate_subsegments` moves the object
along the reference rotation :math:`R(\varphi) = \exp(\varphi\,\hat a)\,R_0` with the
contacts glued and *snaps* it before a fingertip leaves its region (the paper's
quadrants), or when the subsegment reaches ``max_segment_deg``.  At each snap the new
reference contacts come from the policy (the x = ±y, z = 0 intersections of the
rotated egg).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hand_models.surfaces import Surface
from stratopt.errors import InfeasibleTaskError, InvalidInputError
from stratopt.kinematics.fitted_map import object2palm
from stratopt.kinematics.so3 import axis_angle, unit_axis
from stratopt.manipulation.policy import ContactPolicy

__all__ = ["ReorientationTask", "Subsegment", "generate_subsegments"]


@dataclass(frozen=True)
class ReorientationTask:
    """Rotate the object about ``axis`` by ``angle_deg``, position fixed.

    Attributes
    ----------
    axis : (3,) palm-frame rotation axis (any nonzero length).
    angle_deg : float
        Total rotation [deg]; sign follows the right-hand rule about ``axis``.
    max_segment_deg : float
        Largest rotation of one subsegment [deg] (Algorithm 3, step 2).
    target_contacts : (F, 2) or None
        Final contacts (u_i, v_i) [rad] for the fitted stratified method (dexterous
        manipulation); ``None``: the policy's reference contacts at the final pose.
    lift : float
        Height of a relocating fingertip above the surface [length] (the moving-off
        flows of eq. (35) and the relocation paths of section 6).
    region_margin : float
        A fingertip must stay this far inside its region [length]; subsegments snap before.
    """

    axis: tuple = (1.0, 1.0, 1.0)
    angle_deg: float = 30.0
    max_segment_deg: float = 2.0
    target_contacts: tuple | None = None
    lift: float = 0.05
    region_margin: float = 0.02
    R_start: np.ndarray = field(default_factory=lambda: np.eye(3))
    p_object: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", tuple(float(a) for a in unit_axis(self.axis)))
        for name in ("angle_deg", "max_segment_deg", "lift", "region_margin"):
            v = getattr(self, name)
            if not isinstance(v, (int, float, np.floating)) or not math.isfinite(v):
                raise InvalidInputError(f"{name} must be a finite number, got {v!r}")
        if not 0 < self.max_segment_deg <= 90:
            raise InvalidInputError(f"max_segment_deg must be in (0, 90], got {self.max_segment_deg}")
        if abs(self.angle_deg) > 360:
            raise InvalidInputError(f"angle_deg must be within [-360, 360], got {self.angle_deg}")
        if self.lift <= 0:
            raise InvalidInputError(f"lift must be > 0, got {self.lift}")
        if self.target_contacts is not None:
            t = np.asarray(self.target_contacts, dtype=float)
            if t.ndim != 2 or t.shape[1] != 2 or not np.all(np.isfinite(t)):
                raise InvalidInputError(f"target_contacts must be finite (u, v) pairs, shape (F, 2); got {t.shape}")
            object.__setattr__(self, "target_contacts", tuple(map(tuple, t)))

    @property
    def angle(self) -> float:
        """Total rotation [rad]."""
        return math.radians(self.angle_deg)

    def rotation(self, phi: float) -> np.ndarray:
        """Reference palm-from-object rotation after rotating by ``phi`` [rad] along the task."""
        return axis_angle(self.axis, phi) @ np.asarray(self.R_start, dtype=float)

    def to_dict(self) -> dict:
        """JSON-ready description."""
        return {
            "axis": list(self.axis),
            "angle_deg": float(self.angle_deg),
            "max_segment_deg": float(self.max_segment_deg),
            "target_contacts": None if self.target_contacts is None else [list(c) for c in self.target_contacts],
            "lift": float(self.lift),
            "region_margin": float(self.region_margin),
        }


@dataclass(frozen=True)
class Subsegment:
    """One subsegment: the object from ``phi_start`` to ``phi_end`` [rad] along the task.

    ``contacts_start`` are the (glued) contacts during the object phase and
    ``contacts_end`` the reference contacts the fingers relocate to, both (F, 3).
    """

    index: int
    phi_start: float
    phi_end: float
    R_start: np.ndarray
    R_end: np.ndarray
    contacts_start: np.ndarray
    contacts_end: np.ndarray


def generate_subsegments(task: ReorientationTask, surface: Surface, policy: ContactPolicy,
                         contacts_start: np.ndarray | None = None, resolution_deg: float = 0.25) -> list[Subsegment]:
    """Algorithm 3, steps 1–5: snap the reference rotation into subsegments.

    From each snap the object turns with the contacts glued; the next snap is the last
    angle (on a ``resolution_deg`` grid, at most ``max_segment_deg`` further) at which
    every glued fingertip is still ``task.region_margin`` inside its region.

    Raises
    ------
    InfeasibleTaskError
        If a fingertip leaves its region within one grid step of a snap (no progress
        possible), naming the finger and the angle.
    """
    if not 0 < resolution_deg <= task.max_segment_deg:
        raise InvalidInputError(f"resolution_deg must be in (0, max_segment_deg], got {resolution_deg}")
    total = task.angle
    sign = 1.0 if total >= 0 else -1.0
    p = np.asarray(task.p_object, dtype=float)
    C = policy.reference_contacts(surface, task.rotation(0.0), p) if contacts_start is None else np.asarray(contacts_start)
    step = math.radians(resolution_deg)
    max_seg = math.radians(task.max_segment_deg)
    segs: list[Subsegment] = []
    phi = 0.0
    while abs(total - phi) > 1e-12:
        remaining = abs(total - phi)
        n = max(1, int(math.ceil(min(max_seg, remaining) / step - 1e-9)))
        best = None
        for k in range(1, n + 1):
            cand = phi + sign * min(k * step, max_seg, remaining)
            tips = object2palm(surface, task.rotation(cand), p, C)
            margin = policy.region_margin(tips)
            if np.any(margin < task.region_margin):
                finger = int(np.argmin(margin)) + 1
                if best is None:
                    raise InfeasibleTaskError(
                        f"finger {finger} leaves its region (margin {margin[finger - 1]:.3f} < {task.region_margin}) "
                        f"within {resolution_deg} deg of the snap at {math.degrees(phi):.2f} deg; no subsegment possible"
                    )
                break
            best = cand
        R0, R1 = task.rotation(phi), task.rotation(best)
        C_next = policy.reference_contacts(surface, R1, p)
        segs.append(Subsegment(len(segs), phi, best, R0, R1, np.array(C), C_next))
        phi, C = best, C_next
    return segs
