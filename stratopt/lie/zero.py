r"""Zero tests for CasADi SX vector expressions, saying how they decided.

A bracket such as :math:`[f, g]` (eq. A2 of [HLP]_) is *zero* when it vanishes as a
vector field, not only at one point.  Two routes decide it:

``"structural"``
    After :func:`casadi.simplify` every entry is the structural zero, so the field is
    zero everywhere (exact).  Conversely, an entry that simplifies to a nonzero
    *constant* proves the field nonzero everywhere (also exact).
``"numeric"``
    Otherwise the expression is evaluated at the given points (by default ``x0`` and
    seeded random points in a box around it, see :func:`sample_points`) and declared
    zero iff every entry satisfies :math:`|e(x_j)| \le` ``atol`` at every point.

The default absolute tolerance ``atol = 1e-9`` is sized for the fields of this
package: their entries are sums of products of O(1) quantities evaluated in double
precision (rounding error ~1e-15), while every genuinely nonzero bracket entry they
produce is O(0.1 .. 1); 1e-9 leaves six orders of magnitude on either side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError

__all__ = ["ZeroTest", "zero_test", "zero_tests", "sample_points", "DEFAULT_ATOL"]

#: default absolute tolerance of the numeric zero test (see the module docstring).
DEFAULT_ATOL = 1e-9


@dataclass(frozen=True)
class ZeroTest:
    """Outcome of a zero test of one vector expression.

    Attributes
    ----------
    is_zero : bool
        Whether the expression was found to vanish identically.
    method : {"structural", "numeric"}
        How it was decided (see the module docstring).
    max_abs : float
        Largest absolute entry over the points tried (0.0 when decided structurally
        zero; the nonzero constant when decided structurally nonzero).
    atol : float
        Absolute tolerance of the numeric route (reported for both routes).
    n_points : int
        Number of points evaluated (0 for a structural decision).
    seed : int or None
        Seed of the random points, ``None`` if the points were given explicitly.
    nonzero_entries : tuple of int
        0-based indices of the entries found nonzero.
    """

    is_zero: bool
    method: str
    max_abs: float
    atol: float
    n_points: int
    seed: int | None
    nonzero_entries: tuple[int, ...] = ()

    def describe(self) -> str:
        """One line saying what was decided and how."""
        if self.method == "structural":
            if self.is_zero:
                return "zero: structurally zero after CasADi simplification"
            return (
                f"nonzero: structurally, entry {self.nonzero_entries[0] + 1} simplifies to "
                f"a nonzero constant (|.| = {self.max_abs:g})"
            )
        where = f"{self.n_points} points" + (f" (seed {self.seed})" if self.seed is not None else "")
        if self.is_zero:
            return f"zero: numerically, max|.| = {self.max_abs:.1e} <= atol {self.atol:.0e} at {where}"
        return f"nonzero: numerically, max|.| = {self.max_abs:.3g} > atol {self.atol:.0e} at {where}"


def sample_points(
    x0: Sequence[float] | np.ndarray,
    n_random: int = 16,
    radius: float = 0.1,
    seed: int = 0,
) -> np.ndarray:
    """``x0`` followed by ``n_random`` seeded points uniform in the box ``x0 +- radius``.

    Returns
    -------
    numpy.ndarray, shape (n_random + 1, n)
    """
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if not np.all(np.isfinite(x0)):
        raise InvalidInputError("x0 must be finite")
    if n_random < 0 or radius < 0:
        raise InvalidInputError(f"n_random and radius must be >= 0, got {n_random}, {radius}")
    rng = np.random.default_rng(seed)
    pts = x0 + rng.uniform(-radius, radius, size=(n_random, x0.size))
    return np.vstack([x0, pts])


def _structural(e: ca.SX) -> tuple[str, float, tuple[int, ...]]:
    """'zero', 'nonzero' (with the constant and entry) or 'unknown' for a simplified column."""
    if e.is_zero():
        return "zero", 0.0, ()
    n = e.numel()
    pending = False
    for i in range(n):
        ei = e[i]
        if ei.is_zero():
            continue
        if ei.is_constant():
            value = float(ca.DM(ei))
            if value != 0.0:
                return "nonzero", abs(value), (i,)
            continue
        pending = True
    return ("unknown" if pending else "zero"), 0.0, ()


def zero_tests(
    exprs: Sequence[ca.SX],
    x: ca.SX,
    points: np.ndarray | None = None,
    *,
    x0: Sequence[float] | np.ndarray | None = None,
    atol: float = DEFAULT_ATOL,
    n_random: int = 16,
    radius: float = 0.1,
    seed: int = 0,
    simplify: bool = True,
) -> list[ZeroTest]:
    """Zero-test many expressions of ``x`` at once (one CasADi Function for all).

    Parameters
    ----------
    exprs : sequence of casadi.SX
        Expressions (any shape; tested entry-wise) of the state ``x``.
    x : casadi.SX, shape (n, 1)
        The state symbol.
    points : numpy.ndarray, shape (K, n), optional
        Points for the numeric route.  Default: :func:`sample_points` around ``x0``.
    x0 : array_like, shape (n,), optional
        Centre of the default points (needed when ``points`` is not given).
    atol : float
        Absolute tolerance of the numeric route.
    n_random, radius, seed
        Passed to :func:`sample_points`.
    simplify : bool
        Apply :func:`casadi.simplify` before the structural route.

    Returns
    -------
    list of ZeroTest

    Raises
    ------
    InvalidInputError
        If no points can be formed or an expression is not finite at a point.
    """
    x = ca.SX(x)
    n = x.numel()
    results: list[ZeroTest | None] = []
    pending: list[tuple[int, ca.SX]] = []
    for j, e in enumerate(exprs):
        e = ca.SX(e)
        e = ca.vec(ca.simplify(e) if simplify else e)
        verdict, value, entries = _structural(e)
        if verdict == "zero":
            results.append(ZeroTest(True, "structural", 0.0, atol, 0, None))
        elif verdict == "nonzero":
            results.append(ZeroTest(False, "structural", value, atol, 0, None, entries))
        else:
            results.append(None)
            pending.append((j, e))
    if pending:
        used_seed: int | None = None
        if points is None:
            if x0 is None:
                raise InvalidInputError("zero test needs either points or x0 for the numeric route")
            points = sample_points(x0, n_random=n_random, radius=radius, seed=seed)
            used_seed = seed
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if pts.shape[1] != n:
            raise InvalidInputError(f"points have {pts.shape[1]} columns; the state has n={n}")
        sizes = [e.numel() for _, e in pending]
        fun = ca.Function("zero_test", [x], [ca.vertcat(*[e for _, e in pending])])
        values = np.array(fun.map(pts.shape[0])(pts.T), dtype=float).reshape(sum(sizes), pts.shape[0])
        if not np.all(np.isfinite(values)):
            bad = int(np.where(~np.all(np.isfinite(values), axis=0))[0][0])
            raise InvalidInputError(
                f"zero test: an expression is not finite at point {bad} = {pts[bad].tolist()}; "
                "pass points inside the domain of the fields"
            )
        start = 0
        for (j, _), size in zip(pending, sizes):
            block = np.abs(values[start : start + size])
            start += size
            per_entry = block.max(axis=1)
            max_abs = float(per_entry.max()) if size else 0.0
            nonzero = tuple(int(i) for i in np.where(per_entry > atol)[0])
            results[j] = ZeroTest(not nonzero, "numeric", max_abs, atol, pts.shape[0], used_seed, nonzero)
    return [r for r in results if r is not None]


def zero_test(expr: ca.SX, x: ca.SX, points: np.ndarray | None = None, **kwargs) -> ZeroTest:
    """Zero-test one expression; see :func:`zero_tests` for the parameters."""
    return zero_tests([expr], x, points, **kwargs)[0]
