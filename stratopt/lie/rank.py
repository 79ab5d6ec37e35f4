r"""Ranks of distributions, involutive closures and nilpotency (Defs. 14, 15 of [HLP]_).

Ranks are numeric: the fields are evaluated at a point and the rank is the number of
singular values above ``tol = max(atol, rtol * sigma_max)`` with ``rtol = 1e-9`` and
``atol = 1e-12`` by default.  The fields of this package have O(1) entries, so
rounding puts spurious singular values near 1e-15 while genuine ones are O(0.1 .. 1).

The involutive closure :math:`\bar\Delta` of :math:`\Delta = \mathrm{span}\{g_i\}` is
spanned by the iterated brackets of the :math:`g_i`.  By the Jacobi identity the
right-nested brackets :math:`[g_{i_1}, [g_{i_2}, \dots, g_{i_k}]]` suffice, so degree
:math:`k + 1` is built as :math:`[g_i, B]` over the brackets :math:`B` of degree
:math:`k` kept so far.  A candidate is kept iff it adds a direction at ``x0`` or at
one of a few seeded points near it (generic rank), so that a field that is dependent
only at ``x0`` still seeds the next degree; "adds a direction" means its residual after
projection on the kept values (Gram-Schmidt) exceeds ``10 * rtol * max(1, |v|)``.
The ranks reported are SVD ranks of the kept values.  The iteration stops at the first degree that
adds nothing ("the rank stops growing"), when the rank reaches ``n``, or at
``max_degree`` (then ``converged`` is ``False``).  Discarding dependent candidates is
exact at regular points of the distributions involved (where their ranks are locally
constant), which is what the generic points guard.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError
from stratopt.lie.brackets import BracketTree, as_column, bracket_from_tree, tree_label
from stratopt.lie.hall import hall_basis
from stratopt.lie.zero import DEFAULT_ATOL, sample_points, zero_tests

__all__ = [
    "RankResult",
    "ClosureResult",
    "NilpotencyResult",
    "numeric_rank",
    "rank_at",
    "involutive_closure",
    "lie_algebra_rank",
    "is_nilpotent",
    "DEFAULT_RTOL",
    "DEFAULT_RANK_ATOL",
]

#: relative tolerance of the SVD rank (see the module docstring).
DEFAULT_RTOL = 1e-9
#: absolute floor of the SVD rank tolerance.
DEFAULT_RANK_ATOL = 1e-12


@dataclass(frozen=True)
class RankResult:
    """Numeric rank of an (n, m) matrix of field values at a point.

    Attributes
    ----------
    rank : int
    n : int
        Dimension of the state (rows).
    singular_values : tuple of float
        All singular values, descending.
    tol : float
        Threshold used: ``max(atol, rtol * sigma_max)``.
    """

    rank: int
    n: int
    singular_values: tuple[float, ...]
    tol: float

    @property
    def full(self) -> bool:
        """Whether the rank equals the state dimension."""
        return self.rank == self.n

    @property
    def margin(self) -> float:
        """Smallest kept singular value over ``tol`` (``inf`` for rank 0)."""
        return self.singular_values[self.rank - 1] / self.tol if self.rank else float("inf")


def numeric_rank(
    matrix: np.ndarray, *, rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_RANK_ATOL
) -> RankResult:
    """SVD rank of ``matrix`` (shape (n, m)) with ``tol = max(atol, rtol * sigma_max)``."""
    a = np.atleast_2d(np.asarray(matrix, dtype=float))
    if not np.all(np.isfinite(a)):
        raise InvalidInputError("rank: the matrix has non-finite entries")
    if a.size == 0:
        return RankResult(0, a.shape[0], (), atol)
    s = np.linalg.svd(a, compute_uv=False)
    tol = max(atol, rtol * (float(s[0]) if s.size else 0.0))
    return RankResult(int(np.sum(s > tol)), a.shape[0], tuple(float(v) for v in s), tol)


def _columns(fields: Sequence[ca.SX], n: int) -> ca.SX:
    cols = [as_column(g, n, f"field {i}") for i, g in enumerate(fields)]
    return ca.horzcat(*cols) if cols else ca.SX(n, 0)


def _evaluate(fields: Sequence[ca.SX], x: ca.SX, pts: np.ndarray) -> np.ndarray:
    """Values of ``fields`` at each point, shape (K, n, m)."""
    n = x.numel()
    m = len(fields)
    if m == 0:
        return np.zeros((pts.shape[0], n, 0))
    fun = ca.Function("fields", [x], [ca.vec(_columns(fields, n))])
    vals = np.array(fun.map(pts.shape[0])(pts.T), dtype=float)  # (n*m, K), column-major per point
    out = vals.T.reshape(pts.shape[0], m, n).transpose(0, 2, 1)
    if not np.all(np.isfinite(out)):
        raise InvalidInputError("rank: a field is not finite at an evaluation point")
    return out


def _state(x: ca.SX) -> ca.SX:
    x = ca.SX(x)
    if x.shape[1] != 1 and x.shape[0] == 1:
        x = x.T
    if x.shape[1] != 1 or not x.is_valid_input():
        raise InvalidInputError(f"state must be a column of distinct SX symbols, got shape {x.shape}")
    return x


def _point(x0, n: int) -> np.ndarray:
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (n,):
        raise InvalidInputError(f"x0 has {x0.size} entries; the state has n={n}")
    if not np.all(np.isfinite(x0)):
        raise InvalidInputError("x0 must be finite")
    return x0


def rank_at(
    fields: Sequence[ca.SX],
    x: ca.SX,
    x0: Sequence[float] | np.ndarray,
    *,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_RANK_ATOL,
) -> RankResult:
    """Rank of :math:`\\mathrm{span}\\{g_i(x_0)\\}`.

    Parameters
    ----------
    fields : sequence of casadi.SX, each (n, 1)
    x : casadi.SX, shape (n, 1)
    x0 : array_like, shape (n,)

    Returns
    -------
    RankResult
    """
    x = _state(x)
    x0 = _point(x0, x.numel())
    return numeric_rank(_evaluate(list(fields), x, x0[None, :])[0], rtol=rtol, atol=atol)


@dataclass(frozen=True, eq=False)
class ClosureResult:
    """Involutive closure of a distribution, evaluated at ``x0``.

    Attributes
    ----------
    rank : int
        Rank of the closure at ``x0``.
    n : int
        State dimension.
    distribution_rank : int
        Rank of the distribution itself (degree 1) at ``x0``.
    depth : int
        Highest bracket degree that added a direction (1 if the distribution is
        already involutive at ``x0``).
    degrees_checked : int
        Highest degree computed (``depth + 1`` when converged below ``n``).
    ranks_by_degree : tuple of int
        Rank at ``x0`` after including all kept brackets of degree ``<= k``, k = 1, 2, ...
    trees : tuple of BracketTree
        The kept generators and brackets.
    labels : tuple of str
        Their readable names.
    fields : tuple of casadi.SX
        Their expressions (a spanning set of the closure near ``x0``).
    converged : bool
        ``False`` when ``max_degree`` stopped the iteration while the rank still grew.
    tol : float
        SVD threshold of the final rank.
    values : numpy.ndarray, shape (n, len(fields))
        The kept fields evaluated at ``x0``.
    """

    rank: int
    n: int
    distribution_rank: int
    depth: int
    degrees_checked: int
    ranks_by_degree: tuple[int, ...]
    trees: tuple[BracketTree, ...]
    labels: tuple[str, ...]
    fields: tuple[ca.SX, ...]
    converged: bool
    tol: float
    values: np.ndarray

    @property
    def spans(self) -> bool:
        """Whether the closure spans the tangent space (LARC at ``x0``)."""
        return self.rank == self.n

    @property
    def involutive(self) -> bool:
        """Whether no bracket added a direction at ``x0``."""
        return self.rank == self.distribution_rank

    def added_labels(self) -> tuple[str, ...]:
        """Labels of the kept brackets of degree >= 2 (the directions brackets add)."""
        return tuple(lbl for t, lbl in zip(self.trees, self.labels) if not isinstance(t, int))


def involutive_closure(
    fields: Sequence[ca.SX],
    x: ca.SX,
    x0: Sequence[float] | np.ndarray,
    *,
    names: Sequence[str] | None = None,
    max_degree: int | None = None,
    n_generic: int = 2,
    radius: float = 0.1,
    seed: int = 0,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_RANK_ATOL,
) -> ClosureResult:
    r"""Involutive closure :math:`\bar\Delta` of :math:`\mathrm{span}\{g_i\}` at ``x0``.

    See the module docstring for the algorithm and its stopping rule.

    Parameters
    ----------
    fields : sequence of casadi.SX, each (n, 1)
        Generators :math:`g_1, \dots, g_m`.
    x : casadi.SX, shape (n, 1)
    x0 : array_like, shape (n,)
    names : sequence of str, optional
        Generator names for the labels (default ``g1..gm``).
    max_degree : int, optional
        Largest bracket degree to try (default ``n``).
    n_generic : int
        Number of seeded points near ``x0`` (box ``radius``) used besides ``x0`` to
        decide whether a candidate adds a direction.
    radius, seed
        Box half-width and seed of those points.
    rtol, atol
        SVD rank tolerances.

    Returns
    -------
    ClosureResult
    """
    x = _state(x)
    n = x.numel()
    x0 = _point(x0, n)
    gens = list(fields)
    m = len(gens)
    if m == 0:
        raise InvalidInputError("involutive closure needs at least one field")
    if names is not None and len(names) != m:
        raise InvalidInputError(f"{len(names)} names for {m} fields")
    gens = [_columns([g], n) for g in gens]
    if max_degree is None:
        max_degree = n
    if max_degree < 1:
        raise InvalidInputError(f"max_degree must be >= 1, got {max_degree}")
    pts = sample_points(x0, n_random=n_generic, radius=radius, seed=seed)
    gen_jacs = [ca.jacobian(g, x) for g in gens]
    gen_mat = ca.horzcat(*gens)
    # rows i*n .. i*n+n-1 of stacked_jacs hold dg_i/dx, so that reshape(stacked @ B, n, m)
    # has column i = dg_i/dx B (CasADi reshapes column-major)
    stacked_jacs = ca.vertcat(*gen_jacs)
    any_gen_jac = any(j.nnz() for j in gen_jacs)

    def jac(e: ca.SX) -> ca.SX:
        for g, jg in zip(gens, gen_jacs):
            if e is g:
                return jg
        return ca.jacobian(e, x)

    kept_trees: list[BracketTree] = []
    kept_exprs: list[ca.SX] = []
    n_pts = pts.shape[0]
    # per point: orthonormal basis of the kept values (Gram-Schmidt); a candidate is
    # new at a point if its residual exceeds keep_tol * max(1, |v|).  The reported
    # ranks are SVD ranks (numeric_rank) of the kept values.
    keep_tol = max(rtol, 1e-10) * 10
    bases = [np.zeros((n, 0)) for _ in range(n_pts)]
    kept_vals = np.zeros((n_pts, n, 0))

    def consider(cands: list[tuple[BracketTree, ca.SX]]) -> list[tuple[BracketTree, ca.SX]]:
        nonlocal kept_vals
        if not cands:
            return []
        vals = _evaluate([e for _, e in cands], x, pts)
        new = []
        for j, (tree, expr) in enumerate(cands):
            if all(b.shape[1] >= n for b in bases):
                break
            added = False
            for p in range(n_pts):
                v = vals[p, :, j]
                b = bases[p]
                r = v - b @ (b.T @ v)
                r = r - b @ (b.T @ r)  # re-orthogonalise
                nr = float(np.linalg.norm(r))
                if nr > keep_tol * max(1.0, float(np.linalg.norm(v))) and b.shape[1] < n:
                    bases[p] = np.hstack([b, (r / nr)[:, None]])
                    added = True
            if added:
                kept_vals = np.concatenate([kept_vals, vals[:, :, j : j + 1]], axis=2)
                kept_trees.append(tree)
                kept_exprs.append(expr)
                new.append((tree, expr))
        return new

    def rank0() -> int:
        return numeric_rank(kept_vals[0], rtol=rtol, atol=atol).rank if kept_vals.shape[2] else 0

    frontier = consider([(i, g) for i, g in enumerate(gens)])
    distribution_rank = rank0()
    ranks_by_degree = [distribution_rank]
    depth = 1
    degree = 1
    converged = True
    while frontier and ranks_by_degree[-1] < n:
        if degree >= max_degree:
            converged = False
            break
        degree += 1
        cands = []
        for tree, expr in frontier:
            jb = jac(expr)
            if jb.nnz() == 0 and not any_gen_jac:
                continue  # constant fields: every bracket is structurally zero
            # [g_i, B] = dB/dx g_i - dg_i/dx B (eq. A2) for every i in two products
            both = ca.simplify(ca.mtimes(jb, gen_mat) - ca.reshape(ca.mtimes(stacked_jacs, expr), n, m))
            for i in range(m):
                e = both[:, i]
                if not e.is_zero():  # structural zeros add nothing
                    cands.append(((i, tree), e))
        frontier = consider(cands)
        ranks_by_degree.append(rank0())
        if frontier:
            depth = degree
    final = numeric_rank(kept_vals[0], rtol=rtol, atol=atol)
    return ClosureResult(
        rank=final.rank,
        n=n,
        distribution_rank=distribution_rank,
        depth=depth,
        degrees_checked=degree,
        ranks_by_degree=tuple(ranks_by_degree),
        trees=tuple(kept_trees),
        labels=tuple(tree_label(t, names) for t in kept_trees),
        fields=tuple(kept_exprs),
        converged=converged,
        tol=final.tol,
        values=kept_vals[0].copy(),
    )


def lie_algebra_rank(
    fields: Sequence[ca.SX], x: ca.SX, x0: Sequence[float] | np.ndarray, **kwargs
) -> int:
    """Rank at ``x0`` of the Lie algebra generated by ``fields`` (the closure's rank)."""
    return involutive_closure(fields, x, x0, **kwargs).rank


@dataclass(frozen=True)
class NilpotencyResult:
    """Outcome of the nilpotency test of Definition 14.

    Attributes
    ----------
    order : int
        The order ``k`` tested: every bracket of ``k + 1`` generators must vanish.
    nilpotent : bool
    n_brackets : int
        Number of P. Hall basis elements of degree ``k + 1`` tested (they span every
        bracket of that degree, Definition 13).
    witness : str or None
        Label of a nonzero bracket, if any.
    method : str
        How the witness (or, if none, the last bracket) was decided.
    """

    order: int
    nilpotent: bool
    n_brackets: int
    witness: str | None
    method: str


def is_nilpotent(
    fields: Sequence[ca.SX],
    x: ca.SX,
    order: int,
    *,
    x0: Sequence[float] | np.ndarray | None = None,
    points: np.ndarray | None = None,
    names: Sequence[str] | None = None,
    atol: float = DEFAULT_ATOL,
    seed: int = 0,
) -> NilpotencyResult:
    r"""Whether the Lie algebra of ``fields`` is nilpotent of order ``order`` (Def. 14).

    Definition 14: every bracket :math:`[f_{j_1}, [f_{j_2}, \dots, [f_{j_k}, f_{j_{k+1}}]]]`
    of :math:`k + 1` fields vanishes.  These span the degree-:math:`(k+1)` part of the
    Lie algebra, as do the P. Hall basis elements of that degree, which are what is
    tested; brackets of higher degree then vanish too.  Each bracket is zero-tested
    structurally, then numerically at ``points`` (default: ``x0`` and 16 seeded points).

    Parameters
    ----------
    fields : sequence of casadi.SX, each (n, 1)
    x : casadi.SX, shape (n, 1)
    order : int
        ``k >= 1``.
    x0, points, atol, seed
        Passed to :func:`stratopt.lie.zero.zero_tests` for the numeric route.
    names : sequence of str, optional
        Generator names for the witness label.

    Returns
    -------
    NilpotencyResult
    """
    x = _state(x)
    n = x.numel()
    if not isinstance(order, int) or order < 1:
        raise InvalidInputError(f"nilpotency order must be an integer >= 1, got {order!r}")
    gens = [_columns([g], n) for g in fields]
    if not gens:
        raise InvalidInputError("nilpotency test needs at least one field")
    if x0 is None and points is None:
        x0 = np.zeros(n)
    basis = hall_basis(list(names) if names is not None else len(gens), order + 1)
    top = basis.of_degree(order + 1)
    cache: dict = {}
    exprs = [bracket_from_tree(e.tree, gens, x, cache) for e in top]
    tests = zero_tests(exprs, x, points, x0=x0, atol=atol, seed=seed) if exprs else []
    for e, t in zip(top, tests):
        if not t.is_zero:
            return NilpotencyResult(order, False, len(top), e.label, t.describe())
    method = tests[-1].describe() if tests else "no brackets of that degree"
    return NilpotencyResult(order, True, len(top), None, method)
