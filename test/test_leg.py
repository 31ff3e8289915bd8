"""Leg kinematics and Lagrange dynamics checked against their definitions."""

import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.model.leg import (
    UnreachableTargetError,
    bias_forces,
    clamp_to_reach,
    energy,
    forward_kinematics,
    inverse_kinematics,
    jacobian,
    knee_position,
    mass_matrix,
)

LEG = load_params().leg
RNG = np.random.default_rng(7)


def _paper_branch_angles(n):
    """Joint angles on the paper's knee branch (theta2 in (-pi, 0)), away from singularities."""
    t1 = RNG.uniform(-math.pi, math.pi, n)
    t2 = RNG.uniform(-math.pi + 0.05, -0.05, n)
    return np.stack((t1, t2), axis=-1)


def test_forward_kinematics_matches_eq_7_8():
    q = np.array([0.3, -0.7])
    x, y = forward_kinematics(q, LEG)
    assert x == pytest.approx(LEG.L1 * math.cos(0.3) + LEG.L2 * math.cos(-0.4))
    assert y == pytest.approx(-LEG.L1 * math.sin(0.3) - LEG.L2 * math.sin(-0.4))


def test_inverse_of_forward_round_trips_over_workspace():
    q = _paper_branch_angles(2000)
    x, y = forward_kinematics(q, LEG)
    t1, t2 = inverse_kinematics(x, y, LEG)
    # Same angles (theta1 modulo 2 pi) ...
    assert np.allclose(np.angle(np.exp(1j * (t1 - q[:, 0]))), 0, atol=1e-9)
    assert np.allclose(t2, q[:, 1], atol=1e-9)
    # ... and the same foot position.
    x2, y2 = forward_kinematics(np.stack((t1, t2), -1), LEG)
    assert np.allclose(x2, x, atol=1e-12) and np.allclose(y2, y, atol=1e-12)


def test_inverse_keeps_the_paper_knee_branch_for_a_foot_below_the_hip():
    t1, t2 = inverse_kinematics(-0.05, -0.15, LEG)
    assert -math.pi < t2 < 0
    kx, _ = knee_position([t1, t2], LEG)
    assert kx < -0.05  # the knee sits outward of the foot (hip-frame -x)


@pytest.mark.parametrize("target", [(0.0, -0.25), (0.0, -0.005), (0.3, 0.0)])
def test_unreachable_target_names_target_and_range(target):
    with pytest.raises(UnreachableTargetError) as err:
        inverse_kinematics(*target, LEG)
    msg = str(err.value)
    assert f"{target[0]:.4f}" in msg and f"{target[1]:.4f}" in msg
    assert f"{LEG.reach_min:.4f}" in msg and f"{LEG.reach_max:.4f}" in msg


def test_clamp_to_reach_pulls_targets_inside():
    x, y, clamped = clamp_to_reach(np.array([0.0, 0.0]), np.array([-0.25, -0.15]), LEG)
    assert clamped.tolist() == [True, False]
    assert math.hypot(x[0], y[0]) == pytest.approx(LEG.reach_max - 0.005)
    assert y[1] == -0.15
    inverse_kinematics(x, y, LEG)  # reachable now


def test_jacobian_matches_finite_differences():
    q = _paper_branch_angles(50)
    eps = 1e-6
    J = jacobian(q, LEG)
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = eps
        xp, yp = forward_kinematics(q + dq, LEG)
        xm, ym = forward_kinematics(q - dq, LEG)
        assert np.allclose(J[:, 0, j], (xp - xm) / (2 * eps), atol=1e-8)
        assert np.allclose(J[:, 1, j], (yp - ym) / (2 * eps), atol=1e-8)


def test_mass_matrix_is_symmetric_positive_definite_and_gives_kinetic_energy():
    q = _paper_branch_angles(200)
    M = mass_matrix(q, LEG)
    assert np.allclose(M, np.swapaxes(M, -1, -2))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    # K = 1/2 sum m_i |v_i|^2 computed from the point velocities (finite differences).
    qd = RNG.normal(size=(200, 2))
    eps = 1e-7
    kx1, ky1 = knee_position(q + eps * qd, LEG)
    kx0, ky0 = knee_position(q - eps * qd, LEG)
    fx1, fy1 = forward_kinematics(q + eps * qd, LEG)
    fx0, fy0 = forward_kinematics(q - eps * qd, LEG)
    vk2 = ((kx1 - kx0) ** 2 + (ky1 - ky0) ** 2) / (2 * eps) ** 2
    vf2 = ((fx1 - fx0) ** 2 + (fy1 - fy0) ** 2) / (2 * eps) ** 2
    kinetic = 0.5 * (LEG.m1 * vk2 + LEG.m2 * vf2)
    assert np.allclose(0.5 * np.einsum("ni,nij,nj->n", qd, M, qd), kinetic, rtol=1e-6)


def test_gravity_torque_is_the_gradient_of_potential_energy():
    q = _paper_branch_angles(100)
    G = bias_forces(q, np.zeros_like(q), LEG)
    eps = 1e-6
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = eps
        dP = (energy(q + dq, np.zeros_like(q), LEG) - energy(q - dq, np.zeros_like(q), LEG))
        assert np.allclose(G[:, j], dP / (2 * eps), atol=1e-8)
    # The printed eq. 3 gravity term (m1 - m2) g L1 cos(theta1) + ... is not this.
    t1, t2 = q[:, 0], q[:, 1]
    printed = (LEG.m1 - LEG.m2) * LEG.g * LEG.L1 * np.cos(t1) + LEG.m2 * LEG.g * LEG.L2 * np.cos(
        t1 + t2
    )
    assert not np.allclose(G[:, 0], printed, atol=1e-3)


def test_undamped_unactuated_leg_conserves_energy():
    """A free double pendulum (hip fixed, no torque, no damping) keeps its energy."""
    q = np.array([[0.3, -1.0], [2.0, -0.5]])
    qd = np.zeros_like(q)
    e0 = energy(q, qd, LEG)
    h = 2e-5
    for _ in range(25000):  # 0.5 s, symplectic Euler
        qdd = np.linalg.solve(mass_matrix(q, LEG), -bias_forces(q, qd, LEG)[..., None])[..., 0]
        qd = qd + h * qdd
        q = q + h * qd
    swing = LEG.g * (LEG.m1 * LEG.L1 + LEG.m2 * (LEG.L1 + LEG.L2))  # energy scale of the swing
    assert np.all(np.abs(energy(q, qd, LEG) - e0) < 2e-3 * swing)
    assert np.all(np.abs(qd).max(axis=-1) > 0.5)  # it really swung


def test_batched_shapes():
    q = _paper_branch_angles(12).reshape(3, 2, 2, 2)
    assert jacobian(q, LEG).shape == (3, 2, 2, 2, 2)
    assert mass_matrix(q, LEG).shape == (3, 2, 2, 2, 2)
    assert bias_forces(q, q, LEG).shape == (3, 2, 2, 2)
    assert forward_kinematics(q, LEG)[0].shape == (3, 2, 2)
