"""DriftlessSystem.flow / simulate: closed forms against CVODES and against hand-derived
flows (two ways each).

Tolerances: closed-form flows (constant, affine) are exact up to rounding: 1e-14 on
O(1) states.  CVODES runs at abstol = reltol = 1e-14; measured flow errors are ~1e-12,
so CVODES comparisons use 1e-10.
"""

import casadi as ca
import numpy as np
import pytest

from stratopt import DriftlessSystem, FlowStep
from stratopt.errors import InvalidInputError
from stratopt.planning.examples import chained_form, free_step3_system, nonholonomic_integrator, unicycle


def test_field_kinds():
    assert nonholonomic_integrator().field_kinds() == ("affine", "affine")
    assert chained_form(4).field_kinds() == ("affine", "constant")
    assert unicycle().field_kinds() == ("nonlinear", "constant")
    assert free_step3_system().field_kinds() == ("constant", "nonlinear")


def test_integrator_flows_match_hand_formulas():
    sys_ = nonholonomic_integrator()
    x = np.array([0.3, -0.7, 0.2])
    t = -1.3
    np.testing.assert_allclose(sys_.flow(0, t, x), [x[0] + t, x[1], x[2] - x[1] * t], atol=1e-15)
    np.testing.assert_allclose(sys_.flow(1, t, x), [x[0], x[1] + t, x[2] + x[0] * t], atol=1e-15)


def test_unicycle_cvodes_flows_match_closed_form():
    sys_ = unicycle()
    x = np.array([0.1, 0.2, 0.9])
    for t in (0.7, -2.0):
        expected = [x[0] + t * np.cos(x[2]), x[1] + t * np.sin(x[2]), x[2]]
        np.testing.assert_allclose(sys_.flow(0, t, x), expected, atol=1e-10)
        np.testing.assert_allclose(sys_.flow(1, t, x), [x[0], x[1], x[2] + t], atol=1e-15)


def test_free_step3_cvodes_flow_matches_closed_form():
    """g2 = (0, 1, x1, x1^2/2, x1 x2) keeps x1 fixed, so its flow is polynomial in t."""
    sys_ = free_step3_system()
    x = np.array([0.4, -0.3, 0.1, 0.2, -0.5])
    t = 1.7
    x1, x2 = x[0], x[1]
    expected = [x1, x2 + t, x[2] + x1 * t, x[3] + x1**2 / 2 * t, x[4] + x1 * (x2 * t + t**2 / 2)]
    np.testing.assert_allclose(sys_.flow(1, t, x), expected, atol=1e-10)


def test_affine_closed_form_matches_cvodes():
    """The same chained-form flows, once by the augmented-matrix exponential and once
    forced through CVODES."""
    a = chained_form(5)
    b = chained_form(5)
    b._kinds = ("nonlinear", "nonlinear")  # force the integrator path
    rng = np.random.default_rng(0)
    word = [(int(rng.integers(2)), float(rng.normal())) for _ in range(12)]
    x0 = rng.normal(size=5)
    np.testing.assert_allclose(a.simulate(word, x0), b.simulate(word, x0), atol=1e-10)


def test_non_nilpotent_affine_field_uses_scaling_and_squaring():
    """A rotation field (affine, not nilpotent): the flow is the rotation matrix."""
    x = ca.SX.sym("x", 2)
    sys_ = DriftlessSystem(x, [ca.vertcat(-x[1], x[0])])
    assert sys_.field_kinds() == ("affine",)
    t = 5.0
    np.testing.assert_allclose(sys_.flow(0, t, [1.0, 0.0]), [np.cos(t), np.sin(t)], atol=1e-14)


def test_reverse_flow_is_the_inverse():
    sys_ = unicycle()
    x = np.array([0.1, 0.2, 0.9])
    back = sys_.simulate([(0, 0.8), (1, -0.4), (1, 0.4), (0, -0.8)], x)
    np.testing.assert_allclose(back, x, atol=1e-10)


def test_simulate_accepts_steps_and_pairs_and_returns_states():
    sys_ = nonholonomic_integrator()
    steps = [FlowStep(0, 0.5), FlowStep(1, 0.5)]
    pairs = [(0, 0.5), (1, 0.5)]
    x0 = np.zeros(3)
    np.testing.assert_array_equal(sys_.simulate(steps, x0), sys_.simulate(pairs, x0))
    states = sys_.simulate(pairs, x0, return_states=True)
    assert states.shape == (3, 3)
    np.testing.assert_allclose(states[-1], [0.5, 0.5, 0.25], atol=1e-15)
    np.testing.assert_array_equal(sys_.simulate([], x0), x0)


@pytest.mark.parametrize(
    "call,match",
    [
        (lambda s: s.flow(2, 1.0, np.zeros(3)), r"field index 2 out of range; this system has 2 fields \(0..1\)"),
        (lambda s: s.flow(0, np.inf, np.zeros(3)), "duration must be finite"),
        (lambda s: s.simulate([(0, 1.0)], np.zeros(4)), "x0 has 4 entries; this system has n=3"),
        (lambda s: s.simulate([(0, 1.0)], [0, np.nan, 0]), "x0 must be finite"),
        (lambda s: s.simulate([0.5], np.zeros(3)), "step 0 is 0.5; expected a FlowStep"),
        (lambda s: s.simulate([(0, 1.0)], "abc"), "x0 must be a numeric vector"),
    ],
)
def test_simulate_errors(call, match):
    with pytest.raises(InvalidInputError, match=match):
        call(nonholonomic_integrator())


def test_flow_step_validation():
    with pytest.raises(InvalidInputError, match="non-negative int"):
        FlowStep(-1, 1.0)
    with pytest.raises(InvalidInputError, match="finite"):
        FlowStep(0, float("nan"))
    with pytest.raises(InvalidInputError, match="'moving_on' or 'moving_off'"):
        FlowStep(0, 1.0, kind="lift")
