r"""The Lafferriere–Sussmann planner, Algorithm 4 of [HLP]_ (Appendix, after [LS91]_).

Steps as implemented (``docs/planners.md`` has the derivations):

1. **Extension** (eq. 36).  P. Hall basis elements (Definition 13, from
   :mod:`stratopt.lie.hall`) are added in basis order, degree by degree, until the
   fields span :math:`\mathbb{R}^n` at :math:`x_0`; within a degree the most
   independent ones are taken (pivoted QR on what the lower ones leave), so
   :math:`F_e(x_0)` is a well-conditioned square matrix of :math:`n` fields.
2. **Fictitious inputs.**  Along the straight line :math:`x(t) = x_0 + t(x_F - x_0)`,
   :math:`t \in [0, 1]`, solve :math:`F_e(x(t))\, v(t) = x_F - x_0` exactly (time
   varying when the fields are not constant); if the square :math:`F_e` turns
   singular on the line, :math:`v = F_e^+ (x_F - x_0)` over every Hall field up to the
   step (least norm).
3. **Hall coordinates.**  Integrate the forward Chen–Fliess–Sussmann equation
   :math:`A(\tilde h)\,\dot{\tilde h} = v` (A8, A9 and their general form for all
   Hall elements of the step, :meth:`FreeNilpotentAlgebra.cfs_matrix`) for the
   forward coordinates of (A7), :math:`S(1) = e^{\tilde h_1 B_1} \cdots e^{\tilde h_z B_z}`.
4. **Back substitution**, exact in the free nilpotent group of step :math:`r`: each
   factor :math:`e^{\tilde h_k B_k}` (or, with ``substitution="whole"``, the whole
   product) is replaced by a word of original flows whose product *equals* it in
   that group (:meth:`FreeNilpotentAlgebra.realise`: nested group commutators, the
   exact version of (A10), plus correction words degree by degree).

For a system whose brackets of degree above :math:`r` vanish identically the group
acts on the state, so the word reaches :math:`x_F` exactly (up to rounding and the
flow integrator).  Otherwise (Remark 1) the pass is repeated from the reached state.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
import scipy.linalg

from stratopt.errors import InvalidInputError, PlanningError, RankConditionError
from stratopt.lie.brackets import lie_bracket
from stratopt.lie.hall import hall_basis, witt_dimension
from stratopt.planning.flows import FlowSequence, FlowStep, IterationReport
from stratopt.planning.free_nilpotent import FreeNilpotentAlgebra, merge_word
from stratopt.strata.driftless import DriftlessSystem

__all__ = ["plan_lafferriere_sussmann", "Extension", "extend_system", "forward_hall_coordinates"]

#: The nilpotency search stops (and the system is treated as not nilpotent) once a
#: degree would need more Hall elements than this, to bound the symbolic work.
MAX_NILPOTENCY_ELEMENTS = 400


@dataclass(frozen=True)
class Extension:
    """Result of Step 1: the extended system (36) used by the planner.

    Attributes
    ----------
    order : int
        Step :math:`r` of the free nilpotent group the planner works in.
    rank_degree : int
        Smallest degree whose Hall elements give rank :math:`n` at :math:`x_0`.
    nilpotent_step : int or None
        :math:`s` when every bracket of degree :math:`s + 1` vanishes identically
        (then so do all higher ones), found within ``max_degree``; ``None`` otherwise.
    selected : tuple of int
        Hall indices of the :math:`n` fields of :math:`F_e` (Step 1), in basis order.
    labels : tuple of str
        Their labels, e.g. ``("g1", "g2", "[g1,g2]")``.
    zero_fields : frozenset of int
        Hall indices (degree <= order) whose fields vanish identically and whose span
        is an ideal; their factors and corrections are not realised.
    condition : float
        2-norm condition number of :math:`F_e(x_0)` with unit columns.
    algebra : FreeNilpotentAlgebra
        The free nilpotent Lie algebra / group of step ``order``.
    """

    order: int
    rank_degree: int
    nilpotent_step: int | None
    selected: tuple[int, ...]
    labels: tuple[str, ...]
    zero_fields: frozenset[int]
    condition: float
    algebra: FreeNilpotentAlgebra

    @property
    def exact(self) -> bool:
        """Whether one pass is exact: the system is nilpotent of step <= ``order``."""
        return self.nilpotent_step is not None and self.nilpotent_step <= self.order


class _Brackets:
    """Symbolic Hall brackets of a system, computed lazily and cached per system."""

    def __init__(self, system: DriftlessSystem):
        self.system = system
        self.degree = 0
        self.basis = None
        self.exprs: list[ca.SX] = []
        self._zero: dict[int, bool] = {}
        self._eval: dict[tuple[int, ...], ca.Function] = {}
        self._rng_points = None

    def ensure(self, degree: int) -> None:
        if degree <= self.degree:
            return
        basis = hall_basis(list(self.system.field_names) if len(set(self.system.field_names)) == self.system.m
                           else self.system.m, degree)
        x = self.system.state
        for e in basis[len(self.exprs):]:
            if e.degree == 1:
                self.exprs.append(self.system.fields[e.generator])
            else:
                self.exprs.append(lie_bracket(self.exprs[e.left], self.exprs[e.right], x))
        self.basis = basis
        self.degree = degree

    def count(self, degree: int) -> int:
        return sum(witt_dimension(self.system.m, k) for k in range(1, degree + 1))

    def is_zero(self, i: int) -> bool:
        """Whether the field of Hall element ``i`` vanishes identically (structurally, or
        numerically at 8 fixed pseudo-random points when CasADi cannot simplify it)."""
        if i in self._zero:
            return self._zero[i]
        g = self.exprs[i]
        if g.nnz() == 0 or all(ca.SX(g.nz[k]).is_zero() for k in range(g.nnz())):
            z = True
        elif not ca.depends_on(g, self.system.state):
            z = False
        else:
            if self._rng_points is None:
                rng = np.random.default_rng(12345)
                self._rng_points = rng.normal(size=(8, self.system.n))
            f = ca.Function("g", [self.system.state], [g])
            vals = np.array([np.array(f(p), dtype=float).ravel() for p in self._rng_points])
            z = bool(np.all(np.isfinite(vals)) and np.max(np.abs(vals)) <= 1e-12)
        self._zero[i] = z
        return z

    def evaluator(self, idx: tuple[int, ...]) -> ca.Function:
        if idx not in self._eval:
            self._eval[idx] = ca.Function(
                "Fe", [self.system.state], [ca.horzcat(*[self.exprs[i] for i in idx])]
            )
        return self._eval[idx]

    def is_constant(self, idx: tuple[int, ...]) -> bool:
        return not any(ca.depends_on(self.exprs[i], self.system.state) for i in idx)


_BRACKETS: "weakref.WeakKeyDictionary[DriftlessSystem, _Brackets]" = weakref.WeakKeyDictionary()
_ALGEBRAS: dict[tuple[int, int], FreeNilpotentAlgebra] = {}


def _brackets(system: DriftlessSystem) -> _Brackets:
    b = _BRACKETS.get(system)
    if b is None:
        b = _Brackets(system)
        _BRACKETS[system] = b
    return b


def _algebra(m: int, r: int) -> FreeNilpotentAlgebra:
    key = (m, r)
    if key not in _ALGEBRAS:
        _ALGEBRAS[key] = FreeNilpotentAlgebra(m, r)
    return _ALGEBRAS[key]


def extend_system(
    system: DriftlessSystem,
    x0: Sequence[float] | np.ndarray,
    *,
    max_degree: int = 6,
    order: int | None = None,
    rank_tol: float = 1e-9,
) -> Extension:
    """Step 1 of Algorithm 4: extend by P. Hall basis elements until rank ``n`` at ``x0``.

    Parameters
    ----------
    system : DriftlessSystem
    x0 : array_like, shape (n,)
    max_degree : int
        Largest bracket degree tried for the rank condition (and for the nilpotency test).
    order : int, optional
        Step of the free nilpotent group to plan in; default: the nilpotency step when
        one is found within ``max_degree``, else the rank degree.
    rank_tol : float
        A unit column is independent when what the selected ones leave of it has norm
        above ``rank_tol``.

    Returns
    -------
    Extension

    Raises
    ------
    RankConditionError
        When the rank at ``x0`` stays below ``n`` up to ``max_degree`` (or every bracket
        of some degree vanishes identically first); the message names the rank
        reached and the depth tried.
    """
    _check_system(system)
    x0 = system._as_state(x0, "x0")
    if not isinstance(max_degree, (int, np.integer)) or max_degree < 1:
        raise InvalidInputError(f"max_degree must be an integer >= 1, got {max_degree!r}")
    if not (np.isfinite(rank_tol) and 0 < rank_tol < 1):
        raise InvalidInputError(f"rank_tol must be in (0, 1), got {rank_tol!r}")
    n = system.n
    br = _brackets(system)
    selected: list[int] = []
    Q = np.zeros((n, 0))
    rank_degree = None
    vanished_at = None
    for d in range(1, max_degree + 1):
        br.ensure(d)
        idx = [e.index for e in br.basis if e.degree == d]
        if all(br.is_zero(i) for i in idx):
            vanished_at = d
            break
        cols = np.array(br.evaluator(tuple(idx))(x0), dtype=float).reshape(n, len(idx))
        norms = np.linalg.norm(cols, axis=0)
        keep = [k for k in range(len(idx)) if norms[k] > 1e-14]
        if keep:
            U = cols[:, keep] / norms[keep]
            U = U - Q @ (Q.T @ U)
            _, R, piv = scipy.linalg.qr(U, pivoting=True, mode="economic")
            diag = np.abs(np.diag(R)) if R.size else np.zeros(0)
            for j, p in enumerate(piv):
                if len(selected) == n or j >= diag.size or diag[j] <= rank_tol:
                    break
                selected.append(idx[keep[p]])
            if selected:
                cols_sel = np.array(br.evaluator(tuple(selected))(x0), dtype=float).reshape(n, -1)
                Q, _ = np.linalg.qr(cols_sel / np.linalg.norm(cols_sel, axis=0))
        if len(selected) == n:
            rank_degree = d
            break
    if rank_degree is None:
        depth = vanished_at - 1 if vanished_at is not None else max_degree
        why = (
            f"every bracket of degree {vanished_at} vanishes identically, so no higher "
            f"bracket can add a direction"
            if vanished_at is not None
            else "raise max_degree or plan from another start"
        )
        raise RankConditionError(
            f"Lie algebra rank condition fails at x0 = {np.array2string(x0, precision=4)}: "
            f"rank {len(selected)} of n={n} with P. Hall brackets up to degree {depth} "
            f"(max_degree={max_degree}); {why}"
        )
    # Nilpotency step: first degree (above the rank degree) whose brackets all vanish.
    nil = None if vanished_at is None else vanished_at - 1
    d = rank_degree + 1
    while nil is None and d <= max_degree and br.count(d) <= MAX_NILPOTENCY_ELEMENTS:
        br.ensure(d)
        if all(br.is_zero(e.index) for e in br.basis if e.degree == d):
            nil = d - 1
        d += 1
    if order is None:
        r = nil if nil is not None else rank_degree
    else:
        if not isinstance(order, (int, np.integer)) or order < rank_degree:
            raise InvalidInputError(
                f"order must be an integer >= the rank degree {rank_degree}, got {order!r}"
            )
        r = int(order)
    br.ensure(r)
    alg = _algebra(system.m, r)
    zero = {e.index for e in alg.basis if e.index < len(br.exprs) and br.is_zero(e.index)}
    # keep the largest subset whose span is an ideal of the free nilpotent algebra
    C = alg.structure
    changed = True
    while changed:
        changed = False
        for k in sorted(zero):
            out = [c for c in np.flatnonzero(np.any(C[:, k, :] != 0, axis=0)) if c not in zero]
            if out:
                zero.discard(k)
                changed = True
    selected_sorted = tuple(sorted(selected))
    F = np.array(br.evaluator(selected_sorted)(x0), dtype=float).reshape(n, n)
    cond = float(np.linalg.cond(F / np.linalg.norm(F, axis=0)))
    return Extension(
        order=r,
        rank_degree=rank_degree,
        nilpotent_step=nil,
        selected=selected_sorted,
        labels=tuple(br.basis[i].label for i in selected_sorted),
        zero_fields=frozenset(zero),
        condition=cond,
        algebra=alg,
    )


def _chebyshev(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points ``t_j`` on [0, 1] (N + 1 of them, ``t_0 = 0``, ``t_N = 1``) and
    the spectral integration matrix ``Q`` with ``(Q f)_j ~ int_0^{t_j} f``."""
    if N in _CHEB:
        return _CHEB[N]
    j = np.arange(N + 1)
    s = -np.cos(np.pi * j / N)  # from -1 to 1
    V = np.polynomial.chebyshev.chebvander(s, N)  # V[j, k] = T_k(s_j)
    W = np.zeros((N + 1, N + 1))
    Tn = np.polynomial.chebyshev.chebvander(s, N + 1)
    sign = (-1.0) ** np.arange(N + 2)
    W[:, 0] = s + 1.0
    if N >= 1:
        W[:, 1] = (s**2 - 1.0) / 2.0
    for k in range(2, N + 1):
        W[:, k] = (Tn[:, k + 1] - sign[k + 1]) / (2 * (k + 1)) - (Tn[:, k - 1] - sign[k - 1]) / (2 * (k - 1))
    Q = 0.5 * W @ np.linalg.inv(V)  # dt = ds / 2
    _CHEB[N] = ((s + 1.0) / 2.0, Q)
    return _CHEB[N]


_CHEB: dict[int, tuple[np.ndarray, np.ndarray]] = {}

#: Step 3 accepts the Hall coordinates when two Chebyshev resolutions N and 2N agree
#: to this (relative to max(1, |h|)); N starts at 16 and stops at 512.
CFS_TOL = 1e-14


class _SingularAlongLine(PlanningError):
    """F_e is (near) singular somewhere on the straight line of Step 2."""


def forward_hall_coordinates(
    system: DriftlessSystem,
    extension: Extension,
    x_start: np.ndarray,
    x_target: np.ndarray,
    *,
    fields: tuple[int, ...] | None = None,
) -> np.ndarray:
    r"""Steps 2–3: forward Hall coordinates :math:`\tilde h(1)` of the straight-line inputs.

    Solves :math:`F_e(x(t))\,v(t) = x_F - x_I` on :math:`x(t) = x_I + t(x_F - x_I)`
    and integrates the forward CFS equation :math:`A(\tilde h)\dot{\tilde h} = v`,
    :math:`\tilde h(0) = 0` (A8, A9 generalised) over :math:`t \in [0, 1]`.

    The equation is graded: :math:`\dot{\tilde h}_k` depends only on coordinates of
    lower degree, so :math:`r` Picard sweeps solve it exactly given exact quadrature.
    The quadrature is spectral (Chebyshev points, integration matrix); the number of
    points is doubled until two resolutions agree to :data:`CFS_TOL`.  With constant
    fields the integrands are polynomials of degree < r and the first resolution is
    already exact.

    Parameters
    ----------
    fields : tuple of int, optional
        Hall indices of the columns of :math:`F_e` (default ``extension.selected``,
        square); with more than :math:`n` columns :math:`v = F_e^+ (x_F - x_I)`, the
        least-norm solution.

    Returns
    -------
    numpy.ndarray, shape (z,)
        One coordinate per Hall element of degree <= ``extension.order``.

    Raises
    ------
    PlanningError
        If :math:`F_e` becomes singular along the line.
    """
    alg = extension.algebra
    br = _brackets(system)
    sel = tuple(extension.selected if fields is None else fields)
    br.ensure(max(alg.degrees[list(sel)]))
    n = system.n
    x_start = np.asarray(x_start, float)
    delta = np.asarray(x_target, float) - x_start
    sel_idx = np.array(sel, dtype=int)
    constant = br.is_constant(sel)
    labels = ", ".join(br.basis[i].label for i in sel)

    def v_at(t: np.ndarray) -> np.ndarray:
        pts = x_start[None, :] + t[:, None] * delta[None, :]
        k = len(sel)
        if constant:
            F = np.array(br.evaluator(sel)(x_start), dtype=float).reshape(n, k)
            F = np.broadcast_to(F, (t.size, n, k))
        else:
            Fm = np.array(br.evaluator(sel).map(t.size)(pts.T), dtype=float)  # (n, k*N)
            F = Fm.reshape(n, t.size, k).transpose(1, 0, 2)
        sv = np.linalg.svd(F, compute_uv=False)  # (N, min(n, k))
        cond = np.where(sv[:, -1] > 0, sv[:, 0] / np.where(sv[:, -1] > 0, sv[:, -1], 1.0), np.inf)
        if k < n or not np.all(np.isfinite(cond)) or np.max(cond) > 1e12:
            bad = int(np.argmax(np.where(np.isfinite(cond), cond, np.inf)))
            raise _SingularAlongLine(
                f"F_e (fields {labels}) is (near) singular at t={t[bad]:.3g} along the straight "
                f"line (cond {cond[bad]:.1e}); plan via a waypoint"
            )
        rhs = np.broadcast_to(delta, (t.size, n))[..., None]
        if k == n:
            vs = np.linalg.solve(F, rhs)[..., 0]
        else:
            vs = (np.linalg.pinv(F) @ rhs)[..., 0]
        v = np.zeros((t.size, alg.z))
        v[:, sel_idx] = vs
        return v

    def solve(N: int) -> np.ndarray:
        t, Q = _chebyshev(N)
        v = v_at(t)
        h = np.zeros_like(v)
        for _ in range(alg.r):
            h = Q @ alg.cfs_rhs_batch(h, v)
        return h[-1]

    N = 16
    prev = solve(N)
    while True:
        N *= 2
        cur = solve(N)
        if np.max(np.abs(cur - prev)) <= CFS_TOL * max(1.0, float(np.max(np.abs(cur)))):
            return cur
        if N >= 512:
            raise PlanningError(
                f"Hall coordinates did not converge (Chebyshev N={N}: change "
                f"{np.max(np.abs(cur - prev)):.1e}); plan a shorter segment"
            )
        prev = cur


def _check_system(system) -> None:
    if not isinstance(system, DriftlessSystem):
        raise InvalidInputError(
            f"system must be a DriftlessSystem, got {type(system).__name__}"
        )


def _one_pass(system, ext, x_start, x_target, substitution, threshold_scale=1e-14):
    """Steps 2-4 once; returns (Hall coordinates, word, labels of the F_e columns used).

    If the square F_e of Step 1 turns singular on the line, Step 2 falls back to the
    least-norm inputs over every Hall element of degree <= order whose field is not
    identically zero (exact as well when the system is nilpotent)."""
    alg = ext.algebra
    br = _brackets(system)
    try:
        h = forward_hall_coordinates(system, ext, x_start, x_target)
        labels = ext.labels
    except _SingularAlongLine as err:
        br.ensure(alg.r)
        wide = tuple(i for i in range(alg.z) if i not in ext.zero_fields and not br.is_zero(i))
        if len(wide) <= len(ext.selected):
            raise
        try:
            h = forward_hall_coordinates(system, ext, x_start, x_target, fields=wide)
        except _SingularAlongLine as err2:
            raise PlanningError(f"{err}; with every Hall field up to degree {alg.r}: {err2}") from err
        labels = tuple(br.basis[i].label for i in wide)
    thr = threshold_scale * max(1.0, float(np.max(np.abs(h))))
    skip = ext.zero_fields
    if substitution == "whole":
        target = alg.second_kind(np.where(np.abs(h) > thr, h, 0.0))
        word = alg.realise(target, skip=skip, threshold=thr)
    else:
        word = []
        for k in range(alg.z):
            if abs(h[k]) <= thr or k in skip:
                continue
            factor = alg.exp(alg.scale(alg.element(k), h[k]))
            word.extend(alg.realise(factor, start_degree=int(alg.degrees[k]), skip=skip, threshold=thr))
        word = merge_word(word)
    return h, word, labels


def plan_lafferriere_sussmann(
    system: DriftlessSystem,
    x0: Sequence[float] | np.ndarray,
    xf: Sequence[float] | np.ndarray,
    *,
    max_iterations: int = 10,
    tol: float = 1e-10,
    max_degree: int = 6,
    order: int | None = None,
    substitution: Literal["factorwise", "whole"] = "factorwise",
    rank_tol: float = 1e-9,
) -> FlowSequence:
    r"""Flows of the original fields from ``x0`` to ``xf``: Algorithm 4 of [HLP]_ (Appendix).

    One pass is Steps 1–4 (module docstring); the pass is repeated from the state
    reached by simulating its flows with the true fields (:meth:`DriftlessSystem.simulate`)
    until the residual :math:`\|x_F - x\|_2 \le` ``tol`` or ``max_iterations`` passes.
    A pass that would not reduce the residual is retried towards a nearer point of the
    segment (half the remaining displacement, up to 8 times); if none helps the
    planner stops and returns what it has (``converged`` is then false).

    On a system whose brackets above degree ``order`` vanish identically (nilpotent,
    Definitions 14–15) one pass is exact; on others (Remark 1) each pass is an
    approximation whose error shrinks faster than the distance.

    Parameters
    ----------
    system : DriftlessSystem
        Drift-free system :math:`\dot x = \sum_i u_i g_i(x)` (A1).
    x0, xf : array_like, shape (n,)
        Start and target states (finite).
    max_iterations : int
        Maximum number of passes (>= 1).
    tol : float
        Target residual (> 0).
    max_degree : int
        Largest bracket degree tried in Step 1.
    order : int, optional
        Step of the free nilpotent group of Steps 3–4 (default: the nilpotency step
        when found, else the rank degree).
    substitution : {"factorwise", "whole"}
        Step 4: realise each factor :math:`e^{\tilde h_k B_k}` of (A7) by its own word
        (the paper's order), or the whole product at once (shorter sequences).
    rank_tol : float
        Independence threshold of Step 1 (unit columns).

    Returns
    -------
    FlowSequence
        ``.steps`` in the order applied, each with ``.field`` (index into
        ``system.fields``) and signed ``.duration``; ``.residuals`` per iteration,
        ``.iterations`` with the Hall coordinates of each pass, ``.extension`` from Step 1.

    Raises
    ------
    InvalidInputError
        Malformed arguments (shape, non-finite values, ranges).
    RankConditionError
        The rank condition fails at ``x0`` up to ``max_degree`` (the message gives the
        rank reached and the depth tried).
    PlanningError
        :math:`F_e` singular along the straight line even with every Hall field up to
        the step (least-norm fallback of Step 2), or a flow cannot be integrated.
    """
    _check_system(system)
    x0 = system._as_state(x0, "x0")
    xf = system._as_state(xf, "xf")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
        raise InvalidInputError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")
    if not isinstance(tol, (int, float, np.floating)) or not np.isfinite(tol) or tol <= 0:
        raise InvalidInputError(f"tol must be a finite number > 0, got {tol!r}")
    if substitution not in ("factorwise", "whole"):
        raise InvalidInputError(
            f"substitution must be 'factorwise' or 'whole', got {substitution!r}"
        )
    initial = float(np.linalg.norm(xf - x0))
    if initial <= tol:
        return FlowSequence(steps=(), system=system, residuals=(), tol=float(tol),
                            meta={"initial_residual": initial})
    ext = extend_system(system, x0, max_degree=max_degree, order=order, rank_tol=rank_tol)

    word_all: list[tuple[int, float]] = []
    reports: list[IterationReport] = []
    residuals: list[float] = []
    x = x0
    res = initial
    ext_k = ext
    for it in range(int(max_iterations)):
        if it:
            # re-select the extension at the new start (the rank may differ there); keep
            # the previous selection if the rank test fails there (it spanned the last segment)
            try:
                ext_k = extend_system(system, x, max_degree=max_degree, order=order, rank_tol=rank_tol)
            except RankConditionError:
                pass
        alpha = 1.0
        accepted = False
        for _attempt in range(9):
            target = x + alpha * (xf - x)
            h, word, used = _one_pass(system, ext_k, x, target, substitution)
            x_new = system.simulate(word, x)
            res_new = float(np.linalg.norm(xf - x_new))
            if res_new < res:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            break
        reports.append(IterationReport(start=x, target=target, reached=x_new, residual=res_new,
                                       hall_coordinates=h, n_steps=len(word), labels=used))
        residuals.append(res_new)
        word_all.extend(word)
        x, res = x_new, res_new
        if res <= tol:
            break
    word_all = merge_word(word_all)
    steps = tuple(FlowStep(field=i, duration=t, field_name=system.field_names[i]) for i, t in word_all)
    return FlowSequence(
        steps=steps,
        system=system,
        residuals=tuple(residuals),
        tol=float(tol),
        iterations=tuple(reports),
        extension=ext,
        meta={"initial_residual": initial, "substitution": substitution},
    )
