"""Planning time per call and reach error of the planners of issue 4 (Algorithms 4 and 1).

Run:  python benchmarks/bench_planners.py [--targets 20] [--repeats 5]

For each system, ``--targets`` seeded random (x0, xf) pairs are planned; every plan is
timed ``--repeats`` times (warm: symbolic brackets are cached per system after the
first call, which is timed separately as "cold"), and its reach error is measured by
simulating the returned flows with the true fields.  Columns:

  system      the drift-free (or stratified) system and the Step-4 substitution
  |dx|        radius of the targets
  cold [ms]   the first call on a fresh system object (brackets, compilation)
  median [ms] median warm planning time per call
  p90 [ms]    90th percentile warm time
  max err     largest reach error over the targets
  iters       largest number of Algorithm-4 passes
  flows       median number of flows in the plan
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stratopt import plan_lafferriere_sussmann, plan_stratified
from stratopt.planning.examples import (
    chained_form,
    free_step3_system,
    nonholonomic_integrator,
    two_finger_gaiting_system,
    unicycle,
)
from stratopt.strata import fitted_system


def _pairs(seed, n, radius, count, box=1.0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        x0 = rng.uniform(-box, box, n)
        d = rng.normal(size=n)
        d *= radius * rng.uniform(0.05, 1.0) / np.linalg.norm(d)
        out.append((x0, x0 + d))
    return out


def _bottom_pairs(S, seed, count, scale):
    bottom = S.bottom_stratified_system()
    rng = np.random.default_rng(seed)
    x0 = S.initial_state
    return [(x0, bottom.embed(bottom.reduce(x0) + rng.uniform(-scale, scale, bottom.system.n), x0))
            for _ in range(count)]


def _run(label, make, planner, pairs, repeats, radius):
    system = make()
    t0 = time.perf_counter()
    planner(system, *pairs[0])
    cold = time.perf_counter() - t0
    times, errs, iters, flows = [], [], [], []
    for x0, xf in pairs:
        for _ in range(repeats):
            t0 = time.perf_counter()
            plan = planner(system, x0, xf)
            times.append(time.perf_counter() - t0)
        errs.append(float(np.linalg.norm(plan.simulate(x0) - xf)))
        iters.append(len(plan.residuals))
        flows.append(len(plan))
    ms = 1e3 * np.array(times)
    return (label, radius, 1e3 * cold, np.median(ms), np.percentile(ms, 90), max(errs), max(iters),
            int(np.median(flows)))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    T, R = args.targets, args.repeats

    def ls(sub, **kw):
        return lambda s, a, b: plan_lafferriere_sussmann(s, a, b, substitution=sub, **kw)

    rows = []
    for sub in ("factorwise", "whole"):
        rows.append(_run(f"integrator (n=3) {sub}", nonholonomic_integrator, ls(sub),
                         _pairs(1, 3, 2.0, T, box=2.0), R, 2.0))
        rows.append(_run(f"chained form (n=4) {sub}", lambda: chained_form(4), ls(sub),
                         _pairs(2, 4, 2.0, T), R, 2.0))
        rows.append(_run(f"free step 3 (n=5) {sub}", free_step3_system, ls(sub),
                         _pairs(3, 5, 1.0, T), R, 1.0))
        rows.append(_run(f"unicycle {sub}", unicycle, ls(sub, tol=1e-9),
                         _pairs(4, 3, 0.5, T), R, 0.5))
    rows.append(_run("Alg. 1: two-finger gaiting", two_finger_gaiting_system,
                     lambda s, a, b: plan_stratified(s, a, b, tol=1e-9),
                     _bottom_pairs(two_finger_gaiting_system(), 5, T, 0.28), R, 0.48))
    rows.append(_run("Alg. 1: Sigma_fitted (N=4)", fitted_system,
                     lambda s, a, b: plan_stratified(s, a, b),
                     _bottom_pairs(fitted_system(), 6, T, 0.3), R, 1.1))
    head = ("system", "|dx|", "cold [ms]", "median [ms]", "p90 [ms]", "max err", "iters", "flows")
    fmt = "{:<32} {:>5} {:>10} {:>12} {:>9} {:>10} {:>6} {:>6}"
    print(fmt.format(*head))
    print("-" * 96)
    for r in rows:
        print(fmt.format(r[0], f"{r[1]:.2g}", f"{r[2]:.1f}", f"{r[3]:.2f}", f"{r[4]:.2f}", f"{r[5]:.1e}",
                         r[6], r[7]))
    print(f"\n{T} seeded targets per system, {R} timed repeats each; errors by simulating the flows.")


if __name__ == "__main__":
    main()
