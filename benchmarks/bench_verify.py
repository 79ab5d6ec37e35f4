"""Time the full ``stratopt verify`` computation with CasADi and with SymPy, in one run.

The SymPy side re-does the same verification from the same models: the fields and
contact functions are rebuilt in SymPy from the CasADi graphs
(:func:`stratopt.lie.sympy_backend.sx_to_sympy`, timed separately as "convert"), then
SymPy differentiates everything itself: the moving-on/moving-off classification (Lie
derivatives of the contact functions, iterated up to the same order, same decision
routes and seeded points), every Corollary 1 bracket with its zero test, the ranks of
S_1234 and of its involutive closure, the bottom stratified system's rank and Theorem 1
on the strata completed down to S_0.  Numbers are evaluated with ``lambdify`` (NumPy).
Both sides' results are compared and the script says whether they agree.

Usage::

    python benchmarks/bench_verify.py [--system palm|palm_so3|fitted|all] [--repeat N]
                                      [--lie-order K] [--budget SECONDS]

SymPy's iterated Lie derivatives of the egg's contact function swell quickly (order 3
of one derivative already takes ~1 min and ~10^6 operations), so the SymPy side runs
under a time budget per system; when it is exceeded the ratio printed is a lower bound
(marked ``>``).  ``--lie-order 2`` makes both sides stop the iterated route at order 2
(same decisions on these models), so that SymPy finishes and the results can be compared.
"""

from __future__ import annotations

import argparse
import os
import platform
import signal
import time

import numpy as np
import sympy as sp

from stratopt.lie.rank import numeric_rank
from stratopt.lie.sympy_backend import sx_to_sympy, sympy_symbols
from stratopt.lie.zero import DEFAULT_ATOL, sample_points
from stratopt.strata.analysis import build_system, verify_system


class SympyVerifier:
    """The verification of :func:`stratopt.strata.analysis.verify_system`, in SymPy."""

    def __init__(self, name: str, lie_order: int | None = None):
        t = time.perf_counter()
        self.S = build_system(name, lie_order=lie_order)
        self.F = build_system(name, strata="all", lie_order=lie_order)
        self.syms = sympy_symbols(self.S.state)
        self.xs = sp.Matrix(self.syms)
        self._conv: dict[int, sp.Matrix] = {}
        self._jac: dict[int, sp.Matrix] = {}
        self.phis = [sx_to_sympy(p, self.S.state, self.syms)[0] for p in self.S.constraints]
        for system in (self.S, self.F):  # two builds: two sets of SX symbols, one of SymPy
            for s in system.strata:
                for f in s.fields:
                    self._conv[id(f.expr)] = sx_to_sympy(f.expr, system.state, self.syms)
        self.convert_seconds = time.perf_counter() - t
        self.x0 = self.S.initial_state
        self.pts = sample_points(self.x0, n_random=self.S.n_points, radius=self.S.radius, seed=self.S.seed)

    # -- helpers
    def field(self, f) -> sp.Matrix:
        return self._conv[id(f.expr)]

    def jac(self, f) -> sp.Matrix:
        key = id(f.expr)
        if key not in self._jac:
            self._jac[key] = self.field(f).jacobian(self.xs)
        return self._jac[key]

    def evaluate(self, exprs, points) -> np.ndarray:
        """Values of scalar SymPy expressions, shape (len(exprs), len(points))."""
        if not exprs:
            return np.zeros((0, len(points)))
        fun = sp.lambdify([self.syms], exprs, modules="numpy", cse=True)
        return np.array([np.array(fun(p), dtype=float).ravel() for p in points]).T

    # -- Defs 8, 9
    def classify(self, stratum, lower) -> tuple[list[str], list[str]]:
        grads = {k: sp.Matrix([self.phis[k]]).jacobian(self.xs) for k in lower.active}
        on, off = [], []
        lie_order = self.S.lie_order
        for f in stratum.fields:
            g = self.field(f)
            breaks = False
            for k in sorted(lower.active):
                d = (grads[k] * g)[0]
                if d == 0:
                    continue
                if d.is_number:
                    breaks = True
                    break
                vals = self.evaluate([d], self.pts)[0]
                if abs(vals[0]) > DEFAULT_ATOL:
                    breaks = True
                    break
                if np.max(np.abs(vals)) <= DEFAULT_ATOL:
                    continue  # identically zero near x0
                for _ in range(2, lie_order + 1):  # iterated Lie derivatives at x0
                    d = (sp.Matrix([d]).jacobian(self.xs) * g)[0]
                    if d == 0:
                        break
                    if abs(self.evaluate([d], [self.x0])[0, 0]) > DEFAULT_ATOL:
                        breaks = True
                        break
                if breaks:
                    break
            (off if breaks else on).append(f)
        return on, off

    # -- Corollary 1
    def pairs(self) -> list[tuple[str, str, str, str, bool, np.ndarray]]:
        S = self.S
        b = S.bottom_stratum
        on_b, _ = self.classify(b, b)
        self.classification = {}
        raw = []
        for s in S.strata:
            if s is b:
                continue
            on_s, off_s = self.classify(s, b)
            self.classification[s.name] = ([f.name for f in on_s], [f.name for f in off_s])
            ons = [(f, b.name) for f in on_b]
            for f in on_s:
                if not any(f.name == g.name and self.field(f) == self.field(g) for g, _ in ons):
                    ons.append((f, s.name))
            for g in off_s:
                for f, where in ons:
                    br = self.jac(g) * self.field(f) - self.jac(f) * self.field(g)  # eq. (A2)
                    raw.append((s.name, f.name, where, g.name, br))
        out = []
        pending = [i for i, r in enumerate(raw) if not r[4].is_zero_matrix]
        flat = [e for i in pending for e in raw[i][4]]
        vals = self.evaluate(flat, self.pts) if flat else np.zeros((0, len(self.pts)))
        vals = vals.reshape(len(pending), S.n, len(self.pts)) if flat else vals
        where = {i: j for j, i in enumerate(pending)}
        for i, (sn, fn, wn, gn, _) in enumerate(raw):
            if i in where:
                v = vals[where[i]]
                out.append((sn, fn, wn, gn, bool(np.max(np.abs(v)) <= DEFAULT_ATOL), v[:, 0]))
            else:
                out.append((sn, fn, wn, gn, True, np.zeros(S.n)))
        return out

    # -- ranks
    def closure_rank(self, fields, x0) -> tuple[int, int, np.ndarray]:
        """Greedy involutive closure as in stratopt.lie.rank (same points), SymPy brackets."""
        pts = sample_points(x0, n_random=2, radius=0.1, seed=self.S.seed)
        n = len(x0)
        gens = [self.field(f) for f in fields]
        gjac = [self.jac(f) for f in fields]
        kept_vals = np.zeros((len(pts), n, 0))

        def rank(m):
            return numeric_rank(m).rank if m.shape[1] else 0

        def adds(vals):
            nonlocal kept_vals
            new = []
            for j in range(vals.shape[2]):
                trial = np.concatenate([kept_vals, vals[:, :, j : j + 1]], axis=2)
                if any(rank(trial[p]) > rank(kept_vals[p]) for p in range(len(pts))):
                    kept_vals = trial
                    new.append(j)
            return new

        def values(exprs):
            flat = [e for m in exprs for e in m]
            v = self.evaluate(flat, pts)  # (len*n, P)
            return v.reshape(len(exprs), n, len(pts)).transpose(2, 1, 0)

        frontier = [gens[j] for j in adds(values(gens))]
        d_rank = numeric_rank(kept_vals[0]).rank
        while frontier and numeric_rank(kept_vals[0]).rank < n:
            cands = []
            for B in frontier:
                JB = B.jacobian(self.xs)
                for g, J in zip(gens, gjac):
                    c = JB * g - J * B
                    if not c.is_zero_matrix:
                        cands.append(c)
            if not cands:
                break
            frontier = [cands[j] for j in adds(values(cands))]
        return d_rank, numeric_rank(kept_vals[0]).rank, kept_vals[0]

    def run(self) -> dict:
        S = self.S
        pairs = self.pairs()
        b = S.bottom_stratum
        d, c, _ = self.closure_rank(b.fields, self.x0)
        # bottom stratified system (eq. 17): the moving-on fields of every stratum
        on_b, _ = self.classify(b, b)
        bottom = list(on_b)
        for s in S.strata:
            if s is not b:
                on_s, _ = self.classify(s, b)
                bottom += [f for f in on_s if not any(f.name == g.name and self.field(f) == self.field(g) for g in bottom)]
        cut = list(S.bottom_stratified_system().cut_indices)
        keep = [j for j in range(S.n) if j not in cut]
        vals = self.evaluate([e for f in bottom for e in self.field(f)], [self.x0]).reshape(len(bottom), S.n).T
        bottom_rank = numeric_rank(vals[keep]).rank
        # Theorem 1 on the completed lattice: distributions along the best chain
        from stratopt.strata.analysis import _maximal_chains

        chains = _maximal_chains(self.F.strata, self.F.bottom_stratum)
        best = 0
        for ch in chains:
            flds = [f for s in ch for f in s.fields]
            v = self.evaluate([e for f in flds for e in self.field(f)], [self.x0]).reshape(len(flds), S.n).T
            best = max(best, numeric_rank(v).rank)
        if best < S.n:
            for ch in chains:
                mats = [self.closure_rank(s.fields, self.x0)[2] for s in ch if s.fields]
                best = max(best, numeric_rank(np.hstack(mats)).rank)
        return {
            "pairs": pairs,
            "switching_possible": all(p[4] for p in pairs),
            "s1234_rank": d,
            "s1234_closure_rank": c,
            "bottom_rank": bottom_rank,
            "theorem1_rank": best,
        }


def compare(rep, sym: dict) -> bool:
    ok = rep.switching_possible == sym["switching_possible"]
    ok &= (rep.s1234.rank, rep.s1234_closure.rank, rep.bottom_rank.rank, rep.theorem1_all.rank) == (
        sym["s1234_rank"], sym["s1234_closure_rank"], sym["bottom_rank"], sym["theorem1_rank"])
    ok &= len(rep.pairs) == len(sym["pairs"])
    for p, q in zip(rep.pairs, sym["pairs"]):
        ok &= (p.stratum, p.moving_on.name, p.on_stratum, p.moving_off.name, p.commute) == q[:5]
        ok &= bool(np.allclose(p.bracket_at_x0, q[5], atol=1e-10))
    return bool(ok)


class Budget(Exception):
    """Raised by SIGALRM when the SymPy side exceeds its time budget."""


def _alarm(signum, frame):
    raise Budget()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", choices=("palm", "palm_so3", "fitted", "all"), default="all")
    ap.add_argument("--repeat", type=int, default=3, help="CasADi repetitions (best time is reported)")
    ap.add_argument("--lie-order", type=int, default=None,
                    help="highest iterated Lie derivative of the classification, both sides (default 4)")
    ap.add_argument("--budget", type=float, default=120.0,
                    help="SymPy time budget per system [s]; beyond it the ratio is a lower bound")
    args = ap.parse_args(argv)
    names = ("palm", "palm_so3", "fitted") if args.system == "all" else (args.system,)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, python {platform.python_version()}, "
          f"sympy {sp.__version__}; lie_order = {args.lie_order or 4}; SymPy budget {args.budget:g} s/system")
    verify_system("fitted")  # CasADi first-call costs, paid once per process
    rows = []
    signal.signal(signal.SIGALRM, _alarm)
    for name in names:
        best = np.inf
        for _ in range(max(1, args.repeat)):
            t = time.perf_counter()
            rep = verify_system(name, lie_order=args.lie_order)
            best = min(best, time.perf_counter() - t)
        t = time.perf_counter()
        sv = SympyVerifier(name, lie_order=args.lie_order)
        t_conv = time.perf_counter() - t
        t = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, args.budget)
        try:
            res = sv.run()
            done = True
        except Budget:
            res, done = None, False
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
        t_sym = time.perf_counter() - t
        rows.append((name, best, t_conv, t_sym, done, compare(rep, res) if done else None))
    print(f"{'system':10s} {'CasADi [s]':>11s} {'SymPy convert [s]':>18s} {'SymPy [s]':>10s} {'ratio':>9s}  agree")
    tot_c = tot_s = 0.0
    all_done = True
    for name, tc, tconv, ts, done, ok in rows:
        tot_c += tc
        tot_s += ts
        all_done &= done
        mark = "" if done else ">"
        agree = "yes" if ok else ("NO" if ok is not None else "n/a (budget exceeded)")
        print(f"{name:10s} {tc:11.3f} {tconv:18.3f} {mark + f'{ts:.3f}':>10s} {mark + f'{ts / tc:.1f}':>9s}  {agree}")
    mark = "" if all_done else ">"
    print(f"{'total':10s} {tot_c:11.3f} {'':18s} {mark + f'{tot_s:.3f}':>10s} {mark + f'{tot_s / tot_c:.1f}':>9s}")
    print(f"ratio SymPy / CasADi (verification, conversion excluded): {mark}{tot_s / tot_c:.1f}")
    return 0 if all(r[5] is not False for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
