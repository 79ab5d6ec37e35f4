"""Checks of a Plan (stratopt.checks): each passes on a valid plan and fails on a plan broken on purpose.

Every broken plan is made from a valid one by changing the *joint angles* (or the
object pose / contact flags) at known samples, so the checks must find the breakage
through Pinocchio forward kinematics and the surface, with the right time and finger.

Two valid plans come from ``tests/plan_factory.make_plan`` (6 deg about [1, 1, 1],
then finger 1 relocated):

* ``paper_plan``: as made, elbow-up grasp, the generated URDF (0.03 link radius).
  Its distal links run within 0.5 deg of tangent to the egg (a fact measured below),
  so the 0.03-radius link collides with the egg at t = 0: link_clearance fails, every
  other check passes.  The paper ignored link collisions.
* ``clear_plan``: the same motion from the elbow-down grasp, with 0.01-radius links
  (same kinematics, thinner collision geometry): every check passes.
"""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pinocchio as pin
import pytest
from plan_factory import _rot, make_plan

from hand_models import Egg, Sphere
from stratopt.checks import (
    CHECK_NAMES,
    PAPER_QUADRANTS,
    CheckReport,
    QuadrantPolicy,
    check_plan,
    force_closure_quality,
    grasp_wrenches,
)
from stratopt.errors import InvalidInputError, PlanFormatError
from stratopt.grasp import diagonal_contacts, solve_grasp
from stratopt.kinematics.fitted_map import object2palm
from stratopt.kinematics.hand import Hand
from stratopt.plan import Plan

# make_plan's layout (n_rot = 30, n_reloc = 30): samples 0..30 rotate the object with all
# fingers glued (S_1234); 31..58 lift finger 1, 59..87 move it at the lift height, 88..116
# lower it (S_234); sample 117 is the new contact (S_1234).
K_ROT = 20          # a sample in the object rotation
K_LIFTED = 31 + 44  # finger 1 free, at the lift height (0.15), moving in v
LIFT = 0.15


@functools.cache
def paper_plan() -> Plan:
    """make_plan() from the elbow-up grasp with 0.03-radius links: the distal links graze the egg."""
    return make_plan(posture="elbow_up", link_radius=0.03)


@functools.cache
def clear_plan() -> Plan:
    """make_plan() with the project's defaults (elbow-down grasp, thin links): every check passes."""
    return make_plan()


@functools.cache
def clear_report() -> CheckReport:
    return check_plan(clear_plan())


def with_q(plan: Plan, k: int, q_new: np.ndarray) -> Plan:
    q = plan.q.copy()
    q[k] = q_new
    return plan.with_(q=q)


def ik_at(plan: Plan, k: int, finger: int, p_palm) -> np.ndarray:
    """Full q at sample k with ``finger`` moved to the palm point ``p_palm`` by Pinocchio IK."""
    return plan.hand().solve_finger_ik(finger, p_palm, plan.q[k])


def others_pass(report: CheckReport, *names: str) -> None:
    """Every check except ``names`` passes (the breakage is isolated)."""
    assert set(report.failed) == set(names), report.table()


# ----------------------------------------------------------------------------- valid plans
def test_every_check_passes_on_the_clear_plan():
    rep = clear_report()
    assert rep.passed, rep.table()
    assert tuple(r.name for r in rep.results) == CHECK_NAMES
    assert all(r.applicable for r in rep.results)
    # the valid plan's values, each with the reason it is that size
    assert rep.worst("contact_drift") < 1e-12          # IK converged to 1e-12 per sample
    assert rep.worst("contact_on_surface") < 1e-12     # contacts placed by eq. (29) at z = 0
    assert rep.worst("free_tip_outside") > 0           # the lift starts at the contact: first free sample is above it
    assert rep.worst("force_closure") > 0.01


def test_paper_plan_fails_only_link_clearance():
    rep = check_plan(paper_plan())
    others_pass(rep, "link_clearance")
    r = rep["link_clearance"]
    assert r.worst < -0.05 and r.finger == 2 and "finger2_link3" in r.extra["geometry"]


def test_paper_elbow_up_distal_link_grazes_the_egg_at_t0():
    """At the initial grasp the distal link's axis is ~0.003 from the egg at the edge of the
    fingertip zone, so a 0.03-radius cylinder penetrates by ~0.027: coal's depth agrees with the
    exact surface distance of the cylinder's end (tolerance 2e-3: the mesh error ~7.5e-4 plus the
    0.5 deg tilt of the link to the surface over the cylinder's radius)."""
    plan = paper_plan()
    first = _first_samples(plan, 1)
    rep = check_plan(first, checks=["link_clearance"])
    r = rep["link_clearance"]
    model = pin.buildModelFromXML(plan.hand_urdf)
    data = model.createData()
    pin.forwardKinematics(model, data, plan.q[0])
    pin.updateFramePlacements(model, data)
    egg = Egg()
    expected = []
    for i in range(1, 5):
        elbow = data.oMi[model.getJointId(f"finger{i}_joint3")].translation
        tip = data.oMf[model.getFrameId(f"finger{i}_tip")].translation
        end = tip + 0.1 * (elbow - tip) / np.linalg.norm(elbow - tip)  # tip_exclusion = 0.1
        expected.append(egg.project(plan.object_rotation[0].T @ end)[2] - 0.03)
    assert 0 < min(expected) + 0.03 < 0.005  # the axis itself is that close to the egg
    assert abs(r.worst - min(expected)) < 2e-3
    assert r.time == 0.0


def _first_samples(plan: Plan, n: int) -> Plan:
    return plan.with_(times=plan.times[:n], q=plan.q[:n], object_position=plan.object_position[:n],
                      object_rotation=plan.object_rotation[:n], in_contact=plan.in_contact[:n],
                      fitted=plan.fitted[:n], fingertips_palm=plan.fingertips_palm[:n],
                      active_input=plan.active_input[:n], stratum=plan.stratum[:n])


def test_planner_bookkeeping_is_not_trusted():
    """plan.fitted only seeds Newton's method and fingertips_palm is ignored: garbage there changes nothing."""
    plan = clear_plan()
    rng = np.random.default_rng(7)
    junk = plan.with_(fitted=rng.uniform(-1.5, 1.5, plan.fitted.shape),
                      fingertips_palm=rng.normal(size=plan.fingertips_palm.shape))
    a, b = clear_report(), check_plan(junk)
    assert b.passed
    for ra, rb in zip(a.results, b.results):
        # the same Newton roots, to round-off (|z| of a contact is ~1e-16 whatever the start)
        assert abs(ra.worst - rb.worst) <= 1e-13 + 1e-12 * abs(ra.worst), ra.name
        if ra.worst > 1e-12:  # at round-off level the arg-max among equal values is arbitrary
            assert ra.time == rb.time and ra.finger == rb.finger, ra.name


# ------------------------------------------------------------------------------ drift
def test_contact_drift_fails_when_a_glued_finger_moves():
    plan = clear_plan()
    q = plan.q[K_ROT].copy()
    q[plan.hand().finger(3).idx_q[1]] += 1e-4  # joint 2 of finger 3, in contact
    rep = check_plan(with_q(plan, K_ROT, q))
    r = rep["contact_drift"]
    assert not r.passed and r.finger == 3 and r.time == plan.times[K_ROT] and r.sample == K_ROT
    assert 1e-5 < r.worst < 1e-3  # 1e-4 rad times a lever arm of order 1
    assert "contact_drift" in rep.failed


def test_contact_drift_below_tolerance_passes():
    plan = clear_plan()
    q = plan.q[K_ROT].copy()
    q[plan.hand().finger(3).idx_q[1]] += 1e-9  # moves the tip ~1e-9, below drift_tol = 1e-6
    rep = check_plan(with_q(plan, K_ROT, q), checks=["contact_drift"])
    assert rep.passed and 1e-10 < rep.worst("contact_drift") < 1e-8


def test_contact_off_the_surface_is_caught():
    """A finger flagged in contact at one sample while it is 0.15 above the egg."""
    plan = clear_plan()
    flags = plan.in_contact.copy()
    flags[K_LIFTED, 0] = True
    rep = check_plan(plan.with_(in_contact=flags))
    r = rep["contact_on_surface"]
    assert not r.passed and r.finger == 1 and r.time == plan.times[K_LIFTED]
    assert abs(r.worst - LIFT) < 1e-9  # IK to c + 0.15 n to 1e-12; Newton projection to 1e-12
    assert rep["contact_drift"].passed  # a one-sample contact interval cannot drift


# ------------------------------------------------------------------------- free tips
def test_free_fingertip_inside_the_object_fails():
    plan = clear_plan()
    egg = Egg()
    k = 31 + 10  # finger 1 lifting
    c = plan.fitted[k, 0].copy()
    c[2] = -0.05  # 0.05 inside, along the normal
    q = ik_at(plan, k, 1, object2palm(egg, plan.object_rotation[k], plan.object_position[k], c))
    rep = check_plan(with_q(plan, k, q))
    r = rep["free_tip_outside"]
    assert not r.passed and r.finger == 1 and r.time == plan.times[k]
    assert abs(r.worst + 0.05) < 1e-9
    assert rep["contact_drift"].passed and rep["contact_on_surface"].passed


# --------------------------------------------------------------------------- quadrants
def test_fingertip_leaving_its_quadrant_fails():
    plan = clear_plan()
    q = ik_at(plan, K_LIFTED, 1, [-0.05, 1.25, 0.4])  # across x = 0, outside the egg
    rep = check_plan(with_q(plan, K_LIFTED, q))
    r = rep["quadrant"]
    assert not r.passed and r.finger == 1 and r.time == plan.times[K_LIFTED]
    assert abs(r.worst + 0.05) < 1e-9
    assert rep["free_tip_outside"].passed


def test_quadrant_policy_is_pluggable():
    plan = clear_plan()
    # None: not applicable, reported and not failed
    rep = check_plan(plan, quadrants=None)
    r = rep["quadrant"]
    assert r.passed and not r.applicable and r.status == "N/A" and r.worst is None
    # "auto" applies the paper's quadrants to the paper's hand only
    assert not check_plan(plan.with_(hand_name="other"), checks=["quadrant"])["quadrant"].applicable
    # the planner's policy object (region_margin) gives the same margins as ours
    from stratopt.manipulation import PaperQuadrantPolicy

    ours = clear_report()["quadrant"]
    theirs = check_plan(plan, quadrants=PaperQuadrantPolicy(), checks=["quadrant"])["quadrant"]
    assert theirs.worst == ours.worst and theirs.time == ours.time and theirs.finger == ours.finger
    # a custom policy: finger 2 unconstrained (NaN), the others in their paper quadrant
    custom = QuadrantPolicy(((1, 1), None, (-1, 1), (-1, -1)), name="no-f2")
    r = check_plan(plan, quadrants=custom, checks=["quadrant"])["quadrant"]
    assert r.extra["per_finger"]["2"] is None and r.extra["policy"] == "no-f2"
    # a bad policy for this hand is a clear error
    with pytest.raises(InvalidInputError, match="for 2 fingers"):
        check_plan(plan, quadrants=QuadrantPolicy(((1, 1), (1, -1))), checks=["quadrant"])
    with pytest.raises(InvalidInputError, match="unknown quadrant policy"):
        check_plan(plan, quadrants="diagonal")


def test_paper_quadrants_signs():
    tips = np.array([[0.5, 0.5, 0], [0.5, -0.5, 0], [-0.5, 0.5, 0], [-0.5, -0.5, 0]])
    np.testing.assert_array_equal(PAPER_QUADRANTS.region_margin(tips), [0.5] * 4)
    np.testing.assert_array_equal(PAPER_QUADRANTS.region_margin(tips[[1, 0, 3, 2]]), [-0.5] * 4)


# ---------------------------------------------------------------------------- sigma_min
def test_singular_finger_fails_sigma_min():
    plan = clear_plan()
    q = plan.q[K_LIFTED].copy()
    q[plan.hand().finger(1).idx_q[2]] = 0.0  # elbow straight: the finger Jacobian loses rank
    rep = check_plan(with_q(plan, K_LIFTED, q))
    r = rep["sigma_min"]
    assert not r.passed and r.finger == 1 and r.time == plan.times[K_LIFTED]
    assert r.worst < 1e-12  # exactly singular, up to round-off


def test_sigma_min_threshold_is_a_parameter():
    r = check_plan(clear_plan(), sigma_min_threshold=0.3, checks=["sigma_min"])["sigma_min"]
    ref = clear_report()["sigma_min"]
    assert not r.passed and r.worst == ref.worst and r.time == ref.time and r.threshold == 0.3
    # independent: Hand.sigma_min at the reported sample
    assert abs(clear_plan().hand().sigma_min(clear_plan().q[r.sample])[r.finger - 1] - r.worst) < 1e-12


# --------------------------------------------------------------------------- joint limits
def test_joint_beyond_its_limit_fails_and_nothing_else_changes():
    """q + 2 pi on a revolute joint: the same geometry, so only joint_limits can notice."""
    plan = clear_plan()
    k = 10
    q = plan.q[k].copy()
    j = plan.hand().finger(2).idx_q[0]
    q[j] += 2 * math.pi
    rep = check_plan(with_q(plan, k, q))
    others_pass(rep, "joint_limits")
    r = rep["joint_limits"]
    assert r.finger == 2 and r.time == plan.times[k]
    assert abs(r.worst - (math.pi - q[j])) < 1e-12 and "finger2_joint1" in r.detail


# -------------------------------------------------------------------------- link clearance
def test_link_through_the_egg_fails_link_clearance():
    """At 90 deg about [1, 1, 1] the egg passes through finger 2's base."""
    plan = clear_plan()
    k = 40
    R = plan.object_rotation.copy()
    R[k] = _rot((1, 1, 1), math.radians(90))
    rep = check_plan(plan.with_(object_rotation=R), checks=["link_clearance"])
    r = rep["link_clearance"]
    assert not r.passed and r.finger == 2 and r.time == plan.times[k]
    assert r.extra["per_geometry"]["palm_1"] < -0.05  # the mount under finger 2's base


def test_egg_passes_through_finger2_base_between_72_and_108_deg():
    """The base point of finger 2 (Pinocchio's joint-1 placement) is inside the egg rotated
    about [1, 1, 1] exactly for angles in (71.97, 108.03) deg (Brent's method on the signed distance)."""
    from scipy.optimize import brentq

    hand = Hand.paper()
    data = hand.model.createData()
    pin.forwardKinematics(hand.model, data, hand.neutral())
    base = data.oMi[hand.finger(2).joint_ids[0]].translation
    egg = Egg()

    def sd(a):
        return float(egg.project(_rot((1, 1, 1), math.radians(a)).T @ base)[2])

    lo, hi = brentq(sd, 50, 90, xtol=1e-9), brentq(sd, 90, 130, xtol=1e-9)
    assert abs(lo - 71.97) < 0.01 and abs(hi - 108.03) < 0.01 and abs(lo + hi - 180) < 1e-6
    assert sd(90) < 0 and sd(70) > 0 and sd(110) > 0


def test_link_clearance_matches_exact_distances_to_a_sphere():
    """With a sphere as the object the clearance of every cylinder and sphere of the URDF is known
    in closed form (distance of the sphere's centre to the solid primitive, minus the radius):
    the reported value lies in [exact - mesh_error, exact] up to GJK's 1e-6 tolerance."""
    plan = clear_plan()
    ball = Sphere(0.6)
    rep = check_plan(plan.with_(surface=ball.to_dict()), checks=["link_clearance"])
    r = rep["link_clearance"]
    err = r.extra["mesh_error"]
    assert 0 < err < 1e-3
    model = pin.buildModelFromXML(plan.hand_urdf)
    data = model.createData()
    gm = pin.buildGeomFromUrdfString(model, plan.hand_urdf, pin.GeometryType.COLLISION)
    gd = pin.GeometryData(gm)
    exact = {g.name: np.inf for g in gm.geometryObjects}
    for k in range(0, plan.n_samples, 7):
        pin.forwardKinematics(model, data, plan.q[k])
        pin.updateGeometryPlacements(model, data, gm, gd)
        c = plan.object_position[k]  # the sphere's centre in the palm frame
        for g, M in zip(gm.geometryObjects, gd.oMg):
            x = M.rotation.T @ (c - M.translation)  # centre in the primitive's frame
            if hasattr(g.geometry, "halfLength"):
                dr = max(math.hypot(x[0], x[1]) - g.geometry.radius, 0.0)
                dz = max(abs(x[2]) - g.geometry.halfLength, 0.0)
                d = math.hypot(dr, dz)
            else:
                d = max(np.linalg.norm(x) - g.geometry.radius, 0.0)
            exact[g.name] = min(exact[g.name], d - ball.radius)
    sub = check_plan(_every_nth(plan.with_(surface=ball.to_dict()), 7), checks=["link_clearance"])["link_clearance"]
    for name, d in exact.items():
        got = sub.extra["per_geometry"][name]
        assert d - err - 1e-6 <= got <= d + 1e-6, (name, got, d)
    assert r.passed and r.worst > 0.3


def _every_nth(plan: Plan, n: int) -> Plan:
    s = slice(0, None, n)
    return plan.with_(times=plan.times[s], q=plan.q[s], object_position=plan.object_position[s],
                      object_rotation=plan.object_rotation[s], in_contact=plan.in_contact[s],
                      fitted=plan.fitted[s], fingertips_palm=plan.fingertips_palm[s],
                      active_input=plan.active_input[s], stratum=plan.stratum[s])


def test_tip_geometry_excluded_and_exclusion_is_a_parameter():
    plan = clear_plan()
    r = clear_report()["link_clearance"]
    assert r.extra["excluded_geometries"] == []  # the generated URDF has no collision geometry on the tips
    names = list(r.extra["per_geometry"])
    worst = r.extra["geometry"]
    r2 = check_plan(plan, exclude_geometries=[worst], checks=["link_clearance"])["link_clearance"]
    assert worst not in r2.extra["per_geometry"] and r2.worst >= r.worst and len(r2.extra["per_geometry"]) == len(names) - 1
    with pytest.raises(InvalidInputError, match="unknown collision geometries"):
        check_plan(plan, exclude_geometries=["nope"], checks=["link_clearance"])


# ------------------------------------------------------------------------- finger clearance
@functools.cache
def default_paper_plan() -> Plan:
    """The default task of the paper's hand (30 deg about [1, 1, 1], fitted stratified, 977 samples)."""
    from stratopt.manipulation import plan_reorientation

    return plan_reorientation("fitted-stratified", check=False)


@functools.cache
def allegro_plan() -> Plan:
    from stratopt.manipulation.allegro import plan_allegro_reorientation

    return plan_allegro_reorientation(angle_deg=10.0)


def _finger_geometry(plan: Plan):
    """A second model of the plan's hand, independent of Hand and of the checks: the finger of a
    geometry is the root joint (child of the universe) of its parent joint's chain, and the root
    joints are numbered by the fingertip frames."""
    model = pin.buildModelFromXML(plan.hand_urdf)
    gm = pin.buildGeomFromUrdfString(model, plan.hand_urdf, pin.GeometryType.COLLISION,
                                     package_dirs=list(plan.package_dirs))

    def root(j):
        while j and model.parents[j] != 0:
            j = model.parents[j]
        return j

    finger_of_root = {root(model.frames[model.getFrameId(f)].parentJoint): i + 1
                      for i, f in enumerate(plan.fingertip_frames)}
    finger = [finger_of_root.get(root(g.parentJoint)) if g.parentJoint else None for g in gm.geometryObjects]
    pairs = [(a, b) for a in range(gm.ngeoms) for b in range(a + 1, gm.ngeoms)
             if finger[a] and finger[b] and finger[a] != finger[b]]
    return model, gm, finger, pairs


def _coal_distances(plan: Plan, samples) -> tuple[np.ndarray, list, list]:
    """(len(samples), pairs) coal.distance of every finger-finger pair, placements from Pinocchio, GJK/EPA at 1e-12."""
    import coal

    model, gm, finger, pairs = _finger_geometry(plan)
    data, gd = model.createData(), pin.GeometryData(gm)
    req, res = coal.DistanceRequest(), coal.DistanceResult()
    req.gjk_tolerance = req.epa_tolerance = 1e-12
    out = np.empty((len(samples), len(pairs)))
    for r, k in enumerate(samples):
        pin.forwardKinematics(model, data, plan.q[k])
        pin.updateGeometryPlacements(model, data, gm, gd)
        M = [coal.Transform3s(gd.oMg[g].rotation, gd.oMg[g].translation) for g in range(gm.ngeoms)]
        for p, (a, b) in enumerate(pairs):
            res.clear()
            out[r, p] = coal.distance(gm.geometryObjects[a].geometry, M[a], gm.geometryObjects[b].geometry, M[b],
                                      req, res)
    names = [(gm.geometryObjects[a].name, gm.geometryObjects[b].name) for a, b in pairs]
    return out, names, [(finger[a], finger[b]) for a, b in pairs]


def _assert_worst_is_the_independent_minimum(plan: Plan, r) -> None:
    """The reported worst is the minimum over every sample and pair of the second computation, and
    the reported sample and pair attain it.  Tolerance 1e-8: the check's GJK tolerance 1e-9 is
    relative (measured: up to 2e-9 on distances below 2.1) against 1e-12 here."""
    D, names, fingers = _coal_distances(plan, range(plan.n_samples))
    assert abs(r.worst - D.min()) <= 1e-8, (r.worst, D.min())
    p = names.index(tuple(r.extra["geometries"])) if tuple(r.extra["geometries"]) in names else \
        names.index(tuple(reversed(r.extra["geometries"])))
    assert abs(D[r.sample, p] - D.min()) <= 1e-8
    assert sorted(fingers[p]) == r.extra["fingers"] and r.finger == min(fingers[p])
    assert r.time == plan.times[r.sample]
    assert r.extra["n_pairs"] == len(names) and r.extra["n_queries"] == plan.n_samples * len(names)


def _cylinder(plan: Plan, q, name):
    """(rotation, centre, radius, half length) of a collision cylinder at q, from Pinocchio."""
    model, gm, _, _ = _finger_geometry(plan)
    data, gd = model.createData(), pin.GeometryData(gm)
    pin.forwardKinematics(model, data, q)
    pin.updateGeometryPlacements(model, data, gm, gd)
    i = gm.getGeometryId(name)
    g = gm.geometryObjects[i].geometry
    return gd.oMg[i].rotation.copy(), gd.oMg[i].translation.copy(), g.radius, g.halfLength


def _cylinder_distance_qp(A, B) -> float:
    """Distance between two solid cylinders without coal: min |x - y| over x in A, y in B, a convex
    problem solved by SLSQP (a local minimum is the global one)."""
    from scipy.optimize import minimize

    def inside(C, sl):
        R, c, rad, h = C

        def g(z):
            x = R.T @ (z[sl] - c)
            return np.array([rad**2 - x[0] ** 2 - x[1] ** 2, h - x[2], h + x[2]])
        return {"type": "ineq", "fun": g}

    z0 = np.r_[A[1], B[1]]
    sol = minimize(lambda z: np.sum((z[:3] - z[3:]) ** 2), z0, method="SLSQP",
                   constraints=[inside(A, slice(0, 3)), inside(B, slice(3, 6))], options={"ftol": 1e-16, "maxiter": 500})
    assert sol.success and min(c["fun"](sol.x).min() for c in
                               (inside(A, slice(0, 3)), inside(B, slice(3, 6)))) > -1e-12
    return float(np.sqrt(sol.fun))


def _axis_distance(A, B) -> tuple[float, float, float]:
    """Closest points of the two cylinders' axis segments: (distance, s, t), s and t in [0, 1] along each."""
    from scipy.optimize import minimize

    def ends(C):
        R, c, _, h = C
        return c - h * R[:, 2], c + h * R[:, 2]

    (a0, a1), (b0, b1) = ends(A), ends(B)
    f = lambda st: np.sum((a0 + st[0] * (a1 - a0) - b0 - st[1] * (b1 - b0)) ** 2)
    sol = minimize(f, [0.5, 0.5], bounds=[(0, 1), (0, 1)], method="L-BFGS-B", options={"ftol": 1e-20, "gtol": 1e-14})
    return float(np.sqrt(f(sol.x))), float(sol.x[0]), float(sol.x[1])


def test_default_paper_plan_fingers_stay_apart():
    """The default task: the closest two fingers are 3 and 4, their distal cylinders 1.4033 apart.
    Second ways: coal on every pair and sample of an independently built model, and the
    cylinder-cylinder distance as a convex QP (no coal)."""
    plan = default_paper_plan()
    assert plan.n_samples == 977
    rep = check_plan(plan, checks=["finger_clearance"])
    r = rep["finger_clearance"]
    assert rep.passed and r.applicable and r.comparison == ">=" and r.threshold == 0.0 and r.unit == "length"
    assert r.extra["fingers"] == [3, 4] and r.extra["geometries"] == ["finger3_link3_1", "finger4_link3_1"]
    assert round(r.worst, 4) == 1.4033  # the value quoted in docs/reorientation.md and docs/allegro.md
    assert "finger3_link3_1 (finger 3) and finger4_link3_1 (finger 4) are apart by 1.403" in r.detail
    assert r.extra["unpaired_geometries"] == ["palm_0", "palm_1", "palm_2", "palm_3"]  # palm mounts: no finger
    _assert_worst_is_the_independent_minimum(plan, r)
    A = _cylinder(plan, plan.q[r.sample], "finger3_link3_1")
    B = _cylinder(plan, plan.q[r.sample], "finger4_link3_1")
    assert abs(_cylinder_distance_qp(A, B) - r.worst) <= 1e-8  # the check's relative GJK tolerance 1e-9
    assert r.extra["per_finger_pair"]["3-4"] == r.worst and min(r.extra["per_finger"].values()) == r.worst


def test_allegro_plan_fingers_stay_apart_with_the_fingertip_spheres_paired():
    """The Allegro plan (10 deg): middle and ring distal boxes 4.23 mm apart.  The fingertip spheres,
    left out of link clearance (they touch the object by design), are paired here: 5 geometries per
    finger, 6 finger pairs, 150 geometry pairs; only the palm is unpaired."""
    plan = allegro_plan()
    rep = check_plan(plan)
    r = rep["finger_clearance"]
    assert rep.passed and r.passed, rep.table()
    assert r.extra["fingers"] == [2, 3] and r.extra["geometries"] == ["link_7.0_0", "link_11.0_0"]
    assert round(r.worst * 1e3, 2) == 4.23
    tips = [f"{f}_0" for f in plan.fingertip_frames]
    assert sorted(rep.parameters["excluded_geometries"]) == sorted(tips)  # from link clearance only
    assert r.extra["n_pairs"] == 150 and r.extra["unpaired_geometries"] == ["palm_link_0"]
    _assert_worst_is_the_independent_minimum(plan, r)


def test_finger_pushed_into_another_finger_fails_with_the_pair_named():
    """Finger 1 of the valid plan, lifted at sample 75, is moved by IK so that its distal cylinder
    crosses finger 2's distal cylinder.  Second ways: coal from Pinocchio placements at that sample,
    and the closed form of two crossing cylinders, depth r1 + r2 - (distance of the axes), valid
    because the axes' closest points lie inside both segments, farther from the ends than the depth."""
    plan = clear_plan()
    k = K_LIFTED
    hand = plan.hand()
    data = hand.model.createData()
    pin.forwardKinematics(hand.model, data, plan.q[k])
    elbow2 = data.oMi[hand.model.getJointId("finger2_joint3")].translation
    tip2 = hand.fingertip_positions(plan.q[k])[1]
    target = elbow2 + 0.7 * (tip2 - elbow2)  # on finger 2's distal link, inside its collision cylinder
    q1 = hand.solve_finger_ik(1, target, plan.q[k])  # finger 1's tip there (its tip zone has no geometry)
    pin.forwardKinematics(hand.model, data, q1)
    d1 = hand.fingertip_positions(q1)[0] - data.oMi[hand.model.getJointId("finger1_joint3")].translation
    q2 = hand.solve_finger_ik(1, target + 0.12 * d1 / np.linalg.norm(d1), q1)  # push it 0.12 further along itself
    np.testing.assert_array_equal(np.delete(q2, hand.finger(1).idx_q), np.delete(plan.q[k], hand.finger(1).idx_q))
    bad = with_q(plan, k, q2)
    rep = check_plan(bad)
    r = rep["finger_clearance"]
    assert "finger_clearance" in rep.failed and not r.passed and r.worst < 0
    assert r.sample == k and r.time == plan.times[k] and r.finger == 1 and r.extra["fingers"] == [1, 2]
    assert r.extra["geometries"] == ["finger1_link3_1", "finger2_link3_1"]
    assert r.detail.startswith("finger1_link3_1 (finger 1) and finger2_link3_1 (finger 2) overlap by")
    D, names, _ = _coal_distances(bad, [k])
    assert abs(D[0, names.index(("finger1_link3_1", "finger2_link3_1"))] - r.worst) <= 1e-9
    assert abs(D.min() - r.worst) <= 1e-9
    A, B = _cylinder(bad, q2, "finger1_link3_1"), _cylinder(bad, q2, "finger2_link3_1")
    d, s, t = _axis_distance(A, B)
    depth = A[2] + B[2] - d
    assert depth > 0.005  # the axes are closer than the sum of the radii: the cylinders overlap
    assert min(s, 1 - s) * 2 * A[3] > depth and min(t, 1 - t) * 2 * B[3] > depth
    assert abs(r.worst + depth) <= 1e-9  # EPA at the check's tolerance 1e-9


def test_fingertip_spheres_touching_fail_finger_clearance():
    """The Allegro index fingertip moved to 20 mm from the thumb's fingertip (centre to centre): the
    two 12 mm fingertip spheres, which link clearance leaves out, overlap by exactly 4 mm."""
    plan = allegro_plan()
    hand = plan.hand()
    k = 40
    tips = hand.fingertip_positions(plan.q[k])
    u = (tips[0] - tips[3]) / np.linalg.norm(tips[0] - tips[3])
    q = hand.solve_finger_ik(1, tips[3] + 0.02 * u, plan.q[k])
    bad = with_q(plan, k, q)
    r = check_plan(bad, checks=["finger_clearance"])["finger_clearance"]
    assert not r.passed and r.sample == k and r.extra["fingers"] == [1, 4]
    assert r.extra["geometries"] == ["link_3.0_tip_0", "link_15.0_tip_0"]
    new = hand.fingertip_positions(q)
    rho = plan.tip_radius
    assert abs(r.worst - (np.linalg.norm(new[0] - new[3]) - 2 * rho)) <= 1e-12  # sphere-sphere, closed form
    assert abs(r.worst + 0.004) <= 1e-11  # IK converges to 1e-12


def test_finger_clearance_not_applicable_without_collision_geometry():
    import re

    plan = clear_plan()
    bare = plan.with_(hand_urdf=re.sub(r"<collision>.*?</collision>", "", plan.hand_urdf, flags=re.DOTALL))
    rep = check_plan(bare)
    r = rep["finger_clearance"]
    assert r.status == "N/A" and r.passed and not r.applicable and r.worst is None
    assert "no collision geometry on two different fingers" in r.detail
    assert rep.passed and rep.table().splitlines()[-1].startswith("all 8 applicable checks pass")


def test_finger_clearance_threshold_from_the_caller_or_the_plan():
    plan = clear_plan()
    ref = clear_report()["finger_clearance"]
    assert ref.passed and ref.extra["fingers"] == [1, 3]
    r = check_plan(plan, finger_clearance_threshold=2.0, checks=["finger_clearance"])
    assert r.failed == ("finger_clearance",) and r.worst("finger_clearance") == ref.worst
    task = {**plan.task, "check_options": {"finger_clearance_threshold": 2.0}}
    r = check_plan(plan.with_(task=task), checks=["finger_clearance"])
    assert r.failed == ("finger_clearance",) and r.parameters["from_plan"] == ["finger_clearance_threshold"]
    assert check_plan(plan.with_(task=task), finger_clearance_threshold=0.0, checks=["finger_clearance"]).passed
    with pytest.raises(InvalidInputError, match="finger clearance threshold must be finite"):
        check_plan(plan, finger_clearance_threshold=float("nan"))


# --------------------------------------------------------------------------- force closure
def test_initial_contact_normals_have_z_component_0199():
    """At the x = +-y, z = 0 contacts (u = 0) the outward normal of eq. (1) points *down*,
    z = -(1/pi)/sqrt(pi^2/4 + 1/pi^2) = -0.1986, so the pushing direction -n has z = +0.1986:
    every normal force lifts the egg, and friction is needed to push it down."""
    egg = Egg()
    c = diagonal_contacts(egg)
    np.testing.assert_allclose(c[:, 0], 0.0, atol=1e-12)
    n = egg.normal(c[:, 0], c[:, 1])
    nz = -(1 / math.pi) / math.sqrt(math.pi**2 / 4 + 1 / math.pi**2)
    np.testing.assert_allclose(n[:, 2], nz, atol=1e-12)
    assert round(-nz, 3) == 0.199


def test_frictionless_contacts_fail_force_closure():
    rep = check_plan(clear_plan(), friction=0.0)
    r = rep["force_closure"]
    assert not r.passed and r.worst <= 0 and r.time == 0.0 and "S_1234" in r.detail
    others_pass(rep, "force_closure")


def test_friction_threshold_is_the_tilt_of_the_normal():
    """All four initial inward normals tilt up by asin(0.1986); a cone edge lies in the meridian
    plane, so no contact force can point down while mu < tan(asin(0.1986)) = 0.2026."""
    mu_crit = 0.1986 / math.sqrt(1 - 0.1986**2)
    plan = clear_plan()
    below = check_plan(plan, friction=0.2, checks=["force_closure"])["force_closure"]
    above = check_plan(plan, friction=0.21, checks=["force_closure"])["force_closure"]
    assert 0.2 < mu_crit < 0.21
    first = lambda r: r.extra["stances"][0]
    assert first(below)["stance"] == "S_1234" and first(below)["quality"] < 0 and not below.passed
    assert first(above)["quality"] > 1e-6


def test_weakest_stance_is_reported():
    """With a force closure threshold between the S_1234 and S_234 qualities, S_234 (finger 1
    lifted, from t = 0.31 s) is the failing stance."""
    plan = clear_plan()
    r = check_plan(plan, friction=0.3, force_closure_threshold=0.02, checks=["force_closure"])["force_closure"]
    q = {s["stance"]: s["quality"] for s in r.extra["stances"]}
    assert q["S_1234"] > 0.02 > q["S_234"] > 0
    assert not r.passed and r.extra["worst_stance"] == "S_234" and r.time == plan.times[31] and r.finger is None


def test_contacts_below_the_equator_lose_force_closure():
    """Four contacts at u = -0.7 on the x = +-y meridians: the inward normals tilt up by 31.8 deg,
    more than the friction cone (mu = 0.5, 26.6 deg) can tilt back: no force closure.  The
    contacts themselves are valid (on the surface, fixed)."""
    egg = Egg()
    hand = Hand.paper()
    base = clear_plan()
    contacts = diagonal_contacts(egg)
    contacts[:, 0] = -0.7
    n = egg.normal(contacts[:, 0], contacts[:, 1])
    assert math.degrees(math.asin(-n[0, 2])) > math.degrees(math.atan(0.5))
    q = solve_grasp(hand, egg, contacts, posture="elbow_down").q
    T = 3
    plan = base.with_(times=np.arange(T) * 0.01, q=np.tile(q, (T, 1)), object_position=np.zeros((T, 3)),
                      object_rotation=np.tile(np.eye(3), (T, 1, 1)), in_contact=np.ones((T, 4), bool),
                      fitted=np.tile(contacts, (T, 1, 1)), fingertips_palm=np.tile(hand.fingertip_positions(q), (T, 1, 1)),
                      active_input=[""] * T, stratum=["S_1234"] * T, segments=[])
    rep = check_plan(plan, checks=["force_closure", "contact_drift", "contact_on_surface"])
    assert rep.failed == ("force_closure",)
    assert rep.worst("force_closure") < 0 and rep["force_closure"].time == 0.0
    assert check_plan(plan, friction=1.0, checks=["force_closure"]).passed  # 45 deg cones suffice


def test_fewer_than_three_contacts_never_force_closure():
    plan = clear_plan()
    flags = plan.in_contact.copy()
    flags[50:60, 1] = False  # finger 2 "lets go" while finger 1 is free: stance S_34
    rep = check_plan(plan.with_(in_contact=flags), checks=["force_closure"])
    r = rep["force_closure"]
    assert not r.passed and r.extra["worst_stance"] == "S_34" and r.time == plan.times[50]
    assert "< 3 fingers" in r.detail


def test_quality_sign_agrees_with_an_lp():
    """Origin strictly inside conv(W) <=> rank 6 and max_s {sum l_j w_j = 0, sum l_j = 1, l_j >= s} > 0."""
    from scipy.optimize import linprog

    egg = Egg()
    rng = np.random.default_rng(20261213)
    checked, kinds = 0, set()
    for trial in range(40):
        m = int(rng.integers(2, 5))
        uv = np.column_stack([rng.uniform(-1.0, 1.0, m), rng.uniform(-math.pi, math.pi, m)])
        pts = egg.point(uv[:, 0], uv[:, 1])
        W = grasp_wrenches(pts, egg.normal(uv[:, 0], uv[:, 1]), float(rng.choice([0.2, 0.5, 1.0])),
                           torque_scale=egg.bounding_radius)
        qual = force_closure_quality(W)
        if qual != 0 and abs(qual) < 1e-6:  # on the boundary: the LP's sign is round-off there
            continue
        n = W.shape[0]
        # variables (l_1..l_n, s); maximise s
        A_eq = np.vstack([np.hstack([W.T, np.zeros((6, 1))]), np.hstack([np.ones((1, n)), np.zeros((1, 1))])])
        b_eq = np.concatenate([np.zeros(6), [1.0]])
        A_ub = np.hstack([-np.eye(n), np.ones((n, 1))])  # s - l_j <= 0
        lp = linprog(np.r_[np.zeros(n), -1.0], A_ub=A_ub, b_ub=np.zeros(n), A_eq=A_eq, b_eq=b_eq,
                     bounds=[(0, None)] * n + [(None, None)], method="highs")
        interior = lp.status == 0 and -lp.fun > 1e-9 and np.linalg.matrix_rank(W - W.mean(0), 1e-10) == 6
        assert (qual > 0) == interior, (trial, qual, lp.status, lp.fun)
        checked += 1
        kinds.add(qual > 0)
    assert checked >= 35 and kinds == {True, False}  # both outcomes exercised


def test_grasp_wrenches_inscribed_cone():
    """Edges have unit normal component and tangential part mu: they lie on the true cone."""
    n = np.array([[0.0, 0.0, 1.0]])
    W = grasp_wrenches([[0.0, 0.0, 1.0]], n, 0.5, n_edges=8)
    assert W.shape == (8, 6)
    np.testing.assert_allclose(W[:, 2], -1.0)
    np.testing.assert_allclose(np.linalg.norm(W[:, :2], axis=1), 0.5)
    np.testing.assert_allclose(W[:, 3:], np.cross([0.0, 0.0, 1.0], W[:, :3]))
    assert grasp_wrenches([[0, 0, 1.0]], n, 0.0).shape == (1, 6)


# --------------------------------------------------------------------------- report / inputs
def test_report_api_and_json():
    rep = check_plan(paper_plan())
    d = rep.to_dict()
    text = json.dumps(d, allow_nan=False)  # strictly JSON: no NaN or inf anywhere
    back = json.loads(text)
    assert back["failed"] == ["link_clearance"] and back["passed"] is False
    assert [r["name"] for r in back["results"]] == list(CHECK_NAMES)
    assert back["parameters"]["friction"] == 0.5 and back["timings"]["total"] > 0
    table = rep.table()
    lines = table.splitlines()
    assert lines[-1] == "FAILED: link_clearance"
    for name in CHECK_NAMES:
        assert any(line.startswith(name) for line in lines)
    assert rep.worst("link_clearance") == rep["link_clearance"].worst
    with pytest.raises(InvalidInputError, match="unknown check"):
        rep.result("nope")


def test_selecting_checks():
    rep = check_plan(clear_plan(), checks=["sigma_min", "joint_limits"])
    assert [r.name for r in rep.results if r.applicable] == ["sigma_min", "joint_limits"]
    assert rep["link_clearance"].status == "N/A" and rep.passed


@pytest.mark.parametrize("kwargs, message", [
    ({"friction": -0.1}, "friction coefficient must be >= 0"),
    ({"friction": float("nan")}, "friction coefficient must be finite"),
    ({"friction": "x"}, "friction coefficient must be a number"),
    ({"sigma_min_threshold": float("inf")}, "sigma_min threshold must be finite"),
    ({"drift_tol": 0.0}, "contact drift tolerance must be > 0"),
    ({"checks": ["drift"]}, "unknown checks"),
    ({"mesh_resolution": (2, 4)}, "mesh_resolution must be at least"),
    ({"mesh_resolution": (64, 300)}, "n_v <= 250"),
])
def test_bad_parameters(kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        check_plan(clear_plan(), **kwargs)


def test_plan_not_fitting_its_hand():
    plan = clear_plan()
    with pytest.raises(PlanFormatError, match="nq = 12"):
        check_plan(plan.with_(q=plan.q[:, :9]))
    R = plan.object_rotation.copy()
    R[5] *= 1.01
    with pytest.raises(PlanFormatError, match=r"object_rotation\[5\].*not a rotation"):
        check_plan(plan.with_(object_rotation=R))
    with pytest.raises(InvalidInputError, match="unknown surface kind"):
        check_plan(plan.with_(surface={"kind": "cube"}))


def test_another_hand_runs_every_check_without_the_paper_policy():
    """The Allegro hand (4 fingers x 4 joints, metres): nothing assumes the paper's hand.  The
    quadrants are not applicable, the fingertip spheres (collision geometry on the tip frames)
    are left out of link clearance, joints are named from its URDF."""
    hand = Hand.allegro()
    T = 3
    q = np.tile(hand.neutral(), (T, 1))
    tips = hand.fingertip_positions(q[0])
    ball = Sphere(0.02)
    centre = tips[:3].mean(axis=0) + [0.05, 0.0, 0.0]  # a small ball in front of the fingers, clear of them
    plan = Plan(method="synthetic", times=np.arange(T) * 0.1, q=q, object_position=np.tile(centre, (T, 1)),
                object_rotation=np.tile(np.eye(3), (T, 1, 1)), surface=ball.to_dict(),
                in_contact=np.zeros((T, 4), bool), fitted=np.zeros((T, 4, 3)), fingertips_palm=np.tile(tips, (T, 1, 1)),
                active_input=[""] * T, stratum=["S_none"] * T, segments=[], hand_urdf=hand.urdf,
                fingertip_frames=list(hand.fingertip_frames), hand_name=hand.name, package_dirs=list(hand.package_dirs))
    rep = check_plan(plan, sigma_min_threshold=0.01)  # metres per radian: the paper's 0.05 is in link lengths
    assert not rep["quadrant"].applicable
    assert sorted(rep.parameters["excluded_geometries"]) == sorted(f"{f}_0" for f in hand.fingertip_frames)
    assert rep["joint_limits"].passed and rep["joint_limits"].detail.startswith("joint joint_")
    assert rep["free_tip_outside"].passed and rep["link_clearance"].passed and rep["sigma_min"].passed
    assert not rep["force_closure"].passed and rep["force_closure"].extra["worst_stance"] == "S_none"
    np.testing.assert_allclose(rep.worst("free_tip_outside"),
                               np.min(np.linalg.norm(tips - centre, axis=1)) - ball.radius, atol=1e-12)
