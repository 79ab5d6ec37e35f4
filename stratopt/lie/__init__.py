r"""Symbolic Lie-algebra core on CasADi SX (Appendix of [HLP]_).

* :func:`lie_bracket` — eq. (A2); :func:`bracket_from_tree` — iterated brackets.
* :func:`hall_basis` — the P. Hall basis of Definition 13; :func:`witt_dimension`.
* :func:`zero_test` — structural (after simplification) or numeric (seeded points).
* :func:`rank_at`, :func:`involutive_closure`, :func:`lie_algebra_rank`,
  :func:`is_nilpotent` — ranks, closures and Definitions 14, 15.
"""

from stratopt.lie.brackets import BracketTree, bracket_from_tree, lie_bracket, tree_degree, tree_label
from stratopt.lie.hall import HallBasis, HallElement, hall_basis, mobius, witt_dimension
from stratopt.lie.rank import (
    ClosureResult,
    NilpotencyResult,
    RankResult,
    involutive_closure,
    is_nilpotent,
    lie_algebra_rank,
    numeric_rank,
    rank_at,
)
from stratopt.lie.zero import ZeroTest, sample_points, zero_test, zero_tests

__all__ = [
    "BracketTree",
    "lie_bracket",
    "bracket_from_tree",
    "tree_degree",
    "tree_label",
    "HallBasis",
    "HallElement",
    "hall_basis",
    "witt_dimension",
    "mobius",
    "ZeroTest",
    "zero_test",
    "zero_tests",
    "sample_points",
    "RankResult",
    "ClosureResult",
    "NilpotencyResult",
    "numeric_rank",
    "rank_at",
    "involutive_closure",
    "lie_algebra_rank",
    "is_nilpotent",
]
