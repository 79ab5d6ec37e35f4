"""``stratopt demo``: the whole pipeline on the defaults, end to end.

1. plan the default reorientation (30 deg about [1, 1, 1], fitted stratified,
   Algorithm 2 of [HLP]_) for the paper's hand and the egg of eq. (1);
2. check it (Pinocchio, the surface, coal: independent of the planner);
3. optimise it (CasADi Opti + IPOPT, warm-started by the plan) and check again;
4. draw the analogues of Figs. 8, 11 and 12;
5. export a replay page that works offline.

Writes ``plan.json``, ``opt.json``, ``fig*.png`` and ``demo.html`` into ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from stratopt.errors import InvalidInputError


def add_parser(sub) -> None:
    """Register ``stratopt demo``."""
    p = sub.add_parser("demo", help="run the whole pipeline on the defaults (plan, check, optimise, figures, replay page)")
    p.add_argument("--out", metavar="DIR", default="stratopt_demo", help="output directory (default: ./stratopt_demo)")
    p.add_argument("--method", choices=("fitted-stratified", "semi-stratified"), default="fitted-stratified",
                   help="planner (default fitted-stratified)")
    p.add_argument("--no-optimize", action="store_true", help="skip the IPOPT step")
    p.set_defaults(func=run)


def _step(k: int, n: int, text: str) -> float:
    print(f"[{k}/{n}] {text} ...", flush=True)
    return time.perf_counter()


def run(args: argparse.Namespace) -> int:
    """Run the pipeline and print a summary."""
    from stratopt.checks import check_plan
    from stratopt.io import check_writable
    from stratopt.manipulation import ReorientationTask, plan_reorientation
    from stratopt.viz.figures import write_figures
    from stratopt.viz.meshcat_scene import export_html

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {str(out)!r} exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    check_writable(out / "plan.json")
    n = 5 if not args.no_optimize else 4
    t_all = time.perf_counter()
    task = ReorientationTask()

    t0 = _step(1, n, f"planning {task.angle_deg:g} deg about [1, 1, 1] with {args.method}")
    plan = plan_reorientation(args.method, task, check=False,
                              progress=lambda msg: print(f"      {msg}", flush=True))
    t_plan = time.perf_counter() - t0

    t0 = _step(2, n, "checking the plan (Pinocchio, surface, coal)")
    report = check_plan(plan)
    plan.meta["checks"] = report.to_dict()
    plan.save(out / "plan.json")
    t_check = time.perf_counter() - t0
    print(report.table())

    opt = opt_report = None
    k = 3
    if not args.no_optimize:
        from stratopt.optimize import optimize_plan

        t0 = _step(k, n, "optimising the joint trajectory (CasADi Opti + IPOPT, warm start)")
        opt = optimize_plan(plan, start="warm", progress=True)
        opt_report = check_plan(opt)
        opt.meta["checks"] = opt_report.to_dict()
        opt.save(out / "opt.json")
        print(opt_report.table())
        k += 1

    _step(k, n, "figures (analogues of Figs. 8, 11, 12)")
    figures = write_figures(plan, out)
    k += 1
    _step(k, n, "replay page")
    page = export_html(opt if opt is not None else plan, out / "demo.html")

    m = plan.meta
    print()
    print("summary")
    print("-------")
    rows = [
        ("method", plan.method),
        ("task", f"{task.angle_deg:g} deg about [1, 1, 1], subsegments of {task.max_segment_deg:g} deg"),
        ("subsegments / relocations", f"{m['n_subsegments']} / {m['n_relocations']}"),
        ("samples (dt = 0.01 s)", f"{plan.n_samples} ({plan.duration:.2f} s of motion)"),
        ("final rotation error", f"{m['final_rotation_error_rad']:.1e} rad"),
        ("final contact error (u, v)", f"{m['final_contact_error']:.1e} rad"),
        ("checks of the plan", "all pass" if report.passed else "FAILED: " + ", ".join(report.failed)),
        ("worst link clearance", f"{report.worst('link_clearance'):.4f}"),
        ("worst sigma_min", f"{report.worst('sigma_min'):.4f}"),
        ("worst force-closure quality", f"{report.worst('force_closure'):.4f} (mu = 0.5)"),
        ("planning / checking time", f"{t_plan:.2f} s / {t_check:.2f} s"),
    ]
    if opt is not None:
        s = opt.solver
        rows += [
            ("IPOPT (warm start)", f"{s['iterations']} iterations, {s['wall_time_s']:.2f} s, success {s['success']}"),
            ("objective / max violation", f"{s['objective']:.4g} / {s['max_violation']:.1e}"),
            ("checks of the optimised plan", "all pass" if opt_report.passed else "FAILED: " + ", ".join(opt_report.failed)),
        ]
    rows.append(("total wall time", f"{time.perf_counter() - t_all:.1f} s"))
    w = max(len(r[0]) for r in rows)
    for key, val in rows:
        print(f"  {key:<{w}}  {val}")
    print()
    print("files:")
    for p in [out / "plan.json"] + ([out / "opt.json"] if opt is not None else []) + list(figures) + [Path(page.path)]:
        print(f"  {p}")
    print(f"\nreview it: open {out / 'demo.html'} in a browser, or `stratopt view {out / 'plan.json'} --serve`")
    ok = report.passed and (opt_report is None or opt_report.passed)
    return 0 if ok else 1
