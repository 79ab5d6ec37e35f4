"""Reorient the egg with both methods of [HLP] side by side (fitted stratified, Algorithm 2;
fitted semi-stratified, Algorithm 3), check both plans and write them with their figures.

    python examples/reorient_egg.py [--out DIR] [--angle 30] [--axis 1 1 1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="reorient_egg_out", help="output directory")
    ap.add_argument("--angle", type=float, default=30.0, help="rotation [deg] (default 30)")
    ap.add_argument("--axis", type=float, nargs=3, default=[1.0, 1.0, 1.0])
    args = ap.parse_args(argv)

    from stratopt.checks import check_plan
    from stratopt.manipulation import ReorientationTask, plan_reorientation
    from stratopt.viz.figures import write_figures

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    task = ReorientationTask(axis=tuple(args.axis), angle_deg=args.angle)
    rows = {}
    for method in ("fitted-stratified", "semi-stratified"):
        t = time.perf_counter()
        plan = plan_reorientation(method, task, check=False)
        t_plan = time.perf_counter() - t
        report = check_plan(plan)
        plan.meta["checks"] = report.to_dict()
        plan.save(out / f"{method}.json")
        (out / method).mkdir(exist_ok=True)
        write_figures(plan, out / method)
        rows[method] = (plan, report, t_plan)

    names = list(rows)
    print(f"{args.angle:g} deg about {list(task.axis)}")
    print(f"{'':<28}" + "".join(f"{n:>20}" for n in names))

    def line(label, fn):
        print(f"{label:<28}" + "".join(f"{fn(*rows[n]):>20}" for n in names))

    line("samples", lambda p, r, t: str(p.n_samples))
    line("duration of motion [s]", lambda p, r, t: f"{p.duration:.2f}")
    line("subsegments", lambda p, r, t: str(p.meta["n_subsegments"]))
    line("relocations", lambda p, r, t: str(p.meta["n_relocations"]))
    line("final rotation error [rad]", lambda p, r, t: f"{p.meta['final_rotation_error_rad']:.1e}")
    line("final contact error [rad]", lambda p, r, t: f"{p.meta['final_contact_error']:.1e}")
    for res in rows[names[0]][1].results:
        line(f"  {res.name}", lambda p, r, t, name=res.name: "n/a" if r.worst(name) is None else f"{r.worst(name):.4g}")
    line("checks", lambda p, r, t: "PASS" if r.passed else "FAIL")
    line("planning time [s]", lambda p, r, t: f"{t:.2f}")
    print(f"wrote {out}/<method>.json and figures in {out}/<method>/")
    return 0 if all(r.passed for _, r, _ in rows.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
