"""Hand kinematics over pin.Model: sigma_min, limits, IK; the Allegro hand; the CasADi transcription."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import central_difference
from hand_models import ALLEGRO_TIP_FRAMES
from stratopt.errors import FrameNotFoundError, IKError, InvalidInputError
from stratopt.kinematics.hand import Hand
from stratopt.kinematics.symbolic import SymbolicHand

FD_TOL = 1e-8  # central differences, h = 1e-6


def test_sigma_min_and_margins(symmetric_paper_hand, rng):
    paper_hand = symmetric_paper_hand
    q = rng.uniform(-3, 3, 12)
    s = paper_hand.sigma_min(q)
    for f, J in zip(paper_hand.fingers, paper_hand.fingertip_jacobians(q)):
        assert s[f.index - 1] == pytest.approx(np.linalg.svd(J, compute_uv=False).min(), abs=1e-15)
    m = paper_hand.joint_limit_margins(q)
    np.testing.assert_allclose(m, math.pi - np.abs(q), atol=1e-15)
    assert paper_hand.joint_limit_margins(np.full(12, 3.5)).max() < 0  # outside: negative


def test_ik_unreachable_raises(paper_hand):
    with pytest.raises(IKError, match="out of reach"):
        paper_hand.ik_branches(1, [5.0, 5.0, 0.0])


def test_unknown_frame_lists_valid_names():
    from hand_models import paper_hand_urdf

    with pytest.raises(FrameNotFoundError, match="finger1_tip"):
        Hand.from_urdf_string(paper_hand_urdf(), ["finger9_tip"])


def test_bad_q_shape(paper_hand):
    with pytest.raises(InvalidInputError, match="nq = 12"):
        paper_hand.fingertip_positions(np.zeros(11))
    with pytest.raises(InvalidInputError, match="finite"):
        paper_hand.fingertip_positions(np.full(12, np.nan))
    with pytest.raises(InvalidInputError, match="allowed 1..4"):
        paper_hand.finger(5)


def test_allegro_loads_through_the_same_interface(allegro_hand, rng):
    h = allegro_hand
    assert h.n_fingers == 4 and h.nq == 16
    assert h.fingertip_frames == ALLEGRO_TIP_FRAMES
    assert [f.n_joints for f in h.fingers] == [4, 4, 4, 4]
    assert sorted(np.concatenate([f.idx_q for f in h.fingers]).tolist()) == list(range(16))
    for _ in range(20):
        q = rng.uniform(h.lower, h.upper)
        Js = h.fingertip_jacobians(q)
        for f in h.fingers:
            assert Js[f.index - 1].shape == (3, 4)
            fd = central_difference(lambda x, f=f: h.fingertip_positions(h.set_finger(q, f.index, x))[f.index - 1], q[f.idx_q])
            np.testing.assert_allclose(Js[f.index - 1], fd, atol=FD_TOL)
    assert np.all(h.sigma_min(h.neutral()) > 0)


def test_allegro_redundant_ik_and_null_space(allegro_hand):
    h = allegro_hand
    q0 = h.neutral()
    tips = h.fingertip_positions(q0)
    target = tips[0] + np.array([0.0, 0.005, -0.01])
    q = h.solve_finger_ik(1, target, q0)
    assert np.linalg.norm(h.fingertip_positions(q)[0] - target) < 1e-11
    assert np.all(h.joint_limit_margins(q) >= 0)
    np.testing.assert_array_equal(np.delete(q, h.finger(1).idx_q), np.delete(q0, h.finger(1).idx_q))
    with pytest.raises(InvalidInputError, match="4 joints"):
        h.ik_branches(1, target)
    # redundant joint rates: minimum norm + null-space term still realise the tip velocity
    v = np.zeros((4, 3))
    v[0] = (0.01, -0.02, 0.005)
    qd = h.joint_rates_from_tip_velocities(q, v, q_null_rate=h.neutral() - q)
    J = h.fingertip_jacobians(q)[0]
    np.testing.assert_allclose(J @ qd[h.finger(1).idx_v], v[0], atol=1e-14)


@pytest.mark.parametrize("which", ["paper", "allegro"])
def test_casadi_kinematics_equal_pinocchio(which, paper_hand, allegro_hand):
    """The CasADi SX transcription equals Pinocchio's FK and Jacobians within 1e-12 (1000 seeded configurations)."""
    hand = paper_hand if which == "paper" else allegro_hand
    sym = SymbolicHand(hand)
    rng = np.random.default_rng(7)
    lo = np.maximum(hand.lower, -2 * math.pi)
    hi = np.minimum(hand.upper, 2 * math.pi)
    worst_p = worst_j = 0.0
    for _ in range(1000):
        q = rng.uniform(lo, hi)
        worst_p = max(worst_p, np.abs(sym.fingertip_positions(q) - hand.fingertip_positions(q)).max())
        for a, b in zip(sym.fingertip_jacobians(q), hand.fingertip_jacobians(q)):
            worst_j = max(worst_j, np.abs(a - b).max())
    assert worst_p < 1e-12 and worst_j < 1e-12
