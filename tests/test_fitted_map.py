"""Eq. (29) object2palm and its inverse; the input transforms eqs. (10), (20), (22), (30), (32)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import central_difference, random_rotation
from hand_models import Egg
from stratopt.errors import InvalidInputError, SingularConfigurationError
from stratopt.grasp import diagonal_contacts, solve_grasp
from stratopt.kinematics.fitted_map import (
    fitted_tip_velocities,
    joint_rates_fitted,
    object2palm,
    palm2object,
)


def test_object2palm_round_trip_random_poses(egg, rng):
    worst = 0.0
    for _ in range(200):
        R, p = random_rotation(rng), rng.normal(size=3)
        uvz = np.column_stack([rng.uniform(-1.3, 1.3, 4), rng.uniform(-math.pi, math.pi, 4), rng.uniform(-0.1, 0.6, 4)])
        palm = object2palm(egg, R, p, uvz)
        back = palm2object(egg, R, p, palm, guess=uvz + 0.01)
        worst = max(worst, np.abs(back[:, [0, 2]] - uvz[:, [0, 2]]).max(),
                    np.abs(np.remainder(back[:, 1] - uvz[:, 1] + math.pi, 2 * math.pi) - math.pi).max())
    assert worst < 1e-10


def test_object2palm_is_eq29(egg, rng):
    R, p = random_rotation(rng), rng.normal(size=3)
    u, v, z = 0.3, 2.0, 0.25
    c, _, _, n = egg.frame(u, v)
    np.testing.assert_allclose(object2palm(egg, R, p, [u, v, z]), p + R @ (c + z * n), atol=1e-15)


def test_fitted_velocities_vs_finite_difference_of_eq29(egg, rng):
    """d/dt object2palm(R(t), p(t), uvz(t)) equals fitted_tip_velocities (object moving, finger free)."""
    R0, p0 = random_rotation(rng), rng.normal(size=3)
    uvz0 = np.array([[0.2, 0.5, 0.0], [-0.3, 2.0, 0.3]])
    v_o, w_o = rng.normal(size=3), rng.normal(size=3)
    rates = np.array([[0.0, 0.0, 0.0], [0.4, -0.7, 0.2]])

    def pose(t):
        w = w_o * t
        th = np.linalg.norm(w)
        K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / th
        Rt = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K  # exp([w t]x)
        return Rt @ R0, p0 + v_o * t

    def tips(t):
        R, p = pose(t[0])
        return object2palm(egg, R, p, uvz0 + rates * t[0]).reshape(-1)

    fd = central_difference(tips, np.array([0.0]))[:, 0].reshape(2, 3)
    v = fitted_tip_velocities(egg, R0, p0, uvz0, v_o, w_o, rates)
    np.testing.assert_allclose(v, fd, atol=1e-8)


def test_joint_rates_realise_the_fictitious_inputs(paper_hand, egg, rng):
    """J_i qdot_i equals the fingertip velocity each stratum asks for (eqs. 30 and 32)."""
    grasp = solve_grasp(paper_hand, egg, diagonal_contacts(egg))
    v_o, w_o = rng.normal(size=3), rng.normal(size=3)
    for free in (None, 1, 3):
        rates = np.zeros((4, 3))
        if free:
            rates[free - 1] = rng.normal(size=3)
        qd = joint_rates_fitted(paper_hand, grasp.q, egg, np.eye(3), np.zeros(3), grasp.contacts, v_o, w_o, rates)
        want = fitted_tip_velocities(egg, np.eye(3), np.zeros(3), grasp.contacts, v_o, w_o, rates)
        for f, J in zip(paper_hand.fingers, paper_hand.fingertip_jacobians(grasp.q)):
            np.testing.assert_allclose(J @ qd[f.idx_v], want[f.index - 1], atol=1e-12)


def test_eq10_object_motion_matches_eq30_with_zero_fitted_rates(paper_hand, egg, rng):
    grasp = solve_grasp(paper_hand, egg, diagonal_contacts(egg))
    v_o, w_o = rng.normal(size=3), rng.normal(size=3)
    a = paper_hand.joint_rates_object_motion(grasp.q, np.zeros(3), v_o, w_o)
    b = joint_rates_fitted(paper_hand, grasp.q, egg, np.eye(3), np.zeros(3), grasp.contacts, v_o, w_o)
    np.testing.assert_allclose(a, b, atol=1e-12)
    # eq. (22): finger 2 free with its own palm velocity
    vfree = rng.normal(size=3)
    c = paper_hand.joint_rates_object_motion(grasp.q, np.zeros(3), v_o, w_o, {2: vfree})
    J2 = paper_hand.fingertip_jacobians(grasp.q)[1]
    np.testing.assert_allclose(J2 @ c[paper_hand.finger(2).idx_v], vfree, atol=1e-12)
    np.testing.assert_allclose(np.delete(c, paper_hand.finger(2).idx_v), np.delete(a, paper_hand.finger(2).idx_v), atol=1e-14)


def test_integrating_eq30_keeps_contacts_glued(paper_hand, egg):
    """Forward simulation: integrate qdot of eq. (30) for a rotation; the fingertips stay on their contacts."""
    grasp = solve_grasp(paper_hand, egg, diagonal_contacts(egg))
    w = np.array([1.0, 1.0, 1.0]) / math.sqrt(3) * 0.5  # rad/s about [1 1 1]
    q, T, n = grasp.q.copy(), 0.4, 400
    dt = T / n

    def qdot(q, t):
        th = np.linalg.norm(w) * t
        k = w / np.linalg.norm(w)
        K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K
        return joint_rates_fitted(paper_hand, q, egg, R, np.zeros(3), grasp.contacts, np.zeros(3), w), R

    for k in range(n):  # classical RK4
        t = k * dt
        k1, _ = qdot(q, t)
        k2, _ = qdot(q + dt / 2 * k1, t + dt / 2)
        k3, _ = qdot(q + dt / 2 * k2, t + dt / 2)
        k4, _ = qdot(q + dt * k3, t + dt)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    _, R = qdot(q, T)
    want = object2palm(egg, R, np.zeros(3), grasp.contacts)
    # RK4 global error ~ C dt^4 with dt = 1e-3 -> ~1e-12; 1e-9 allows for C
    assert np.abs(paper_hand.fingertip_positions(q) - want).max() < 1e-9


def test_singular_configuration_names_finger(paper_hand):
    q = np.zeros(12)
    q[3:6] = (0.3, 0.7, 0.0)  # finger 2 stretched straight: rank-deficient Jacobian
    q[[1, 2, 7, 8, 10, 11]] = (0.5, -1.0, 0.5, -1.0, 0.5, -1.0)  # r = sin q2 + sin(q2 - q3) != 0
    with pytest.raises(SingularConfigurationError, match="finger 2") as info:
        paper_hand.joint_rates_from_tip_velocities(q, np.ones((4, 3)))
    assert info.value.finger == 2 and info.value.sigma_min < 1e-12
    with pytest.raises(SingularConfigurationError, match="finger 2"):
        paper_hand.check_nonsingular(q)


def test_bad_inputs(egg):
    with pytest.raises(InvalidInputError, match="rotation"):
        object2palm(egg, np.ones((3, 3)), np.zeros(3), [0.1, 0.2, 0.0])
    with pytest.raises(InvalidInputError, match="3-vector"):
        object2palm(egg, np.eye(3), [0, 0], [0.1, 0.2, 0.0])
    with pytest.raises(InvalidInputError, match="shape"):
        fitted_tip_velocities(egg, np.eye(3), np.zeros(3), [0.1, 0.2, 0.0], np.zeros(3), np.zeros(3))
    assert isinstance(Egg(), type(egg))
