"""``stratopt optimize PLAN --out FILE``: re-optimise a plan's joint trajectory (CasADi Opti + IPOPT).

Warm start from the plan (default) or ``--cold`` (linear interpolation in joint space
between each phase's end states).  IPOPT's iterations are shown on stderr unless
``--quiet``; stdout gets the solver record and the check table of the result (the same
checks as ``stratopt check``).  Exit code 0 when IPOPT succeeded and every check
passes, 1 when a check fails (the plan is written), 2 on bad input or an IPOPT failure
(one line on stderr naming the status, no output file).
"""

from __future__ import annotations

import argparse
import sys

from stratopt.cli._args import count as _count
from stratopt.cli._args import number as _number
from stratopt.errors import InvalidInputError


def add_parser(sub) -> None:
    """Register ``stratopt optimize``."""
    p = sub.add_parser("optimize", help="re-optimise a plan with IPOPT (warm-started by the plan, or --cold)",
                       description=__doc__.splitlines()[0])
    p.add_argument("plan", metavar="PLAN", help="plan JSON file (schema stratopt.plan/1)")
    p.add_argument("--out", metavar="FILE", required=True, help="output plan (JSON)")
    p.add_argument("--cold", action="store_true",
                   help="cold start: linear interpolation in joint space between each phase's end states")
    p.add_argument("--knots", metavar="N", type=_count("--knots"), default=8,
                   help="knot intervals per phase of the contact schedule (default 8)")
    p.add_argument("--z-min", metavar="X", type=_number("--z-min", min_value=0.0), default=None,
                   help="free fingertip clearance above the surface at the knots [length] "
                        "(default 0.4 x the plan's lift: 0.02 for the paper's hand)")
    p.add_argument("--sigma-margin", metavar="X", type=_number("--sigma-margin", min_value=0.0), default=None,
                   help="lower bound on sigma_min of every finger Jacobian [length/rad] "
                        "(default 1.2 x the plan's sigma_min check threshold: 0.06 for the paper's hand)")
    p.add_argument("--choose-contacts", action="store_true",
                   help="also choose the relocation targets (u, v), maximising sigma_min and link clearance")
    p.add_argument("--free-goal-contacts", action="store_true",
                   help="with --choose-contacts: choose the final grasp's contacts too (default: keep the plan's)")
    p.add_argument("--max-iter", metavar="N", type=_count("--max-iter"), default=500,
                   help="IPOPT iteration limit (default 500)")
    p.add_argument("--friction", metavar="MU", type=_number("--friction", min_value=0.0), default=0.5,
                   help="friction coefficient of the force-closure check and, with --choose-contacts, constraints (default 0.5)")
    p.add_argument("--quiet", action="store_true", help="do not show IPOPT's progress on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Load, optimise, check, write, summarise."""
    from stratopt.io import check_writable
    from stratopt.optimize import optimize_plan
    from stratopt.plan import Plan

    check_writable(args.out)
    plan = Plan.load(args.plan)
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    try:
        out = optimize_plan(plan, start="cold" if args.cold else "warm", knots=args.knots, z_min=args.z_min,
                            sigma_margin=args.sigma_margin, choose_contacts=args.choose_contacts,
                            fix_goal_contacts=not args.free_goal_contacts, friction=args.friction,
                            ipopt_options={"max_iter": args.max_iter}, progress=progress)
    except ValueError as err:  # a plan the transcription cannot read (shapes, contacts)
        if isinstance(err, InvalidInputError):
            raise
        raise InvalidInputError(f"cannot optimise {args.plan!r}: {err}") from err
    from stratopt.checks import check_plan

    report = check_plan(out, friction=args.friction)
    out.meta["checks"] = report.to_dict()
    out.save(args.out)
    rec = out.solver
    print(f"solver                 : IPOPT {rec['status']} ({rec['start']} start)")
    print(f"iterations             : {rec['iterations']}")
    print(f"wall time              : {rec['wall_time_s']:.2f} s")
    print(f"objective              : {rec['objective']:.6g}")
    print(f"max violation          : {rec['max_violation']:.2e}")
    d = out.meta["optimize"]["drift"]
    print(f"knots                  : {out.meta['optimize']['n_knots']} "
          f"(contact drift {d['knots']:.1e} at the knots, {d['samples']:.1e} at every sample)")
    print(report.table())
    print(f"wrote {args.out} ({out.n_samples} samples, {out.duration:.2f} s)")
    return 0 if report.passed else 1
