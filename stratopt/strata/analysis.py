r"""The claims of [HLP]_ computed from the models: Propositions 1, 2, Corollary 1, Theorem 1.

Everything here is computed from :mod:`stratopt.strata.models`; nothing is typed in
except the paper's printed values, kept as :data:`PAPER_PROP1_CLAIM` for comparison.

* :func:`proposition1_brackets` — the brackets :math:`[f_2, g_1]`, :math:`[f_3, g_2]`,
  :math:`[f_1, g_3]` of the proof of Proposition 1 (eqs. 26, 27), with their nonzero
  entries in the paper's 1-based state numbering.
* :func:`theorem1` — Goodwine's Theorem 1: the sum of the involutive closures of the
  strata along a nested sequence, compared with :math:`T_{x_0}M`.
* :func:`stratum_ranks` — rank of a stratum's distribution and of its closure.
* :func:`verify_system` / :func:`verify` — the report behind ``stratopt verify``.

Theorem 1 and the choice of strata.  The theorem's nested sequence ends at
:math:`S_0 \equiv M` (no contact).  The paper's models only list the bottom stratum
and the one-free-finger strata (eqs. 19-25, 28, 31); among those the longest nested
sequences are :math:`S_{1234} \subset S_{j_1 j_2 j_3}`, whose closures add up to
:math:`6 + 3 = 9` of the 18 dimensions of :math:`\Sigma_{fitted}` (the other
fingers' :math:`(u, v, z)` directions belong to other chains).  So Theorem 1 is
checked on the models built with ``strata="all"`` (every contact subset down to
:math:`S_0`), and the best chain within the paper's own strata is reported next to it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field as dc_field

import casadi as ca
import numpy as np

from stratopt.errors import InvalidInputError
from stratopt.lie.brackets import lie_bracket
from stratopt.lie.rank import ClosureResult, RankResult, involutive_closure, numeric_rank, rank_at
from stratopt.lie.zero import ZeroTest, zero_tests
from stratopt.strata.models import fitted_system, palm_system
from stratopt.strata.stratified import (
    BottomStratifiedSystem,
    BracketPair,
    Field,
    StratifiedSystem,
    Stratum,
    format_entries,
)

__all__ = [
    "PAPER_PROP1_CLAIM",
    "SYSTEMS",
    "PaperBracket",
    "Theorem1Result",
    "SystemReport",
    "proposition1_brackets",
    "stratum_ranks",
    "theorem1",
    "build_system",
    "verify_system",
    "verify",
]

#: The equation after (27) of [HLP]_: all three brackets printed as e_9 (1-based).
PAPER_PROP1_CLAIM: dict[str, tuple[tuple[int, float], ...]] = {
    "[f2,g1]": ((9, 1.0),),
    "[f3,g2]": ((9, 1.0),),
    "[f1,g3]": ((9, 1.0),),
}

#: ``stratopt verify --system`` names -> (model, keyword arguments).
SYSTEMS: dict[str, tuple[str, dict]] = {
    "palm": ("palm", {"chart": "paper"}),
    "palm_so3": ("palm", {"chart": "so3"}),
    "fitted": ("fitted", {}),
}


def build_system(
    name: str, *, n_fingers: int = 4, strata: str = "paper", lie_order: int | None = None
) -> StratifiedSystem:
    """The model called ``name`` (``"palm"``, ``"palm_so3"`` or ``"fitted"``).

    ``lie_order`` overrides the highest iterated Lie derivative of the classification
    (:class:`~stratopt.strata.stratified.StratifiedSystem`, default 4).
    """
    if name not in SYSTEMS:
        raise InvalidInputError(f"unknown system {name!r}; valid systems: {', '.join(SYSTEMS)}")
    model, kwargs = SYSTEMS[name]
    if model == "palm":
        sysm = palm_system(n_fingers, strata=strata, **kwargs)
    else:
        sysm = fitted_system(n_fingers, strata=strata, **kwargs)
    if lie_order is not None:
        if not isinstance(lie_order, int) or lie_order < 1:
            raise InvalidInputError(f"lie_order must be an integer >= 1, got {lie_order!r}")
        sysm.lie_order = lie_order
    return sysm


# ---------------------------------------------------------------- Proposition 1
@dataclass(frozen=True)
class PaperBracket:
    """One bracket of the proof of Proposition 1, computed and compared with the paper.

    Attributes
    ----------
    label : str
        e.g. ``"[f2,g1]"`` (paper names).
    moving_on, moving_off : Field
        :math:`f_k` (an :math:`\\omega_o` column of eq. 26, bottom stratum) and
        :math:`g_j` (a free-fingertip field of eq. 27).
    on_stratum, off_stratum : str
    bracket : casadi.SX, shape (n, 1)
    value : numpy.ndarray, shape (n,)
        The bracket at ``x0``.
    entries : tuple of (int, float)
        Its nonzero entries, 1-based.
    paper_entries : tuple of (int, float)
        What the paper prints (``((9, 1.0),)`` for all three).
    agrees : bool
        Whether ``entries`` equal ``paper_entries``.
    zero_test : ZeroTest
    """

    label: str
    moving_on: Field
    moving_off: Field
    on_stratum: str
    off_stratum: str
    bracket: ca.SX
    value: np.ndarray
    entries: tuple[tuple[int, float], ...]
    paper_entries: tuple[tuple[int, float], ...]
    agrees: bool
    zero_test: ZeroTest

    def entries_str(self) -> str:
        """The computed bracket as ``+1*e9`` etc."""
        return format_entries(self.value)

    def paper_str(self) -> str:
        """The paper's value as ``1*e9``."""
        v = np.zeros(self.value.size)
        for i, c in self.paper_entries:
            v[i - 1] = c
        return format_entries(v)


def _entries(v: np.ndarray, tol: float = 1e-9) -> tuple[tuple[int, float], ...]:
    return tuple((int(i) + 1, float(v[i])) for i in np.where(np.abs(v) > tol)[0])


def proposition1_brackets(system: StratifiedSystem, x0=None, *, free_finger: int = 1) -> tuple[PaperBracket, ...]:
    r"""The brackets :math:`[f_2, g_1], [f_3, g_2], [f_1, g_3]` of the proof of Proposition 1.

    :math:`f_k` are the fields the bottom stratum names ``f1..f3`` (the
    :math:`\omega_o` columns of eq. 19 = :math:`F_{on}` of eq. 26) and :math:`g_j`
    those the stratum with ``free_finger`` free names ``g1..g3`` (its free-fingertip
    fields, :math:`G_{off}` of eq. 27; for finger 1, :math:`S_{234}` of eq. 21).

    Parameters
    ----------
    system : StratifiedSystem
        A :func:`~stratopt.strata.models.palm_system` (either chart).
    x0 : array_like, shape (n,), optional
        Evaluation point (default: the initial grasp).
    free_finger : int
        1-based finger whose :math:`G_{off}` is used.

    Returns
    -------
    tuple of PaperBracket
    """
    x = system._x0(x0)
    bottom = system.bottom_stratum
    k = free_finger - 1
    off = [s for s in system.strata if s.active == bottom.active - {k}]
    if len(off) != 1:
        raise InvalidInputError(
            f"{system.name} has no stratum with only finger {free_finger} free; strata: "
            f"{', '.join(system.stratum_names)}"
        )
    off_s = off[0]
    specs = [("f2", "g1"), ("f3", "g2"), ("f1", "g3")]
    pairs = [(bottom.field(a), off_s.field(b)) for a, b in specs]
    exprs = [lie_bracket(f.expr, g.expr, system.state) for f, g in pairs]
    tests = zero_tests(exprs, system.state, x0=x, n_random=system.n_points, radius=system.radius,
                       seed=system.seed, atol=system.atol, simplify=False)
    fun = ca.Function("prop1", [system.state], [ca.horzcat(*exprs)])
    vals = np.array(fun(x), dtype=float).reshape(system.n, len(exprs), order="F")
    out = []
    for j, ((a, b), (f, g), e, t) in enumerate(zip(specs, pairs, exprs, tests)):
        label = f"[{a},{b}]"
        v = vals[:, j].copy()
        ent = _entries(v)
        paper = PAPER_PROP1_CLAIM[label]
        agrees = len(ent) == len(paper) and all(i == pi and abs(c - pc) < 1e-9 for (i, c), (pi, pc) in zip(ent, paper))
        out.append(PaperBracket(label, f, g, bottom.name, off_s.name, e, v, ent, paper, agrees, t))
    return tuple(out)


# ------------------------------------------------------------------ ranks
def stratum_ranks(system: StratifiedSystem, stratum: str | Stratum | None = None, x0=None) -> tuple[RankResult, ClosureResult]:
    """Rank at ``x0`` of a stratum's distribution and of its involutive closure (default: bottom)."""
    s = system.bottom_stratum if stratum is None else system.stratum(stratum)
    x = system._x0(x0)
    exprs = [f.expr for f in s.fields]
    return (
        rank_at(exprs, system.state, x),
        involutive_closure(exprs, system.state, x, names=[f.name for f in s.fields], seed=system.seed),
    )


# ------------------------------------------------------------------ Theorem 1
@dataclass(frozen=True)
class Theorem1Result:
    """Goodwine's Theorem 1 along the best nested sequence of strata.

    Attributes
    ----------
    holds : bool
        Whether :math:`\\sum_j \\bar\\Delta_{S_j}|_{x_0} = T_{x_0}M` along ``chain``.
    chain : tuple of str
        :math:`S_p \\subset \\dots \\subset S_0`, lowest stratum first.
    rank : int
        Dimension of the sum at ``x0``.
    n : int
        :math:`\\dim T_{x_0}M`.
    closure_ranks : tuple of (str, int)
        Rank of each stratum's involutive closure at ``x0``.
    chains_checked : int
    ends_at_s0 : bool
        Whether the chain reaches :math:`S_0` (no active constraint), as the theorem's
        sequence does.
    strata_set : str
        Which strata were searched (``"paper"``, ``"all"`` or ``"subset"``).
    decided_by : {"distributions", "closures"}
        ``distributions`` when the fields themselves (no bracket) already span
        along ``chain``; ``closures`` when the involutive closures were compared.
    """

    holds: bool
    chain: tuple[str, ...]
    rank: int
    n: int
    closure_ranks: tuple[tuple[str, int], ...]
    chains_checked: int
    ends_at_s0: bool
    strata_set: str
    decided_by: str = "closures"

    def chain_str(self) -> str:
        """``S_1234 < S_234 < ...`` with the subset sign."""
        return " \u2282 ".join(self.chain)


def _maximal_chains(strata: Sequence[Stratum], start: Stratum) -> list[tuple[Stratum, ...]]:

    def covers(s: Stratum) -> list[Stratum]:
        below = [t for t in strata if t.active < s.active]
        return [t for t in below if not any(t.active < u.active < s.active for u in below)]

    out: list[tuple[Stratum, ...]] = []

    def dfs(path: tuple[Stratum, ...]) -> None:
        nxt = covers(path[-1])
        if not nxt:
            out.append(path)
            return
        for t in nxt:
            dfs(path + (t,))

    dfs((start,))
    return out


def theorem1(
    system: StratifiedSystem,
    x0=None,
    *,
    chain: Sequence[str] | None = None,
    strata: Sequence[str] | None = None,
) -> Theorem1Result:
    r"""Goodwine's Theorem 1 at ``x0``: does :math:`\sum_{j} \bar\Delta_{S_j}|_{x_0}` span :math:`T_{x_0}M`?

    Parameters
    ----------
    system : StratifiedSystem
    x0 : array_like, shape (n,), optional
        Default: the initial state (in the bottom stratum).
    chain : sequence of str, optional
        A nested sequence, lowest stratum first (:math:`S_p, \dots, S_0`).  By default
        every maximal nested sequence starting at the bottom stratum is tried and the
        one with the largest sum is returned.
    strata : sequence of str, optional
        Restrict the search to these strata (default: all of the system's).

    Returns
    -------
    Theorem1Result
    """
    x = system._x0(x0)
    n = system.n
    cache = system.__dict__.setdefault("_closure_cache", {})

    def closure(s: Stratum) -> tuple[np.ndarray, int]:
        key = (s.name, x.tobytes())
        if key not in cache:
            if not s.fields:
                cache[key] = (np.zeros((n, 0)), 0)
            else:
                cl = involutive_closure([f.expr for f in s.fields], system.state, x, seed=system.seed)
                cache[key] = (cl.values, cl.rank)
        return cache[key]

    pool = system.strata if strata is None else tuple(system.stratum(nm) for nm in strata)

    if chain is not None:
        seq = tuple(system.stratum(c) for c in chain)
        if not seq:
            raise InvalidInputError("chain must name at least one stratum")
        for lo, hi in zip(seq, seq[1:]):
            if not hi.active < lo.active:
                raise InvalidInputError(
                    f"chain is not nested: {lo.name} must be a proper substratum of {hi.name} "
                    "(list the lowest stratum first)"
                )
        system._check_in(x, seq[0])
        chains = [seq]
    else:
        most = max(s.codim for s in pool)
        starts = [s for s in pool if s.codim == most]
        for st in starts:
            system._check_in(x, st)
        chains = [c for st in starts for c in _maximal_chains(pool, st)]
    def dist(s: Stratum) -> np.ndarray:
        key = ("dist", s.name, x.tobytes())
        if key not in cache:
            if not s.fields:
                cache[key] = np.zeros((n, 0))
            else:
                fun = ca.Function("dist", [system.state], [ca.horzcat(*[f.expr for f in s.fields])])
                cache[key] = np.array(fun(x), dtype=float).reshape(n, len(s.fields), order="F")
        return cache[key]

    def best_of(get) -> tuple[int, tuple[Stratum, ...]]:
        best: tuple[int, tuple[Stratum, ...]] | None = None
        for c in chains:
            mats = [get(s) for s in c]
            r = numeric_rank(np.hstack(mats)).rank if any(m.size for m in mats) else 0
            if best is None or r > best[0]:
                best = (r, c)
        return best  # type: ignore[return-value]

    # the closures contain the distributions: if a chain's distributions already
    # span T_x0 M no bracket is needed to decide; otherwise compare closure sums.
    r, c = best_of(dist)
    decided = "distributions"
    if r < n:
        r, c = best_of(lambda s: closure(s)[0])
        decided = "closures"
    return Theorem1Result(
        holds=r == n,
        chain=tuple(s.name for s in c),
        rank=r,
        n=n,
        closure_ranks=tuple((s.name, closure(s)[1]) for s in c),
        chains_checked=len(chains),
        ends_at_s0=not c[-1].active,
        strata_set=str(system.metadata.get("strata", "")) if strata is None else "subset",
        decided_by=decided,
    )


# ------------------------------------------------------------------ report
@dataclass
class SystemReport:
    """Everything ``stratopt verify`` reports for one system (see :meth:`to_json`)."""

    name: str
    title: str
    system: StratifiedSystem
    pairs: list[BracketPair]
    switching_possible: bool
    s1234: RankResult
    s1234_closure: ClosureResult
    bottom: BottomStratifiedSystem
    bottom_rank: RankResult
    bottom_closure: ClosureResult
    theorem1_paper: Theorem1Result
    theorem1_all: Theorem1Result
    prop1: tuple[PaperBracket, ...] | None
    seconds: float = 0.0
    notes: list[str] = dc_field(default_factory=list)

    @property
    def state_dim(self) -> int:
        """Dimension of the full state."""
        return self.system.n

    @property
    def stratified_controllable(self) -> bool:
        """Theorem 1's condition, on the lattice of strata completed down to S_0."""
        return self.theorem1_all.holds

    def to_json(self) -> dict:
        """The documented JSON object of ``stratopt verify --json`` (one entry of ``systems``)."""
        return {
            "name": self.name,
            "state_dim": self.state_dim,
            "bottom_rank": self.bottom_rank.rank,
            "s1234_rank": self.s1234.rank,
            "s1234_closure_rank": self.s1234_closure.rank,
            "switching_possible": self.switching_possible,
            "stratified_controllable": self.stratified_controllable,
            "pairs": [
                {
                    "stratum": p.stratum,
                    "moving_on": p.moving_on.name,
                    "moving_off": p.moving_off.name,
                    "commute": p.commute,
                    "bracket": [float(v) + 0.0 for v in p.bracket_at_x0],  # + 0.0: no -0.0
                    "moving_on_stratum": p.on_stratum,
                    "decided_by": p.zero_test.method,
                }
                for p in self.pairs
            ],
            # extensions (documented in docs/lie_and_strata.md)
            "title": self.title,
            "chart": self.system.metadata.get("chart"),
            "strata": list(self.system.stratum_names),
            "bottom_stratum": self.bottom.stratum.name,
            "bottom_state_dim": self.bottom.system.n,
            "bottom_fields": len(self.bottom.fields),
            "bottom_closure_rank": self.bottom_closure.rank,
            "s1234_closure_depth": self.s1234_closure.depth,
            "noncommuting_pairs": sum(not p.commute for p in self.pairs),
            "theorem1": {
                "holds": self.theorem1_all.holds,
                "strata": "all contact subsets down to S_0",
                "chain": list(self.theorem1_all.chain),
                "rank": self.theorem1_all.rank,
                "paper_strata_chain": list(self.theorem1_paper.chain),
                "paper_strata_rank": self.theorem1_paper.rank,
                "paper_strata_holds": self.theorem1_paper.holds,
            },
            "proposition1": None
            if self.prop1 is None
            else [
                {
                    "bracket": b.label,
                    "fields": [b.moving_on.name, b.moving_off.name],
                    "entries": [[i, c] for i, c in b.entries],
                    "paper_entries": [[i, c] for i, c in b.paper_entries],
                    "agrees_with_paper": b.agrees,
                }
                for b in self.prop1
            ],
            "seconds": round(self.seconds, 4),
        }


def verify_system(name: str, *, n_fingers: int = 4, lie_order: int | None = None) -> SystemReport:
    """Compute every claim ``stratopt verify`` reports for the system ``name``.

    Parameters
    ----------
    name : {"palm", "palm_so3", "fitted"}
    n_fingers : int
    lie_order : int, optional
        See :func:`build_system` (default: the systems' own, 4).

    Returns
    -------
    SystemReport
    """
    t0 = time.perf_counter()
    sysm = build_system(name, n_fingers=n_fingers, strata="paper", lie_order=lie_order)
    x0 = sysm.initial_state
    pairs = sysm.pairs(x0)
    switching = all(p.commute for p in pairs)
    s_rank, s_closure = stratum_ranks(sysm, None, x0)
    bottom = sysm.bottom_stratified_system(x0)
    xr = bottom.reduce(x0)
    b_exprs = list(bottom.system.fields)
    b_rank = rank_at(b_exprs, bottom.system.state, xr)
    b_closure = involutive_closure(b_exprs, bottom.system.state, xr, names=bottom.system.field_names, seed=sysm.seed)
    full = build_system(name, n_fingers=n_fingers, strata="all", lie_order=lie_order)
    th_all = theorem1(full, full.initial_state)
    th_paper = theorem1(full, full.initial_state, strata=sysm.stratum_names)
    prop1 = proposition1_brackets(sysm, x0) if sysm.metadata.get("model") == "palm" else None
    rep = SystemReport(
        name=name,
        title=str(sysm.metadata.get("title", name)),
        system=sysm,
        pairs=pairs,
        switching_possible=switching,
        s1234=s_rank,
        s1234_closure=s_closure,
        bottom=bottom,
        bottom_rank=b_rank,
        bottom_closure=b_closure,
        theorem1_paper=th_paper,
        theorem1_all=th_all,
        prop1=prop1,
    )
    rep.seconds = time.perf_counter() - t0
    return rep


def verify(names: Sequence[str] = ("palm", "palm_so3", "fitted"), *, n_fingers: int = 4) -> list[SystemReport]:
    """:func:`verify_system` for each name, in order."""
    return [verify_system(nm, n_fingers=n_fingers) for nm in names]
