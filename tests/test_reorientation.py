"""Reorienting the egg (issue 5): subsegments, eq. (35), relocations, joint trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from hand_models import Egg
from stratopt.errors import InfeasibleTaskError, InvalidInputError
from stratopt.grasp import diagonal_contacts
from stratopt.kinematics.fitted_map import joint_rates_fitted, object2palm
from stratopt.kinematics.so3 import axis_angle, rotation_angle_between
from stratopt.manipulation import (
    PaperQuadrantPolicy,
    ReorientationTask,
    generate_subsegments,
    plan_reorientation,
    subsegment_flows,
)

TASK = ReorientationTask(angle_deg=12.0, max_segment_deg=3.0)


@pytest.fixture(scope="module")
def fitted_plan():
    return plan_reorientation("fitted-stratified", TASK, check=False)


@pytest.fixture(scope="module")
def semi_plan():
    return plan_reorientation("semi-stratified", TASK, check=False)


def test_quadrant_exit_angles_fact():
    """Rotating about [1, 1, 1] with glued contacts, fingers 2 and 3 leave their quadrants at 60 deg, 1 and 4 at 120 deg."""
    egg, pol = Egg(), PaperQuadrantPolicy()
    C = diagonal_contacts(egg)

    def margin(phi, i):
        return pol.region_margin(object2palm(egg, axis_angle([1, 1, 1], phi), np.zeros(3), C))[i]

    exits = []
    for i in range(4):
        grid = np.radians(np.arange(1.0, 180.0, 1.0))
        k = next(j for j, g in enumerate(grid) if margin(g, i) < 0)
        exits.append(math.degrees(brentq(lambda p: margin(p, i), grid[k - 1], grid[k], xtol=1e-12)))
    np.testing.assert_allclose(exits, [120.0, 60.0, 60.0, 120.0], atol=1e-5)


def test_subsegments_snap_before_leaving_quadrant():
    egg, pol = Egg(), PaperQuadrantPolicy()
    task = ReorientationTask(angle_deg=70.0, max_segment_deg=90.0, region_margin=0.02)
    segs = generate_subsegments(task, egg, pol)
    # the first snap comes before finger 2/3 reach their boundary at 60 deg
    assert 45.0 < math.degrees(segs[0].phi_end) < 60.0
    for s in segs:  # glued contacts stay inside at the snap; the next contacts are on x = +-y
        tips = object2palm(egg, s.R_end, np.zeros(3), s.contacts_start)
        assert np.all(pol.region_margin(tips) >= task.region_margin)
        new = object2palm(egg, s.R_end, np.zeros(3), s.contacts_end)
        np.testing.assert_allclose(np.abs(new[:, 0]), np.abs(new[:, 1]), atol=1e-12)
        np.testing.assert_allclose(new[:, 2], 0.0, atol=1e-12)
    assert math.degrees(segs[-1].phi_end) == pytest.approx(70.0)
    small = generate_subsegments(ReorientationTask(angle_deg=10.0, max_segment_deg=3.0), egg, pol)
    np.testing.assert_allclose(np.degrees([s.phi_end for s in small]), [3, 6, 9, 10], atol=1e-9)


def test_eq35_shape_one_input_at_a_time(fitted_plan):
    """Per subsegment: w_o1, w_o2, w_o3 in S_1234, then per finger z_i (lift), u_i, v_i, z_i (lower)."""
    segs = fitted_plan.segments
    by_sub: dict[int, list] = {}
    for s in segs:
        by_sub.setdefault(s["subsegment"], []).append(s)
    assert len(by_sub) == 4
    for phases in by_sub.values():
        names = [p["active_input"] for p in phases]
        assert names[:3] == ["w_o1", "w_o2", "w_o3"]
        assert all(p["stratum"] == "S_1234" for p in phases[:3])
        rest = names[3:]
        expected = []
        for i in range(1, 5):
            expected += [f"z_{i}", f"u_{i}", f"v_{i}", f"z_{i}"]
        # a zero-length flow (e.g. u_i when u does not change) may be omitted
        it = iter(expected)
        assert all(any(n == e for e in it) for n in rest)
        strata = {p["active_input"][-1]: p["stratum"] for p in phases[3:]}
        assert strata == {"1": "S_234", "2": "S_134", "3": "S_124", "4": "S_123"}


def test_planner_vs_forward_simulation_of_the_fitted_system():
    """The flows of Algorithm 1 on Sigma_fitted, simulated with the true fields, reach x_F."""
    from stratopt.strata.models import fitted_system

    seg = generate_subsegments(TASK, Egg(), PaperQuadrantPolicy())[1]
    flows, x_I, x_F = subsegment_flows(seg, 4, np.zeros(3), lift=0.1)
    sys = fitted_system(4)
    x = np.asarray(x_I, dtype=float)
    for step in flows.steps:  # constant fields: the flow is x + t g (closed form)
        x = x + step.duration * sys.stratum_system(step.stratum).field_matrix(x)[
            :, sys.stratum_system(step.stratum).field_names.index(step.field_name)]
    np.testing.assert_allclose(x, x_F, atol=1e-12)


@pytest.mark.parametrize("which", ["fitted", "semi"])
def test_final_errors_and_contacts_exact(which, fitted_plan, semi_plan, paper_hand):
    plan = fitted_plan if which == "fitted" else semi_plan
    assert plan.meta["final_rotation_error_rad"] < 1e-8
    assert plan.meta["final_contact_error"] < 1e-8
    R_goal = axis_angle([1, 1, 1], math.radians(12.0))
    assert rotation_angle_between(plan.object_rotation[-1], R_goal) < 1e-8
    egg = Egg()
    # recompute with Pinocchio: every fingertip in contact stays at its contact point
    worst = 0.0
    for i in range(1, 5):
        for a, b in plan.contact_intervals(i):
            ref = plan.object_rotation[a].T @ paper_hand.fingertip_positions(plan.q[a])[i - 1]
            assert abs(egg.implicit_value(ref)) < 1e-9
            for k in range(a, b + 1):
                p = plan.object_rotation[k].T @ paper_hand.fingertip_positions(plan.q[k])[i - 1]
                worst = max(worst, float(np.linalg.norm(p - ref)))
    assert worst < 1e-9


@pytest.mark.parametrize("which", ["fitted", "semi"])
def test_joint_trajectory_continuous_and_decoupled(which, fitted_plan, semi_plan, paper_hand):
    plan = fitted_plan if which == "fitted" else semi_plan
    dq = np.abs(np.diff(plan.q, axis=0))
    assert dq.max() < 0.1  # no IK branch switch: steps of 1/100 s move joints by < 0.1 rad
    for seg in plan.segments:
        if seg["finger"] is None:
            continue
        k0 = int(np.searchsorted(plan.times, seg["t_start"]))
        k1 = int(np.searchsorted(plan.times, seg["t_end"]))
        others = np.delete(np.arange(12), paper_hand.finger(seg["finger"]).idx_q)
        # while a finger relocates, the joints of the other fingers do not change (Fig. 12)
        assert np.array_equal(plan.q[k0:k1 + 1][:, others], np.repeat(plan.q[k0:k0 + 1][:, others], k1 - k0 + 1, 0))


def test_object_flows_follow_eq30(fitted_plan, paper_hand):
    """Finite-difference joint rates during an object flow equal eq. (30)."""
    egg = Egg()
    seg = next(s for s in fitted_plan.segments if s["active_input"] == "w_o2")
    ks = np.nonzero((fitted_plan.times > seg["t_start"]) & (fitted_plan.times < seg["t_end"]))[0]
    k = int(ks[len(ks) // 2])
    t = fitted_plan.times
    qd_fd = (fitted_plan.q[k + 1] - fitted_plan.q[k - 1]) / (t[k + 1] - t[k - 1])
    R = fitted_plan.object_rotation
    W = (R[k + 1] - R[k - 1]) / (t[k + 1] - t[k - 1]) @ R[k].T
    w = np.array([W[2, 1], W[0, 2], W[1, 0]])
    qd = joint_rates_fitted(paper_hand, fitted_plan.q[k], egg, R[k], np.zeros(3), fitted_plan.fitted[k, :, :],
                            np.zeros(3), w)
    # central differences over 2 dt = 0.02 s: O(dt^2) ~ 1e-4 relative; 1e-3 absolute at rates ~1 rad/s
    np.testing.assert_allclose(qd_fd, qd, atol=1e-3)
    assert np.abs(w - [0, np.sign(w[1]) * abs(w[1]), 0]).max() < 1e-3  # a rotation about palm y only


def test_semi_stratified_straight_relocation_geometry(semi_plan, paper_hand):
    egg = Egg()
    segs = [s for s in semi_plan.segments if s["finger"] == 1 and s["subsegment"] == 0]
    assert [s["kind"] for s in segs] == ["lift", "move", "lower"]
    pts = []
    for s in segs:
        k0 = int(np.searchsorted(semi_plan.times, s["t_start"]))
        k1 = int(np.searchsorted(semi_plan.times, s["t_end"]))
        path = semi_plan.fingertips_palm[k0:k1 + 1, 0]
        d = path[-1] - path[0]
        # straight: every sample on the chord
        off = np.linalg.norm(np.cross(path - path[0], d / np.linalg.norm(d)), axis=1)
        assert off.max() < 1e-9
        pts.append((path[0], path[-1]))
    # lift and descent run along the surface normal
    R = semi_plan.object_rotation[int(np.searchsorted(semi_plan.times, segs[0]["t_start"]))]
    for (a, b), contact in ((pts[0], pts[0][0]), (pts[2], pts[2][1])):
        uvz = egg.project(R.T @ contact)
        n = R @ egg.normal(uvz[0], uvz[1])
        u = (b - a) / np.linalg.norm(b - a)
        assert abs(abs(u @ n) - 1.0) < 1e-9


def test_semi_constant_distance_keeps_height():
    plan = plan_reorientation("semi-stratified", ReorientationTask(angle_deg=3.0), relocation="constant-distance",
                              check=False)
    moves = [s for s in plan.segments if s["kind"] == "move"]
    egg = Egg()
    for s in moves:
        k0 = int(np.searchsorted(plan.times, s["t_start"]))
        k1 = int(np.searchsorted(plan.times, s["t_end"]))
        i = s["finger"]
        for k in range(k0, k1 + 1):
            z = egg.project(plan.object_rotation[k].T @ plan.fingertips_palm[k, i - 1], guess=plan.fitted[k, i - 1])[2]
            assert z == pytest.approx(ReorientationTask().lift, abs=1e-9)


def test_fitted_stratified_reaches_target_contacts():
    target = [(0.05, math.pi / 4 + 0.06), (-0.04, -math.pi / 4 - 0.05), (0.03, 3 * math.pi / 4), (0.0, -3 * math.pi / 4 + 0.04)]
    task = ReorientationTask(angle_deg=3.0, max_segment_deg=3.0, target_contacts=tuple(target))
    plan = plan_reorientation("fitted-stratified", task, check=False)
    got = plan.fitted[-1, :, :2]
    np.testing.assert_allclose(got[:, 0], [t[0] for t in target], atol=1e-9)
    np.testing.assert_allclose(np.remainder(got[:, 1] - [t[1] for t in target] + math.pi, 2 * math.pi) - math.pi, 0,
                               atol=1e-9)
    assert plan.meta["final_contact_error"] < 1e-8


def test_bad_task_input():
    with pytest.raises(InvalidInputError, match="nonzero"):
        ReorientationTask(axis=(0, 0, 0))
    with pytest.raises(InvalidInputError, match="finite"):
        ReorientationTask(angle_deg=float("nan"))
    with pytest.raises(InvalidInputError, match="max_segment_deg"):
        ReorientationTask(max_segment_deg=0)
    with pytest.raises(InvalidInputError, match="unknown method"):
        plan_reorientation("rolling")
    with pytest.raises(InvalidInputError, match="unknown relocation"):
        plan_reorientation("semi-stratified", relocation="teleport")


def test_infeasible_request_is_refused():
    with pytest.raises(InfeasibleTaskError) as info:
        plan_reorientation("fitted-stratified", ReorientationTask(angle_deg=100.0, max_segment_deg=5.0), check=False)
    # one readable line: the request as the user wrote it, not NumPy reprs
    msg = str(info.value)
    assert "\n" not in msg and "np.float64" not in msg
    assert msg.startswith("100 deg about [0.5774, 0.5774, 0.5774] is infeasible with fitted-stratified: ")
