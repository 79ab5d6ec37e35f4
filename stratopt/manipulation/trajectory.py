r"""From phases of the fitted system to sampled joint trajectories (eqs. 29–32 of [HLP]_).

A *phase* is one flow of the fitted system (an object rotation about a palm axis, a
fingertip moving in its fitted coordinates) or one unconstrained relocation segment
(a straight palm-frame line, section 6).  :func:`sample_phases` samples every phase at
a fixed ``dt`` and turns it into joint angles by **predictor–corrector continuation**:

* predictor: one Euler step of the joint rates of eq. (30) (all fingers in contact),
  eq. (32) (a free finger in fitted coordinates) or eq. (22) (a free fingertip with a
  palm-frame velocity), from :mod:`stratopt.kinematics.fitted_map`;
* corrector: Newton's method on the contact constraint ``FK_i(q) = object2palm(...)``
  (eq. 29) for every finger that moves in the phase, so the contacts are exact to
  1e-12 at every sample whatever the step.

The corrector starts from the predicted q, so the IK branch is continued (the joint
step per sample is bounded; a jump raises :class:`InfeasibleTaskError`).  Fingers that
do not move in a phase keep their joint angles exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hand_models.surfaces import Surface
from stratopt.errors import IKError, InfeasibleTaskError, SingularConfigurationError, SurfaceSingularityError
from stratopt.kinematics.fitted_map import joint_rates_fitted, object2palm, palm2object
from stratopt.kinematics.hand import Hand
from stratopt.kinematics.so3 import rot_about

__all__ = ["Phase", "ObjectRotation", "FittedFingerMove", "PalmLineMove", "Samples", "sample_phases", "stratum_label"]


def stratum_label(in_contact) -> str:
    """``"S_"`` followed by the 1-based numbers of the fingers in contact (``"S_0"`` for none)."""
    idx = [str(i + 1) for i, c in enumerate(in_contact) if c]
    return "S_" + ("".join(idx) if idx else "0")


@dataclass
class Phase:
    """Base class: one phase of ``duration`` [s] with a label and bookkeeping."""

    active_input: str
    kind: str
    subsegment: int
    finger: int | None

    def length(self) -> float:  # path length in the phase's own coordinates
        raise NotImplementedError

    def state(self, s: float, R0: np.ndarray, uvz0: np.ndarray):
        """(R, uvz (F,3), palm_override {finger: p}) at phase parameter s in [0, 1]."""
        raise NotImplementedError

    def moving(self, n_fingers: int) -> list[int]:
        """1-based fingers whose joints move in this phase."""
        return [self.finger] if self.finger is not None else list(range(1, n_fingers + 1))

    def free(self) -> set[int]:
        """Fingers off the surface during the phase interior."""
        return {self.finger} if self.finger is not None else set()


@dataclass
class ObjectRotation(Phase):
    """Flow of ω_o(k): the object turns about palm axis ``axis`` (0, 1, 2) by ``angle`` [rad], contacts glued (eq. 28)."""

    axis: int = 0
    angle: float = 0.0

    def length(self) -> float:
        return abs(self.angle)

    def state(self, s, R0, uvz0):
        return rot_about(self.axis, self.angle * s) @ R0, uvz0, {}

    def velocities(self, duration: float):
        w = np.zeros(3)
        w[self.axis] = self.angle / duration
        return np.zeros(3), w


@dataclass
class FittedFingerMove(Phase):
    """A fingertip moves in its fitted coordinates by ``delta`` (du, dv, dz) (eqs. 31, 32); the object is still."""

    delta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ends_in_contact: bool = False

    def length(self) -> float:
        return float(np.linalg.norm(self.delta))

    def state(self, s, R0, uvz0):
        uvz = np.array(uvz0, dtype=float)
        uvz[self.finger - 1] = uvz0[self.finger - 1] + s * np.asarray(self.delta)
        return R0, uvz, {}


@dataclass
class PalmLineMove(Phase):
    """An unconstrained relocation segment: fingertip on a straight palm-frame line (section 6, eq. 22)."""

    p_start: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p_end: np.ndarray = field(default_factory=lambda: np.zeros(3))
    ends_in_contact: bool = False
    end_uvz: np.ndarray | None = None  # exact fitted coordinates of p_end (a contact), if known

    def length(self) -> float:
        return float(np.linalg.norm(np.asarray(self.p_end) - np.asarray(self.p_start)))

    def state(self, s, R0, uvz0):
        return R0, uvz0, {self.finger: np.asarray(self.p_start) + s * (np.asarray(self.p_end) - np.asarray(self.p_start))}


@dataclass
class Samples:
    """Sampled trajectory (arrays over T samples) and per-phase segment records."""

    times: np.ndarray
    q: np.ndarray
    R: np.ndarray
    fitted: np.ndarray
    in_contact: np.ndarray
    active_input: list
    stratum: list
    segments: list


def sample_phases(hand: Hand, surface: Surface, phases: list[Phase], q0: np.ndarray, R0: np.ndarray,
                  uvz0: np.ndarray, p_object=None, *, dt: float = 0.01, speed: float = 1.0,
                  max_joint_step: float = 0.25, t0: float = 0.0, null_gain: float = 1.0,
                  null_target=None) -> Samples:
    r"""Sample ``phases`` at ``dt`` [s] and solve the joint angles (see the module docstring).

    Each phase lasts ``max(length / speed, dt)`` seconds (the fictitious inputs have
    unit magnitude, Algorithm 1 step 4), rounded up to a whole number of samples.

    Redundant fingers (more than 3 joints) resolve the extra freedom by a null-space
    term in the predictor: finger i's rates are

    .. math:: \dot q_i = J_i^{+} v_i + N_i\, k\,(q_{ref} - q_i), \qquad N_i = I - J_i^{+} J_i,

    with gain k = ``null_gain`` [1/s] toward ``null_target`` :math:`q_{ref}` (default:
    joint mid-range, :meth:`Hand.neutral`).  The corrector is minimum-norm Gauss-Newton
    (``solve_finger_ik(..., null_gain=0)``): its steps lie in the row space of
    :math:`J_i`, so they do not undo the null-space term.  A finger that does not move
    in a phase keeps its joints.  k = 0 gives the minimum-norm rates.

    Parameters
    ----------
    q0 : (nq,) joint angles at the start (fingertips on ``uvz0``).
    R0 : (3, 3) object rotation at the start; uvz0 : (F, 3) fitted coordinates at the start.
    null_gain : float, k >= 0 [1/s].
    null_target : (nq,), optional; :math:`q_{ref}` [rad] (default mid-range).

    Raises
    ------
    InfeasibleTaskError
        If the IK fails (unreachable, joint limits), a Jacobian is singular, a joint jumps
        by more than ``max_joint_step`` [rad] in one sample, or a fingertip reaches a pole
        of the surface; the message names the time, phase and finger.
    """
    F = hand.n_fingers
    p_o = np.zeros(3) if p_object is None else np.asarray(p_object, dtype=float)
    q = np.array(q0, dtype=float)
    q_mid = hand.neutral() if null_target is None else np.asarray(null_target, dtype=float).reshape(hand.nq)
    R = np.array(R0, dtype=float)
    uvz = np.array(uvz0, dtype=float)
    times, qs, Rs, fits, contacts, active, strata, segments = [t0], [q.copy()], [R.copy()], [uvz.copy()], [], [""], [], []
    contact = np.ones(F, dtype=bool)
    contacts.append(contact.copy())
    strata.append(stratum_label(contact))
    t = t0
    for k, ph in enumerate(phases):
        duration = max(ph.length() / speed, dt)
        n = max(1, int(math.ceil(duration / dt - 1e-9)))
        h = duration / n
        R_start, uvz_start = R.copy(), uvz.copy()
        t_start = t
        moving = ph.moving(F)
        for j in range(1, n + 1):
            s = j / n
            where = f"t = {t + h:.3f} s (phase {k}: {ph.active_input}, subsegment {ph.subsegment})"
            try:
                R_new, uvz_new, override = ph.state(s, R_start, uvz_start)
                targets = object2palm(surface, R_new, p_o, uvz_new)
                for i, p in override.items():
                    targets[i - 1] = p
                null = None
                if any(hand.finger(i).n_joints > 3 for i in moving):
                    null = np.zeros(hand.nq)
                    for i in moving:
                        idx = hand.finger(i).idx_q
                        null[idx] = null_gain * (q_mid[idx] - q[idx])
                q_pred = q + h * _joint_rates(hand, q, surface, ph, R, uvz, p_o, duration, override, targets, null)
                q_new = q_pred
                for i in moving:
                    q_new = hand.solve_finger_ik(i, targets[i - 1], q_new, wrap=False, null_gain=0.0)
            except (IKError, SingularConfigurationError, SurfaceSingularityError) as err:
                raise InfeasibleTaskError(f"joint trajectory fails at {where}: {err}") from err
            jump = float(np.max(np.abs(q_new - q)))
            if jump > max_joint_step:
                raise InfeasibleTaskError(
                    f"joint trajectory jumps by {jump:.3f} rad (> {max_joint_step}) at {where}: IK branch switch or near-singular posture"
                )
            q, R, uvz = q_new, R_new, uvz_new
            contact = np.ones(F, dtype=bool)
            for i in ph.free():
                contact[i - 1] = s == 1.0 and getattr(ph, "ends_in_contact", False)
            fitted = uvz.copy()
            for i in override:
                end_uvz = getattr(ph, "end_uvz", None)
                if s == 1.0 and end_uvz is not None:
                    fitted[i - 1] = end_uvz
                else:
                    fitted[i - 1] = palm2object(surface, R, p_o, targets[i - 1], guess=fits[-1][i - 1])
            if override:
                uvz = fitted.copy()
            t = t_start + s * duration
            times.append(t)
            qs.append(q.copy())
            Rs.append(R.copy())
            fits.append(fitted)
            contacts.append(contact.copy())
            active.append(ph.active_input)
            strata.append(stratum_label(contact))
        segments.append(
            {
                "index": k,
                "kind": ph.kind,
                "t_start": float(t_start),
                "t_end": float(t),
                "stratum": stratum_label([i not in ph.free() for i in range(1, F + 1)]),
                "finger": ph.finger,
                "subsegment": ph.subsegment,
                "active_input": ph.active_input,
            }
        )
    return Samples(np.array(times), np.array(qs), np.array(Rs), np.array(fits), np.array(contacts), active, strata,
                   segments)


def _joint_rates(hand, q, surface, ph, R, uvz, p_o, duration, override, targets, null=None):
    """Predictor rates: eq. (30)/(32) for fitted phases, eq. (22) for palm-line phases."""
    F = hand.n_fingers
    if isinstance(ph, ObjectRotation):
        v_o, w_o = ph.velocities(duration)
        return joint_rates_fitted(hand, q, surface, R, p_o, uvz, v_o, w_o, q_null_rate=null)
    if isinstance(ph, FittedFingerMove):
        rates = np.zeros((F, 3))
        rates[ph.finger - 1] = np.asarray(ph.delta) / duration
        return joint_rates_fitted(hand, q, surface, R, p_o, uvz, np.zeros(3), np.zeros(3), rates, q_null_rate=null)
    if isinstance(ph, PalmLineMove):
        v = np.zeros((F, 3))
        v[ph.finger - 1] = (np.asarray(ph.p_end) - np.asarray(ph.p_start)) / duration
        return hand.joint_rates_from_tip_velocities(q, v, q_null_rate=null)
    raise TypeError(f"unknown phase type {type(ph).__name__}")
