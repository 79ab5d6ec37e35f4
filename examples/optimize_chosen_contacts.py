"""Beyond the paper: reorient the egg further than the fixed-contact planner can, by letting
the trajectory optimisation choose the relocation targets (issue 6, item 5).

    python examples/optimize_chosen_contacts.py [--out DIR] [--angle 35] [--axis 1 1 1]
                                                [--max-segment 2] [--knots 4] [--free-goal]

Plans the task with the paper's fixed x = +-y contacts (fitted stratified, Algorithm 2)
and checks it; then optimises the same plan with CasADi Opti + IPOPT, the relocation
targets (u_i, v_i) being decision variables that maximise sigma_min and link clearance
under force closure (``optimize_plan(plan, choose_contacts=True)``), and checks the
result with the same Pinocchio/coal checks.  At 35 deg about [1, 1, 1] the fixed-contact
plan fails link clearance (-0.0006) and the optimised one passes (+0.0055; 142 IPOPT
iterations, 100 s in all on 2 cores; the measured range is in docs/optimization.md).

Writes DIR/plan.json, DIR/optimized.json (replay with ``stratopt view``) and
DIR/chosen_contacts.png (sigma_min over time and the planned vs chosen contacts).
Exit code 0 when the optimised plan passes every check, 1 when a check fails, 2 on bad
input or when the planner or IPOPT fails (one line on stderr).
"""

from __future__ import annotations

import argparse
import io
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="chosen_contacts_out", help="output directory (default chosen_contacts_out)")
    ap.add_argument("--angle", type=float, default=35.0, help="rotation [deg] (default 35)")
    ap.add_argument("--axis", type=float, nargs=3, default=[1.0, 1.0, 1.0], metavar=("X", "Y", "Z"))
    ap.add_argument("--max-segment", type=float, default=2.0, help="largest subsegment [deg] (default 2)")
    ap.add_argument("--knots", type=int, default=4, help="knot intervals per phase (default 4)")
    ap.add_argument("--free-goal", action="store_true", help="choose the final grasp's contacts too")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from stratopt.checks import check_plan
    from stratopt.errors import StratoptError
    from stratopt.io import write_bytes_atomic
    from stratopt.manipulation import ReorientationTask, plan_reorientation
    from stratopt.optimize import optimize_plan

    try:
        task = ReorientationTask(axis=tuple(args.axis), angle_deg=args.angle, max_segment_deg=args.max_segment)
        t0 = time.perf_counter()
        plan = plan_reorientation("fitted-stratified", task, check=False)
        t_plan = time.perf_counter() - t0
        fixed = check_plan(plan)
        print(f"{args.angle:g} deg about {list(args.axis)}: planned in {t_plan:.1f} s, {plan.n_samples} samples; "
              f"fixed contacts: {'every check passes' if fixed.passed else 'FAIL ' + ', '.join(fixed.failed)}")
        print(f"optimising with chosen contacts (knots per phase {args.knots}) ...", flush=True)
        opt = optimize_plan(plan, knots=args.knots, choose_contacts=True, fix_goal_contacts=not args.free_goal)
    except StratoptError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    chosen = check_plan(opt)
    rec = opt.solver
    print(f"IPOPT: {rec['status']}, {rec['iterations']} iterations, {rec['wall_time_s']:.1f} s; "
          f"chosen contacts: {'every check passes' if chosen.passed else 'FAIL ' + ', '.join(chosen.failed)}")
    print(f"{'check':<18} {'fixed contacts':>16} {'chosen contacts':>16}")
    for res in fixed.results:
        a, b = fixed.worst(res.name), chosen.worst(res.name)
        print(f"{res.name:<18} {'n/a' if a is None else f'{a:.4g}':>16} {'n/a' if b is None else f'{b:.4g}':>16}")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    plan.meta["checks"] = fixed.to_dict()
    opt.meta["checks"] = chosen.to_dict()
    plan.save(out / "plan.json")
    opt.save(out / "optimized.json")

    # sigma_min of the worst finger over time, and the contacts in the (u, v) plane
    hand = plan.hand()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for p, label in ((plan, "fixed contacts (planner)"), (opt, "chosen contacts (optimiser)")):
        ax1.plot(p.times, [hand.sigma_min(q).min() for q in p.q], label=label)
    ax1.axhline(fixed.result("sigma_min").threshold, color="k", ls="--", lw=0.8, label="check threshold")
    ax1.set_xlabel("t [s]")
    ax1.set_ylabel("min over fingers of sigma_min(J_i) [length/rad]")
    ax1.legend()
    moved = opt.meta["optimize"]["chosen_contacts"]
    if moved:
        uv0 = np.array([c["uv_plan"] for c in moved])
        uv1 = np.array([c["uv"] for c in moved])
        ax2.scatter(uv0[:, 1], uv0[:, 0], marker="o", facecolors="none", edgecolors="C0", label="planned (x = +-y)")
        ax2.scatter(uv1[:, 1], uv1[:, 0], marker="x", color="C1", label="chosen")
        for a, b in zip(uv0, uv1):
            ax2.plot([a[1], b[1]], [a[0], b[0]], color="0.6", lw=0.6)
    ax2.set_xlabel("v [rad]")
    ax2.set_ylabel("u [rad]")
    ax2.set_title(f"{len(moved)} relocation targets")
    ax2.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    write_bytes_atomic(out / "chosen_contacts.png", buf.getvalue())
    print(f"wrote {out}/plan.json, {out}/optimized.json and {out}/chosen_contacts.png")
    return 0 if chosen.passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
