r"""The fitted-coordinate maps of section 5 of [HLP]_.

A fingertip is described in the *fitted* coordinates :math:`p^o_{pf_i} = (u_i, v_i, z_i)`:
:math:`(u_i, v_i)` are the surface parameters of the foot of the normal through the
fingertip and :math:`z_i` its distance along the **outward** normal (Fig. 5).

* :func:`object2palm` is eq. (29):
  :math:`p_{pf_i} = p_o + R_{po}\,\big(c(u_i, v_i) + z_i\, n(u_i, v_i)\big)`.
* :func:`palm2object` is its inverse (Newton projection along the normal).
* :func:`fitted_tip_velocities` and :func:`joint_rates_fitted` are the input
  transforms eq. (30) (all fingers in contact, :math:`\dot u = \dot v = \dot z = 0`) and
  eq. (32) (a free finger moving in its fitted coordinates).

Frames: ``R_palm_object`` (3, 3) rotates object-frame vectors into the palm frame,
``p_palm_object`` (3,) is the object origin in the palm frame.  The paper places the
object origin at the palm origin; we keep it general.

Eq. (32) as printed gives the free finger :math:`\dot q_1 = J^{v\,-1}_{pf_1}(\dot u_1, \dot v_1, \dot z_1)`,
which mixes units (a fingertip velocity is not a vector of parameter rates).  The
consistent form, used here, is
:math:`v_{pf_1} = v_o + \omega_o \times (p_{pf_1} - p_o) + R_{po}\,\partial(c + z n)/\partial(u, v, z)\,(\dot u_1, \dot v_1, \dot z_1)`:
the fitted coordinates live in the object frame, so a free fingertip with constant
(u, v, z) is carried along by the object (eq. 31 lets the object move in S_234 too).
"""

from __future__ import annotations

import numpy as np

from hand_models.surfaces import Surface
from stratopt.errors import InvalidInputError

__all__ = [
    "object2palm",
    "palm2object",
    "fitted_tip_velocities",
    "joint_rates_fitted",
    "check_rotation",
]


def check_rotation(R, what: str = "R_palm_object", tol: float = 1e-9) -> np.ndarray:
    """Validate a rotation matrix (3, 3): finite, orthonormal to ``tol``, det +1."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InvalidInputError(f"{what} must be a finite 3x3 rotation matrix, got shape {R.shape}")
    err = np.abs(R.T @ R - np.eye(3)).max()
    if err > tol or np.linalg.det(R) < 0:
        raise InvalidInputError(f"{what} is not a rotation (|R^T R - I| = {err:.1e}, det = {np.linalg.det(R):.3f})")
    return R


def _vec3(x, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (3,) or not np.all(np.isfinite(x)):
        raise InvalidInputError(f"{what} must be a finite 3-vector, got shape {x.shape}")
    return x


def object2palm(surface: Surface, R_palm_object, p_palm_object, uvz) -> np.ndarray:
    r"""Eq. (29): palm-frame fingertip positions from the object pose and fitted coordinates.

    Parameters
    ----------
    surface : Surface
    R_palm_object : (3, 3)
    p_palm_object : (3,)
    uvz : array_like, shape (..., 3)
        Fitted coordinates (u [rad], v [rad], z [length]).

    Returns
    -------
    ndarray, shape (..., 3)

    Raises
    ------
    SurfaceSingularityError
        At a pole of the parametrization.
    """
    R = check_rotation(R_palm_object)
    p = _vec3(p_palm_object, "p_palm_object")
    return surface.offset_point(uvz) @ R.T + p


def palm2object(surface: Surface, R_palm_object, p_palm_object, p_palm, guess=None) -> np.ndarray:
    """Inverse of :func:`object2palm`: fitted coordinates (..., 3) of palm-frame points (..., 3).

    ``guess`` (..., 3) seeds Newton's method (e.g. the previous trajectory sample);
    without it the nearest foot of the normal is found from a parameter grid.
    """
    R = check_rotation(R_palm_object)
    p = _vec3(p_palm_object, "p_palm_object")
    pts = np.asarray(p_palm, dtype=float)
    if pts.shape[-1:] != (3,):
        raise InvalidInputError(f"palm points must have a last axis of size 3, got shape {pts.shape}")
    return surface.project((pts - p) @ R, guess=guess)


def fitted_tip_velocities(surface: Surface, R_palm_object, p_palm_object, uvz, v_o, w_o, uvz_rate=None) -> np.ndarray:
    r"""Palm-frame fingertip velocities of the fitted system, shape (F, 3).

    .. math:: v_{pf_i} = v_o + \omega_o \times (p_{pf_i} - p_o)
              + R_{po}\, \frac{\partial (c + z n)}{\partial (u, v, z)}\Big|_{(u_i, v_i, z_i)} (\dot u_i, \dot v_i, \dot z_i)

    with :math:`p_{pf_i}` from eq. (29).  Zero fitted rates give the fingers in
    contact of eq. (30); a nonzero row is a free finger of eqs. (31), (32).

    Parameters
    ----------
    uvz : (F, 3) fitted coordinates.
    v_o, w_o : (3,) object velocity and angular velocity in the palm frame.
    uvz_rate : (F, 3), optional; default zeros (all fingers in contact).
    """
    R = check_rotation(R_palm_object)
    p_o = _vec3(p_palm_object, "p_palm_object")
    uvz = np.asarray(uvz, dtype=float)
    if uvz.ndim != 2 or uvz.shape[1] != 3:
        raise InvalidInputError(f"uvz must have shape (F, 3), got {uvz.shape}")
    rates = np.zeros_like(uvz) if uvz_rate is None else np.asarray(uvz_rate, dtype=float)
    if rates.shape != uvz.shape:
        raise InvalidInputError(f"uvz_rate must have shape {uvz.shape}, got {rates.shape}")
    p = object2palm(surface, R, p_o, uvz)
    v = _vec3(v_o, "v_o") + np.cross(_vec3(w_o, "w_o"), p - p_o)
    moving = np.any(rates != 0.0, axis=1)
    if np.any(moving):
        J = surface.offset_jacobian(uvz[moving])  # (k, 3, 3)
        v[moving] += np.einsum("ij,kjl,kl->ki", R, J, rates[moving])
    return v


def joint_rates_fitted(hand, q, surface: Surface, R_palm_object, p_palm_object, uvz, v_o, w_o,
                       uvz_rate=None, *, tol: float | None = None, q_null_rate=None) -> np.ndarray:
    """Eqs. (30)/(32): joint rates (nq,) realising the fitted system's fictitious inputs.

    ``hand`` is a :class:`~stratopt.kinematics.hand.Hand`; the fingertip velocities of
    :func:`fitted_tip_velocities` are mapped through each finger's inverse Jacobian.

    Raises
    ------
    SingularConfigurationError
        If a finger Jacobian is singular (names the finger and its sigma_min).
    """
    v = fitted_tip_velocities(surface, R_palm_object, p_palm_object, uvz, v_o, w_o, uvz_rate)
    kwargs = {} if tol is None else {"tol": tol}
    return hand.joint_rates_from_tip_velocities(q, v, q_null_rate=q_null_rate, **kwargs)

