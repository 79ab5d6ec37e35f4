r"""Relocation policies: where the fingers go back to, and which workspace each keeps.

The paper's quadrants and x = ±y, z = 0 contacts (section 2, Fig. 3; Algorithm 3,
steps 4 and 7) are a policy of *its* hand.  The planners take a policy object, so
another hand brings its own (issue 8: the Allegro hand).

A policy answers two questions:

* :meth:`ContactPolicy.reference_contacts` — the fitted coordinates (F, 3) of the
  contacts to relocate to when the object is at pose (R, p);
* :meth:`ContactPolicy.region_margin` — how far inside its workspace each fingertip
  is (positive inside), used to snap subsegments before a finger leaves it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from hand_models.surfaces import Surface
from stratopt.errors import InvalidInputError
from stratopt.grasp import PAPER_DIAGONALS, diagonal_contacts

__all__ = ["ContactPolicy", "PaperQuadrantPolicy", "NearestPointPolicy"]


class ContactPolicy(ABC):
    """Where fingers relocate to and which workspace region each finger keeps."""

    name: str = "policy"

    @abstractmethod
    def reference_contacts(self, surface: Surface, R_palm_object, p_palm_object) -> np.ndarray:
        """Fitted coordinates (F, 3) of the reference contacts for the object at (R, p)."""

    @abstractmethod
    def region_margin(self, fingertips_palm) -> np.ndarray:
        """Signed margin (..., F) of each fingertip inside its region [length]; > 0 inside."""


class PaperQuadrantPolicy(ContactPolicy):
    r"""The paper's policy: x = ±y, z = 0 contacts, and one palm quadrant per finger.

    Finger 1 keeps x > 0, y > 0; finger 2 x > 0, y < 0; finger 3 x < 0, y > 0;
    finger 4 x < 0, y < 0 (the quadrants of the bases :math:`T_{p0f1..4}`).  The margin
    of a fingertip is :math:`\min(s_x x, s_y y)`: its distance to the nearer
    quadrant boundary, negative once it has crossed one.
    """

    name = "paper-quadrants"

    def __init__(self, directions: np.ndarray = PAPER_DIAGONALS):
        self.directions = np.asarray(directions, dtype=float)
        self.signs = np.sign(self.directions[:, :2])

    def reference_contacts(self, surface, R_palm_object, p_palm_object) -> np.ndarray:
        return diagonal_contacts(surface, R_palm_object, p_palm_object, self.directions)

    def region_margin(self, fingertips_palm) -> np.ndarray:
        p = np.asarray(fingertips_palm, dtype=float)
        return np.min(p[..., :2] * self.signs, axis=-1)


class NearestPointPolicy(ContactPolicy):
    r"""Relocate each finger to the surface point nearest its *home* fingertip position.

    A policy for hands other than the paper's (issue 8): each finger ``i`` has a
    palm-frame home point :math:`h_i` (e.g. its fingertip in a comfortable grasp).
    The reference contact is the foot of the normal through :math:`h_i` on the object
    at its current pose, and the finger's region is the ball of radius ``radius``
    about :math:`h_i` (margin :math:`\rho - \lVert p_i - h_i\rVert`).  For a sphere the
    reference contacts are the same palm-frame points at every pose, so a grasp that
    is force closure at the start stays force closure after every relocation.

    Parameters
    ----------
    home_palm : (F, 3) home fingertip positions in the palm frame.
    radius : float or (F,) region radius per finger [length].
    """

    name = "nearest-point"

    def __init__(self, home_palm, radius):
        self.home = np.asarray(home_palm, dtype=float)
        if self.home.ndim != 2 or self.home.shape[1] != 3:
            raise InvalidInputError(f"home_palm must have shape (F, 3), got {self.home.shape}")
        self.radius = np.broadcast_to(np.asarray(radius, dtype=float), (self.home.shape[0],)).copy()
        if not np.all(self.radius > 0):
            raise InvalidInputError("region radius must be > 0")

    def reference_contacts(self, surface, R_palm_object, p_palm_object) -> np.ndarray:
        from stratopt.kinematics.fitted_map import palm2object

        uvz = palm2object(surface, R_palm_object, p_palm_object, self.home)
        uvz[:, 2] = 0.0
        return uvz

    def region_margin(self, fingertips_palm) -> np.ndarray:
        p = np.asarray(fingertips_palm, dtype=float)
        return self.radius - np.linalg.norm(p - self.home, axis=-1)
