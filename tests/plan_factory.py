"""A small, valid Plan built from the foundations API only (no planner).

The object turns about ``axis`` by ``angle_deg`` with all four fingers glued
(stratum S_1234, active input ``w_o``), then finger 1 is relocated straight up along
the normal by ``lift``, across and down to a new contact (stratum S_234).  Joint
angles come from IK continuation with Pinocchio, so every check should pass; tests
break it on purpose to see each check fail.
"""

from __future__ import annotations

import math

import numpy as np

from hand_models import Egg, paper_hand_urdf
from stratopt.grasp import diagonal_contacts, solve_grasp
from stratopt.kinematics.fitted_map import object2palm
from stratopt.kinematics.hand import Hand
from stratopt.kinematics.so3 import axis_angle as _rot
from stratopt.plan import Plan


def make_plan(angle_deg: float = 6.0, axis=(1.0, 1.0, 1.0), lift: float = 0.15, n_rot: int = 30,
              n_reloc: int = 30, du: float = 0.0, dv: float = 0.08, posture: str = "elbow_down",
              **urdf_kwargs) -> Plan:
    """``posture`` is the initial grasp's; ``urdf_kwargs`` go to :func:`paper_hand_urdf` (e.g. link_radius)."""
    urdf = paper_hand_urdf(**urdf_kwargs)
    hand = Hand.from_urdf_string(urdf, [f"finger{i}_tip" for i in range(1, 5)], name="paper")
    egg = Egg()
    contacts = diagonal_contacts(egg)
    q = solve_grasp(hand, egg, contacts, posture=posture).q
    rows = []  # (t, q, R, in_contact, fitted, active, stratum)
    t = 0.0
    dt = 0.01
    for k in range(n_rot + 1):
        R = _rot(axis, math.radians(angle_deg) * k / n_rot)
        tips = object2palm(egg, R, np.zeros(3), contacts)
        for i in range(1, 5):
            q = hand.solve_finger_ik(i, tips[i - 1], q)
        rows.append((t, q.copy(), R, [True] * 4, contacts.copy(), "w_o", "S_1234"))
        t += dt
    R = rows[-1][2]
    start = contacts[0].copy()
    goal = start + np.array([du, dv, 0.0])
    # lift along the normal, move at constant height, lower (the fitted path of eq. 35)
    path = []
    for s in np.linspace(0, 1, n_reloc)[1:]:
        path.append((start + np.array([0, 0, lift * s]), "z_1"))
    for s in np.linspace(0, 1, n_reloc)[1:]:
        path.append((start + (goal - start) * s + np.array([0, 0, lift]), "v_1"))
    for s in np.linspace(0, 1, n_reloc)[1:]:
        path.append((goal + np.array([0, 0, lift * (1 - s)]), "z_1"))
    fitted = contacts.copy()
    for k, (uvz, active) in enumerate(path):
        fitted = fitted.copy()
        fitted[0] = uvz
        tip = object2palm(egg, R, np.zeros(3), uvz)
        q = hand.solve_finger_ik(1, tip, q)
        last = k == len(path) - 1
        rows.append((t, q.copy(), R, [last, True, True, True], fitted, active, "S_1234" if last else "S_234"))
        t += dt
    T = len(rows)
    qs = np.array([r[1] for r in rows])
    Rs = np.array([r[2] for r in rows])
    fitted_all = np.array([r[4] for r in rows])
    tips = np.array([hand.fingertip_positions(qk) for qk in qs])
    return Plan(
        method="test-factory",
        times=np.array([r[0] for r in rows]),
        q=qs,
        object_position=np.zeros((T, 3)),
        object_rotation=Rs,
        surface=egg.to_dict(),
        in_contact=np.array([r[3] for r in rows]),
        fitted=fitted_all,
        fingertips_palm=tips,
        active_input=[r[5] for r in rows],
        stratum=[r[6] for r in rows],
        segments=[
            {"index": 0, "kind": "object", "t_start": 0.0, "t_end": rows[n_rot][0], "stratum": "S_1234",
             "finger": None, "subsegment": 0, "active_input": "w_o"},
            {"index": 1, "kind": "relocation", "t_start": rows[n_rot + 1][0], "t_end": rows[-1][0],
             "stratum": "S_234", "finger": 1, "subsegment": 0, "active_input": "z_1,v_1,z_1"},
        ],
        hand_urdf=urdf,
        fingertip_frames=list(hand.fingertip_frames),
        hand_name="paper",
        task={"axis": list(axis), "angle_deg": angle_deg},
    )
