"""Issue 8: the fitted stratified planner on the Allegro hand (fingertip spheres, a hand-specific
policy, redundancy), end to end through the Plan, the checks, the CLI and the replay page."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hand_models.surfaces import Egg, OffsetSurface, Sphere, surface_from_dict
from stratopt.checks import DEFAULT_CHECK_OPTIONS, check_plan
from stratopt.errors import InvalidInputError, PlanFormatError
from stratopt.manipulation import plan_reorientation
from stratopt.manipulation.allegro import (
    ALLEGRO_CHECK_OPTIONS,
    ALLEGRO_GRASP_Q,
    allegro_sphere_task,
    grasp_report,
    pivot_axis,
    sphere_through_fingertips,
)
from stratopt.plan import Plan

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def setup():
    return allegro_sphere_task()


@pytest.fixture(scope="module")
def short_plans(setup):
    """10 deg about the thumb axis (2 subsegments, 6 relocations) with the null-space pull and without it."""
    s = allegro_sphere_task(angle_deg=10.0)
    return {k: plan_reorientation("fitted-stratified", check=False, **{**s.plan_kwargs(), "null_gain": k})
            for k in (1.0, 0.0)}


# ----------------------------------------------------------------------------- the example, end to end
def test_example_writes_a_plan_that_stratopt_check_passes(tmp_path):
    r = subprocess.run([sys.executable, "examples/allegro_reorient.py", "--out", str(tmp_path)], capture_output=True,
                       text=True, cwd=ROOT, timeout=600, check=False)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "all 8 applicable checks pass" in r.stdout
    plan = Plan.load(tmp_path / "plan.json")
    assert plan.hand_name == "allegro_right" and plan.tip_radius == pytest.approx(0.012)
    assert plan.task["check_options"] == ALLEGRO_CHECK_OPTIONS
    assert plan.meta["n_relocations"] == 18  # 6 subsegments x 3 fingers; the thumb is the pivot
    assert plan.meta["final_rotation_error_rad"] < 1e-12
    html = (tmp_path / "replay.html").read_text()
    assert html.count("<script") >= 1 and len(html) > 1_000_000  # the viewer and the Allegro meshes inline
    # the command line judges the file by the thresholds it carries
    c = subprocess.run([sys.executable, "-m", "stratopt", "check", str(tmp_path / "plan.json")], capture_output=True,
                       text=True, cwd=ROOT, timeout=600, check=False)
    assert c.returncode == 0, c.stdout + c.stderr
    assert "thresholds from the plan (task.check_options): friction = 0.5, sigma_min_threshold = 0.01" in c.stdout
    # and an explicit threshold still wins: the paper hand's sigma_min (unit links) fails in metres
    c = subprocess.run([sys.executable, "-m", "stratopt", "check", str(tmp_path / "plan.json"), "--sigma-min", "0.05",
                        "--only", "sigma_min"], capture_output=True, text=True, cwd=ROOT, timeout=600,
                       check=False)
    assert c.returncode == 1 and "FAILED: sigma_min" in c.stdout


# ----------------------------------------------------------------------------- the grasp
def test_grasp_holds_the_sphere_with_every_stance_of_the_pivot_gait(setup):
    hand, q = setup.hand, setup.q_start
    g = grasp_report(hand, q, setup.surface, setup.centre, axis=setup.task.axis, delta_deg=5.0, order=(1, 2, 3, 4))
    # each fingertip sphere touches the object: the centres are r + rho from the centre (round-off of the solve)
    assert np.abs(g.gap).max() < 1e-12
    assert 0.03 < setup.radius < 0.05
    # force closure with mu = 0.5 of the 4-finger grasp and of every 3-finger stance holding the thumb
    for label in ("S_1234", "S_124", "S_134", "S_234"):
        assert g.stance_quality[label] > 0.005, (label, g.stance_quality[label])
    # and after +-5 deg with the index, middle, ring relocating in turn (the thumb never lifts)
    for label in ("S_234+", "S_134+", "S_124+", "S_234-", "S_134-", "S_124-"):
        assert g.stance_quality[label] > 0.005, (label, g.stance_quality[label])
    # without the thumb the three fingers do not hold the sphere: why the thumb is the pivot
    assert g.stance_quality["S_123"] < 0
    assert g.clearance > 0.002 and g.finger_distance > 0.002
    assert g.sigma_min.min() > 0.02 and g.joint_margin.min() > 0.1


def test_pivot_axis_passes_through_the_thumb_contact(setup):
    a = pivot_axis(setup.hand, setup.q_start)
    tip = setup.hand.fingertip_positions(setup.q_start)[3]
    assert np.linalg.norm(np.cross(a, tip - setup.centre)) < 1e-12
    assert np.allclose(setup.task.axis, a, atol=1e-15)


def test_sphere_through_fingertips_recovers_a_known_sphere(allegro_hand):
    c, r = sphere_through_fingertips(allegro_hand, ALLEGRO_GRASP_Q)
    tips = allegro_hand.fingertip_positions(ALLEGRO_GRASP_Q)
    assert np.allclose(np.linalg.norm(tips - c, axis=1), r + 0.012, atol=1e-12)
    with pytest.raises(InvalidInputError, match="smaller than the fingertip radius"):
        sphere_through_fingertips(allegro_hand, ALLEGRO_GRASP_Q, tip_radius=1.0)


# ----------------------------------------------------------------------------- fingertip radius
def test_tip_radii_come_from_the_collision_spheres(allegro_hand, paper_hand):
    assert np.array_equal(allegro_hand.tip_radii, np.full(4, 0.012))
    assert allegro_hand.tip_radius == 0.012
    assert np.array_equal(paper_hand.tip_radii, np.zeros(4))  # its tip sphere is visual only


def test_offset_surface_is_the_base_plus_rho_along_the_normal(egg, rng):
    off = OffsetSurface(egg, 0.1)
    uv = np.column_stack([rng.uniform(-1.2, 1.2, 20), rng.uniform(-np.pi, np.pi, 20)])
    c, n = egg.point(uv[:, 0], uv[:, 1]), egg.normal(uv[:, 0], uv[:, 1])
    assert np.abs(off.point(uv[:, 0], uv[:, 1]) - (c + 0.1 * n)).max() < 1e-14
    assert np.abs(off.normal(uv[:, 0], uv[:, 1]) - n).max() < 1e-12
    # fitted z on the offset surface is the gap above the base: z = 0.05 is 0.15 from the egg
    p = c + 0.15 * n
    assert np.abs(off.project(p)[:, 2] - 0.05).max() < 1e-12
    assert np.abs(off.implicit_value(p) - 0.05).max() < 1e-12
    assert surface_from_dict(off.to_dict()) == off and hash(surface_from_dict(off.to_dict())) == hash(off)
    s = OffsetSurface(Sphere(0.04), 0.012)
    assert s.implicit_value(np.array([0.0, 0.0, 0.06])) == pytest.approx(0.008, abs=1e-15)
    with pytest.raises(InvalidInputError, match="offset must be finite and >= 0"):
        OffsetSurface(Egg(), -0.1)


def test_checks_measure_contacts_against_the_physical_sphere(short_plans):
    plan = short_plans[1.0]
    ok = check_plan(plan, checks=["contact_on_surface", "free_tip_outside"])
    assert ok.passed and ok.worst("contact_on_surface") < 1e-12
    assert ok.worst("free_tip_outside") == pytest.approx(0.01, abs=1e-12)  # the lift: sphere 1 cm above the object
    # a plan that forgets its fingertip radius: the centres are 12 mm above the surface
    bad = check_plan(plan.with_(tip_radius=0.0), checks=["contact_on_surface"])
    assert not bad.passed and bad.worst("contact_on_surface") == pytest.approx(0.012, abs=1e-12)


def test_old_plan_files_load_with_point_contacts(short_plans, tmp_path):
    d = short_plans[1.0].to_dict()
    del d["tip_radius"]
    p = Plan.from_dict(d)
    assert p.tip_radius == 0.0
    with pytest.raises(PlanFormatError, match="tip_radius"):
        Plan.from_dict({**d, "tip_radius": -1.0})


def test_plan_check_options_fill_in_what_the_caller_leaves_unset(short_plans):
    plan = short_plans[1.0]
    rep = check_plan(plan, checks=["sigma_min"])
    assert rep.parameters["sigma_min_threshold"] == ALLEGRO_CHECK_OPTIONS["sigma_min_threshold"]
    assert rep.parameters["from_plan"] == ["friction", "sigma_min_threshold"]
    assert check_plan(plan, checks=["sigma_min"], sigma_min_threshold=0.05).parameters["from_plan"] == ["friction"]
    plain = plan.with_(task={k: v for k, v in plan.task.items() if k != "check_options"})
    assert check_plan(plain, checks=["sigma_min"]).parameters["sigma_min_threshold"] == \
        DEFAULT_CHECK_OPTIONS["sigma_min_threshold"]
    with pytest.raises(PlanFormatError, match="unknown keys"):
        check_plan(plan.with_(task={**plan.task, "check_options": {"sigma": 0.0}}))


# ----------------------------------------------------------------------------- redundancy
def test_null_space_term_is_the_documented_one(setup, rng):
    """q_dot_i = J_i^+ v_i + N_i k (q_ref - q)_i, N_i = I - J_i^+ J_i: the tip velocity is exact and the
    null-space part is the projected pull (tolerance: round-off of a 3x4 pseudo-inverse, 1e-12)."""
    hand, q = setup.hand, setup.q_start
    q_ref = q + rng.normal(0, 0.2, q.size)
    v = rng.normal(0, 0.05, (4, 3))
    k = 1.0
    qd = hand.joint_rates_from_tip_velocities(q, v, q_null_rate=k * (q_ref - q))
    for f, J, vi in zip(hand.fingers, hand.fingertip_jacobians(q), v):
        Jp = np.linalg.pinv(J)
        N = np.eye(4) - Jp @ J
        assert np.abs(J @ qd[f.idx_v] - vi).max() < 1e-12
        assert np.abs(N @ qd[f.idx_v] - N @ (k * (q_ref - q)[f.idx_q])).max() < 1e-12
        assert np.abs(qd[f.idx_v] - (Jp @ vi + N @ (k * (q_ref - q)[f.idx_q]))).max() < 1e-12


def test_null_space_pull_keeps_the_fingers_near_the_grasp_posture(short_plans, setup):
    """With k = 0 (minimum-norm rates) the self-motion coordinate drifts; the documented pull toward the
    grasp posture keeps it smaller at every relocation's end and within the URDF limits."""
    drift = {}
    for k, plan in short_plans.items():
        hand = setup.hand
        worst = 0.0
        for q in plan.q:
            for f, J in zip(hand.fingers, hand.fingertip_jacobians(q)):
                n = np.linalg.svd(J)[2][-1]  # unit null-space direction of the 3x4 Jacobian
                worst = max(worst, abs(n @ (q[f.idx_q] - setup.q_start[f.idx_q])))
        drift[k] = worst
        rep = check_plan(plan, checks=["joint_limits"])
        assert rep.passed and rep.worst("joint_limits") > 0.1
    assert drift[1.0] < drift[0.0]
    assert plan.task["redundancy"]["null_target"] == "start"


def test_the_thumb_is_the_pivot(short_plans, setup):
    """The thumb's contact is on the rotation axis: after every subsegment it is where it was, so the
    thumb never relocates (its flows have zero length), and the other fingers relocate in turn."""
    plan = short_plans[1.0]
    assert plan.in_contact[:, 3].all()
    assert [s["finger"] for s in plan.segments if s["kind"] == "lower"] == [1, 2, 3] * 2
    assert {s for s in plan.stratum} == {"S_1234", "S_234", "S_134", "S_124"}
