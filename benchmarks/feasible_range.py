"""Feasible range of the default reorientation: which check fails first as the angle grows.

For each method and each angle about [1, 1, 1] (default task otherwise), plan without
the built-in check, run every check, and record each check's worst value relative to
its threshold.  Prints a table and writes a figure of the margins against the angle
(``docs/img/feasible_range.png`` by default).

    python benchmarks/feasible_range.py [--angles 10 60 2.5] [--out docs/img/feasible_range.png]
"""

from __future__ import annotations

import argparse
import io
import json

import numpy as np


def scan(method: str, angles, **task_kwargs):
    from stratopt.checks import check_plan
    from stratopt.errors import InfeasibleTaskError
    from stratopt.manipulation import ReorientationTask, plan_reorientation

    rows = []
    for a in angles:
        try:
            plan = plan_reorientation(method, ReorientationTask(angle_deg=float(a), **task_kwargs), check=False)
        except InfeasibleTaskError as err:
            rows.append({"angle": float(a), "planned": False, "reason": str(err)})
            continue
        rep = check_plan(plan)
        margins = {}
        for r in rep.results:
            if r.worst is None or not r.applicable:
                continue
            margin = (r.worst - r.threshold) if r.comparison == ">=" else (r.threshold - r.worst)
            margins[r.name] = margin
        rows.append({"angle": float(a), "planned": True, "passed": rep.passed, "failed": list(rep.failed),
                     "margins": margins})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--angles", type=float, nargs=3, default=[10.0, 50.0, 2.5], metavar=("FROM", "TO", "STEP"))
    ap.add_argument("--out", default="docs/img/feasible_range.png")
    ap.add_argument("--json", default=None, help="also write the raw table as JSON")
    args = ap.parse_args()
    angles = np.arange(args.angles[0], args.angles[1] + 1e-9, args.angles[2])
    results = {m: scan(m, angles) for m in ("fitted-stratified", "semi-stratified")}

    for m, rows in results.items():
        print(f"\n{m}")
        last_ok = None
        for r in rows:
            if not r["planned"]:
                print(f"  {r['angle']:5.1f} deg  not planned: {r['reason'][:110]}")
                continue
            status = "PASS" if r["passed"] else "FAIL " + ",".join(r["failed"])
            lc = r["margins"].get("link_clearance", float("nan"))
            sm = r["margins"].get("sigma_min", float("nan"))
            print(f"  {r['angle']:5.1f} deg  {status:<28} clearance {lc:+.4f}  sigma_min-0.05 {sm:+.4f}")
            if r["passed"]:
                last_ok = r["angle"]
        print(f"  largest angle with every check passing: {last_ok}")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from stratopt.io import write_bytes_atomic

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    for ax, (m, rows) in zip(axes, results.items()):
        names = sorted({n for r in rows if r["planned"] for n in r["margins"]} - {"contact_drift", "contact_on_surface"})
        for n in names:
            xs = [r["angle"] for r in rows if r["planned"] and n in r["margins"]]
            ys = [r["margins"][n] for r in rows if r["planned"] and n in r["margins"]]
            ax.plot(xs, ys, marker="o", ms=3, label=n)
        bad = [r["angle"] for r in rows if not r["planned"] or not r["passed"]]
        if bad:
            ax.axvspan(min(bad) - 1.25, angles[-1] + 1.25, color="red", alpha=0.08, label="a check fails")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(m)
        ax.set_xlabel("rotation about [1, 1, 1] [deg]")
        ax.set_ylim(-0.1, 0.75)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("worst value - threshold (>= 0 passes)")
    axes[1].legend(fontsize=8, loc="upper right")
    fig.suptitle("Feasible range of the default task (2 deg subsegments, elbow-down, thin links)")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_bytes_atomic(args.out, buf.getvalue())
    print(f"\nwrote {args.out}")
    if args.json:
        write_bytes_atomic(args.json, json.dumps(results, indent=1).encode())


if __name__ == "__main__":
    main()
