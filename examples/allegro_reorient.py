"""Reorient a sphere held by the Allegro hand with the fitted stratified planner (issue 8): plan, check,
write the Plan and its replay page.

    python examples/allegro_reorient.py --out DIR [--axis X Y Z] [--angle 30] [--max-segment 5]
                                        [--method fitted-stratified|semi-stratified]

Writes DIR/plan.json (check with ``stratopt check DIR/plan.json``) and DIR/replay.html
(self-contained, opens offline).  The default axis runs from the sphere centre
through the thumb's contact: the thumb is the pivot and never relocates (see
docs/allegro.md; about other axes the thumb must relocate and the index, middle and
ring fingers alone do not hold the sphere, which the checks report).  Exit code 0 when every check passes, 1 when one fails,
2 on bad input or an infeasible request (one line on stderr).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, help="output directory (created if missing)")
    ap.add_argument("--axis", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                    help="palm-frame rotation axis through the sphere centre (default: through the thumb's contact)")
    ap.add_argument("--angle", type=float, default=30.0, help="rotation [deg] (default 30)")
    ap.add_argument("--max-segment", type=float, default=5.0, help="largest subsegment [deg] (default 5)")
    ap.add_argument("--method", choices=("fitted-stratified", "semi-stratified"), default="fitted-stratified")
    args = ap.parse_args(argv)

    import numpy as np

    from stratopt.checks import check_plan
    from stratopt.errors import StratoptError
    from stratopt.manipulation.allegro import (
        allegro_sphere_task,
        grasp_report,
        plan_allegro_reorientation,
    )
    from stratopt.viz.meshcat_scene import export_html

    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        setup = allegro_sphere_task("thumb" if args.axis is None else tuple(args.axis), args.angle,
                                    max_segment_deg=args.max_segment)
        g = grasp_report(setup.hand, setup.q_start, setup.surface, setup.centre)
        t = time.perf_counter()
        plan = plan_allegro_reorientation(args.method, setup, check=False)
        t_plan = time.perf_counter() - t
        t = time.perf_counter()
        report = check_plan(plan)  # thresholds from plan.task["check_options"]
        t_check = time.perf_counter() - t
        plan.meta["checks"] = report.to_dict()
        plan.save(out / "plan.json")
        page = export_html(plan, out / "replay.html")
    except (StratoptError, OSError) as err:
        print(f"allegro_reorient: {err}", file=sys.stderr)
        return 2

    c = setup.centre
    print(f"Allegro right hand, sphere r = {setup.radius * 1000:.2f} mm at ({c[0] * 1000:.1f}, {c[1] * 1000:.1f}, "
          f"{c[2] * 1000:.1f}) mm (palm frame), fingertip spheres rho = {plan.tip_radius * 1000:.1f} mm")
    fc = ", ".join(f"{k} {v:.4f}" for k, v in g.stance_quality.items())
    print(f"grasp: sigma_min {np.round(g.sigma_min, 4).tolist()} m/rad, joint margin {g.joint_margin.min():.3f} rad, "
          f"clearance {g.clearance * 1000:.2f} mm; force closure (mu = {setup.check_options['friction']:g}): {fc}")
    axis = ", ".join(f"{a:.4f}" for a in setup.task.axis)
    print(f"task: {args.angle:g} deg about [{axis}], subsegments <= {args.max_segment:g} deg, "
          f"{args.method}, policy {setup.policy.name}, null-space pull to the grasp posture (k = {setup.null_gain:g}/s)")
    print(f"plan: {plan.n_samples} samples, {plan.duration:.2f} s of motion, {plan.meta['n_subsegments']} subsegments, "
          f"{plan.meta['n_relocations']} relocations, planned in {t_plan:.2f} s, checked in {t_check:.2f} s; "
          f"final rotation error {plan.meta['final_rotation_error_rad']:.1e} rad")
    print(report.table())
    print(f"wrote {out / 'plan.json'}")
    print(f"wrote {page.path} ({page.n_bytes / 1e6:.2f} MB, {page.n_keyframes} keyframes)")
    return 0 if report.passed else 1


if __name__ == "__main__":
    raise SystemExit(main())
