"""Algorithm 1 of [HLP] (Goodwine's stratified planner) on our two-finger gaiting model
(Examples 2, 3), on Sigma_fitted (eq. 35) and its refusal of Sigma_f (Proposition 1).

Reach errors are measured by simulating the returned plan on the *full* state with
``plan.system.simulate``; the stratum of every step is checked against the contacts
that actually hold in the simulated states.

Tolerances: Sigma_fitted has constant fields (closed-form flows) and an abelian bottom
system, so reach is exact to rounding: 1e-12.  The gaiting model's bottom system is the
unicycle (not nilpotent, CVODES flows): 1e-6 within 10 iterations, as for the unicycle.
"""

import re

import numpy as np
import pytest

from stratopt import plan_stratified
from stratopt.errors import InvalidInputError, SwitchingNotPossibleError
from stratopt.planning.examples import two_finger_gaiting_system
from stratopt.strata import fitted_system, palm_system


def _check_strata_along(S, plan, x0):
    """Every moving-on step runs with exactly its stratum's contacts holding; every
    moving-off step changes exactly its own contact; the plan ends on the bottom stratum."""
    states = plan.simulate(x0, return_states=True)
    bottom_active = S.bottom_stratum.active
    for k, step in enumerate(plan.steps):
        before, after = S.active_at(states[k], tol=1e-9), S.active_at(states[k + 1], tol=1e-9)
        if step.kind == "moving_on":
            assert before == after == S.stratum(step.stratum).active, (k, step)
        else:
            (changed,) = before ^ after
            assert plan.system.field_names[step.field] == S.constraint_names[changed]
            # a lift/lower runs in the higher of the two strata it connects
            assert S.stratum(step.stratum).active == (before & after)
    assert S.active_at(states[-1]) == bottom_active
    return states


def _random_bottom_targets(S, seed, count, scale):
    bottom = S.bottom_stratified_system()
    rng = np.random.default_rng(seed)
    x0 = S.initial_state
    for _ in range(count):
        xr = bottom.reduce(x0) + rng.uniform(-scale, scale, bottom.system.n)
        yield x0, bottom.embed(xr, x0)


# ------------------------------------------------------------------- Sigma_fitted
def test_fitted_plan_has_the_shape_of_eq_35():
    S = fitted_system()
    for x0, xf in _random_bottom_targets(S, seed=0, count=10, scale=0.3):
        plan = plan_stratified(S, x0, xf, lift_height=0.05)
        names = [s.field_name for s in plan.steps]
        obj = ["v_o1", "v_o2", "v_o3", "w_o1", "w_o2", "w_o3"]
        fingers = []
        for i in range(1, 5):
            fingers += [f"z_{i}", f"u_{i}", f"v_{i}", f"z_{i}"]
        assert names == obj + fingers
        assert all(s.stratum == "S_1234" and s.kind == "moving_on" for s in plan.steps[:6])
        others = {1: "S_234", 2: "S_134", 3: "S_124", 4: "S_123"}
        for i in range(1, 5):
            lift, u, v, lower = plan.steps[6 + 4 * (i - 1): 10 + 4 * (i - 1)]
            assert (lift.kind, u.kind, v.kind, lower.kind) == ("moving_off", "moving_on", "moving_on", "moving_off")
            assert {lift.stratum, u.stratum, v.stratum, lower.stratum} == {others[i]}
            assert lift.duration == 0.05 and lower.duration == -0.05
        # durations are the displacements (A8): flows of constant commuting fields
        bottom = plan.meta["bottom"]
        dx = bottom.reduce(xf) - bottom.reduce(x0)
        moving = [s.duration for s in plan.steps if s.kind == "moving_on"]
        np.testing.assert_allclose(moving, dx, atol=1e-15)
        xr = plan.simulate(x0)
        assert np.linalg.norm(xr - xf) < 1e-12
        assert plan.meta["full_reach_error"] < 1e-12
        states = _check_strata_along(S, plan, x0)
        # while finger i's (u_i, v_i) move, z_i = lift height > 0 (finger off the surface)
        for k, s in enumerate(plan.steps):
            if re.fullmatch(r"[uv]_\d", s.field_name):
                zi = S.state_names.index("z_" + s.field_name[2:])
                assert states[k][zi] == pytest.approx(0.05)


def test_fitted_plan_omits_zero_flows_and_their_lifts():
    """Only the object moves: six object flows in S_1234 and no finger relocation."""
    S = fitted_system()
    x0 = S.initial_state
    xf = x0.copy()
    xf[:6] = [0.1, -0.2, 0.05, 0.3, 0.0, -0.1]
    plan = plan_stratified(S, x0, xf)
    assert [s.field_name for s in plan.steps] == ["v_o1", "v_o2", "v_o3", "w_o1", "w_o3"]
    assert {s.stratum for s in plan.steps} == {"S_1234"}
    np.testing.assert_allclose(plan.simulate(x0), xf, atol=1e-15)


def test_fitted_field_layout_and_meta():
    S = fitted_system()
    x0 = S.initial_state
    xf = x0.copy()
    xf[6] += 0.1  # u_1
    plan = plan_stratified(S, x0, xf)
    bottom = plan.meta["bottom"]
    m_b = bottom.system.m
    assert plan.system.n == S.n == 18 and plan.system.m == m_b + 4
    assert plan.system.field_names[:m_b] == bottom.system.field_names
    assert plan.system.field_names[m_b:] == ("z_1", "z_2", "z_3", "z_4")
    assert plan.meta["moving_off_index"] == {0: 14, 1: 15, 2: 16, 3: 17}
    assert [s.field for s in plan.steps] == [14, 6, 14]


# -------------------------------------------------------------------- Sigma_f
def test_palm_system_is_refused_naming_a_pair():
    """Proposition 1: Sigma_f fails Corollary 1; Algorithm 1 refuses it."""
    S = palm_system()
    x0 = S.initial_state
    with pytest.raises(SwitchingNotPossibleError, match=r"moving-on \S+ .* and moving-off \S+ do not commute"):
        plan_stratified(S, x0, x0)


# ------------------------------------------------------- two-finger gaiting
def test_gaiting_model_satisfies_corollary_1_and_bottom_is_the_unicycle():
    S = two_finger_gaiting_system()
    S.check_switching()
    bottom = S.bottom_stratified_system()
    assert bottom.system.field_names == ("push", "turn")
    assert bottom.field_strata == ("S_1", "S_2")
    assert bottom.system.n == 3


def test_gaiting_reaches_random_targets_with_example_3_insertions():
    S = two_finger_gaiting_system()
    worst = 0.0
    for x0, xf in _random_bottom_targets(S, seed=5, count=12, scale=0.28):  # |dx| <= 0.28*sqrt(3) < 0.5
        plan = plan_stratified(S, x0, xf, tol=1e-8)
        assert plan.converged and len(plan.residuals) <= 10
        e = float(np.linalg.norm(plan.simulate(x0) - xf))
        assert e == pytest.approx(plan.meta["full_reach_error"], abs=1e-12)
        worst = max(worst, e)
        _check_strata_along(S, plan, x0)
        # eq. (14): push (S_1) always sits inside lift z_2 ... lower z_2, turn inside z_1
        names = [s.field_name for s in plan.steps]
        for k, s in enumerate(plan.steps):
            if s.kind == "moving_on":
                other = "z_2" if s.field_name == "push" else "z_1"
                assert names[k - 1] == other and names[k + 1] == other
                assert plan.steps[k - 1].duration == -plan.steps[k + 1].duration == 0.1
    assert worst < 1e-6


def test_gaiting_push_then_turn_is_eq_14():
    """A push then a turn from the bottom stratum: lift 2, push, lower 2, lift 1, turn, lower 1."""
    S = two_finger_gaiting_system()
    x0 = np.zeros(5)
    # reachable by push 0.2 then turn 0.3: (0.2, 0, 0.3); the planner finds its own flows,
    # but any plan must open with the S_1 or S_2 insertion pattern of eq. (14)
    plan = plan_stratified(S, x0, [0.2, 0.0, 0.3, 0, 0], tol=1e-9)
    kinds = [(s.field_name, s.kind) for s in plan.steps[:6]]
    assert kinds in (
        [("z_2", "moving_off"), ("push", "moving_on"), ("z_2", "moving_off"),
         ("z_1", "moving_off"), ("turn", "moving_on"), ("z_1", "moving_off")],
        [("z_1", "moving_off"), ("turn", "moving_on"), ("z_1", "moving_off"),
         ("z_2", "moving_off"), ("push", "moving_on"), ("z_2", "moving_off")],
    )
    assert np.linalg.norm(plan.simulate(x0) - [0.2, 0.0, 0.3, 0, 0]) < 1e-8


# --------------------------------------------------------------- degenerate
def test_target_equal_to_start_gives_an_empty_plan():
    for S in (fitted_system(), two_finger_gaiting_system()):
        x0 = S.initial_state
        plan = plan_stratified(S, x0, x0.copy())
        assert plan.steps == () and plan.reach_error == 0.0


@pytest.mark.parametrize(
    "change,kwargs,match",
    [
        ({3: 0.2}, {}, r"x0 is not on the bottom stratum S_12: z_1\(x0\) = 0.2, must be 0"),
        ({}, {"lift_height": 0.0}, "lift_height must be a finite number > 0"),
        ({}, {"lift_height": float("nan")}, "lift_height must be a finite number > 0"),
    ],
)
def test_invalid_arguments(change, kwargs, match):
    S = two_finger_gaiting_system()
    x0 = np.zeros(5)
    for k, v in change.items():
        x0[k] = v
    with pytest.raises(InvalidInputError, match=match):
        plan_stratified(S, x0, np.zeros(5), **kwargs)


def test_wrong_types_and_shapes():
    S = two_finger_gaiting_system()
    with pytest.raises(InvalidInputError, match="must be a StratifiedSystem"):
        plan_stratified(S.stratum_system("S_1"), np.zeros(5), np.zeros(5))
    with pytest.raises(InvalidInputError, match="xf has 3 entries; this system has n=5"):
        plan_stratified(S, np.zeros(5), np.zeros(3))
