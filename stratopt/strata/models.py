r"""The stratified models of [HLP]_: :math:`\Sigma_f` (section 4) and :math:`\Sigma_{fitted}` (section 5).

State numbering (1-based in reports, as in the paper):

* :math:`\Sigma_f` (:func:`palm_system`): :math:`p_o` (1-3), orientation
  :math:`\theta` (4-6), then the palm-frame fingertip positions :math:`p_{f_i}`
  (7-9 for finger 1, 10-12 for finger 2, ...): :math:`6 + 3N` states (18 for N = 4).
* :math:`\Sigma_{fitted}` (:func:`fitted_system`): :math:`p_o` (1-3), :math:`\theta`
  (4-6), then :math:`(u_i, v_i, z_i)` per finger: :math:`6 + 3N` states; its bottom
  stratified system (eq. 34) drops the :math:`z_i`: :math:`6 + 2N` states (14).

Contact functions.  :math:`\Sigma_{fitted}`: :math:`\phi_i = z_i` (distance of
fingertip :math:`i` from the surface).  :math:`\Sigma_f`: an implicit function of the
egg of eq. (1), written in the object frame :math:`r = R(\theta)^T (p_{f_i} - p_o)`:

.. math:: \phi(r) = \sqrt{r_x^2 + r_y^2} - \rho\bigl(\arcsin(2 r_z/\pi)\bigr),
          \qquad \rho(u) = (1 + u/\pi)\cos u,

which is zero exactly on :math:`c(u, v)` (there :math:`r_z = \tfrac{\pi}{2}\sin u`
and :math:`\sqrt{r_x^2+r_y^2} = \rho(u)`), negative inside and positive outside; it
is a signed *radial* distance [length units of eq. 1], smooth for
:math:`|r_z| < \pi/2` off the z axis.  :math:`R(\theta)` is the rotation with
exponential coordinates (rotation vector) :math:`\theta`, Rodrigues' formula.

Orientation chart of :math:`\Sigma_f` (``chart=``):

``"paper"``
    eq. (19) as printed: :math:`\dot\theta = \omega_o` (three commuting coordinates)
    while contacting fingertips move by :math:`\dot p_{f_i} = v_o + \omega_o \times p_{f_i}`
    (:math:`[-p_{f_i}\times]\,\omega_o`) and :math:`\dot p_o = v_o`.
``"so3"``
    an SO(3)-consistent version: :math:`\theta` are exponential coordinates with
    :math:`\dot\theta = J_l(\theta)^{-1}\omega_o` (left Jacobian, spatial angular
    velocity, :math:`\dot R = [\omega_o]_\times R`), and a fingertip glued to the
    object moves with the object's material point,
    :math:`\dot p_{f_i} = v_o + \omega_o \times (p_{f_i} - p_o)`.  Valid for
    :math:`|\theta| < 2\pi`.  The two charts agree at :math:`\theta = 0, p_o = 0`
    (the paper's assumption that the frames' origins coincide).

Strata (``strata=``): ``"paper"`` gives the bottom stratum :math:`S_{12\dots N}`
and the :math:`N` strata with one finger free (eqs. 19, 21, 25 resp. 28, 31);
``"all"`` gives every subset of contacts down to :math:`S_0` (no contact), which
Theorem 1's nested sequences end at.  With no contact the object is not held, so
:math:`S_0` has only the fingertip fields; every other stratum has the six object
fields (:math:`v_o`, :math:`\omega_o`) plus three fields per free finger.

The initial grasp: :math:`p_o = 0`, :math:`\theta = 0`, fingertips on the egg at
``initial_contacts`` :math:`(u_i, v_i)`; for N = 4 by default the intersections of
the egg with :math:`x = \pm y` at :math:`u = 0`, i.e.
:math:`p_{f_i} = (\pm 1/\sqrt 2, \pm 1/\sqrt 2, 0)` in the order (+,+), (+,-), (-,+),
(-,-) of the finger bases :math:`T_{p0f1..4}`; for other N, :math:`u_i = 0`,
:math:`v_i = \pi/4 + 2\pi (i-1)/N`.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError
from stratopt.strata.stratified import Field, StratifiedSystem, Stratum

__all__ = [
    "palm_system",
    "fitted_system",
    "egg_point",
    "egg_implicit",
    "rotation_matrix",
    "left_jacobian_inverse",
    "skew",
    "initial_contacts",
    "stratum_name",
    "CHARTS",
    "STRATA_SETS",
]

CHARTS = ("paper", "so3")
STRATA_SETS = ("paper", "all")

# Below s = |theta|^2 = 1e-2 the coefficient functions use their Taylor series
# (truncation error < 1e-18 there); above, the closed forms on a clamped argument,
# so that neither branch is ever evaluated at the removable singularity theta = 0.
_S_SWITCH = 1e-2
# sin t / t, (1 - cos t) / t^2, (1 - (t/2) cot(t/2)) / t^2 as series in s = t^2.
_A_SERIES = (1.0, -1 / 6, 1 / 120, -1 / 5040, 1 / 362880, -1 / 39916800)
_B_SERIES = (1 / 2, -1 / 24, 1 / 720, -1 / 40320, 1 / 3628800, -1 / 479001600)
_C_SERIES = (1 / 12, 1 / 720, 1 / 30240, 1 / 1209600, 1 / 47900160, 691 / 1307674368000)


def skew(a) -> ca.SX:
    r""":math:`[a]_\times`, shape (3, 3), with :math:`[a]_\times b = a \times b`."""
    a = ca.SX(a)
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def _cross_unit(k: int, a) -> ca.SX:
    """:math:`e_k \\times a` for a unit axis ``k`` (0, 1, 2), without a general cross product."""
    if k == 0:
        return ca.vertcat(0, -a[2], a[1])
    if k == 1:
        return ca.vertcat(a[2], 0, -a[0])
    return ca.vertcat(-a[1], a[0], 0)


def _coeff(s: ca.SX, series: Sequence[float], exact) -> ca.SX:
    taylor = sum(c * s**i for i, c in enumerate(series))
    safe = ca.if_else(s < _S_SWITCH, _S_SWITCH, s)
    return ca.if_else(s < _S_SWITCH, taylor, exact(ca.sqrt(safe), safe))


def rotation_matrix(theta) -> ca.SX:
    r"""Rodrigues' formula :math:`R = \exp([\theta]_\times)`, shape (3, 3).

    :math:`R = I + \frac{\sin t}{t}[\theta]_\times + \frac{1 - \cos t}{t^2}[\theta]_\times^2`,
    :math:`t = |\theta|` [rad], smooth through :math:`\theta = 0`.
    """
    theta = ca.SX(theta)
    s = ca.dot(theta, theta)
    a = _coeff(s, _A_SERIES, lambda t, s: ca.sin(t) / t)
    b = _coeff(s, _B_SERIES, lambda t, s: (1 - ca.cos(t)) / s)
    k = skew(theta)
    return ca.SX.eye(3) + a * k + b * ca.mtimes(k, k)


def left_jacobian_inverse(theta) -> ca.SX:
    r""":math:`J_l(\theta)^{-1}`, shape (3, 3): :math:`\dot\theta = J_l^{-1}\omega` for :math:`\dot R = [\omega]_\times R`.

    :math:`J_l^{-1} = I - \tfrac12[\theta]_\times + \frac{1 - (t/2)\cot(t/2)}{t^2}[\theta]_\times^2`,
    valid for :math:`t = |\theta| < 2\pi`.
    """
    theta = ca.SX(theta)
    s = ca.dot(theta, theta)
    c = _coeff(s, _C_SERIES, lambda t, s: (1 - (t / 2) * ca.cos(t / 2) / ca.sin(t / 2)) / s)
    k = skew(theta)
    return ca.SX.eye(3) - 0.5 * k + c * ca.mtimes(k, k)


def egg_point(u: float, v: float) -> np.ndarray:
    """The egg surface point c(u, v) of eq. (1), shape (3,), object frame."""
    r = (1 + u / np.pi) * np.cos(u)
    return np.array([r * np.cos(v), r * np.sin(v), np.pi / 2 * np.sin(u)])


def egg_implicit(r) -> ca.SX:
    r"""Signed radial distance of ``r`` (object frame, shape (3, 1)) from the egg of eq. (1).

    :math:`\phi(r) = \sqrt{r_x^2 + r_y^2} - \rho(\arcsin(2 r_z/\pi))`,
    :math:`\rho(u) = (1 + u/\pi)\cos u`; zero on the surface, negative inside.
    """
    r = ca.SX(r)
    u = ca.asin(2 * r[2] / ca.pi)
    return ca.sqrt(r[0] ** 2 + r[1] ** 2) - (1 + u / ca.pi) * ca.cos(u)


def initial_contacts(n_fingers: int) -> tuple[tuple[float, float], ...]:
    """Default initial contact parameters (u_i, v_i) [rad] of the models (see the module docstring)."""
    _check_fingers(n_fingers)
    if n_fingers == 4:
        vs = (np.pi / 4, -np.pi / 4, 3 * np.pi / 4, -3 * np.pi / 4)
    else:
        vs = tuple(np.pi / 4 + 2 * np.pi * i / n_fingers for i in range(n_fingers))
    return tuple((0.0, float(v)) for v in vs)


def stratum_name(contacts: Sequence[int], n_fingers: int) -> str:
    """``S_`` followed by the 1-based fingers in contact (``S_0`` for none); commas if N > 9."""
    if not contacts:
        return "S_0"
    sep = "," if n_fingers > 9 else ""
    return "S_" + sep.join(str(c + 1) for c in sorted(contacts))


def _check_fingers(n_fingers) -> None:
    if not isinstance(n_fingers, (int, np.integer)) or isinstance(n_fingers, bool) or n_fingers < 1:
        raise InvalidInputError(f"n_fingers must be an integer >= 1, got {n_fingers!r}")


def _contact_sets(n: int, strata: str) -> list[tuple[int, ...]]:
    if strata not in STRATA_SETS:
        raise InvalidInputError(f"unknown strata set {strata!r}; allowed: {', '.join(STRATA_SETS)}")
    every = tuple(range(n))
    if strata == "paper":
        return [every] + [tuple(c for c in every if c != i) for i in range(n)] if n > 1 else [every, ()]
    out = []
    for n_free in range(n + 1):
        for free in itertools.combinations(every, n_free):
            out.append(tuple(c for c in every if c not in free))
    return out


def _contacts_arg(n: int, contacts) -> tuple[tuple[float, float], ...]:
    if contacts is None:
        return initial_contacts(n)
    arr = np.asarray(contacts, dtype=float)
    if arr.shape != (n, 2) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"initial_contacts must be {n} finite (u, v) pairs, got shape {arr.shape}")
    if np.any(np.abs(arr[:, 0]) >= np.pi / 2):
        raise InvalidInputError("initial_contacts: u must lie in (-pi/2, pi/2) (eq. 1)")
    return tuple((float(u), float(v)) for u, v in arr)


def palm_system(
    n_fingers: int = 4,
    chart: str = "paper",
    *,
    strata: str = "paper",
    initial_contacts: Sequence[tuple[float, float]] | None = None,
) -> StratifiedSystem:
    r""":math:`\Sigma_f`, the palm-frame stratified system of eqs. (19), (21), (25) of [HLP]_.

    Parameters
    ----------
    n_fingers : int
        Number of fingers N (4 in the paper): 6 + 3N states.
    chart : {"paper", "so3"}
        Orientation chart (see the module docstring).
    strata : {"paper", "all"}
        Which strata to build (see the module docstring).
    initial_contacts : sequence of (u, v), optional
        Initial contact parameters on the egg [rad]; default :func:`initial_contacts`.

    Returns
    -------
    StratifiedSystem
        Field names: ``v_o1..3``, ``w_o1..3`` (object), ``dp_f{i}x/y/z`` (free
        fingertip ``i``).  The bottom stratum's ``w_o1..3`` carry the paper names
        ``f1..f3`` (eq. 26) and the free-fingertip fields of each one-free-finger
        stratum carry ``g1..g3`` (eq. 27).
    """
    _check_fingers(n_fingers)
    if chart not in CHARTS:
        raise InvalidInputError(f"unknown chart {chart!r}; allowed: {', '.join(CHARTS)}")
    n = int(n_fingers)
    contacts0 = _contacts_arg(n, initial_contacts)
    dim = 6 + 3 * n
    x = ca.SX.sym("x", dim)
    p_o = x[0:3]
    theta = x[3:6]
    tips = [x[6 + 3 * i : 9 + 3 * i] for i in range(n)]
    names = ["p_ox", "p_oy", "p_oz", "th_x", "th_y", "th_z"]
    for i in range(n):
        names += [f"p_f{i + 1}x", f"p_f{i + 1}y", f"p_f{i + 1}z"]
    eye = np.eye(3)
    jinv = left_jacobian_inverse(theta) if chart == "so3" else ca.SX.eye(3)

    zero3 = ca.SX.zeros(3, 1)
    units = [ca.SX(eye[:, k]) for k in range(3)]

    def block(parts: dict[int, ca.SX]) -> ca.SX:
        return ca.vertcat(*[parts.get(b, zero3) for b in range(2 + n)])

    all_strata = []
    sets = _contact_sets(n, strata)
    for contacts in sets:
        free = [i for i in range(n) if i not in contacts]
        fields: list[Field] = []
        is_bottom = len(contacts) == n
        one_free = len(free) == 1
        if contacts:
            for k in range(3):
                e = units[k]
                fields.append(Field(f"v_o{k + 1}", block({0: e, **{2 + i: e for i in contacts}})))
            for k in range(3):
                e = units[k]
                rot = {}
                for i in contacts:
                    arm = tips[i] if chart == "paper" else tips[i] - p_o
                    rot[2 + i] = _cross_unit(k, arm)  # [-p x] e_k = e_k x p
                fields.append(
                    Field(
                        f"w_o{k + 1}",
                        block({1: ca.mtimes(jinv, e), **rot}),
                        f"f{k + 1}" if is_bottom else None,
                    )
                )
        for i in free:
            for k, axis in enumerate("xyz"):
                fields.append(
                    Field(
                        f"dp_f{i + 1}{axis}",
                        block({2 + i: units[k]}),
                        f"g{k + 1}" if one_free else None,
                    )
                )
        all_strata.append(Stratum(stratum_name(contacts, n), frozenset(contacts), tuple(fields)))

    rot_t = rotation_matrix(theta).T
    constraints = [egg_implicit(ca.mtimes(rot_t, tips[i] - p_o)) for i in range(n)]
    x0 = np.zeros(dim)
    for i, (u, v) in enumerate(contacts0):
        x0[6 + 3 * i : 9 + 3 * i] = egg_point(u, v)
    label = "palm" if chart == "paper" else "palm_so3"
    return StratifiedSystem(
        x,
        constraints,
        all_strata,
        state_names=names,
        constraint_names=[f"phi_{i + 1}" for i in range(n)],
        name=label,
        initial_state=x0,
        metadata={
            "model": "palm",
            "chart": chart,
            "strata": strata,
            "n_fingers": n,
            "equations": "eqs. (19), (21), (25)",
            "title": "Sigma_f, palm frame" + (" (paper chart)" if chart == "paper" else " (SO(3) exponential coordinates)"),
        },
    )


def fitted_system(
    n_fingers: int = 4,
    *,
    strata: str = "paper",
    initial_contacts: Sequence[tuple[float, float]] | None = None,
) -> StratifiedSystem:
    r""":math:`\Sigma_{fitted}` of eqs. (28), (31) of [HLP]_.

    Every field is a unit vector :math:`e_i` (eq. 33): ``v_o1..3``, ``w_o1..3`` on
    :math:`p_o, \theta` and ``u_i``, ``v_i``, ``z_i`` on the free finger ``i``; the
    contact functions are :math:`\phi_i = z_i`.  The orientation inputs are the rates
    of the three orientation coordinates (as eq. 28 writes them), so the fields are
    constant and chart-free; how an object flow reaches a target rotation is the
    planners' concern.

    Parameters
    ----------
    n_fingers : int
        N; 6 + 3N states, bottom stratified system 6 + 2N states.
    strata : {"paper", "all"}
        See the module docstring.
    initial_contacts : sequence of (u, v), optional
        Initial :math:`(u_i, v_i)` [rad]; :math:`z_i = 0`.

    Returns
    -------
    StratifiedSystem
    """
    _check_fingers(n_fingers)
    n = int(n_fingers)
    contacts0 = _contacts_arg(n, initial_contacts)
    dim = 6 + 3 * n
    x = ca.SX.sym("x", dim)
    names = ["p_ox", "p_oy", "p_oz", "th_x", "th_y", "th_z"]
    for i in range(n):
        names += [f"u_{i + 1}", f"v_{i + 1}", f"z_{i + 1}"]

    def unit(j: int) -> ca.SX:
        e = ca.SX.zeros(dim, 1)
        e[j] = 1
        return e

    all_strata = []
    for contacts in _contact_sets(n, strata):
        free = [i for i in range(n) if i not in contacts]
        fields: list[Field] = []
        if contacts:
            fields += [Field(f"v_o{k + 1}", unit(k)) for k in range(3)]
            fields += [Field(f"w_o{k + 1}", unit(3 + k)) for k in range(3)]
        for i in free:
            for k, what in enumerate("uvz"):
                fields.append(Field(f"{what}_{i + 1}", unit(6 + 3 * i + k)))
        all_strata.append(Stratum(stratum_name(contacts, n), frozenset(contacts), tuple(fields)))
    constraints = [x[6 + 3 * i + 2] for i in range(n)]
    x0 = np.zeros(dim)
    for i, (u, v) in enumerate(contacts0):
        x0[6 + 3 * i : 8 + 3 * i] = (u, v)
    return StratifiedSystem(
        x,
        constraints,
        all_strata,
        state_names=names,
        constraint_names=[f"z_{i + 1}" for i in range(n)],
        name="fitted",
        initial_state=x0,
        metadata={
            "model": "fitted",
            "chart": "fitted",
            "strata": strata,
            "n_fingers": n,
            "equations": "eqs. (28), (31), (34)",
            "title": "Sigma_fitted",
        },
    )
