"""Zero tests, ranks, involutive closures and nilpotency (Defs. 14, 15 of [HLP]).

Reference systems with known answers: the unicycle (rank 2, closure 3 at depth 2, not
nilpotent), the 4-state chained form (closure 4 at depth 3, nilpotent of order 3 and not
of order 2), and constant fields (involutive, nilpotent of order 1).  Ranks use the
documented SVD tolerance (rtol 1e-9 of sigma_max): every genuine singular value here is
O(1) and every spurious one is ~1e-16.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from stratopt.errors import InvalidInputError
from stratopt.lie import (
    involutive_closure,
    is_nilpotent,
    lie_algebra_rank,
    numeric_rank,
    rank_at,
    sample_points,
    zero_test,
    zero_tests,
)

X3 = ca.SX.sym("x", 3)
UNICYCLE = [ca.vertcat(ca.cos(X3[2]), ca.sin(X3[2]), 0), ca.vertcat(0, 0, 1)]
X4 = ca.SX.sym("y", 4)
CHAINED = [ca.vertcat(1, 0, X4[1], X4[2]), ca.vertcat(0, 1, 0, 0)]


# ------------------------------------------------------------------ zero tests
def test_zero_test_structural_zero():
    t = zero_test(ca.vertcat(0, X3[0] - X3[0]), X3, x0=np.zeros(3))
    assert t.is_zero and t.method == "structural" and t.n_points == 0
    assert "structurally zero" in t.describe()


def test_zero_test_structural_nonzero_names_the_entry():
    t = zero_test(ca.vertcat(X3[0], 0, 2), X3, x0=np.zeros(3))
    assert not t.is_zero and t.method == "structural" and t.nonzero_entries == (2,)
    assert "entry 3" in t.describe() and "|.| = 2" in t.describe()


def test_zero_test_numeric_zero_when_simplification_cannot_tell():
    # x0 (x1 + x2) - x0 x1 - x0 x2 is zero but CasADi's simplify leaves it as it is
    e = X3[0] * (X3[1] + X3[2]) - X3[0] * X3[1] - X3[0] * X3[2]
    assert not ca.simplify(e).is_zero()
    t = zero_test(e, X3, x0=np.ones(3), seed=5)
    assert t.is_zero and t.method == "numeric" and t.n_points == 17 and t.seed == 5
    assert t.max_abs <= t.atol
    assert "numerically" in t.describe() and "seed 5" in t.describe()


def test_zero_test_numeric_nonzero_and_batch():
    tests = zero_tests([ca.vertcat(X3[0], 0), ca.SX.zeros(2, 1), ca.sin(X3[1])], X3, x0=np.zeros(3))
    assert [t.is_zero for t in tests] == [False, True, False]
    assert tests[0].method == "numeric" and tests[0].nonzero_entries == (0,)
    assert tests[1].method == "structural"


def test_zero_test_explicit_points_and_errors():
    pts = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    t = zero_test(X3[2] * X3[0], X3, pts)
    assert t.is_zero and t.seed is None and t.n_points == 2
    with pytest.raises(InvalidInputError, match="points or x0"):
        zero_test(X3[0], X3)
    with pytest.raises(InvalidInputError, match="columns"):
        zero_test(X3[0], X3, np.zeros((2, 2)))
    with pytest.raises(InvalidInputError, match="not finite"):
        zero_test(ca.log(X3[0]), X3, np.array([[-1.0, 0, 0]]))


def test_sample_points_are_seeded_and_centred():
    a = sample_points([1.0, 2.0], n_random=4, radius=0.5, seed=1)
    b = sample_points([1.0, 2.0], n_random=4, radius=0.5, seed=1)
    assert a.shape == (5, 2) and np.array_equal(a, b)
    assert np.array_equal(a[0], [1.0, 2.0]) and np.all(np.abs(a - [1.0, 2.0]) <= 0.5)


# ------------------------------------------------------------------ ranks
def test_numeric_rank_and_tolerance():
    r = numeric_rank(np.diag([1.0, 1e-3, 1e-14]))
    assert r.rank == 2 and r.n == 3 and r.tol == pytest.approx(1e-9)
    assert not r.full and r.margin > 1
    with pytest.raises(InvalidInputError):
        numeric_rank(np.array([[np.nan]]))


def test_rank_at_unicycle():
    assert rank_at(UNICYCLE, X3, [0, 0, 0.4]).rank == 2
    with pytest.raises(InvalidInputError, match="entries"):
        rank_at(UNICYCLE, X3, [0, 0])


def test_closure_of_unicycle_spans_at_depth_two():
    c = involutive_closure(UNICYCLE, X3, [0.1, -0.2, 0.4], names=["drive", "turn"])
    assert (c.distribution_rank, c.rank, c.depth) == (2, 3, 2)
    assert c.spans and not c.involutive and c.converged
    assert c.ranks_by_degree == (2, 3)
    assert c.added_labels() == ("[turn,drive]",)
    assert c.values.shape == (3, 3)
    assert lie_algebra_rank(UNICYCLE, X3, [0, 0, 0]) == 3


def test_closure_of_chained_form_needs_depth_three():
    c = involutive_closure(CHAINED, X4, np.zeros(4))
    assert c.ranks_by_degree == (2, 3, 4) and c.depth == 3 and c.rank == 4


def test_closure_stops_when_rank_stops_growing():
    # span{d/dx1, d/dx2} in R^3 is involutive: rank 2, nothing added, degree 2 checked
    c = involutive_closure([ca.vertcat(1, 0, 0), ca.vertcat(0, 1, 0)], X3, np.zeros(3))
    assert (c.rank, c.depth, c.degrees_checked) == (2, 1, 2) and c.involutive


def test_closure_truncated_by_max_degree_reports_not_converged():
    c = involutive_closure(CHAINED, X4, np.zeros(4), max_degree=2)
    assert c.rank == 3 and not c.converged


def test_closure_keeps_a_field_dependent_only_at_x0():
    # g2 = x1 d/dx2 vanishes at x0 = 0 but not nearby; its bracket with d/dx1 is d/dx2.
    fields = [ca.vertcat(1, 0, 0), ca.vertcat(0, X3[0], 0)]
    c = involutive_closure(fields, X3, np.zeros(3))
    assert c.distribution_rank == 1 and c.rank == 2


# ------------------------------------------------------------------ nilpotency
def test_nilpotency_of_chained_form():
    # Def. 14: nilpotent of order k iff every bracket of k + 1 fields vanishes
    assert not is_nilpotent(CHAINED, X4, 1).nilpotent
    r2 = is_nilpotent(CHAINED, X4, 2)
    assert not r2.nilpotent and r2.witness == "[g1,[g1,g2]]" and r2.n_brackets == 2
    r3 = is_nilpotent(CHAINED, X4, 3)
    assert r3.nilpotent and r3.n_brackets == 3 and r3.witness is None


def test_unicycle_is_not_nilpotent_up_to_order_four():
    for k in range(1, 5):
        res = is_nilpotent(UNICYCLE, X3, k, x0=[0.1, 0.2, 0.3])
        assert not res.nilpotent, k


def test_constant_fields_are_nilpotent_of_order_one():
    res = is_nilpotent([ca.vertcat(1, 0, 0), ca.vertcat(0, 0, 1)], X3, 1)
    assert res.nilpotent and "structurally" in res.method


def test_nilpotency_rejects_bad_order():
    with pytest.raises(InvalidInputError, match="order"):
        is_nilpotent(UNICYCLE, X3, 0)
