"""``stratopt demo``: the default job, end to end on the defaults.

Today: build the paper's hand from its generated URDF, find the x = +-y, z = 0
contacts on the egg of eq. (1), enumerate every IK branch of every finger, choose
the elbow-up grasp, check it two ways (Pinocchio FK vs the fitted map, eq. 29) and
write ``hand.urdf`` and ``grasp.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from stratopt.errors import InvalidInputError


def add_parser(sub) -> None:
    """Register ``stratopt demo``."""
    p = sub.add_parser("demo", help="run the default job (paper hand, egg, initial grasp) and write its files")
    p.add_argument("--out", metavar="DIR", default="stratopt_demo", help="output directory (default: ./stratopt_demo)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the demo and print a summary."""
    from hand_models import Egg, paper_hand_urdf
    from stratopt.grasp import diagonal_contacts, solve_grasp
    from stratopt.io import write_text_atomic
    from stratopt.kinematics.fitted_map import object2palm, palm2object
    from stratopt.kinematics.hand import Hand

    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {str(out)!r} exists and is not a directory")
    t0 = time.perf_counter()
    print("[1/4] generating the paper hand URDF and loading it in Pinocchio ...", flush=True)
    urdf = paper_hand_urdf()
    hand = Hand.from_urdf_string(urdf, [f"finger{i}_tip" for i in range(1, 5)], name="paper")
    egg = Egg()
    print("[2/4] contacts: the egg (eq. 1) on the lines x = +-y in z = 0 ...", flush=True)
    contacts = diagonal_contacts(egg)
    print("[3/4] inverse kinematics: every branch of every finger ...", flush=True)
    grasp = solve_grasp(hand, egg, contacts, posture="elbow_up")
    print("[4/4] checking the grasp two ways (Pinocchio FK vs eq. 29) ...", flush=True)
    eye, zero = np.eye(3), np.zeros(3)
    fitted_back = palm2object(egg, eye, zero, grasp.fingertips_palm)
    roundtrip = float(np.abs(object2palm(egg, eye, zero, fitted_back) - grasp.fingertips_palm).max())
    elapsed = time.perf_counter() - t0

    print()
    print(hand.describe())
    print()
    hdr = f"{'finger':>6} {'contact (palm) x y z':>28} {'u,v [deg]':>16} {'branches':>8} {'q [deg] (chosen)':>28} {'sigma_min':>9}"
    print(hdr)
    print("-" * len(hdr))
    for f in hand.fingers:
        k = f.index - 1
        p = grasp.fingertips_palm[k]
        uv = np.degrees(grasp.contacts[k, :2])
        qd = np.degrees(grasp.q[f.idx_q])
        print(f"{f.index:>6} {p[0]:>9.5f} {p[1]:>9.5f} {p[2]:>8.1e} {uv[0]:>7.2f},{uv[1]:>8.2f} "
              f"{len(grasp.branches[k]):>8} {qd[0]:>9.2f}{qd[1]:>9.2f}{qd[2]:>10.2f} {grasp.sigma_min[k]:>9.4f}")
    print()
    print(f"contact error (FK vs contact)   : {grasp.contact_error:.2e}")
    print(f"fitted-map round trip (eq. 29)  : {roundtrip:.2e}")
    print(f"smallest joint-limit margin     : {np.degrees(grasp.joint_margin.min()):.2f} deg")
    print(f"wall time                       : {elapsed:.2f} s")

    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "hand.urdf", urdf)
    record = {
        "hand": "paper",
        "surface": egg.to_dict(),
        "fingertip_frames": list(hand.fingertip_frames),
        "q": grasp.q.tolist(),
        "contacts_uvz": grasp.contacts.tolist(),
        "fingertips_palm": grasp.fingertips_palm.tolist(),
        "sigma_min": grasp.sigma_min.tolist(),
        "ik_branches": [[b.tolist() for b in br] for br in grasp.branches],
        "chosen_branch": list(grasp.chosen),
    }
    write_text_atomic(out / "grasp.json", json.dumps(record, indent=2) + "\n")
    print(f"\nwrote {out / 'hand.urdf'} and {out / 'grasp.json'}")
    return 0
