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
from stratopt.grasp import PAPER_DIAGONALS, diagonal_contacts

__all__ = ["ContactPolicy", "PaperQuadrantPolicy"]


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
