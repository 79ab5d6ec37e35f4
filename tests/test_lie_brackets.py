"""Lie bracket (eq. A2 of [HLP]): skew symmetry and the Jacobi identity on random
polynomial fields (property tests), and the bracket against the flow commutator (A3).

Tolerances.
* Identities: the fields are integer polynomials of degree <= 2 evaluated in a box of
  half-width 1, so entries are O(100) at most; the zero test's absolute 1e-9 is 1e-11
  relative, far above rounding (~1e-14) and far below any genuine nonzero entry.
* Flow commutator: flows are integrated with DOP853 at rtol = 1e-13, atol = 1e-14, so
  the integration error (~1e-13) is below the smallest commutator error measured
  (~eps^3 ~ 1e-6 at eps = 0.0125) by seven orders; the slope of log(error) against
  log(eps) must lie in [2.5, 3.5] (the O(eps^3) remainder of A3).
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from stratopt.errors import InvalidInputError
from stratopt.lie import bracket_from_tree, lie_bracket, tree_degree, tree_label, zero_test
from stratopt.strata import palm_system

N = 3
X = ca.SX.sym("x", N)
MONOMIALS = [ca.SX(1)] + [X[i] for i in range(N)] + [X[i] * X[j] for i, j in itertools.combinations_with_replacement(range(N), 2)]

coeffs = st.lists(st.integers(-3, 3), min_size=N * len(MONOMIALS), max_size=N * len(MONOMIALS))


def poly_field(c) -> ca.SX:
    c = np.asarray(c).reshape(N, len(MONOMIALS))
    return ca.vertcat(*[sum(int(c[i, k]) * MONOMIALS[k] for k in range(len(MONOMIALS))) for i in range(N)])


def is_zero_field(expr) -> bool:
    return zero_test(expr, X, x0=np.zeros(N), radius=1.0, n_random=12, seed=7).is_zero


@settings(max_examples=40, deadline=None, derandomize=True)
@given(coeffs, coeffs)
def test_skew_symmetry(cf, cg):
    f, g = poly_field(cf), poly_field(cg)
    assert is_zero_field(lie_bracket(f, g, X) + lie_bracket(g, f, X))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(coeffs, coeffs, coeffs)
def test_jacobi_identity(cf, cg, ch):
    f, g, h = poly_field(cf), poly_field(cg), poly_field(ch)
    jac = (
        lie_bracket(f, lie_bracket(g, h, X), X)
        + lie_bracket(g, lie_bracket(h, f, X), X)
        + lie_bracket(h, lie_bracket(f, g, X), X)
    )
    assert is_zero_field(jac)


@settings(max_examples=20, deadline=None, derandomize=True)
@given(coeffs, coeffs)
def test_bracket_is_bilinear(cf, cg):
    f, g = poly_field(cf), poly_field(cg)
    assert is_zero_field(lie_bracket(2 * f + g, g, X) - 2 * lie_bracket(f, g, X))


def test_bracket_convention_of_a2():
    # [f, g] = dg/dx f - df/dx g: for f = d/dx1 and g = x1 d/dx2, [f, g] = +d/dx2.
    f = ca.vertcat(1, 0, 0)
    g = ca.vertcat(0, X[0], 0)
    v = ca.DM(ca.simplify(lie_bracket(f, g, X)))
    assert np.allclose(np.array(v).ravel(), [0, 1, 0])


def test_bracket_from_tree_and_labels():
    f = ca.vertcat(1, 0, 0)
    g = ca.vertcat(0, 1, X[0])
    h = ca.vertcat(0, 0, X[1] * X[0])
    cache: dict = {}
    tree = (0, (0, 1))
    manual = lie_bracket(f, lie_bracket(f, g, X), X)
    assert is_zero_field(bracket_from_tree(tree, [f, g, h], X, cache) - manual)
    assert tree in cache and (0, 1) in cache
    assert tree_degree(tree) == 3
    assert tree_label(tree) == "[g1,[g1,g2]]"
    assert tree_label(tree, ["f", "g", "h"]) == "[f,[f,g]]"
    with pytest.raises(InvalidInputError, match="out of range"):
        bracket_from_tree(5, [f, g], X)
    with pytest.raises(InvalidInputError, match="malformed"):
        bracket_from_tree((0, 1, 2), [f, g, h], X)
    with pytest.raises(InvalidInputError, match="shape"):
        lie_bracket(ca.vertcat(1, 0), g, X)


# ------------------------------------------------------------------- (A3)
def _flow(fun, x, t):
    sol = solve_ivp(lambda _t, y: np.asarray(fun(y)).ravel(), (0.0, t), x, method="DOP853", rtol=1e-13, atol=1e-14)
    assert sol.success
    return sol.y[:, -1]


def _commutator_errors(f, g, x, x0, eps_list):
    F = ca.Function("f", [x], [f])
    G = ca.Function("g", [x], [g])
    B = np.array(ca.Function("b", [x], [lie_bracket(f, g, x)])(x0)).ravel()
    errs = []
    for eps in eps_list:
        y = _flow(F, x0, eps)
        y = _flow(G, y, eps)
        y = _flow(lambda z: -np.asarray(F(z)), y, eps)
        y = _flow(lambda z: -np.asarray(G(z)), y, eps)
        errs.append(np.linalg.norm(y - x0 - eps**2 * B))
    return np.array(errs), B


EPS = np.array([0.1, 0.05, 0.025, 0.0125])


def _slope(errs):
    return np.polyfit(np.log(EPS), np.log(errs), 1)[0]


def test_flow_commutator_matches_bracket_on_polynomial_fields():
    rng = np.random.default_rng(3)
    f = poly_field(rng.integers(-2, 3, size=N * len(MONOMIALS)))
    g = poly_field(rng.integers(-2, 3, size=N * len(MONOMIALS)))
    x0 = np.array([0.3, -0.2, 0.1])
    errs, b = _commutator_errors(f, g, X, x0, EPS)
    assert np.linalg.norm(b) > 0.1  # a genuinely nonzero bracket
    assert 2.5 <= _slope(errs) <= 3.5, errs


def test_flow_commutator_matches_proposition1_bracket():
    # [f2, g1] of the proof of Proposition 1 on Sigma_f, checked by the flows themselves
    S = palm_system()
    f2 = S.bottom_stratum.field("f2").expr
    g1 = S.stratum("S_234").field("g1").expr
    errs, b = _commutator_errors(f2, g1, S.state, S.initial_state, EPS)
    assert np.allclose(b, np.eye(18)[8])  # e_9 (1-based)
    assert 2.5 <= _slope(errs) <= 3.5, errs
