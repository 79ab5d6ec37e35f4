"""URDF text from a hand description.

A hand is a palm (the URDF root link ``palm``) and fingers; every finger is a serial
chain of revolute joints ending in a fingertip frame.  The description is geometric
(transforms, axes, limits) and the generated URDF is what Pinocchio loads: the rest
of stratopt takes its kinematics from ``pin.buildModelFromXML`` of this text, never
from the description itself.

Geometry written for every finger: a cylinder along each link (from a joint to the
next joint or to the tip), a sphere at every joint and a sphere at the fingertip
(together a capsule chain), as ``<visual>`` and ``<collision>``, except next to the
fingertip: the fingertip sphere is visual only and the distal link's collision
cylinder stops ``tip_exclusion`` short of the tip (the tip touches the object by
design).  The palm gets a mount (short cylinder) under each finger base.  Lengths in the model's unit (the
paper's hand: unit links), angles in radians.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from stratopt.errors import InvalidInputError

__all__ = ["JointSpec", "FingerSpec", "HandSpec", "hand_urdf", "rpy_from_matrix"]


@dataclass(frozen=True)
class JointSpec:
    """A revolute joint of a finger.

    Attributes
    ----------
    origin : ndarray, shape (4, 4)
        Homogeneous transform from the previous link frame (the palm for the first
        joint) to this joint's frame at q = 0.
    axis : ndarray, shape (3,)
        Rotation axis in the joint frame (unit vector).
    lower, upper : float
        Joint limits [rad].
    """

    origin: np.ndarray
    axis: tuple[float, float, float]
    lower: float = -math.pi
    upper: float = math.pi
    effort: float = 10.0
    velocity: float = 10.0


@dataclass(frozen=True)
class FingerSpec:
    """A finger: its joints in order from the palm and the fingertip offset.

    Attributes
    ----------
    joints : sequence of JointSpec
    tip : ndarray, shape (4, 4)
        Transform from the last joint frame to the fingertip frame.
    """

    joints: tuple[JointSpec, ...]
    tip: np.ndarray


@dataclass(frozen=True)
class HandSpec:
    """A whole hand.

    Attributes
    ----------
    name : str
        URDF robot name.
    fingers : sequence of FingerSpec
        Finger ``i`` (1-based) gets joints ``finger{i}_joint{j}`` and the fingertip
        frame ``finger{i}_tip``.
    link_radius, tip_radius, joint_radius : float
        Radii of the link cylinders, the fingertip sphere and the joint spheres.
    mount_radius, mount_height : float
        Palm mount (cylinder) under each finger base.
    tip_exclusion : float
        Length of the distal link, next to the fingertip, left out of the *collision*
        geometry: the fingertip touches the object by design (a point contact at the
        tip frame), so link-to-object clearance is measured on the rest of the finger.
        The fingertip sphere is visual only for the same reason.
    """

    name: str
    fingers: tuple[FingerSpec, ...]
    link_radius: float = 0.05
    tip_radius: float = 0.05
    joint_radius: float = 0.05
    mount_radius: float = 0.1
    mount_height: float = 0.1
    tip_exclusion: float = 0.1
    colors: dict = field(default_factory=lambda: {"link": (0.55, 0.6, 0.7, 1.0), "tip": (0.9, 0.35, 0.2, 1.0)})


def rpy_from_matrix(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    R = np.asarray(R, dtype=float)
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) > 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _check_transform(T, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise InvalidInputError(f"{what} must be a finite 4x4 homogeneous transform, got shape {T.shape}")
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
        raise InvalidInputError(f"{what} has a rotation block that is not a proper rotation")
    if np.abs(T[3] - [0, 0, 0, 1]).max() > 0:
        raise InvalidInputError(f"{what} must have last row [0 0 0 1]")
    return T


def _f(x: float) -> str:
    s = repr(float(x))
    return "0" if s in ("0.0", "-0.0") else s


def _origin(T: np.ndarray) -> str:
    r, p, y = rpy_from_matrix(T[:3, :3])
    xyz = " ".join(_f(v) for v in T[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{_f(r)} {_f(p)} {_f(y)}"/>'


def _segment_origin(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Transform placing a z-axis cylinder between points a and b (in the link frame)."""
    d = b - a
    length = np.linalg.norm(d)
    z = d / length
    ref = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, y, z])
    T[:3, 3] = (a + b) / 2
    return T


def _geometry_block(tag: str, origin: np.ndarray, geom: str, material: str | None) -> str:
    mat = f'<material name="{material}"/>' if (material and tag == "visual") else ""
    return f"    <{tag}>{_origin(origin)}<geometry>{geom}</geometry>{mat}</{tag}>"


def _link(name: str, shapes: Sequence[tuple]) -> str:
    """A link; each shape is (origin, geometry, material[, tags]) with tags ("visual", "collision")."""
    lines = [f"  <link name={quoteattr(name)}>"]
    for shape in shapes:
        origin, geom, material = shape[:3]
        tags = shape[3] if len(shape) > 3 else ("visual", "collision")
        for tag in tags:
            lines.append(_geometry_block(tag, origin, geom, material))
    lines.append('    <inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>')
    lines.append("  </link>")
    return "\n".join(lines)


def hand_urdf(spec: HandSpec) -> str:
    """URDF text for ``spec`` (see :class:`HandSpec` for the naming scheme).

    Raises
    ------
    InvalidInputError
        On a malformed transform, axis or limit.
    """
    if not spec.fingers:
        raise InvalidInputError("a hand needs at least one finger")
    out = ['<?xml version="1.0"?>', f"<robot name={quoteattr(spec.name)}>"]
    rl, gl, bl, al = spec.colors["link"]
    rt, gt, bt, at = spec.colors["tip"]
    out.append(f'  <material name="link"><color rgba="{rl} {gl} {bl} {al}"/></material>')
    out.append(f'  <material name="tip"><color rgba="{rt} {gt} {bt} {at}"/></material>')
    out.append('  <material name="palm"><color rgba="0.3 0.3 0.35 1"/></material>')

    mounts = []
    for i, finger in enumerate(spec.fingers, start=1):
        if not finger.joints:
            raise InvalidInputError(f"finger {i} has no joints")
        base = _check_transform(finger.joints[0].origin, f"finger {i} joint 1 origin")
        T = np.eye(4)
        T[:3, 3] = base[:3, 3] - np.array([0, 0, spec.mount_height / 2 + spec.joint_radius])
        mounts.append((T, f'<cylinder radius="{_f(spec.mount_radius)}" length="{_f(spec.mount_height)}"/>', "palm"))
    out.append(_link("palm", mounts))

    for i, finger in enumerate(spec.fingers, start=1):
        parent = "palm"
        n = len(finger.joints)
        for j, joint in enumerate(finger.joints, start=1):
            origin = _check_transform(joint.origin, f"finger {i} joint {j} origin")
            axis = np.asarray(joint.axis, dtype=float)
            if axis.shape != (3,) or not np.isfinite(axis).all() or np.linalg.norm(axis) < 1e-12:
                raise InvalidInputError(f"finger {i} joint {j}: axis must be a nonzero 3-vector, got {joint.axis}")
            axis = axis / np.linalg.norm(axis)
            if not (math.isfinite(joint.lower) and math.isfinite(joint.upper) and joint.lower < joint.upper):
                raise InvalidInputError(
                    f"finger {i} joint {j}: limits must be finite with lower < upper, got [{joint.lower}, {joint.upper}]"
                )
            link = f"finger{i}_link{j}"
            # geometry of this link: from its frame origin to the next joint (or the tip)
            nxt = finger.joints[j].origin if j < n else finger.tip
            nxt = _check_transform(nxt, f"finger {i} {'tip' if j == n else f'joint {j + 1} origin'}")
            shapes = [(np.eye(4), f'<sphere radius="{_f(spec.joint_radius)}"/>', "link")]
            a, b = np.zeros(3), nxt[:3, 3]
            length = float(np.linalg.norm(b - a))
            if length > 1e-9:
                cyl = f'<cylinder radius="{_f(spec.link_radius)}" length="{_f(length)}"/>'
                if j < n or spec.tip_exclusion <= 0:
                    shapes.append((_segment_origin(a, b), cyl, "link"))
                else:  # distal link: full visual, collision stops tip_exclusion short of the tip
                    shapes.append((_segment_origin(a, b), cyl, "link", ("visual",)))
                    keep = length - spec.tip_exclusion
                    if keep > 1e-9:
                        b2 = a + (b - a) * (keep / length)
                        short = f'<cylinder radius="{_f(spec.link_radius)}" length="{_f(keep)}"/>'
                        shapes.append((_segment_origin(a, b2), short, "link", ("collision",)))
            out.append(_link(link, shapes))
            out.append(
                f'  <joint name="finger{i}_joint{j}" type="revolute">\n'
                f'    <parent link="{parent}"/><child link="{link}"/>\n'
                f"    {_origin(origin)}\n"
                f'    <axis xyz="{" ".join(_f(v) for v in axis)}"/>\n'
                f'    <limit lower="{_f(joint.lower)}" upper="{_f(joint.upper)}" effort="{_f(joint.effort)}" velocity="{_f(joint.velocity)}"/>\n'
                "  </joint>"
            )
            parent = link
        tip = f"finger{i}_tip"
        out.append(_link(tip, [(np.eye(4), f'<sphere radius="{_f(spec.tip_radius)}"/>', "tip", ("visual",))]))
        out.append(
            f'  <joint name="finger{i}_tip_joint" type="fixed">\n'
            f'    <parent link="{parent}"/><child link="{tip}"/>\n'
            f"    {_origin(finger.tip)}\n"
            "  </joint>"
        )
    out.append("</robot>")
    return "\n".join(out) + "\n"
