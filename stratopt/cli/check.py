"""``stratopt check PLAN``: recompute every check of a plan (see :mod:`stratopt.checks`).

Prints a table (check, worst value, time, finger, threshold, PASS/FAIL) whose last
line names the failing checks; ``--json`` prints the report as JSON instead.
Exit code 0 when every check passes, 1 when one fails, 2 on bad input (a missing
or malformed plan file, a bad number): one line on stderr and no output file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from stratopt.cli._args import number as _number
from stratopt.errors import InvalidInputError, PlanFormatError

_QUADRANTS = ("auto", "paper", "none")


def _check_names(text: str) -> list[str]:
    from stratopt.checks import CHECK_NAMES

    names = [s.strip() for s in text.split(",") if s.strip()]
    bad = [n for n in names if n not in CHECK_NAMES]
    if not names or bad:
        raise argparse.ArgumentTypeError(
            f"unknown check {', '.join(map(repr, bad)) if bad else '(none given)'}; allowed: {', '.join(CHECK_NAMES)}"
        )
    return names


def add_parser(sub) -> None:
    """Register ``stratopt check``."""
    p = sub.add_parser(
        "check",
        help="check a plan: contact drift, free tips, quadrants, sigma_min, joint limits, link clearance, "
        "finger clearance, force closure",
        description=__doc__.splitlines()[0],
    )
    p.add_argument("plan", metavar="PLAN", help="plan JSON file (schema stratopt.plan/1)")
    p.add_argument("--friction", metavar="MU", type=_number("--friction (Coulomb coefficient)", min_value=0.0),
                   default=None, help="friction coefficient of the fingertip contacts (default: the plan's "
                   "task.check_options, else 0.5)")
    p.add_argument("--sigma-min", metavar="X", type=_number("--sigma-min", min_value=0.0), default=None,
                   help="lowest acceptable sigma_min of a finger Jacobian [length/rad] (default: the plan's "
                   "task.check_options, else 0.05)")
    p.add_argument("--joint-margin", metavar="RAD", type=_number("--joint-margin"), default=None,
                   help="lowest acceptable distance to a joint limit [rad] (default: the plan's, else 0)")
    p.add_argument("--clearance", metavar="X", type=_number("--clearance"), default=None,
                   help="lowest acceptable link-to-object clearance [length] (default: the plan's, else 0: "
                   "no penetration)")
    p.add_argument("--finger-clearance", metavar="X", type=_number("--finger-clearance"), default=None,
                   help="lowest acceptable distance between two different fingers' collision geometry [length] "
                   "(default: the plan's, else 0: no finger-finger penetration)")
    p.add_argument("--drift-tol", metavar="X", type=_number("--drift-tol", positive=True), default=None,
                   help="largest acceptable contact drift and distance from the surface [length] (default: the "
                   "plan's, else 1e-6)")
    p.add_argument("--quadrants", choices=_QUADRANTS, default="auto",
                   help="workspace policy: the paper's quadrants ('auto': for the paper's hand only)")
    p.add_argument("--only", metavar="NAMES", type=_check_names, default=None,
                   help="comma-separated checks to run (the others are reported N/A)")
    p.add_argument("--json", action="store_true", help="print the report as JSON instead of the table")
    p.add_argument("--figures", metavar="DIR", default=None,
                   help="also write the figures (Figs. 8, 11, 12 analogs, PNG) into the existing directory DIR")
    p.set_defaults(func=run)


def _load(path_text: str):
    from stratopt.plan import SCHEMA, Plan

    path = Path(path_text)
    hint = f"give a plan JSON file (schema {SCHEMA})"
    if path.is_dir():
        raise PlanFormatError(f"plan path {path_text!r} is a directory; {hint}")
    if not path.exists():
        raise PlanFormatError(f"plan file {path_text!r} does not exist; {hint}")
    try:
        return Plan.load(path)
    except PlanFormatError as err:
        raise PlanFormatError(f"{err}; {hint}") from err
    except (TypeError, ValueError, KeyError, OSError) as err:  # malformed values deep inside the JSON
        raise PlanFormatError(f"plan file {path_text!r} is malformed ({type(err).__name__}: {err}); {hint}") from err


def run(args: argparse.Namespace) -> int:
    """Load, check, print; 0 all pass, 1 some check fails (2 is raised as a StratoptError)."""
    from stratopt.checks import check_plan

    fig_dir = None
    if args.figures is not None:
        fig_dir = Path(args.figures)
        if not fig_dir.is_dir():
            raise InvalidInputError(f"--figures: directory {args.figures!r} does not exist; give an existing directory")
    plan = _load(args.plan)
    report = check_plan(
        plan,
        friction=args.friction,
        sigma_min_threshold=args.sigma_min,
        joint_margin_threshold=args.joint_margin,
        clearance_threshold=args.clearance,
        finger_clearance_threshold=args.finger_clearance,
        drift_tol=args.drift_tol,
        surface_tol=args.drift_tol,
        quadrants=args.quadrants,
        checks=args.only,
    )
    notes = []
    if fig_dir is not None:
        from stratopt.viz.figures import write_figures

        for p in write_figures(plan, fig_dir):
            notes.append(f"wrote {p}")
    if args.json:
        for n in notes:
            sys.stderr.write(n + "\n")
        print(json.dumps(report.to_dict(), indent=2, allow_nan=False))
        if not report.passed:
            sys.stderr.write(f"stratopt check: FAILED: {', '.join(report.failed)}\n")
    else:
        for n in notes:
            print(n)
        print(f"{args.plan}: {plan.method}, {plan.n_samples} samples, {plan.duration:.3f} s, hand {plan.hand_name!r}"
              + (f", fingertip radius {plan.tip_radius:g}" if plan.tip_radius else ""))
        used = report.parameters.get("from_plan") or []
        if used:
            print("thresholds from the plan (task.check_options): "
                  + ", ".join(f"{k} = {report.parameters[k]:g}" for k in used))
        print(report.table())
    return 0 if report.passed else 1
