"""The hand of section 2 of [HLP]: generated URDF, Pinocchio kinematics, eq. (3)."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from conftest import central_difference
from hand_models import PAPER_FINGER_BASES, paper_hand_urdf
from hand_models.paper_hand import paper_finger_fk, paper_finger_ik, paper_finger_jacobian, paper_jacobian_eq3

# Central differences with h = 1e-6 on trigonometric maps with unit links: truncation
# ~h^2 = 1e-12, round-off ~eps/h = 2e-10; 1e-8 leaves two orders of margin.
FD_TOL = 1e-8


def test_urdf_names_and_structure():
    model = pin.buildModelFromXML(paper_hand_urdf())
    assert model.nq == 12
    names = [model.names[j] for j in range(1, model.njoints)]
    assert names == [f"finger{i}_joint{j}" for i in range(1, 5) for j in range(1, 4)]
    for i in range(1, 5):
        assert model.existFrame(f"finger{i}_tip")
    # joint 1 of each finger sits at T_p0f_i and turns about the base z axis
    for i, T in enumerate(PAPER_FINGER_BASES, start=1):
        j = model.getJointId(f"finger{i}_joint1")
        M = model.jointPlacements[j]
        np.testing.assert_allclose(M.rotation, T[:3, :3], atol=1e-15)
        np.testing.assert_allclose(M.translation, T[:3, 3], atol=1e-15)
        assert model.joints[j].shortname() == "JointModelRZ"
    # joint 2 turns in [-pi/2, 3pi/2] so that the elbow-down posture (q2 ~ 168 deg) is not at the seam
    np.testing.assert_allclose(model.lowerPositionLimit, np.tile([-math.pi, -math.pi / 2, -math.pi], 4))
    np.testing.assert_allclose(model.upperPositionLimit, np.tile([math.pi, 3 * math.pi / 2, math.pi], 4))
    sym = pin.buildModelFromXML(paper_hand_urdf(lower=-math.pi, upper=math.pi))
    np.testing.assert_allclose(sym.lowerPositionLimit, -math.pi)
    np.testing.assert_allclose(sym.upperPositionLimit, math.pi)


def test_urdf_has_link_and_tip_geometry():
    text = paper_hand_urdf()
    gm = pin.buildGeomFromUrdfString(pin.buildModelFromXML(text), text, pin.GeometryType.COLLISION)
    names = [g.name for g in gm.geometryObjects]
    # a sphere at each of the 3 joints, a cylinder along each of the 2 unit links
    # (joints 1 and 2 coincide, so link 1 has no length), four palm mounts; the tip
    # sphere is visual only and the distal cylinder stops tip_exclusion short of the tip
    assert sum(n.startswith("finger1_link") for n in names) == 5
    assert sum(n.startswith("finger1_tip") for n in names) == 0
    assert sum(n.startswith("palm") for n in names) == 4
    vis = pin.buildGeomFromUrdfString(pin.buildModelFromXML(text), text, pin.GeometryType.VISUAL)
    assert sum(g.name.startswith("finger1_tip") for g in vis.geometryObjects) == 1
    distal = [g for g in gm.geometryObjects if g.name.startswith("finger1_link3") and hasattr(g.geometry, "halfLength")]
    assert len(distal) == 1 and 2 * distal[0].geometry.halfLength == pytest.approx(0.9)


def test_fk_of_all_fingers_matches_closed_form(paper_hand, rng):
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 12)
        tips = paper_hand.fingertip_positions(q)
        for i in range(1, 5):
            np.testing.assert_allclose(tips[i - 1], paper_finger_fk(q[3 * i - 3: 3 * i], i), atol=1e-14)


def test_pinocchio_jacobians_vs_finite_differences(paper_hand, rng):
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 12)
        Js = paper_hand.fingertip_jacobians(q)
        for f in paper_hand.fingers:
            def tip(qf, f=f):
                return paper_hand.fingertip_positions(paper_hand.set_finger(q, f.index, qf))[f.index - 1]
            np.testing.assert_allclose(Js[f.index - 1], central_difference(tip, q[f.idx_q]), atol=FD_TOL)
            np.testing.assert_allclose(Js[f.index - 1], paper_finger_jacobian(q[f.idx_q], f.index), atol=1e-14)


def test_eq3_columns_1_and_2_exact_column_3_negated(paper_hand, rng):
    """Eq. (3) as printed: columns 1, 2 are finger 1's Jacobian; column 3 is minus the derivative."""
    for _ in range(200):
        q = rng.uniform(-math.pi, math.pi, 12)
        J = paper_hand.fingertip_jacobians(q)[0]
        P = paper_jacobian_eq3(q[:3])
        np.testing.assert_allclose(P[:, :2], J[:, :2], atol=1e-14)
        np.testing.assert_allclose(P[:, 2], -J[:, 2], atol=1e-14)


def test_eq3_column_3_is_no_derivative(rng):
    """No forward kinematics gives eq. (3): its mixed partials d(col 2)/dq3 and d(col 3)/dq2 disagree.

    A Jacobian J = dp/dq must satisfy dJ[:,1]/dq3 = dJ[:,2]/dq2 (symmetry of second
    derivatives).  For eq. (3) the two sides are negatives of each other.
    """
    worst = 0.0
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 3)
        d_col2_dq3 = central_difference(lambda x: paper_jacobian_eq3(np.array([q[0], q[1], x[0]]))[:, 1], q[2:3])[:, 0]
        d_col3_dq2 = central_difference(lambda x: paper_jacobian_eq3(np.array([q[0], x[0], q[2]]))[:, 2], q[1:2])[:, 0]
        np.testing.assert_allclose(d_col2_dq3, -d_col3_dq2, atol=FD_TOL)
        worst = max(worst, float(np.abs(d_col2_dq3 - d_col3_dq2).max()))
    assert worst > 0.1  # the integrability condition fails by O(1), not by round-off


def test_initial_grasp_facts(symmetric_paper_hand, egg):
    """Facts of the issue: q1 = 45 deg, two postures each with a q1 - 180 copy, sigma_min 0.4035, ...

    Taken with every joint in [-pi, pi], the ranges the facts speak of.
    """
    paper_hand = symmetric_paper_hand
    s = 1 / math.sqrt(2)
    targets = np.array([[s, s, 0], [s, -s, 0], [-s, s, 0], [-s, -s, 0]])
    for i, target in enumerate(targets, start=1):
        base = PAPER_FINGER_BASES[i - 1][:3, 3]
        assert np.linalg.norm(target - base) == pytest.approx(math.sqrt(2) - 1, abs=1e-15)
        branches = paper_hand.ik_branches(i, target)
        assert len(branches) == 4
        q1s = sorted(round(math.degrees(b[0]), 9) for b in branches)
        assert q1s == [-135.0, -135.0, 45.0, 45.0]
        sig = [paper_hand.sigma_min(paper_hand.set_finger(paper_hand.neutral(), i, b))[i - 1] for b in branches]
        np.testing.assert_allclose(sig, 0.40346334302, atol=1e-10)
        # elbow down: |q2| about 12 deg from pi -> the +-pi limits are tight
        gap = min(math.pi - abs(b[1]) for b in branches)
        assert math.degrees(gap) == pytest.approx(11.95, abs=0.01)
    assert egg.point(math.pi / 2 - 1e-9, 0.0)[2] == pytest.approx(math.pi / 2)
    assert math.pi / 2 > math.sqrt(2)


def test_numeric_ik_branches_equal_closed_form(symmetric_paper_hand, rng):
    """Multi-start numeric IK (Pinocchio) vs the closed-form solution, on random reachable targets."""
    paper_hand = symmetric_paper_hand
    checked = 0
    for _ in range(30):
        i = int(rng.integers(1, 5))
        q = rng.uniform(-math.pi, math.pi, 3)
        target = paper_finger_fk(q, i)
        closed = paper_finger_ik(target, i)
        numeric = paper_hand.ik_branches(i, target)
        inside = [c for c in closed if np.all(np.abs(c) < math.pi - 1e-6)]
        assert len(numeric) == len(inside)
        for c in inside:
            assert min(np.abs(n - c).max() for n in numeric) < 1e-8
        for n in numeric:  # every branch reproduces its target
            tip = paper_hand.fingertip_positions(paper_hand.set_finger(paper_hand.neutral(), i, n))[i - 1]
            assert np.linalg.norm(tip - target) < 1e-11
        checked += len(numeric)
    assert checked >= 60
