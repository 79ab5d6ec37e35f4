r"""Grasps: the paper's reference contacts and the IK that puts the fingers on them.

The reference contacts of [HLP]_ (section 2, Fig. 1, Algorithm 3 steps 4 and 7) are
the intersections of the object surface with the lines :math:`x = \pm y` in the palm
plane :math:`z = 0`.  Finger ``i`` takes the ray toward its own base quadrant:
finger 1 (+x, +y), finger 2 (+x, -y), finger 3 (-x, +y), finger 4 (-x, -y) — the
quadrants of the bases :math:`T_{p0f1..4}`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

from hand_models.surfaces import Surface
from stratopt.errors import IKError, InvalidInputError
from stratopt.kinematics.fitted_map import check_rotation, object2palm, palm2object
from stratopt.kinematics.hand import Hand

__all__ = ["PAPER_DIAGONALS", "diagonal_contacts", "Grasp", "solve_grasp", "choose_branch"]

#: unit palm-frame directions of the x = +-y rays, in finger order.
PAPER_DIAGONALS: np.ndarray = np.array(
    [[1.0, 1.0, 0.0], [1.0, -1.0, 0.0], [-1.0, 1.0, 0.0], [-1.0, -1.0, 0.0]]
) / math.sqrt(2.0)


def diagonal_contacts(surface: Surface, R_palm_object=None, p_palm_object=None,
                      directions: np.ndarray = PAPER_DIAGONALS) -> np.ndarray:
    """Fitted coordinates (F, 3) of the surface points on the palm-frame rays ``directions`` from the palm origin.

    For the paper: the intersections of the (rotated) object with x = +-y in z = 0
    (Algorithm 3, steps 4 and 7).  The first crossing of each ray with the surface is
    found by a scan and Brent's method on the surface's implicit function, then
    projected to (u, v, z) (z = 0 up to 1e-12).

    Raises
    ------
    InvalidInputError
        If the palm origin is not inside the object, or a ray does not leave it.
    """
    R = np.eye(3) if R_palm_object is None else check_rotation(R_palm_object)
    p_o = np.zeros(3) if p_palm_object is None else np.asarray(p_palm_object, dtype=float).reshape(3)
    origin_obj = R.T @ (np.zeros(3) - p_o)
    if not surface.is_inside(origin_obj):
        raise InvalidInputError("the palm origin is not inside the object: the x = +-y rays have no first crossing")
    smax = 2.0 * (surface.bounding_radius + float(np.linalg.norm(p_o)))
    out = []
    for d in np.asarray(directions, dtype=float):
        d = d / np.linalg.norm(d)
        g = lambda s: float(surface.implicit_value(R.T @ (s * d - p_o)))  # noqa: E731
        grid = np.linspace(0.0, smax, 400)
        vals = surface.implicit_value((grid[:, None] * d - p_o) @ R)
        k = np.argmax(vals > 0)
        if vals[k] <= 0:
            raise InvalidInputError(f"the ray {d} does not leave the object within {smax:g}")
        s = brentq(g, grid[k - 1], grid[k], xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)
        out.append(palm2object(surface, R, p_o, s * d))
    return np.array(out)


@dataclass(frozen=True)
class Grasp:
    """A hand configuration with every fingertip on its contact.

    Attributes
    ----------
    q : ndarray, shape (nq,)
    contacts : ndarray, shape (F, 3)
        Fitted coordinates (u, v, z) of the contacts.
    fingertips_palm : ndarray, shape (F, 3)
        Fingertip positions from Pinocchio FK at ``q``.
    sigma_min : ndarray, shape (F,)
    joint_margin : ndarray, shape (nq,)
        Distance to the joint limits [rad].
    branches : list of list of ndarray
        For each finger, every IK branch found (each (n_i,)); empty for redundant fingers.
    contact_error : float
        Largest distance between a fingertip (Pinocchio FK) and its contact point [length].
    chosen : tuple of int
        Index of the chosen branch per finger (-1 for redundant fingers).
    """

    q: np.ndarray
    contacts: np.ndarray
    fingertips_palm: np.ndarray
    sigma_min: np.ndarray
    joint_margin: np.ndarray
    contact_error: float
    branches: list = field(default_factory=list)
    chosen: tuple = ()


def choose_branch(hand: Hand, finger: int, branches, q_base, posture: str = "elbow_up") -> int:
    """Pick a branch: ``"elbow_up"`` (highest last joint, then largest joint margin, then nearest mid-range) or ``"elbow_down"``.

    The paper's hand has, at each contact, two postures each with a copy at
    q1 - 180 deg that is geometrically the same arm; the copy nearer mid-range wins.
    """
    if posture not in ("elbow_up", "elbow_down"):
        raise InvalidInputError(f"unknown posture {posture!r}; allowed: 'elbow_up', 'elbow_down'")
    f = hand.finger(finger)
    import pinocchio as pin

    scores = []
    for b in branches:
        q = hand.set_finger(q_base, finger, b)
        pin.forwardKinematics(hand.model, hand.data, q)
        elbow_z = float(hand.data.oMi[f.joint_ids[-1]].translation[2])
        margin = float(np.min(hand.joint_limit_margins(q)[f.idx_q]))
        height = elbow_z if posture == "elbow_up" else -elbow_z
        spread = -float(np.linalg.norm(q[f.idx_q] - hand.neutral()[f.idx_q]))
        scores.append((round(height, 9), round(margin, 9), spread))
    return int(max(range(len(branches)), key=lambda k: scores[k]))


def solve_grasp(hand: Hand, surface: Surface, contacts, R_palm_object=None, p_palm_object=None,
                posture: str = "elbow_up", q_start=None) -> Grasp:
    """Joint configuration putting every fingertip on its contact (fitted coordinates (F, 3)).

    3-joint fingers: every IK branch is enumerated and one chosen by ``posture``
    (:func:`choose_branch`): one posture for all fingers or a sequence, one per finger.  Redundant fingers: damped Newton from ``q_start``
    (default mid-range) with the null space pulled to mid-range.

    Raises
    ------
    IKError
        If a contact is out of reach of its finger (names the finger).
    """
    R = np.eye(3) if R_palm_object is None else check_rotation(R_palm_object)
    p_o = np.zeros(3) if p_palm_object is None else np.asarray(p_palm_object, dtype=float).reshape(3)
    contacts = np.asarray(contacts, dtype=float)
    if contacts.shape != (hand.n_fingers, 3):
        raise InvalidInputError(f"contacts must have shape ({hand.n_fingers}, 3), got {contacts.shape}")
    targets = object2palm(surface, R, p_o, contacts)
    q = hand.neutral() if q_start is None else np.asarray(q_start, dtype=float).copy()
    branches, chosen = [], []
    postures = (posture,) * hand.n_fingers if isinstance(posture, str) else tuple(posture)
    if len(postures) != hand.n_fingers:
        raise InvalidInputError(f"give one posture or one per finger ({hand.n_fingers}), got {len(postures)}")
    for f in hand.fingers:
        if f.n_joints == 3:
            br = hand.ik_branches(f.index, targets[f.index - 1])
            k = choose_branch(hand, f.index, br, q, postures[f.index - 1])
            q = hand.set_finger(q, f.index, br[k])
            branches.append(br)
            chosen.append(k)
        else:
            q = hand.solve_finger_ik(f.index, targets[f.index - 1], q)
            branches.append([])
            chosen.append(-1)
    tips = hand.fingertip_positions(q)
    err = float(np.max(np.linalg.norm(tips - targets, axis=1)))
    if err > 1e-9:
        raise IKError(f"grasp IK residual {err:.2e} exceeds 1e-9")
    return Grasp(
        q=q,
        contacts=contacts,
        fingertips_palm=tips,
        sigma_min=hand.sigma_min(q),
        joint_margin=hand.joint_limit_margins(q),
        contact_error=err,
        branches=branches,
        chosen=tuple(chosen),
    )
