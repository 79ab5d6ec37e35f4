"""Trajectory optimisation of a plan with fingertip spheres (the Allegro hand, issues 6 and 8).

A plan with ``tip_radius`` = rho > 0 puts each fingertip frame (the sphere's centre) at
c(u, v) + (rho + z) n(u, v); the optimiser must glue the same point, or the plan's own
state violates its contact constraints by rho and IPOPT reports the problem infeasible
(what it did before the transcription knew rho).  Margins in length units come from the
plan (metres here, link lengths for the paper's hand).
"""

from __future__ import annotations

import numpy as np
import pytest

from stratopt.checks import check_plan
from stratopt.kinematics.fitted_map import object2palm
from stratopt.manipulation import ReorientationTask, plan_reorientation
from stratopt.manipulation.allegro import ALLEGRO_SIGMA_MIN_THRESHOLD, plan_allegro_reorientation
from stratopt.optimize import Transcription, TranscriptionOptions, default_margins, optimize_plan

KNOTS = 3


@pytest.fixture(scope="module")
def plan():
    # 10 deg about the thumb axis in two 5-deg subsegments: 10 phases, each check passes
    return plan_allegro_reorientation(angle_deg=10.0)


@pytest.fixture(scope="module")
def optimised(plan):
    return optimize_plan(plan, knots=KNOTS)


def test_margins_follow_the_plan_units(plan):
    lift = plan.task["lift"]
    m = default_margins(plan)
    assert m["z_min"] == pytest.approx(0.4 * lift)
    assert m["link_clearance"] == pytest.approx(0.2 * lift)
    assert m["tip_exclusion"] == pytest.approx(2.0 * lift)
    assert m["sigma_margin"] == pytest.approx(1.2 * ALLEGRO_SIGMA_MIN_THRESHOLD)
    # the paper's hand keeps the margins of its unit (link lengths)
    paper = plan_reorientation("fitted-stratified", ReorientationTask(angle_deg=5.0, max_segment_deg=2.5), check=False)
    assert default_margins(paper) == pytest.approx(
        {"z_min": 0.02, "sigma_margin": 0.06, "link_clearance": 0.01, "tip_exclusion": 0.1})


def test_warm_start_satisfies_the_sphere_contacts(plan):
    """The plan's own knots are on eq. (29) with the offset surface: zero contact residual."""
    tr = Transcription(plan, TranscriptionOptions(knots_per_phase=KNOTS, **{
        k: v for k, v in default_margins(plan).items() if k != "link_clearance"}))
    assert tr.tip_radius == pytest.approx(plan.tip_radius) and plan.tip_radius > 0
    tr.set_initial(tr.initial_values("warm"))
    viol = tr.violations("initial")
    assert viol["contact"] < 1e-9
    # against the physical surface (rho ignored) the same contacts miss by exactly rho
    kn = tr.schedule.knots
    glued = plan.in_contact[kn]
    uvz = plan.fitted[kn].copy()
    uvz[..., 2] = 0.0
    phys = np.array([object2palm(plan.surface_object(), plan.object_rotation[k], plan.object_position[k], uvz[j])
                     for j, k in enumerate(kn)])
    miss = np.linalg.norm(plan.fingertips_palm[kn] - phys, axis=2)[glued]
    np.testing.assert_allclose(miss, plan.tip_radius, atol=1e-9)
    tips = plan.fingertips_palm[tr.schedule.knots]
    centre = plan.object_position[tr.schedule.knots][:, None, :]
    r = plan.surface_object().radius
    np.testing.assert_allclose(np.linalg.norm(tips - centre, axis=2)[glued], r + plan.tip_radius, atol=1e-9)


def test_optimised_allegro_plan_passes_the_checks(plan, optimised):
    assert optimised.solver["success"] and optimised.solver["status"] == "Solve_Succeeded"
    assert optimised.tip_radius == plan.tip_radius
    rep = check_plan(optimised)
    assert rep.passed, rep.failed
    drift = optimised.meta["optimize"]["drift"]
    assert drift["knots"] < 1e-6 and drift["samples"] < 1e-6
    # every fingertip sphere touches the sphere where the plan says it is in contact
    centre = optimised.object_position[:, None, :]
    gap = np.linalg.norm(optimised.fingertips_palm - centre, axis=2) - (plan.surface_object().radius + plan.tip_radius)
    assert np.max(np.abs(gap[optimised.in_contact])) < 1e-6
    assert np.min(gap[~optimised.in_contact]) >= -1e-9
    # the singularity margin in metres, not the paper's 0.06 link lengths
    assert optimised.meta["optimize"]["options"]["sigma_margin"] == pytest.approx(1.2 * ALLEGRO_SIGMA_MIN_THRESHOLD)
