"""The Allegro hand shipped by example-robot-data (robot files only; no Python loader in 6.x).

The URDF lies in the package's share folder,
``.../share/example-robot-data/robots/allegro_hand_description/urdf/allegro_{right,left}_hand.urdf``;
:func:`allegro_urdf_path` finds it through the installed distribution's file list.
Four fingers of four revolute joints (index, middle, ring, thumb); the fingertip
frames are the fixed ``link_*_tip`` links.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import metadata
from pathlib import Path

from stratopt.errors import InvalidInputError, StratoptError

__all__ = ["allegro_urdf_path", "allegro_package_dir", "ALLEGRO_TIP_FRAMES", "ALLEGRO_FINGER_NAMES"]

#: fingertip frames of the right hand, in the order index, middle, ring, thumb.
ALLEGRO_TIP_FRAMES: tuple[str, ...] = ("link_3.0_tip", "link_7.0_tip", "link_11.0_tip", "link_15.0_tip")
ALLEGRO_FINGER_NAMES: tuple[str, ...] = ("index", "middle", "ring", "thumb")


@lru_cache(maxsize=None)
def allegro_urdf_path(side: str = "right") -> Path:
    """Path of ``allegro_{side}_hand.urdf`` in the installed example-robot-data.

    Raises
    ------
    InvalidInputError
        If ``side`` is not ``"right"`` or ``"left"``.
    StratoptError
        If example-robot-data is not installed or does not ship the file.
    """
    if side not in ("right", "left"):
        raise InvalidInputError(f"Allegro hand side must be 'right' or 'left', got {side!r}")
    name = f"allegro_{side}_hand.urdf"
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError as err:
        raise StratoptError("example-robot-data is not installed (pip install example-robot-data)") from err
    for f in dist.files or ():
        if f.name == name and "allegro_hand_description" in str(f):
            path = Path(dist.locate_file(f)).resolve()
            if path.is_file():
                return path
    raise StratoptError(f"example-robot-data {dist.version} does not ship {name}")


def allegro_package_dir(side: str = "right") -> Path:
    """The folder to pass to Pinocchio as package dir: the URDF's mesh URIs read
    ``package://example-robot-data/robots/allegro_hand_description/meshes/...``, so
    this is the ``share`` folder that holds ``example-robot-data``."""
    return allegro_urdf_path(side).parents[4]
