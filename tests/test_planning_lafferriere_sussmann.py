"""Algorithm 4 of [HLP] (Lafferriere-Sussmann): accuracy on seeded random targets,
ordering/sign conventions, the paper's (A9) as printed, degenerate cases and errors.

Every reach error is measured independently of the planner: the returned flows are
run with ``system.simulate`` (closed form for constant/affine fields, CVODES at 1e-14
otherwise) and compared with the target.

Tolerances (item 4 of issue 4):
* nonholonomic integrator (affine fields, exact flows): 1e-10; observed ~1e-15.
* 4-state chained form (affine fields): 1e-9; observed ~1e-15.
* free step-3 system (CVODES flows, ~1e-12 each): 1e-10.
* unicycle (not nilpotent, CVODES): 1e-6 within 10 iterations for |xf - x0| <= 0.5.
"""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from stratopt import DriftlessSystem, FlowSequence, FlowStep, plan_lafferriere_sussmann
from stratopt.errors import InvalidInputError, RankConditionError
from stratopt.planning.examples import chained_form, free_step3_system, nonholonomic_integrator, unicycle
from stratopt.planning.free_nilpotent import merge_word
from stratopt.planning.lafferriere_sussmann import extend_system

N_TARGETS = 20


def _targets(seed, n, radius, box=1.0):
    """Seeded random (x0, xf) pairs: x0 uniform in [-box, box]^n, |xf - x0| uniform in (0, radius]."""
    rng = np.random.default_rng(seed)
    for _ in range(N_TARGETS):
        x0 = rng.uniform(-box, box, n)
        d = rng.normal(size=n)
        d *= radius * rng.uniform(0.05, 1.0) / np.linalg.norm(d)
        yield x0, x0 + d


def _reach(system, plan, x0, xf):
    return float(np.linalg.norm(system.simulate(plan, x0) - xf))


def _assert_well_formed(plan, m):
    assert isinstance(plan, FlowSequence)
    assert all(isinstance(s, FlowStep) and 0 <= s.field < m for s in plan.steps)
    assert all(s.duration != 0.0 for s in plan.steps)
    assert all(a.field != b.field for a, b in zip(plan.steps, plan.steps[1:]))


@pytest.mark.parametrize("substitution", ["factorwise", "whole"])
def test_nonholonomic_integrator_exact_on_random_targets(substitution):
    sys_ = nonholonomic_integrator()
    worst = 0.0
    for x0, xf in _targets(1, 3, radius=2.0, box=2.0):
        plan = plan_lafferriere_sussmann(sys_, x0, xf, substitution=substitution)
        _assert_well_formed(plan, 2)
        assert len(plan.residuals) == 1  # nilpotent: one pass
        worst = max(worst, _reach(sys_, plan, x0, xf))
    assert worst < 1e-10


@pytest.mark.parametrize("substitution", ["factorwise", "whole"])
def test_chained_form_exact_on_random_targets(substitution):
    sys_ = chained_form(4)
    worst = 0.0
    for x0, xf in _targets(2, 4, radius=2.0):
        plan = plan_lafferriere_sussmann(sys_, x0, xf, substitution=substitution)
        _assert_well_formed(plan, 2)
        assert len(plan.residuals) == 1
        assert plan.extension.exact and plan.extension.order == 3
        worst = max(worst, _reach(sys_, plan, x0, xf))
    assert worst < 1e-9


def test_free_step3_system_exact_on_random_targets():
    """Here [g2,[g1,g2]] is nonzero: its Hall coordinate (the one A9 gets wrong) matters."""
    sys_ = free_step3_system()
    worst = 0.0
    for x0, xf in _targets(3, 5, radius=1.0):
        plan = plan_lafferriere_sussmann(sys_, x0, xf)
        assert len(plan.residuals) == 1
        worst = max(worst, _reach(sys_, plan, x0, xf))
    assert worst < 1e-10


def test_unicycle_converges_on_random_targets_within_half():
    sys_ = unicycle()
    worst = 0.0
    for x0, xf in _targets(4, 3, radius=0.5):
        plan = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=10, tol=1e-7)
        assert plan.extension.nilpotent_step is None and not plan.extension.exact
        assert plan.converged and len(plan.residuals) <= 10
        # residuals shrink monotonically, and the planner's own last residual is honest
        assert all(b < a for a, b in zip(plan.residuals, plan.residuals[1:]))
        e = _reach(sys_, plan, x0, xf)
        assert e == pytest.approx(plan.reach_error, abs=1e-11)
        worst = max(worst, e)
    assert worst < 1e-6


def test_unicycle_one_iteration_is_only_an_approximation():
    """Remark 1: one pass on a non-nilpotent system misses; the result says so."""
    sys_ = unicycle()
    x0, xf = np.zeros(3), np.array([0.3, -0.2, 0.4])
    plan = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=1, tol=1e-10)
    assert len(plan.residuals) == 1
    assert 1e-6 < plan.reach_error < 0.1
    assert not plan.converged
    assert plan.reach_error == pytest.approx(_reach(sys_, plan, x0, xf), abs=1e-12)


def test_pure_bracket_target_gives_the_a10_commutator_in_the_applied_order():
    """Integrator, target (0, 0, c): [g1, g2] = (0, 0, 2) so h3 = c/2 and Step 4 gives
    g1, g2, -g1, -g2 for sqrt(c/2) each, applied in that order (A3, A10)."""
    sys_ = nonholonomic_integrator()
    c = 0.18
    plan = plan_lafferriere_sussmann(sys_, np.zeros(3), [0.0, 0.0, c])
    np.testing.assert_allclose(plan.iterations[0].hall_coordinates, [0, 0, c / 2], atol=1e-15)
    eps = np.sqrt(c / 2)
    assert plan.fields == (0, 1, 0, 1)
    np.testing.assert_allclose(plan.durations, [eps, eps, -eps, -eps], rtol=1e-14)
    # the reverse order reaches the opposite bracket: the order convention is not symmetric
    reverse = [(s.field, s.duration) for s in reversed(plan.steps)]
    np.testing.assert_allclose(sys_.simulate(reverse, np.zeros(3)), [0, 0, -c], atol=1e-15)


def _a9_as_printed_rhs(alg):
    """(A8)/(A9) exactly as printed: h_i' = v_i, and h_i' = -v_j h_k + v_i for B_i = [B_j, B_k]."""
    def rhs(h, v):
        hd = np.array(v, dtype=float)
        for e in alg.basis:
            if e.degree > 1:
                hd[..., e.index] = -v[..., e.left] * h[..., e.right] + v[..., e.index]
        return hd
    return rhs


def test_a9_as_printed_misses_on_a_step3_system(monkeypatch):
    """Disagreement with the paper, made testable: Step 3 with (A9) as printed instead of
    the general CFS recursion misses the target of the free step-3 system (where
    [g2,[g1,g2]] matters) by far more than the exact planner's 1e-10."""
    sys_ = free_step3_system()
    x0, xf = np.zeros(5), np.array([0.4, 0.5, 0.1, -0.2, 0.3])
    exact = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=1)
    assert exact.reach_error < 1e-10
    alg = extend_system(sys_, x0).algebra
    monkeypatch.setattr(alg, "cfs_rhs_batch", _a9_as_printed_rhs(alg))
    printed = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=1)
    assert printed.reach_error > 1e-3
    # only the coordinate of [g2,[g1,g2]] differs
    h_ok = exact.iterations[0].hall_coordinates
    h_a9 = printed.iterations[0].hall_coordinates
    np.testing.assert_allclose(h_a9[:4], h_ok[:4], atol=1e-13)
    assert abs(h_a9[4] - h_ok[4]) > 1e-3


def test_a9_gap_with_constant_inputs_is_the_missing_term():
    """With constant v the formal solution of (A6) is exp(sum v_i B_i); the general CFS
    recursion reproduces it, (A9) as printed is off in h5 by int_0^1 (v2 t)^2 v1 / 2."""
    alg = extend_system(free_step3_system(), np.zeros(5)).algebra
    v = np.array([0.7, -0.9, 0.3, 0.2, -0.4])
    ode = dict(method="DOP853", rtol=1e-13, atol=1e-15)
    h_general = solve_ivp(lambda t, h: alg.cfs_rhs(h, v), (0, 1), np.zeros(5), **ode).y[:, -1]
    printed = _a9_as_printed_rhs(alg)
    h_printed = solve_ivp(lambda t, h: printed(h, v), (0, 1), np.zeros(5), **ode).y[:, -1]
    assert h_general[4] - h_printed[4] == pytest.approx(v[0] * v[1] ** 2 / 6, rel=1e-9)
    S = alg.exp(alg.lie(v))
    assert alg.distance(alg.second_kind(h_general), S) < 1e-12
    assert alg.distance(alg.second_kind(h_printed), S) > 0.05


def test_target_equal_to_start_gives_an_empty_sequence():
    for sys_ in (nonholonomic_integrator(), unicycle()):
        x0 = np.array([0.3, -0.1, 0.2])
        plan = plan_lafferriere_sussmann(sys_, x0, x0.copy())
        assert len(plan) == 0 and plan.steps == ()
        assert plan.residuals == () and plan.reach_error == 0.0 and plan.converged
        np.testing.assert_array_equal(sys_.simulate(plan, x0), x0)


def test_rank_condition_failure_names_rank_and_depth():
    x = ca.SX.sym("x", 3)
    flat = DriftlessSystem(x, [ca.vertcat(1, 0, 0), ca.vertcat(0, 1, 0)])
    with pytest.raises(RankConditionError, match=r"rank 2 of n=3 .* degree 1") as err:
        plan_lafferriere_sussmann(flat, np.zeros(3), np.ones(3))
    assert "vanishes identically" in str(err.value)
    # a non-involutive but rank-deficient-at-x0 system: ad_g1^k g2 vanish at x = 0
    sing = DriftlessSystem(x, [ca.vertcat(1, 0, 0), ca.vertcat(0, 1, x[0] ** 7)])
    with pytest.raises(RankConditionError, match=r"rank 2 of n=3 with P. Hall brackets up to degree 4 \(max_degree=4\)"):
        plan_lafferriere_sussmann(sing, np.zeros(3), np.ones(3), max_degree=4)


def test_extension_reports_the_selected_fields():
    ext = extend_system(chained_form(4), np.zeros(4))
    assert ext.labels == ("g1", "g2", "[g1,g2]", "[g1,[g1,g2]]")
    assert ext.rank_degree == 3 and ext.nilpotent_step == 3 and ext.exact
    assert ext.zero_fields == frozenset({4})  # [g2,[g1,g2]] = 0 in the chained form
    assert ext.condition < 10
    ext = extend_system(unicycle(), np.zeros(3))
    assert ext.labels == ("drive", "turn", "[drive,turn]") and ext.nilpotent_step is None


def test_constant_fields_give_one_flow_per_field_in_order():
    """Fully actuated by commuting constant fields (like eq. 34): Hall coordinates are
    the displacement (A8) and the plan is one flow per field, in field order."""
    n = 6
    x = ca.SX.sym("x", n)
    sys_ = DriftlessSystem(x, [ca.DM.eye(n)[:, i] for i in range(n)])
    rng = np.random.default_rng(8)
    x0, xf = rng.normal(size=n), rng.normal(size=n)
    plan = plan_lafferriere_sussmann(sys_, x0, xf)
    assert plan.fields == tuple(range(n))
    np.testing.assert_allclose(plan.durations, xf - x0, atol=1e-15)
    assert plan.extension.order == 1 and plan.extension.nilpotent_step == 1


def test_plan_total_time_and_describe():
    sys_ = nonholonomic_integrator()
    plan = plan_lafferriere_sussmann(sys_, np.zeros(3), [0.1, 0.2, 0.3])
    assert plan.total_time == pytest.approx(np.sum(np.abs(plan.durations)))
    assert plan.describe().count("\n") == len(plan) - 1
    np.testing.assert_allclose(plan.simulate(np.zeros(3)), [0.1, 0.2, 0.3], atol=1e-14)
    assert merge_word([(s.field, s.duration) for s in plan]) == [(s.field, s.duration) for s in plan]


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"x0": np.zeros(2)}, "x0 has 2 entries; this system has n=3"),
        ({"xf": [0, np.nan, 0]}, "xf must be finite"),
        ({"max_iterations": 0}, "max_iterations must be an integer >= 1"),
        ({"max_iterations": 2.5}, "max_iterations must be an integer >= 1"),
        ({"tol": -1.0}, "tol must be a finite number > 0"),
        ({"tol": float("inf")}, "tol must be a finite number > 0"),
        ({"substitution": "cbh"}, "substitution must be 'factorwise' or 'whole'"),
        ({"max_degree": 0}, "max_degree must be an integer >= 1"),
        ({"order": 1}, "order must be an integer >= the rank degree 2"),
    ],
)
def test_invalid_arguments_raise_one_line_errors(kwargs, match):
    sys_ = nonholonomic_integrator()
    args = {"x0": np.zeros(3), "xf": np.array([0.1, 0.2, 0.3])}
    args.update(kwargs)
    x0, xf = args.pop("x0"), args.pop("xf")
    with pytest.raises(InvalidInputError, match=match):
        plan_lafferriere_sussmann(sys_, x0, xf, **args)


def test_not_a_system():
    with pytest.raises(InvalidInputError, match="system must be a DriftlessSystem"):
        plan_lafferriere_sussmann("integrator", np.zeros(3), np.ones(3))


def test_higher_order_on_a_non_nilpotent_system_converges_faster_or_equal():
    """order=3 keeps the degree-3 Hall coordinates: the one-pass error on the unicycle
    is smaller than with the rank degree 2 (it is not exact either)."""
    sys_ = unicycle()
    x0, xf = np.zeros(3), np.array([0.3, -0.2, 0.4])
    e2 = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=1).reach_error
    e3 = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=1, order=3).reach_error
    assert e3 < e2


def test_far_unicycle_target_is_approached_through_intermediate_points():
    """|xf - x0| = 6: the first full pass would not reduce the residual, so the planner
    aims at a nearer point of the segment first (halving), then converges."""
    sys_ = unicycle()
    rng = np.random.default_rng(0)
    x0 = rng.uniform(-1, 1, 3)
    d = rng.normal(size=3)
    xf = x0 + 6.0 * d / np.linalg.norm(d)
    plan = plan_lafferriere_sussmann(sys_, x0, xf, max_iterations=30, tol=1e-9)
    assert plan.converged
    assert not np.allclose(plan.iterations[0].target, xf)  # an intermediate aim
    assert np.allclose(plan.iterations[-1].target, xf)
    assert _reach(sys_, plan, x0, xf) < 1e-8


def test_target_within_tol_gives_an_empty_sequence_reporting_the_distance():
    sys_ = nonholonomic_integrator()
    x0 = np.array([0.3, -0.1, 0.2])
    plan = plan_lafferriere_sussmann(sys_, x0, x0 + [0.0, 0.0, 1e-12], tol=1e-10)
    assert plan.steps == () and plan.reach_error == pytest.approx(1e-12) and plan.converged


def test_singular_square_extension_falls_back_to_least_norm_inputs():
    """g2 = (0, 1, x1^2): [g1,g2] = (0, 0, 2 x1) vanishes on x1 = 0, which the line from
    x1 = 1 to x1 = -1 crosses; Step 2 then uses v = F_e^+ dx over all Hall fields up to
    the step (3), and the plan is still exact (the system is nilpotent)."""
    x = ca.SX.sym("x", 3)
    sys_ = DriftlessSystem(x, [ca.vertcat(1, 0, 0), ca.vertcat(0, 1, x[0] ** 2)])
    x0, xf = np.array([1.0, 0.0, 0.0]), np.array([-1.0, 0.0, 0.5])
    plan = plan_lafferriere_sussmann(sys_, x0, xf)
    assert plan.extension.labels == ("g1", "g2", "[g1,g2]")
    assert plan.iterations[0].labels == ("g1", "g2", "[g1,g2]", "[g1,[g1,g2]]")
    assert _reach(sys_, plan, x0, xf) < 1e-12


def test_rank_drop_along_the_line_is_a_clear_planning_error():
    """g2 = (0, 1, x1^7): every bracket up to degree 7 vanishes on x1 = 0."""
    from stratopt.errors import PlanningError

    x = ca.SX.sym("x", 3)
    sys_ = DriftlessSystem(x, [ca.vertcat(1, 0, 0), ca.vertcat(0, 1, x[0] ** 7)])
    with pytest.raises(PlanningError, match=r"singular at t=0.5 along the straight line"):
        plan_lafferriere_sussmann(sys_, [1.0, 0.0, 0.0], [-1.0, 0.0, 0.5], max_degree=4)
