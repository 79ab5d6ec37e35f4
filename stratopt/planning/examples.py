r"""Small drift-free systems used by the planner tests, benchmarks and docs.

Every one is a :class:`~stratopt.strata.driftless.DriftlessSystem` on CasADi SX.

======================  =====  =====  ==========================================
factory                 n      m      nilpotent?
======================  =====  =====  ==========================================
nonholonomic_integrator 3      2      step 2 (Brockett's integrator)
chained_form(n)         n      2      step n - 1 (Murray–Sastry chained form)
free_step3_system       5      2      step 3, the free nilpotent group itself
unicycle                3      2      no (its Lie algebra is se(2))
======================  =====  =====  ==========================================

and one stratified system, :func:`two_finger_gaiting_system`, our concrete model of
Goodwine's two-finger gaiting of Examples 2 and 3 of [HLP]_.
"""

from __future__ import annotations

import casadi as ca

from stratopt.errors import InvalidInputError
from stratopt.strata.driftless import DriftlessSystem
from stratopt.strata.stratified import Field, StratifiedSystem, Stratum

__all__ = [
    "nonholonomic_integrator",
    "chained_form",
    "free_step3_system",
    "unicycle",
    "two_finger_gaiting_system",
]


def nonholonomic_integrator() -> DriftlessSystem:
    r""":math:`\dot x_1 = u_1,\ \dot x_2 = u_2,\ \dot x_3 = x_1 u_2 - x_2 u_1`.

    :math:`g_1 = (1, 0, -x_2)`, :math:`g_2 = (0, 1, x_1)`, :math:`[g_1, g_2] = (0, 0, 2)`
    by (A2); nilpotent of step 2.
    """
    x = ca.SX.sym("x", 3)
    return DriftlessSystem(
        x,
        [ca.vertcat(1, 0, -x[1]), ca.vertcat(0, 1, x[0])],
        field_names=("g1", "g2"),
        state_names=("x1", "x2", "x3"),
        name="nonholonomic integrator",
    )


def chained_form(n: int = 4) -> DriftlessSystem:
    r"""Two-input chained form :math:`\dot x_1 = u_1,\ \dot x_2 = u_2,\ \dot x_k = x_{k-1} u_1` (k >= 3).

    :math:`g_1 = (1, 0, x_2, \dots, x_{n-1})`, :math:`g_2 = e_2`; nilpotent of step
    :math:`n - 1`, rank :math:`n` with :math:`\mathrm{ad}_{g_1}^{k} g_2`, k < n - 1.
    """
    if not isinstance(n, int) or n < 3:
        raise InvalidInputError(f"chained form needs n >= 3 states, got {n!r}")
    x = ca.SX.sym("x", n)
    g1 = ca.vertcat(1, 0, *[x[k - 1] for k in range(2, n)])
    g2 = ca.vertcat(0, 1, *[0] * (n - 2))
    return DriftlessSystem(
        x, [g1, g2], field_names=("g1", "g2"), state_names=tuple(f"x{k + 1}" for k in range(n)),
        name=f"chained form (n={n})",
    )


def free_step3_system() -> DriftlessSystem:
    r"""A model of the free nilpotent group of step 3 on 2 generators (5 states).

    :math:`g_1 = e_1`, :math:`g_2 = (0, 1, x_1, x_1^2/2, x_1 x_2)`.  Its five P. Hall
    elements :math:`g_1, g_2, [g_1, g_2], [g_1,[g_1,g_2]], [g_2,[g_1,g_2]]` are
    independent everywhere and every bracket of degree 4 vanishes, so each Hall
    coordinate of (A7), including the one of :math:`[g_2,[g_1,g_2]]`, matters for reach.
    """
    x = ca.SX.sym("x", 5)
    g1 = ca.vertcat(1, 0, 0, 0, 0)
    g2 = ca.vertcat(0, 1, x[0], x[0] ** 2 / 2, x[0] * x[1])
    return DriftlessSystem(
        x, [g1, g2], field_names=("g1", "g2"), state_names=tuple(f"x{k + 1}" for k in range(5)),
        name="free step-3 system",
    )


def unicycle() -> DriftlessSystem:
    r"""Unicycle :math:`\dot x = u_1 \cos\theta,\ \dot y = u_1 \sin\theta,\ \dot\theta = u_2`; not nilpotent.

    :math:`[g_1, g_2] = (\sin\theta, -\cos\theta, 0)` and :math:`[g_2, [g_1, g_2]] = g_1`.
    """
    q = ca.SX.sym("q", 3)
    return DriftlessSystem(
        q,
        [ca.vertcat(ca.cos(q[2]), ca.sin(q[2]), 0), ca.vertcat(0, 0, 1)],
        field_names=("drive", "turn"),
        state_names=("x", "y", "theta"),
        name="unicycle",
    )


def two_finger_gaiting_system() -> StratifiedSystem:
    r"""Two-finger gaiting (Examples 2, 3 and Fig. 4 of [HLP]_): our concrete model.

    State :math:`x = (p_x, p_y, 	heta, z_1, z_2)`: a planar object's position and
    heading, and the heights of the two fingertips above it; contact :math:`i` holds
    iff :math:`\phi_i = z_i = 0`.

    ========  ======================  ==============================================
    stratum   contacts                fields
    ========  ======================  ==============================================
    S_12      both (bottom, Fig. 4)   none: with both fingertips glued the object
                                      cannot move (the paper: "not controllable in
                                      the bottom stratum")
    S_1       finger 1                :math:`g_{1,1} = \partial_{z_2}` (moving off:
                                      lifts finger 2), :math:`g_{1,2}` = ``push`` =
                                      :math:`(\cos	heta, \sin	heta, 0, 0, 0)`:
                                      finger 1 pushes the object along its heading
    S_2       finger 2                :math:`g_{2,1} = \partial_{z_1}` (lifts finger
                                      1), :math:`g_{2,2}` = ``turn`` = :math:`e_3`:
                                      finger 2 turns the object
    S_0       none                    :math:`\partial_{z_1}, \partial_{z_2}`
    ========  ======================  ==============================================

    The moving-on fields do not depend on :math:`z`, so they commute with the
    moving-off fields (Corollary 1 holds), and the bottom stratified system (17) on
    :math:`(p_x, p_y, 	heta)` is the unicycle: ``push``, ``turn`` and their bracket
    span, so Algorithm 1 needs the extension (18) and, the unicycle not being
    nilpotent, iterates.
    """
    x = ca.SX.sym("x", 5)

    def e(j: int) -> ca.SX:
        v = ca.SX.zeros(5, 1)
        v[j] = 1
        return v

    push = ca.vertcat(ca.cos(x[2]), ca.sin(x[2]), 0, 0, 0)
    strata = [
        Stratum("S_12", frozenset({0, 1}), ()),
        Stratum("S_1", frozenset({0}), (Field("z_2", e(4), "g_{1,1}"), Field("push", push, "g_{1,2}"))),
        Stratum("S_2", frozenset({1}), (Field("z_1", e(3), "g_{2,1}"), Field("turn", e(2), "g_{2,2}"))),
        Stratum("S_0", frozenset(), (Field("z_1", e(3)), Field("z_2", e(4)))),
    ]
    return StratifiedSystem(
        x,
        [x[3], x[4]],
        strata,
        state_names=("p_x", "p_y", "theta", "z_1", "z_2"),
        constraint_names=("z_1", "z_2"),
        name="two-finger gaiting",
        initial_state=[0.0, 0.0, 0.0, 0.0, 0.0],
        metadata={"model": "two_finger_gaiting", "equations": "Examples 2, 3, eq. (14)"},
    )
