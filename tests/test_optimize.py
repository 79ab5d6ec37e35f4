"""Trajectory optimisation warm-started by the stratified plan (issue 6).

The small task: 5 deg about [1, 1, 1] in two 2.5-deg subsegments (fitted stratified,
10 phases, 8 relocations) on the default hand and grasp (elbow-down, 0.005-radius links,
docs/reorientation.md), whose plan passes every check, so the re-check of the optimised
plan is meaningful.  ``knots=3`` keeps each IPOPT solve near one second.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from stratopt.checks import check_plan
from stratopt.errors import InvalidInputError, SolverError
from stratopt.kinematics.fitted_map import object2palm
from stratopt.kinematics.hand import Hand
from stratopt.kinematics.symbolic import SymbolicHand
from stratopt.manipulation import PaperQuadrantPolicy, ReorientationTask, plan_reorientation
from stratopt.optimize import (
    Schedule,
    Transcription,
    TranscriptionOptions,
    cold_start,
    optimize_plan,
    solver_record_keys,
    warm_start,
)
from stratopt.optimize.geometry import clearance_function, link_points, singularity_function
from stratopt.optimize.solve import _solve

SMALL_TASK = ReorientationTask(angle_deg=5.0, max_segment_deg=2.5)
KNOTS = 3
# IPOPT stops at constr_viol_tol = 1e-9 on the CasADi model; the same quantities recomputed
# with Pinocchio agree with it to ~1e-13, so 1e-8 leaves a decade of room and no more.
SOLUTION_TOL = 1e-8


@pytest.fixture(scope="module")
def plan():
    return plan_reorientation("fitted-stratified", SMALL_TASK, check=False)


@pytest.fixture(scope="module")
def warm(plan):
    return optimize_plan(plan, start="warm", knots=KNOTS)


@pytest.fixture(scope="module")
def transcription(plan):
    return Transcription(plan, TranscriptionOptions(knots_per_phase=KNOTS))


# ----------------------------------------------------------------- schedule
def test_schedule_follows_the_contact_schedule(plan, transcription):
    sch = transcription.schedule
    C = plan.in_contact
    kinds = [ph.kind for ph in sch.phases]
    # per subsegment: the object phase, then finger 1..4 relocated one at a time (eq. 35)
    assert kinds == (["object"] + ["relocate"] * 4) * 2
    assert [ph.free for ph in sch.phases if ph.kind == "relocate"] == [(1,), (2,), (3,), (4,)] * 2
    for ph in sch.phases:
        assert C[ph.k_start].all() and C[ph.k_end].all()  # phases start and end in a grasp
        inner = C[ph.k_start + 1:ph.k_end]
        free = [i - 1 for i in ph.free]
        assert not inner[:, free].any() and np.delete(inner, free, axis=1).all()
        assert ph.k_start in sch.knots and ph.k_end in sch.knots
    # every flow boundary of the plan is a knot, and contact_of agrees with in_contact
    for s in plan.segments:
        assert int(np.argmin(np.abs(plan.times - s["t_end"]))) in sch.knots
    np.testing.assert_array_equal(sch.contact_of >= 0, C[sch.knots])
    # a contact interval per finger and grasp: 1 start grasp + 2 relocations per finger
    assert [sum(ci.finger == i for ci in sch.intervals) for i in range(1, 5)] == [3, 3, 3, 3]


def test_schedule_rejects_a_plan_that_does_not_start_in_a_grasp(plan):
    bad = plan.with_(in_contact=np.vstack([np.zeros((1, 4), dtype=bool), plan.in_contact[1:]]))
    with pytest.raises(InvalidInputError, match="start with every finger in contact"):
        Schedule.from_plan(bad)
    with pytest.raises(InvalidInputError, match="knots_per_phase"):
        Schedule.from_plan(plan, 0)


# ------------------------------------------------------------ initial guesses
def test_cold_start_is_linear_interpolation_between_phase_end_states(plan, transcription):
    tr = transcription
    cold = cold_start(tr)
    t = plan.times
    for j, k in enumerate(tr.schedule.knots):
        ph = next(p for p in tr.schedule.phases if p.k_start <= k <= p.k_end)
        s = (t[k] - t[ph.k_start]) / (t[ph.k_end] - t[ph.k_start])
        expect = (1 - s) * plan.q[ph.k_start] + s * plan.q[ph.k_end]
        np.testing.assert_allclose(cold["Q"][:, j], expect, rtol=0, atol=1e-15)
    # free fingertips: (u, v, z) interpolated between the contacts at the run's ends, so z = 0
    for key, (_, idx) in tr.free_vars.items():
        finger = key[0]
        ka, kb = tr.schedule.knots[idx[0] - 1], tr.schedule.knots[idx[-1] + 1]
        s = (t[tr.schedule.knots[idx]] - t[ka]) / (t[kb] - t[ka])
        W = cold["W"][key]
        for m in (0, 2):  # u and z (v is unwrapped to the nearer copy first)
            expect = (1 - s) * plan.fitted[ka, finger - 1, m] + s * plan.fitted[kb, finger - 1, m]
            np.testing.assert_allclose(W[m], expect, rtol=0, atol=1e-15)
        assert np.max(np.abs(W[2])) < 1e-12  # the contacts' z is 0 up to the planner's round-off
    # it is not the plan: the interior of a relocation differs from the warm start
    assert np.max(np.abs(cold["Q"] - warm_start(tr)["Q"])) > 0.01


def test_warm_start_is_the_plan_at_the_knots(plan, transcription):
    w = warm_start(transcription)
    np.testing.assert_array_equal(w["Q"], plan.q[transcription.schedule.knots].T)
    viol = Transcription(plan, TranscriptionOptions(knots_per_phase=KNOTS))
    viol.set_initial(w)
    v = viol.violations("initial")
    # the plan satisfies eq. (29) at every knot (its IK converges to 1e-12)
    assert v["contact"] < 1e-10 and v["free_tip_fk"] < 1e-10


# ------------------------------------------------------------------ solution
def test_constraints_hold_at_the_solution_recomputed_with_pinocchio(plan, warm):
    hand, egg = plan.hand(), plan.surface_object()
    opts = warm.meta["optimize"]["options"]
    knots = np.array(warm.meta["optimize"]["knots"])
    np.testing.assert_allclose(warm.q[0], plan.q[0], atol=1e-12)  # the start state
    signs = PaperQuadrantPolicy().signs
    for k in knots:
        q = warm.q[k]
        tips = hand.fingertip_positions(q)
        R, p = warm.object_rotation[k], warm.object_position[k]
        glued = warm.in_contact[k]
        # glued fingers on their contact points (the plan's, fixed), eq. (29) with z = 0
        for i in np.flatnonzero(glued):
            ci = next(c for c in plan.contact_intervals(i + 1) if c[0] <= k <= c[1])
            target = object2palm(egg, R, p, np.r_[plan.fitted[ci[0], i, :2], 0.0])
            assert np.linalg.norm(tips[i] - target) < SOLUTION_TOL
        # free fingertips at least z_min above the surface (Newton projection), the bound
        # ramped from 0 over z_ramp seconds after lift-off and before landing
        for i in np.flatnonzero(~glued):
            run = [c for c in plan.contact_intervals(i + 1)]
            t_off = max(plan.times[c[1]] for c in run if c[1] < k)
            t_on = min(plan.times[c[0]] for c in run if c[0] > k)
            ramp = min(1.0, (plan.times[k] - t_off) / opts["z_ramp"], (t_on - plan.times[k]) / opts["z_ramp"])
            z = egg.project((tips[i] - p) @ R, guess=warm.fitted[k, i])[2]
            assert z >= opts["z_min"] * ramp - SOLUTION_TOL
            assert z > 0
        assert hand.sigma_min(q).min() >= opts["sigma_margin"] - SOLUTION_TOL
        assert hand.joint_limit_margins(q).min() >= opts["joint_margin"] - SOLUTION_TOL
        assert np.min(tips[:, :2] * signs) >= opts["quadrant_margin"] - SOLUTION_TOL
    assert warm.meta["optimize"]["drift"]["knots"] < 1e-9


def test_link_clearance_holds_where_imposed(plan):
    tr = Transcription(plan, TranscriptionOptions(knots_per_phase=KNOTS))
    tr.set_initial(tr.initial_values("warm"))
    tr.opti.solver("ipopt", {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"})
    sol = tr.opti.solve()
    Q = sol.value(tr.Q)
    dist = clearance_function(tr.surface)
    for (k, l_), lb in zip(tr.link_sel, tr.link_lower):
        x = np.array(tr.links.function(Q[:, k]))[:, l_]
        assert float(dist(tr.R[k].T @ (x - tr.p[k]))) >= lb - SOLUTION_TOL
    # imposed at the free knots only (a glued finger on a fixed contact cannot move its links)
    assert set(map(tuple, tr.link_sel[:, :1].tolist())) <= {(k,) for k in range(tr.K)
                                                            if (tr.schedule.contact_of[k] < 0).any()}


def test_solver_record(warm):
    rec = warm.solver
    assert tuple(rec) == solver_record_keys
    assert isinstance(rec["iterations"], int) and rec["iterations"] > 0
    assert rec["success"] is True and rec["start"] == "warm" and rec["status"] == "Solve_Succeeded"
    assert isinstance(rec["wall_time_s"], float) and rec["wall_time_s"] > 0
    assert isinstance(rec["objective"], float) and math.isfinite(rec["objective"])
    assert isinstance(rec["max_violation"], float) and 0 <= rec["max_violation"] < 1e-6
    assert warm.method == "optimized" and warm.meta["optimize"]["source_method"] == "fitted-stratified"


def test_cold_start_reaches_the_same_optimum(plan, warm):
    cold = optimize_plan(plan, start="cold", knots=KNOTS)
    assert cold.solver["start"] == "cold" and cold.solver["success"]
    # both starts solve the same NLP; here they find the same local optimum (to IPOPT's tol)
    assert cold.solver["objective"] == pytest.approx(warm.solver["objective"], rel=1e-6)


def test_no_primal_start_is_3x_cheaper_than_the_cold_start(plan):
    """Issue 6's target (the warm start needs >= 3x fewer IPOPT iterations) is out of reach
    for this NLP, whatever the initial guess: started at the NLP's *own optimum*, with the
    same options, IPOPT still needs about as many iterations as from the cold start, since
    its barrier schedule (mu from 0.1 down to the tolerance), not the initial point, sets the
    count.  Only with the optimal multipliers as well, which no kinematic plan carries, does it
    stop at once.  Recorded in docs/optimization.md ("The 3x target")."""
    opts = TranscriptionOptions(knots_per_phase=KNOTS)
    tr = Transcription(plan, opts)
    tr.set_initial(tr.initial_values("warm"))
    rec_warm, sol, _ = _solve(tr, "warm", None, None)
    optimum, duals = tr.values(sol), sol.value(tr.opti.lam_g)
    cold = Transcription(plan, opts)
    cold.set_initial(cold.initial_values("cold"))
    rec_cold, _, _ = _solve(cold, "cold", None, None)
    oracle = Transcription(plan, opts)
    oracle.set_initial(optimum)
    rec_oracle, _, _ = _solve(oracle, "warm", None, None)
    assert rec_oracle["objective"] == pytest.approx(rec_warm["objective"], rel=1e-6)
    # the best possible primal start still needs more than a third of the cold start's iterations
    # (measured: warm 9, cold 10, the optimum itself 10)
    assert rec_cold["iterations"] < 3 * rec_oracle["iterations"]
    primal_dual = Transcription(plan, opts)
    primal_dual.set_initial(optimum)
    primal_dual.opti.set_initial(primal_dual.opti.lam_g, duals)
    rec_pd, _, _ = _solve(primal_dual, "warm", {"mu_init": 1e-9, "warm_start_init_point": "yes",
                                                 "warm_start_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9,
                                                 "warm_start_slack_bound_push": 1e-9}, None)
    assert rec_pd["iterations"] <= 2
    assert rec_pd["objective"] == pytest.approx(rec_warm["objective"], rel=1e-6)


def test_optimised_plan_passes_the_checks(plan, warm):
    assert check_plan(plan).passed  # the warm start itself is valid
    report = check_plan(warm)
    assert report.passed, report.table()
    assert report.worst("contact_drift") < 1e-6
    drift = warm.meta["optimize"]["drift"]
    # between knots: the fingertips are put back on eq. (29) (1e-12); plain linear
    # interpolation of q would drift by O(h^2): reported, and small at this knot spacing
    assert drift["samples"] < 1e-9 and drift["linear_between_knots"] < 1e-2
    # smoother than the plan: the objective at the plan is larger
    tr = Transcription(plan, TranscriptionOptions(knots_per_phase=KNOTS))
    tr.set_initial(warm_start(tr))
    assert float(tr.evaluate(tr.J, "initial")) > warm.solver["objective"]


def test_output_keeps_the_schedule_and_the_object_motion(plan, warm):
    np.testing.assert_array_equal(warm.times, plan.times)
    np.testing.assert_array_equal(warm.in_contact, plan.in_contact)
    np.testing.assert_array_equal(warm.object_rotation, plan.object_rotation)
    assert warm.stratum == plan.stratum
    hand = warm.hand()
    np.testing.assert_allclose(warm.fingertips_palm, [hand.fingertip_positions(q) for q in warm.q], atol=1e-14)
    knots = warm.meta["optimize"]["knots"]
    only = optimize_plan(plan, knots=KNOTS, resample="knots")
    np.testing.assert_array_equal(only.times, plan.times[knots])


# ------------------------------------------------------------------- failures
def test_iteration_limit_surfaces_as_solver_error_naming_the_status(plan):
    with pytest.raises(SolverError, match="Maximum_Iterations_Exceeded") as info:
        optimize_plan(plan, knots=KNOTS, ipopt_options={"max_iter": 2})
    err = info.value
    assert err.status == "Maximum_Iterations_Exceeded"
    assert err.record["success"] is False and err.record["iterations"] == 2
    assert "\n" not in str(err)


def test_infeasible_margin_surfaces_as_solver_error(plan):
    """sigma_min >= 0.5 is impossible: the glued fingers are fixed by their contacts (sigma_min ~0.4)."""
    with pytest.raises(SolverError) as info:
        optimize_plan(plan, knots=KNOTS, sigma_margin=0.5)
    assert info.value.status == "Infeasible_Problem_Detected"
    assert "Infeasible_Problem_Detected" in str(info.value)


def test_bad_arguments(plan):
    with pytest.raises(InvalidInputError, match="unknown start"):
        optimize_plan(plan, start="lukewarm")
    with pytest.raises(InvalidInputError, match="unknown weights"):
        optimize_plan(plan, weights={"jerk": 1.0})
    with pytest.raises(InvalidInputError, match="z_min"):
        optimize_plan(plan, z_min=float("nan"))
    with pytest.raises(InvalidInputError, match="knots_per_phase"):
        optimize_plan(plan, knots=0)


# --------------------------------------------------------------- quiet/progress
def test_quiet_by_default_and_progress_lines(plan, capfd):
    optimize_plan(plan, knots=KNOTS)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    lines: list[str] = []
    opt = optimize_plan(plan, knots=KNOTS, progress=lines.append)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    header = next(i for i, s in enumerate(lines) if s.split() == ["iter", "objective", "inf_pr"])
    rows = [s.split() for s in lines[header + 1:] if s.split() and s.split()[0].isdigit()]
    assert [int(r[0]) for r in rows] == list(range(opt.solver["iterations"] + 1))
    assert float(rows[-1][1]) == pytest.approx(opt.solver["objective"], rel=1e-6)
    assert "Solve_Succeeded" in lines[-1]
    # IPOPT's own log is captured, not printed
    assert "Number of Iterations....:" in opt.meta["optimize"]["ipopt_log"]


# ------------------------------------------------------------ symbolic pieces
def test_singularity_surrogate_is_exact(rng):
    """e1, e2, e3 of J J^T - eps^2 I are all >= 0 exactly when sigma_min(J) >= eps."""
    hand = Hand.paper()
    f = singularity_function(SymbolicHand(hand))
    agree = 0
    for _ in range(300):
        q = rng.uniform(-math.pi, math.pi, hand.nq)
        eps = rng.uniform(0.0, 0.8, 4)
        E = np.array(f(q, eps)).reshape(4, 3)
        sig = hand.sigma_min(q)
        for i in range(4):
            if abs(sig[i] - eps[i]) < 1e-9:
                continue
            assert (E[i] >= 0).all() == (sig[i] >= eps[i])
            agree += 1
    assert agree > 1000


def test_link_points_follow_pinocchio(rng):
    import pinocchio as pin

    hand = Hand.paper()
    lp = link_points(hand, fractions=(0.5, 1.0), tip_exclusion=0.1)
    assert lp.n_points == 4 * 4  # links 2 and 3 of every finger (the base joints do not move)
    for _ in range(20):
        q = rng.uniform(-math.pi, math.pi, hand.nq)
        X = np.array(lp.function(q))
        pin.forwardKinematics(hand.model, hand.data, q)
        for f in hand.fingers:
            elbow = hand.data.oMi[f.joint_ids[2]].translation
            tip = hand.fingertip_positions(q)[f.index - 1]
            cols = np.flatnonzero(lp.finger == f.index)
            np.testing.assert_allclose(X[:, cols[1]], elbow, atol=1e-12)  # link 2 @ 1.0
            np.testing.assert_allclose(X[:, cols[3]], elbow + 0.9 * (tip - elbow), atol=1e-12)  # link 3 @ 0.9


def test_clearance_is_a_first_order_distance(egg):
    d = clearance_function(egg)
    for u, v in [(0.0, 0.3), (0.6, -2.0), (-0.7, 1.0)]:
        c, _, _, n = egg.frame(u, v)
        for h in (1e-3, 1e-2):
            # Sampson distance: exact to first order along the normal, O(h^2) error
            assert float(d(c + h * n)) == pytest.approx(h, abs=5 * h * h + 1e-12)
            assert float(d(c - h * n)) == pytest.approx(-h, abs=5 * h * h + 1e-12)


# ---------------------------------------------------------------- chosen contacts
def test_chosen_contacts_keep_force_closure_and_pass_the_checks(plan):
    out = optimize_plan(plan, knots=KNOTS, choose_contacts=True)
    chosen = out.meta["optimize"]["chosen_contacts"]
    # every relocation target but the final grasp's is chosen: 2 relocations x 4 fingers - 4
    assert len(chosen) == 4
    moved = max(np.max(np.abs(np.subtract(c["uv"], c["uv_plan"]))) for c in chosen)
    assert 1e-4 < moved <= 0.6 + 1e-9  # the contacts moved, within contact_box
    report = check_plan(out)
    assert report.passed, report.table()
    # the glued fingers hold the chosen contacts (not the plan's)
    hand, egg = out.hand(), out.surface_object()
    for c in chosen:
        i = c["finger"] - 1
        k = int(np.searchsorted(out.times, c["t_start"]))
        tip = hand.fingertip_positions(out.q[k])[i]
        target = object2palm(egg, out.object_rotation[k], out.object_position[k], np.r_[c["uv"], 0.0])
        assert np.linalg.norm(tip - target) < SOLUTION_TOL


def test_symbolic_offset_matches_object2palm(plan, egg):
    from stratopt.optimize.geometry import offset_function

    f = offset_function(egg)
    for uvz in ([0.1, 0.2, 0.05], [-0.4, 2.5, 0.0]):
        np.testing.assert_allclose(np.array(f(uvz)).ravel(), object2palm(egg, np.eye(3), np.zeros(3), uvz),
                                   atol=1e-14)
    assert isinstance(f, ca.Function)
