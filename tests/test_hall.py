"""P. Hall basis (Definition 13 of [HLP]) against Witt's formula and the free Lie algebra.

The counts are checked against Witt's formula (1/k) sum_{d|k} mu(d) m^{k/d} up to degree
8 for m = 2 and 6 for m = 3.  Counting is not enough for a basis, so each degree is also
realised in the free associative algebra (noncommutative polynomials, [a, b] = ab - ba)
and its elements are shown linearly independent: independence plus Witt's count is a
basis of that degree.  The ranks are of small integer matrices (entries |c| <= 2^k), so
the default SVD tolerance of numpy.linalg.matrix_rank is far from every singular value.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from stratopt.errors import InvalidInputError
from stratopt.lie import hall_basis, mobius, witt_dimension

WITT_M2 = [2, 1, 2, 3, 6, 9, 18, 30]  # issue text, degrees 1..8
WITT_M3 = [3, 3, 8, 18, 48, 116]  # degrees 1..6


def test_mobius_first_values():
    assert [mobius(n) for n in range(1, 13)] == [1, -1, -1, 0, -1, 1, -1, 0, 0, 1, -1, 0]


@pytest.mark.parametrize("m, expected", [(2, WITT_M2), (3, WITT_M3)])
def test_witt_formula_values(m, expected):
    assert [witt_dimension(m, k) for k in range(1, len(expected) + 1)] == expected


@pytest.mark.parametrize("m, max_degree", [(2, 8), (3, 6)])
def test_hall_counts_equal_witt(m, max_degree):
    basis = hall_basis(m, max_degree)
    assert basis.counts() == [witt_dimension(m, k) for k in range(1, max_degree + 1)]
    assert all(e.degree == k for k in range(1, max_degree + 1) for e in basis.of_degree(k))


def _expand(tree, memo):
    """Noncommutative polynomial of a bracket tree: dict word(tuple) -> integer coefficient."""
    if tree in memo:
        return memo[tree]
    if isinstance(tree, int):
        out = {(tree,): 1}
    else:
        a, b = _expand(tree[0], memo), _expand(tree[1], memo)
        acc = defaultdict(int)
        for wa, ca_ in a.items():
            for wb, cb in b.items():
                acc[wa + wb] += ca_ * cb
                acc[wb + wa] -= ca_ * cb
        out = {w: c for w, c in acc.items() if c}
    memo[tree] = out
    return out


def _degree_rank(elements):
    memo = {}
    polys = [_expand(e.tree, memo) for e in elements]
    words = sorted({w for p in polys for w in p})
    index = {w: i for i, w in enumerate(words)}
    mat = np.zeros((len(polys), len(words)))
    for r, p in enumerate(polys):
        for w, c in p.items():
            mat[r, index[w]] = c
    return np.linalg.matrix_rank(mat)


@pytest.mark.parametrize("m, max_degree", [(2, 8), (3, 5)])
def test_hall_elements_are_independent_in_the_free_lie_algebra(m, max_degree):
    basis = hall_basis(m, max_degree)
    for k in range(1, max_degree + 1):
        elems = basis.of_degree(k)
        assert _degree_rank(elems) == len(elems) == witt_dimension(m, k), k


def test_definition_13_as_printed_overcounts_and_is_dependent():
    # Definition 13 as printed ("B_l <= B_r") admits [g1,[g2,[g1,g2]]] besides the P. Hall
    # elements of degree 4: 4 elements where Witt's formula gives 3, and they are dependent.
    printed = hall_basis(2, 5, rule="as_printed")
    assert printed.counts()[:3] == [2, 1, 2]
    assert printed.counts()[3] == 4 and witt_dimension(2, 4) == 3
    assert _degree_rank(printed.of_degree(4)) == 3
    assert printed.counts()[4] == 10 and witt_dimension(2, 5) == 6
    assert _degree_rank(printed.of_degree(5)) == 6
    p_hall = {e.label for e in hall_basis(2, 5).of_degree(4)}
    extra = {e.label for e in printed.of_degree(4)} - p_hall
    assert extra == {"[g1,[g2,[g1,g2]]]"}


def test_hall_basis_structure_and_names():
    b = hall_basis(["f", "g"], 3)
    assert [e.label for e in b] == ["f", "g", "[f,g]", "[f,[f,g]]", "[g,[f,g]]"]
    assert b[2].left == 0 and b[2].right == 1 and b[0].generator == 0
    assert [e.index for e in b] == list(range(len(b)))
    assert len(b) == 5 and "size=5" in repr(b)


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((0, 3), {}, "at least one generator"),
        ((["a", "a"], 3), {}, "distinct"),
        ((2, 0), {}, "max_degree"),
        ((2, 3), {"rule": "other"}, "allowed"),
    ],
)
def test_hall_basis_rejects_bad_input(args, kwargs, match):
    with pytest.raises(InvalidInputError, match=match):
        hall_basis(*args, **kwargs)


def test_witt_and_mobius_reject_bad_input():
    with pytest.raises(InvalidInputError):
        witt_dimension(0, 2)
    with pytest.raises(InvalidInputError):
        mobius(0)
