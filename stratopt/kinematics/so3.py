r"""Rotations: axis-angle, rotation vectors, and fixed-axis XYZ angles.

Σ_fitted (eq. 28) drives the object orientation with three fictitious inputs
:math:`\omega_o = (\dot\phi_x, \dot\phi_y, \dot\phi_z)` (section 7) and treats them as
commuting coordinates, but rotations about fixed axes do not commute.  stratopt reads
the three orientation states of Σ_fitted, over one subsegment, as **fixed-axis XYZ
angles relative to the subsegment's start** (canonical coordinates of the second kind
on SO(3)): the flows of :math:`\omega_{o1}, \omega_{o2}, \omega_{o3}` applied in that
order for :math:`\alpha, \beta, \gamma` give

.. math:: R_F = R_z(\gamma)\, R_y(\beta)\, R_x(\alpha)\, R_I ,

so :func:`fixed_xyz_angles` of :math:`R_F R_I^T` gives durations that reach the target
rotation exactly (to round-off), away from the gimbal lock :math:`|\beta| = \pi/2`.
"""

from __future__ import annotations

import math

import numpy as np

from stratopt.errors import InvalidInputError

__all__ = ["axis_angle", "rotvec", "rotvec_of", "rot_x", "rot_y", "rot_z", "rot_about", "fixed_xyz_angles",
           "rotation_angle_between", "unit_axis"]


def unit_axis(axis) -> np.ndarray:
    """Normalise a rotation axis; :class:`InvalidInputError` if zero or non-finite."""
    a = np.asarray(axis, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InvalidInputError(f"rotation axis must be 3 finite numbers, got {axis!r}")
    n = float(np.linalg.norm(a))
    if n < 1e-12:
        raise InvalidInputError("rotation axis must be nonzero (got the zero vector)")
    return a / n


def axis_angle(axis, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) for ``angle`` [rad] about ``axis`` (Rodrigues)."""
    if not math.isfinite(angle):
        raise InvalidInputError(f"rotation angle must be finite, got {angle!r}")
    k = unit_axis(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def rotvec(w) -> np.ndarray:
    """exp of a rotation vector ``w`` (3,) [rad]."""
    w = np.asarray(w, dtype=float).reshape(3)
    th = float(np.linalg.norm(w))
    return np.eye(3) if th < 1e-300 else axis_angle(w / th, th)


def rotvec_of(R) -> np.ndarray:
    """log of a rotation matrix as a rotation vector (3,), angle in [0, pi]."""
    R = np.asarray(R, dtype=float)
    c = max(-1.0, min(1.0, (np.trace(R) - 1.0) / 2.0))
    th = math.acos(c)
    if th < 1e-12:
        return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    if math.pi - th < 1e-6:
        # near pi: axis from the symmetric part
        B = (R + np.eye(3)) / 2.0
        k = np.sqrt(np.clip(np.diag(B), 0.0, None))
        i = int(np.argmax(k))
        k = B[i] / k[i]
        return th * k / np.linalg.norm(k)
    return th / (2.0 * math.sin(th)) * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])


def rot_x(a: float) -> np.ndarray:
    """Rotation about the x axis by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    """Rotation about the y axis by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    """Rotation about the z axis by ``a`` [rad]."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_about(k: int, a: float) -> np.ndarray:
    """Rotation about palm axis ``k`` (0 = x, 1 = y, 2 = z) by ``a`` [rad]."""
    return (rot_x, rot_y, rot_z)[k](a)


def fixed_xyz_angles(R) -> np.ndarray:
    r"""(alpha, beta, gamma) with :math:`R = R_z(\gamma) R_y(\beta) R_x(\alpha)` (fixed axes, x first).

    Raises
    ------
    InvalidInputError
        Within 1e-6 of the gimbal lock :math:`|\beta| = \pi/2` (the split is not unique).
    """
    R = np.asarray(R, dtype=float)
    sb = -R[2, 0]
    if abs(sb) > 1.0 - 1e-12:
        raise InvalidInputError("rotation is at the gimbal lock of fixed-axis XYZ angles (|beta| = pi/2)")
    beta = math.asin(max(-1.0, min(1.0, sb)))
    alpha = math.atan2(R[2, 1], R[2, 2])
    gamma = math.atan2(R[1, 0], R[0, 0])
    return np.array([alpha, beta, gamma])


def rotation_angle_between(Ra, Rb) -> float:
    """Geodesic angle [rad] between two rotations (robust near 0)."""
    return float(np.linalg.norm(rotvec_of(np.asarray(Ra).T @ np.asarray(Rb))))
