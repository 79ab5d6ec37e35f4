"""Planning time of the two reorientation methods (issue 5), with a baseline in the same process.

Prints, for each method and angle: the median wall time of ``plan_reorientation``
(without and with the checks), the number of samples, subsegments and relocations,
and the final rotation and contact errors.  The baseline row is the cost of the
initial grasp alone (IK of all branches), so the ratio says what planning adds.
Then the cost of ``check_plan`` on each plan: the median over the repeats of its
total and of the two clearance checks (``report.timings``, wall clock), with the
number of coal queries of finger clearance.

    python benchmarks/bench_reorientation.py [--repeats 3] [--angles 30 60]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--angles", type=float, nargs="+", default=[30.0])
    args = ap.parse_args()

    from hand_models import Egg
    from stratopt.checks import check_plan
    from stratopt.errors import InfeasibleTaskError
    from stratopt.grasp import diagonal_contacts, solve_grasp
    from stratopt.kinematics.hand import Hand
    from stratopt.manipulation import ReorientationTask, plan_reorientation

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    hand, egg = Hand.paper(), Egg()
    plan_reorientation("fitted-stratified", ReorientationTask(angle_deg=3.0), check=False)  # warm caches

    base = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        solve_grasp(hand, egg, diagonal_contacts(egg))
        base.append(time.perf_counter() - t)
    t_base = statistics.median(base)
    print(f"baseline (initial grasp, all IK branches): {t_base:.3f} s")
    hdr = f"{'method':<18} {'angle':>6} {'plan [s]':>9} {'+checks [s]':>11} {'x base':>7} {'samples':>8} {'subseg':>6} {'reloc':>6} {'rot err':>9} {'contact err':>11}"
    print(hdr)
    print("-" * len(hdr))
    checked = []
    for angle in args.angles:
        for method in ("fitted-stratified", "semi-stratified"):
            times, times_c, plan = [], [], None
            try:
                for _ in range(args.repeats):
                    t = time.perf_counter()
                    plan = plan_reorientation(method, ReorientationTask(angle_deg=angle), check=False)
                    times.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    plan_reorientation(method, ReorientationTask(angle_deg=angle), check=True)
                    times_c.append(time.perf_counter() - t)
            except InfeasibleTaskError as err:
                print(f"{method:<18} {angle:>6.1f}  infeasible: {err}")
                continue
            tp, tc = statistics.median(times), statistics.median(times_c)
            m = plan.meta
            print(f"{method:<18} {angle:>6.1f} {tp:>9.3f} {tc:>11.3f} {tp / t_base:>7.1f} {plan.n_samples:>8d} "
                  f"{m['n_subsegments']:>6d} {m['n_relocations']:>6d} {m['final_rotation_error_rad']:>9.1e} "
                  f"{m['final_contact_error']:>11.1e}")
            checked.append((method, angle, plan))

    print()
    hdr = (f"{'check_plan on':<18} {'angle':>6} {'total [s]':>9} {'link_clear [s]':>14} {'finger_clear [s]':>16} "
           f"{'queries':>8} {'worst finger distance':>22}")
    print(hdr)
    print("-" * len(hdr))
    for method, angle, plan in checked:
        reports = [check_plan(plan) for _ in range(args.repeats)]
        med = {k: statistics.median(r.timings[k] for r in reports) for k in ("total", "link_clearance",
                                                                               "finger_clearance")}
        fc = reports[0]["finger_clearance"]
        print(f"{method:<18} {angle:>6.1f} {med['total']:>9.3f} {med['link_clearance']:>14.3f} "
              f"{med['finger_clearance']:>16.3f} {fc.extra['n_queries']:>8d} {fc.worst:>22.4f}")


if __name__ == "__main__":
    main()
