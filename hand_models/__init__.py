"""What the hand and the object are: generated URDF hands and parametric surfaces.

* :func:`paper_hand_urdf` -- the 4-finger, 3-joint hand of section 2 of [HLP]_.
* :func:`allegro_urdf_path` -- the Allegro hand shipped by example-robot-data.
* :class:`Egg` (eq. 1), :class:`Sphere`, :class:`Ellipsoid` -- object surfaces.
"""

from hand_models.surfaces import Egg, Ellipsoid, Mesh, Sphere, Surface, surface_from_dict

__all__ = ["Egg", "Ellipsoid", "Mesh", "Sphere", "Surface", "surface_from_dict"]

from hand_models.allegro import ALLEGRO_TIP_FRAMES, allegro_package_dir, allegro_urdf_path  # noqa: E402
from hand_models.paper_hand import (  # noqa: E402
    PAPER_FINGER_BASES,
    PAPER_TIP_FRAMES,
    paper_hand_spec,
    paper_hand_urdf,
)
from hand_models.urdf import FingerSpec, HandSpec, JointSpec, hand_urdf  # noqa: E402

__all__ += [
    "ALLEGRO_TIP_FRAMES",
    "allegro_package_dir",
    "allegro_urdf_path",
    "PAPER_FINGER_BASES",
    "PAPER_TIP_FRAMES",
    "paper_hand_spec",
    "paper_hand_urdf",
    "FingerSpec",
    "HandSpec",
    "JointSpec",
    "hand_urdf",
]
