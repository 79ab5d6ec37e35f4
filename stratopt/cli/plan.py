"""``stratopt plan``: plan a reorientation (Algorithm 2 or 3 of [HLP]_) and write the Plan."""

from __future__ import annotations

import argparse

from stratopt.cli._args import number
from stratopt.errors import InvalidInputError


def add_parser(sub) -> None:
    """Register ``stratopt plan``."""
    from stratopt.manipulation import METHODS, RELOCATIONS

    p = sub.add_parser("plan", help="plan a reorientation of the egg and write plan.json")
    p.add_argument("--method", choices=METHODS, default="fitted-stratified",
                   help="fitted-stratified (Algorithm 2) or semi-stratified (Algorithm 3)")
    p.add_argument("--axis", nargs=3, type=number("--axis"), metavar=("X", "Y", "Z"), default=[1.0, 1.0, 1.0],
                   help="palm-frame rotation axis (default 1 1 1)")
    p.add_argument("--angle", type=number("--angle"), metavar="DEG", default=30.0, help="rotation angle [deg] (default 30)")
    p.add_argument("--max-segment", type=number("--max-segment", positive=True), metavar="DEG", default=2.0,
                   help="largest subsegment [deg] (default 2)")
    p.add_argument("--relocation", choices=RELOCATIONS, default="straight",
                   help="semi-stratified relocation path (default straight)")
    p.add_argument("--lift", type=number("--lift", positive=True), default=0.05, help="relocation lift height [link lengths] (default 0.05)")
    p.add_argument("--posture", choices=("elbow_down", "elbow_up"), default="elbow_down",
                   help="initial finger posture (default elbow_down: the elbow-up distal link grazes the egg)")
    p.add_argument("--dt", type=number("--dt", positive=True), default=0.01, help="sample period [s] (default 0.01)")
    p.add_argument("--friction", type=number("--friction", min_value=0.0), default=0.5, help="friction coefficient for force closure (default 0.5)")
    p.add_argument("--no-check", action="store_true", help="write the plan even if a check fails")
    p.add_argument("--figures", metavar="DIR", help="also write the Fig. 8/11/12 analogues as PNG into DIR")
    p.add_argument("--out", metavar="FILE", required=True, help="output plan (JSON)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Plan, check, write, summarise."""
    from stratopt.io import check_writable
    from stratopt.manipulation import ReorientationTask, plan_reorientation

    check_writable(args.out)
    if args.friction < 0:
        raise InvalidInputError(f"--friction must be >= 0, got {args.friction}")
    task = ReorientationTask(axis=tuple(args.axis), angle_deg=args.angle, max_segment_deg=args.max_segment,
                             lift=args.lift)
    plan = plan_reorientation(
        args.method, task, relocation=args.relocation, dt=args.dt, check=False, posture=args.posture,
        progress=lambda msg: print(f"  ... {msg}", flush=True),
    )
    from stratopt.checks import check_plan

    report = check_plan(plan, friction=args.friction)
    plan.meta["checks"] = report.to_dict()
    if not report.passed and not args.no_check:
        failing = ", ".join(r.name for r in report.results if not r.passed)
        print(report.table())
        raise InvalidInputError(
            f"the requested rotation is infeasible: failing checks {failing} (see the table above); "
            "try a smaller --angle or --max-segment, or --no-check to write it anyway"
        )
    plan.save(args.out)
    print_summary(plan, report)
    if args.figures:
        from stratopt.viz.figures import write_figures

        for path in write_figures(plan, args.figures):
            print(f"wrote {path}")
    print(f"wrote {args.out} ({plan.n_samples} samples, {plan.duration:.2f} s)")
    return 0 if report.passed else 1


def print_summary(plan, report) -> None:
    """The summary lines of ``stratopt plan``."""
    m = plan.meta
    print(f"method                 : {plan.method}")
    print(f"task                   : {plan.task['angle_deg']:g} deg about {plan.task['axis']}")
    print(f"subsegments            : {m['n_subsegments']}")
    print(f"relocations            : {m['n_relocations']}")
    print(f"final rotation error   : {m['final_rotation_error_rad']:.2e} rad")
    print(f"final contact error    : {m['final_contact_error']:.2e} (u, v) [rad]")
    print(f"planning time          : {m['planning_time_s']:.2f} s")
    print(report.table())
