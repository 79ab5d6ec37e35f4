r"""Lie brackets of CasADi SX vector fields.

The bracket convention is the one of eq. (A2) of [HLP]_:

.. math:: [g_1, g_2](x) = \frac{\partial g_2}{\partial x} g_1(x) - \frac{\partial g_1}{\partial x} g_2(x).

Bracket *trees* name iterated brackets: a generator is an ``int`` (its index in the
list of fields) and a bracket is a pair ``(left, right)`` of trees, e.g.
``(0, (0, 1))`` is :math:`[g_1, [g_1, g_2]]`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Union

import casadi as ca

from stratopt.errors import InvalidInputError

__all__ = ["BracketTree", "lie_bracket", "bracket_from_tree", "tree_degree", "tree_label"]

BracketTree = Union[int, tuple["BracketTree", "BracketTree"]]


def as_column(v, n: int, what: str) -> ca.SX:
    """``v`` as an (n, 1) SX column (a (1, n) row is transposed); ``what`` names it in the error."""
    v = ca.SX(v)
    if v.shape == (1, n) and n != 1:
        v = v.T
    if v.shape != (n, 1):
        raise InvalidInputError(f"{what} has shape {v.shape}; expected ({n}, 1) to match the state")
    return v


def lie_bracket(f: ca.SX, g: ca.SX, x: ca.SX) -> ca.SX:
    r"""Lie bracket :math:`[f, g] = \partial g/\partial x\, f - \partial f/\partial x\, g`, eq. (A2).

    Parameters
    ----------
    f, g : casadi.SX, shape (n, 1)
        Vector fields as expressions of ``x``.
    x : casadi.SX, shape (n, 1)
        The state symbol.

    Returns
    -------
    casadi.SX, shape (n, 1)
    """
    x = ca.SX(x)
    n = x.numel()
    f = as_column(f, n, "first field")
    g = as_column(g, n, "second field")
    return ca.simplify(ca.mtimes(ca.jacobian(g, x), f) - ca.mtimes(ca.jacobian(f, x), g))


def tree_degree(tree: BracketTree) -> int:
    """Degree l(.) of eq. (A4): 1 for a generator, sum of the degrees for a bracket."""
    if isinstance(tree, int):
        return 1
    left, right = tree
    return tree_degree(left) + tree_degree(right)


def tree_label(tree: BracketTree, names: Sequence[str] | None = None) -> str:
    """Readable label, e.g. ``[g1,[g1,g2]]`` (1-based names by default)."""
    if isinstance(tree, int):
        return names[tree] if names is not None else f"g{tree + 1}"
    left, right = tree
    return f"[{tree_label(left, names)},{tree_label(right, names)}]"


def bracket_from_tree(
    tree: BracketTree,
    fields: Sequence[ca.SX],
    x: ca.SX,
    cache: dict | None = None,
) -> ca.SX:
    """The iterated bracket named by ``tree`` over ``fields`` (memoised in ``cache``).

    Raises
    ------
    InvalidInputError
        If a generator index is out of range or the tree is malformed.
    """
    if cache is None:
        cache = {}
    if tree in cache:
        return cache[tree]
    if isinstance(tree, int):
        if not 0 <= tree < len(fields):
            raise InvalidInputError(
                f"generator index {tree} out of range; the system has {len(fields)} fields (0..{len(fields) - 1})"
            )
        value = as_column(fields[tree], ca.SX(x).numel(), f"field {tree}")
    elif isinstance(tree, tuple) and len(tree) == 2:
        value = lie_bracket(
            bracket_from_tree(tree[0], fields, x, cache),
            bracket_from_tree(tree[1], fields, x, cache),
            x,
        )
    else:
        raise InvalidInputError(f"malformed bracket tree {tree!r}; use an int or a pair (left, right)")
    cache[tree] = value
    return value
