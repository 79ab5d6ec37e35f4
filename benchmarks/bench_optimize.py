"""Warm vs cold start of the trajectory optimisation (issue 6), and chosen-contact relocations.

    python benchmarks/bench_optimize.py                 # the default task, warm and cold, both methods
    python benchmarks/bench_optimize.py --contacts      # ... and the chosen-contact problem warm and cold
    python benchmarks/bench_optimize.py --allegro       # the Allegro hand's default task, warm and cold
    python benchmarks/bench_optimize.py --scan          # largest angle about [1,1,1] passing every check:
                                                        # the fixed-contact planner vs optimiser-chosen contacts
    python benchmarks/bench_optimize.py --scan --free-goal   # ... the final grasp chosen too

Default mode: plans the default task (30 deg about [1, 1, 1]) with each method, solves the
same NLP from the warm start (the plan) and from the cold start (linear interpolation in
joint space between each phase's end states), re-checks both results with
``stratopt.checks.check_plan`` and prints one row per solve plus the ratios cold / warm.
Diagnostic rows follow (``--no-diagnostics`` skips them), to show where the iterations go:
the same NLP from a *blind* start (one straight line in joint space from the plan's first
to its last state, ignoring every phase end); warm/cold with IPOPT's warm-start settings
(small initial barrier parameter and bound push) and with its adaptive barrier update;
and the *oracle*: the NLP started at its own optimum (primal only, with each of the three
settings; then with the optimal multipliers as well), the floor that no initial guess
from a plan can beat.

Scan mode: for every angle, plans with the fixed x = +-y contacts (the paper's policy) and
checks; then optimises the same plan with ``choose_contacts=True`` and checks the result.
A row per angle; the largest angle passing every check is reported for both.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time

import numpy as np

from stratopt.checks import check_plan
from stratopt.errors import SolverError, StratoptError
from stratopt.manipulation import ReorientationTask, plan_reorientation
from stratopt.optimize import Transcription, TranscriptionOptions, default_margins, optimize_plan
from stratopt.optimize.solve import _solve


def machine() -> str:
    """nproc, CPU model and library versions."""
    import casadi
    import pinocchio

    model = platform.processor() or ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
        model = next((ln.split(":", 1)[1].strip() for ln in out.splitlines() if ln.startswith("Model name")), model)
    except OSError:
        pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"nproc = {os.cpu_count()}, {model}, Python {platform.python_version()}, CasADi {casadi.__version__} "
            f"(IPOPT bundled), Pinocchio {pinocchio.__version__}, load average {load:.1f}")


def row(label, start, rec, checks) -> str:
    return (f"{label:<30} {start:<6} {rec['iterations']:>5} {rec['success']!s:>7} {rec['wall_time_s']:>9.2f} "
            f"{rec['objective']:>14.6f} {rec['max_violation']:>10.1e}  {checks}")


HEADER = (f"{'plan':<30} {'start':<6} {'iters':>5} {'success':>7} {'wall [s]':>9} {'objective':>14} "
          f"{'max viol':>10}  checks")


def solve(plan, start, **kw):
    """(record, check summary) of one solve; a failed solve gives its record and the status."""
    try:
        out = optimize_plan(plan, start=start, **kw)
    except SolverError as err:
        return err.record, f"solver: {err.status}"
    rep = check_plan(out)
    return out.solver, "pass" if rep.passed else "FAIL " + ",".join(rep.failed)


def blind(plan, knots: int) -> dict:
    """The NLP from one straight joint-space line between the plan's first and last states."""
    tr = Transcription(plan, TranscriptionOptions(knots_per_phase=knots, **default_margins(plan)))
    v = tr.initial_values("cold")
    s = (tr.t - tr.t[0]) / (tr.t[-1] - tr.t[0])
    v["Q"] = plan.q[0][:, None] * (1 - s)[None, :] + plan.q[-1][:, None] * s[None, :]
    tr.set_initial(v)
    try:
        rec, _, _ = _solve(tr, "cold", None, None)
    except SolverError as err:
        rec = err.record
    return rec


def oracle(plan, knots: int) -> list:
    """Rows (label, record) of the NLP started *at its own optimum*: the floor no initial guess can beat.

    The optimum comes from a warm solve; it is then given back as the initial point (primal
    only, as a plan could give it) with IPOPT's default options and with its warm-start
    barrier settings, and finally with the optimal multipliers too (which no plan has).
    """
    opts = TranscriptionOptions(knots_per_phase=knots, **default_margins(plan))
    tr = Transcription(plan, opts)
    tr.set_initial(tr.initial_values("warm"))
    _, sol, _ = _solve(tr, "warm", None, None)
    vals, lam = tr.values(sol), sol.value(tr.opti.lam_g)
    rows = []
    for label, ip, duals in (
            ("  oracle: optimum, default", None, False),
            ("  oracle: optimum, mu0=1e-4", WARM_IPOPT, False),
            ("  oracle: optimum, adaptive mu", ADAPTIVE_IPOPT, False),
            ("  oracle: optimum + duals", {"mu_init": 1e-9, "warm_start_init_point": "yes",
                                           "warm_start_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9,
                                           "warm_start_slack_bound_push": 1e-9}, True)):
        t2 = Transcription(plan, opts)
        t2.set_initial(vals)
        if duals:
            t2.opti.set_initial(t2.opti.lam_g, lam)
        try:
            rec, _, _ = _solve(t2, "warm", ip, None)
        except SolverError as err:
            rec = err.record
        rows.append((label, rec))
    return rows


#: IPOPT's usual warm-start settings for an interior-point method (small initial barrier and bound push).
WARM_IPOPT = {"mu_init": 1e-4, "bound_push": 1e-6, "bound_frac": 1e-6}

#: IPOPT's adaptive barrier update (mu from the iterate's complementarity, not a fixed schedule).
ADAPTIVE_IPOPT = {"mu_strategy": "adaptive"}


def bench_default(args) -> None:
    task = ReorientationTask()
    if args.allegro:
        print(f"Allegro default task: 30 deg about the thumb axis, 5 deg subsegments (docs/allegro.md), "
              f"knots per phase {args.knots}")
    else:
        print(f"default task: {task.angle_deg:g} deg about [1, 1, 1], subsegments of {task.max_segment_deg:g} deg, "
              f"knots per phase {args.knots}")
    print(machine())
    for method in args.methods:
        t0 = time.perf_counter()
        if args.allegro:
            from stratopt.manipulation.allegro import plan_allegro_reorientation

            plan = plan_allegro_reorientation(method, check=False)
        else:
            plan = plan_reorientation(method, task, check=False)
        t_plan = time.perf_counter() - t0
        tr = Transcription(plan, TranscriptionOptions(knots_per_phase=args.knots, **default_margins(plan)))
        print(f"\n{method}: {plan.n_samples} samples, {len(tr.schedule.phases)} phases, {tr.K} knots, "
              f"{tr.opti.nx} variables, {tr.opti.ng} constraints; planning {t_plan:.2f} s; "
              f"plan checks: {'pass' if check_plan(plan).passed else 'FAIL'}")
        print(HEADER)
        recs = {}
        for start in ("warm", "cold"):
            rec, checks = solve(plan, start, knots=args.knots)
            recs[start] = rec
            print(row(method, start, rec, checks))
        w, c = recs["warm"], recs["cold"]
        print(f"{'ratio cold / warm':<37} {c['iterations'] / max(w['iterations'], 1):>5.2f} {'':>7} "
              f"{c['wall_time_s'] / w['wall_time_s']:>9.2f} {c['objective'] / w['objective']:>14.6f}")
        if args.contacts:
            for start in ("warm", "cold"):
                rec, checks = solve(plan, start, knots=4, choose_contacts=True)
                print(row("  chosen contacts, knots=4", start, rec, checks), flush=True)
        if args.diagnostics:
            rec = blind(plan, args.knots)
            print(row("  diagnostic: blind", "line", rec, "-"))
            for label, ip in (("  diagnostic: mu0=1e-4", WARM_IPOPT), ("  diagnostic: adaptive mu", ADAPTIVE_IPOPT)):
                for start in ("warm", "cold"):
                    rec, checks = solve(plan, start, knots=args.knots, ipopt_options=ip)
                    print(row(label, start, rec, checks), flush=True)
            for label, rec in oracle(plan, args.knots):
                print(row(label, "opt", rec, "-"), flush=True)


def bench_scan(args) -> None:
    print(f"largest reorientation about [1, 1, 1] passing every check ({args.methods[0]}, knots per phase "
          f"{args.knots}; chosen contacts: {'every relocation target, the final grasp too' if args.free_goal else 'every relocation target but the final grasp'})")
    print(machine())
    print(f"{'angle':>6}  {'fixed contacts (planner)':<44}  {'chosen contacts (optimiser)':<60}")
    best = {"fixed": None, "chosen": None}
    for angle in args.angles:
        task = ReorientationTask(angle_deg=angle)
        try:
            plan = plan_reorientation(args.methods[0], task, check=False)
        except StratoptError as err:
            print(f"{angle:>6.1f}  planner fails: {str(err)[:90]}")
            continue
        rep = check_plan(plan)
        fixed = "pass" if rep.passed else "FAIL " + ",".join(rep.failed)
        fixed += f" (clear {rep.worst('link_clearance'):+.4f}, sigma {rep.worst('sigma_min'):.3f})"
        if rep.passed:
            best["fixed"] = angle
        t0 = time.perf_counter()
        try:
            out = optimize_plan(plan, knots=args.knots, choose_contacts=True, fix_goal_contacts=not args.free_goal)
            rep2 = check_plan(out)
            chosen = "pass" if rep2.passed else "FAIL " + ",".join(rep2.failed)
            chosen += (f" (clear {rep2.worst('link_clearance'):+.4f}, sigma {rep2.worst('sigma_min'):.3f}, "
                       f"fc {rep2.worst('force_closure'):.4f}; {out.solver['iterations']} it, "
                       f"{time.perf_counter() - t0:.0f} s)")
            if rep2.passed:
                best["chosen"] = angle
        except SolverError as err:
            chosen = f"solver: {err.status} ({err.record['iterations']} it, {time.perf_counter() - t0:.0f} s)"
        print(f"{angle:>6.1f}  {fixed:<44}  {chosen}", flush=True)
    print(f"\nlargest angle passing every check: fixed contacts {best['fixed']}, chosen contacts {best['chosen']}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scan", action="store_true", help="chosen vs fixed contacts over a range of angles")
    p.add_argument("--angles", type=float, nargs="+", default=[30.0, 32.5, 35.0, 37.5, 40.0, 45.0, 50.0])
    p.add_argument("--methods", nargs="+", default=["fitted-stratified", "semi-stratified"],
                   choices=["fitted-stratified", "semi-stratified"])
    p.add_argument("--knots", type=int, default=None, help="knot intervals per phase (default 8; scan: 4)")
    p.add_argument("--no-diagnostics", dest="diagnostics", action="store_false")
    p.add_argument("--free-goal", action="store_true",
                   help="scan: let the optimiser choose the final grasp's contacts too (fix_goal_contacts=False)")
    p.add_argument("--allegro", action="store_true",
                   help="default mode on the Allegro hand's default task (fingertip spheres, metres) instead")
    p.add_argument("--contacts", action="store_true",
                   help="also solve the chosen-contact problem (knots=4) warm and cold (a few minutes)")
    args = p.parse_args(argv)
    if args.knots is None:
        args.knots = 4 if args.scan else 8
    np.set_printoptions(precision=4)
    (bench_scan if args.scan else bench_default)(args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
