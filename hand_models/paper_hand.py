r"""The hand of section 2 of [HLP]_: four fingers, three revolute joints each.

Finger ``i`` is mounted at the palm transform :math:`T_{p0fi}` (section 2).  In the
finger's base frame:

* joint 1 rotates about the base z axis (angle :math:`\bar q(1)`);
* joint 2, at the base, rotates about the (rotated) y axis: link 1 (length 1) makes
  the angle :math:`\bar q(2)` with the base z axis;
* joint 3, at the end of link 1, rotates about **-y**: link 2 (length 1) makes the
  angle :math:`\bar q(2) - \bar q(3)` with the base z axis.

So the fingertip in the base frame is

.. math:: p_b = \big(r \cos\bar q_1,\ r \sin\bar q_1,\ \cos\bar q_2 + \cos(\bar q_2 - \bar q_3)\big),
   \quad r = \sin\bar q_2 + \sin(\bar q_2 - \bar q_3),

which is the convention under which finger 1's palm-frame linear Jacobian equals
eq. (3) in columns 1 and 2 *exactly*.  Column 3 of eq. (3) as printed is the negative
of :math:`\partial p/\partial \bar q_3`: no forward kinematics can produce it, since its
mixed partials disagree with column 2 (:func:`paper_jacobian_eq3` reproduces the
printed matrix so that a test can show it; see ``docs/paper_notes.md``).

The paper gives no joint limits.  At the initial grasp the elbow-down posture has
:math:`\bar q_2 \approx 168^\circ`, only 12 degrees from :math:`\pi`, so limits of
:math:`\pm\pi` on joint 2 would put the seam of that revolute joint right next to the
posture that keeps the distal link clear of the egg (the elbow-up distal link lies
within half a degree of tangent to the egg).  The generated hand therefore turns
joint 2 in :math:`[-\pi/2, 3\pi/2]` (joints 1 and 3 in :math:`[-\pi, \pi]`); pass
``lower=-pi, upper=pi`` for the symmetric ranges.

Geometry: links are thin capsules (radius 0.005 for unit links: the clearance check
of issue 5 fails from about 30 degrees on with radius 0.01), joints and fingertips are
spheres of radius 0.03.
"""

from __future__ import annotations

import math

import numpy as np

from hand_models.urdf import FingerSpec, HandSpec, JointSpec, hand_urdf

__all__ = [
    "PAPER_FINGER_BASES",
    "paper_hand_spec",
    "paper_hand_urdf",
    "paper_finger_fk",
    "paper_finger_jacobian",
    "paper_jacobian_eq3",
    "paper_finger_ik",
    "PAPER_TIP_FRAMES",
    "PAPER_JOINT_LIMITS",
]


def _T(R, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


#: T_p0f1..T_p0f4 of section 2, palm-from-finger-base homogeneous transforms.
PAPER_FINGER_BASES: tuple[np.ndarray, ...] = (
    _T([[-1, 0, 0], [0, -1, 0], [0, 0, 1]], [1, 1, 0]),
    _T([[0, -1, 0], [1, 0, 0], [0, 0, 1]], [1, -1, 0]),
    _T([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], [-1, 1, 0]),
    _T([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [-1, -1, 0]),
)

#: fingertip frame names in finger order.
PAPER_TIP_FRAMES: tuple[str, ...] = tuple(f"finger{i}_tip" for i in range(1, 5))


#: default joint ranges [rad] of joints 1-3 (see the module docstring).
PAPER_JOINT_LIMITS: tuple[tuple[float, float], ...] = (
    (-math.pi, math.pi),
    (-math.pi / 2, 3 * math.pi / 2),
    (-math.pi, math.pi),
)


def paper_hand_spec(
    link_length: float = 1.0,
    link_radius: float = 0.005,
    tip_radius: float = 0.03,
    joint_radius: float = 0.03,
    tip_exclusion: float = 0.1,
    joint_limits=PAPER_JOINT_LIMITS,
    lower: float | None = None,
    upper: float | None = None,
) -> HandSpec:
    """The :class:`~hand_models.urdf.HandSpec` of the paper's hand (see module docstring).

    ``joint_limits`` holds three (lower, upper) pairs [rad] for joints 1-3 (every finger
    alike); ``lower``/``upper``, when given, set one range for all three joints instead
    (e.g. ``lower=-pi, upper=pi``).
    """
    up = _T(np.eye(3), [0, 0, link_length])
    if lower is not None or upper is not None:
        joint_limits = [(-math.pi if lower is None else lower, math.pi if upper is None else upper)] * 3
    lims = [tuple(map(float, lu)) for lu in joint_limits]
    if len(lims) != 3:
        raise ValueError(f"joint_limits needs 3 (lower, upper) pairs, got {len(lims)}")
    fingers = []
    for base in PAPER_FINGER_BASES:
        joints = (
            JointSpec(origin=base, axis=(0.0, 0.0, 1.0), lower=lims[0][0], upper=lims[0][1]),
            JointSpec(origin=np.eye(4), axis=(0.0, 1.0, 0.0), lower=lims[1][0], upper=lims[1][1]),
            JointSpec(origin=up, axis=(0.0, -1.0, 0.0), lower=lims[2][0], upper=lims[2][1]),
        )
        fingers.append(FingerSpec(joints=joints, tip=up))
    return HandSpec(
        name="hlp_paper_hand",
        fingers=tuple(fingers),
        link_radius=link_radius,
        tip_radius=tip_radius,
        joint_radius=joint_radius,
        mount_radius=0.08,
        mount_height=0.06,
        tip_exclusion=tip_exclusion,
    )


def paper_hand_urdf(**kwargs) -> str:
    """URDF text of the paper's hand: joints ``finger{i}_joint{j}``, frames ``finger{i}_tip``.

    Keyword arguments go to :func:`paper_hand_spec` (link length, radii, limits).
    """
    return hand_urdf(paper_hand_spec(**kwargs))


def paper_finger_fk(q, finger: int = 1) -> np.ndarray:
    """Closed-form palm-frame fingertip of ``finger`` (1..4) at joint angles ``q`` (3,) [rad]."""
    q1, q2, q3 = np.asarray(q, dtype=float)
    r = math.sin(q2) + math.sin(q2 - q3)
    pb = np.array([r * math.cos(q1), r * math.sin(q1), math.cos(q2) + math.cos(q2 - q3), 1.0])
    return (PAPER_FINGER_BASES[finger - 1] @ pb)[:3]


def paper_finger_jacobian(q, finger: int = 1) -> np.ndarray:
    """Closed-form 3x3 palm-frame linear Jacobian of the fingertip of ``finger`` (the true derivative)."""
    q1, q2, q3 = np.asarray(q, dtype=float)
    s1, c1 = math.sin(q1), math.cos(q1)
    a = q2 - q3
    r = math.sin(q2) + math.sin(a)
    dr2, dr3 = math.cos(q2) + math.cos(a), -math.cos(a)
    dh2, dh3 = -math.sin(q2) - math.sin(a), math.sin(a)
    Jb = np.array(
        [
            [-r * s1, dr2 * c1, dr3 * c1],
            [r * c1, dr2 * s1, dr3 * s1],
            [0.0, dh2, dh3],
        ]
    )
    return PAPER_FINGER_BASES[finger - 1][:3, :3] @ Jb


def paper_jacobian_eq3(q) -> np.ndarray:
    r"""Eq. (3) of [HLP]_ *as printed*: finger 1's 3x3 linear Jacobian in the palm frame.

    Columns 1 and 2 equal :func:`paper_finger_jacobian`; column 3 is its negative.
    """
    q1, q2, q3 = np.asarray(q, dtype=float)
    s1, c1 = math.sin(q1), math.cos(q1)
    sa, ca_ = math.sin(q2 - q3), math.cos(q2 - q3)
    return np.array(
        [
            [s1 * (sa + math.sin(q2)), -c1 * ca_ * (1 + math.cos(q3)) + c1 * sa * math.sin(q3), -c1 * ca_],
            [-c1 * (sa + math.sin(q2)), -s1 * ca_ * (1 + math.cos(q3)) + s1 * sa * math.sin(q3), -s1 * ca_],
            [0.0, -sa * (1 + math.cos(q3)) - ca_ * math.sin(q3), -sa],
        ]
    )


def paper_finger_ik(p_palm, finger: int = 1, link_length: float = 1.0) -> list[np.ndarray]:
    """All closed-form IK solutions (up to 4) of ``finger`` for a palm-frame target, angles in (-pi, pi].

    Two branches of joint 1 (q1 and q1 - pi, with r of either sign) times two elbow
    postures.  Used as the independent reference for the numeric IK of
    :class:`stratopt.kinematics.hand.Hand`.
    """
    T = PAPER_FINGER_BASES[finger - 1]
    pb = T[:3, :3].T @ (np.asarray(p_palm, dtype=float) - T[:3, 3])
    L = link_length
    rho = math.hypot(pb[0], pb[1])
    sols = []
    for sign in (1.0, -1.0):
        q1 = math.atan2(sign * pb[1], sign * pb[0])
        r, h = sign * rho, pb[2]
        d = math.hypot(r, h)
        if d > 2 * L + 1e-12 or d < 1e-12:
            continue
        phi = math.atan2(r, h)  # direction of (r, h) from the z axis
        half = math.acos(min(1.0, d / (2 * L)))
        for e in (1.0, -1.0):
            a1 = phi + e * half  # link 1 angle from z
            a2 = phi - e * half  # link 2 angle from z
            q = np.array([q1, a1, a1 - a2])
            q = (q + math.pi) % (2 * math.pi) - math.pi
            if not any(np.allclose(q, s, atol=1e-9) for s in sols):
                sols.append(q)
    return sols
