"""The coupled base-and-legs model (base.dynamics: multibody, rlg_sim.model.multibody).

Checked on what the derivation must give, not on its own formulas: M against the kinetic
energy of the point masses, the velocity terms, gravity and the foot forces against
Lagrange's equations by finite differences, the torque limit's active set against every
active set, then the invariants of the whole step: momentum of the free-floating gear with
its joints driven, energy of the passive gear, the flat-ground equilibrium of both models.
"""

import itertools
import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing
from rlg_sim.loop.stepper import LandingStepper
from rlg_sim.model.multibody import (
    _MAX_ITER,
    centre_of_mass,
    generalised_terms,
    mass_points,
    servo_solve4,
)
from rlg_sim.model.plant import Plant
from rlg_sim.params.params import ConfigError, mass_split

PARAMS = load_params()
MB = PARAMS.with_overrides({"base.dynamics": "multibody"})


def _model(**changes):
    """The multibody plant's ModelConstants, with fields replaced (g = 0 where the file
    forbids it)."""
    return Plant(MB).model._replace(**changes)


def _coords(Q, Qd):
    """Plant-state arrays (batch 1) of generalised coordinates Q and rates Qd (7,)."""
    return (np.array(Q[3:], dtype=float).reshape(1, 2, 2),
            np.array(Qd[3:], dtype=float).reshape(1, 2, 2),
            np.array([Q[0] + 1j * Q[1]]), np.array([Qd[0] + 1j * Qd[1]]),
            np.array([Q[2]]), np.array([Qd[2]]))


def _kinetic(model, Q, Qd):
    """T [J] from the masses' velocities (mass_points) and the base body's rotation."""
    q, qd, pos, vel, roll, rate = _coords(Q, Qd)
    _, v, m = mass_points(q, qd, pos, vel, roll, rate, model)
    return float(0.5 * (np.abs(v[0]) ** 2 @ m) + 0.5 * model.body_inertia * Qd[2] ** 2)


def _positions(model, Q):
    q, qd, pos, vel, roll, rate = _coords(Q, np.zeros(7))
    x, _, m = mass_points(q, qd, pos, vel, roll, rate, model)
    return x[0], m


def _random_state(rng):
    """A gear state near the descent posture, moving: Q and Qd (7,) each."""
    t1, t2 = Plant(PARAMS).posture_angles()
    Q = np.array([0.3, 1.2, 0.0, t1, t2, t1, t2]) + rng.uniform(-0.5, 0.5, 7)
    Qd = rng.normal(0.0, 2.0, 7)
    return Q, Qd


def _terms(model, Q, Qd, foot_force=(0j, 0j), **kw):
    return generalised_terms(model, Q[3:].reshape(2, 2), Qd[3:].reshape(2, 2), Q[2], Qd[2],
                             np.array(foot_force), **kw)


# -- the split of the file's mass ---------------------------------------------------------
def test_the_default_is_the_papers_point_mass_model():
    assert PARAMS.base.dynamics == "point_mass"
    assert not Plant(PARAMS).model.multibody and Plant(MB).model.multibody


def test_the_split_keeps_the_files_totals_at_the_descent_posture():
    model = Plant(MB).model
    split = mass_split(MB)
    leg = MB.leg
    assert split.body_mass == pytest.approx(MB.base.mass - 2 * (leg.m1 + leg.m2))
    assert (model.body_mass, model.body_inertia) == (split.body_mass, split.body_inertia)
    plant = Plant(MB)
    s = plant.state
    x, _, m = mass_points(s.q, s.qd, s.pos, s.vel, s.roll, s.roll_rate, model)
    r = x[0] - s.pos[0]
    assert m.sum() == pytest.approx(MB.base.mass)
    assert model.body_inertia + m @ np.abs(r) ** 2 == pytest.approx(MB.base.inertia)
    # The CoM hangs below the hips, between them.
    com = centre_of_mass(s.q, s.pos, s.roll, model)[0] - s.pos[0]
    assert com.real == pytest.approx(0.0, abs=1e-12) and -0.025 < com.imag < -0.015


def test_legs_heavier_than_the_gear_are_refused():
    with pytest.raises(ConfigError, match="base.dynamics multibody"):
        MB.with_overrides({"leg.m2_kg": 1.4})
    PARAMS.with_overrides({"leg.m2_kg": 1.4})  # the point-mass model has no split to make


# -- the derivation against Lagrange's equations ------------------------------------------
def test_mass_matrix_is_the_kinetic_energys_hessian():
    rng = np.random.default_rng(1)
    model = _model()
    for _ in range(5):
        Q, Qd = _random_state(rng)
        M, _ = _terms(model, Q, Qd)
        eye = np.eye(7)
        T = np.array([[_kinetic(model, Q, eye[i] + eye[j]) for j in range(7)]
                      for i in range(7)])
        diag = np.array([_kinetic(model, Q, eye[i]) for i in range(7)])
        hessian = T - diag[:, None] - diag[None, :]
        np.fill_diagonal(hessian, 2 * diag)
        np.testing.assert_allclose(M, hessian, rtol=0, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(M) > 0)
        assert _kinetic(model, Q, Qd) == pytest.approx(0.5 * Qd @ M @ Qd, rel=1e-12)


def test_velocity_terms_are_lagranges():
    """g = 0, no forces: r = -(d/dt dT/dQd - dT/dQ) at Qdd = 0 = dT/dQ - (dM/dt) Qd, both
    by central differences of the kinetic energy and of M."""
    rng = np.random.default_rng(2)
    model = _model(g=0.0)
    eps = 1e-6
    for _ in range(5):
        Q, Qd = _random_state(rng)
        _, r = _terms(model, Q, Qd)
        dM = (_terms(model, Q + eps * Qd, Qd)[0] - _terms(model, Q - eps * Qd, Qd)[0]) / (
            2 * eps)
        dT = np.array([(_kinetic(model, Q + eps * e, Qd) - _kinetic(model, Q - eps * e, Qd))
                       / (2 * eps) for e in np.eye(7)])
        expected = dT - dM @ Qd
        assert r == pytest.approx(expected, abs=1e-6 * np.abs(expected).max())
        assert np.abs(expected).max() > 1e-3  # there are velocity terms to get wrong


def test_gravity_and_applied_forces_are_their_generalised_forces():
    """r at rest: -dV/dQ of V = g sum m_k y_k, the feet's J^T F, the thrust, the wind."""
    rng = np.random.default_rng(3)
    model = _model()
    eps = 1e-6
    zero = np.zeros(7)
    for _ in range(5):
        Q, _ = _random_state(rng)

        def potential(Q):
            x, m = _positions(model, Q)
            return model.g * (x.imag @ m)

        _, r = _terms(model, Q, zero)
        grad = np.array([(potential(Q + eps * e) - potential(Q - eps * e)) / (2 * eps)
                         for e in np.eye(7)])
        assert r == pytest.approx(-grad, abs=1e-7)
        forces = rng.normal(0, 10, 2) + 1j * rng.normal(0, 10, 2)
        _, rf = _terms(model, Q, zero, foot_force=forces, thrust=20.0, wind_force=1.5,
                       wind_moment=-0.7)
        jac = np.array([(_positions(model, Q + eps * e)[0] - _positions(model, Q - eps * e)[0])
                        / (2 * eps) for e in np.eye(7)])  # (7, 5): d X_k / d Q_j
        feet = jac[:, [2, 4]]
        expected = (np.conj(feet) * forces).real.sum(axis=1) + np.array(
            [1.5, 20.0, -0.7, 0, 0, 0, 0])
        assert rf - r == pytest.approx(expected, abs=1e-7)


def test_mass_matrix_and_bias_are_mujocos_for_the_same_gear():
    """An engine of its own: bench_vs_mujoco's MJCF of the gear (legs as bodies with these
    point masses, the same split), no actuators, in the air. Its joint-space inertia and
    bias forces at random states are the model's (to the MJCF's 1e-7 kg m^2 rotational
    inertia of each point mass)."""
    import importlib.util
    import re
    from pathlib import Path

    import mujoco  # requirements.txt: the independent engine this check needs

    path = Path(__file__).resolve().parent.parent / "bench" / "bench_vs_mujoco.py"
    spec = importlib.util.spec_from_file_location("bench_vs_mujoco", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    xml, _ = bench.gear_mjcf(MB)
    m = mujoco.MjModel.from_xml_string(re.sub(r"<actuator>.*</actuator>", "", xml,
                                              flags=re.S))
    d = mujoco.MjData(m)
    model = _model()
    rng = np.random.default_rng(5)
    for _ in range(5):
        Q, Qd = _random_state(rng)
        Q[1] += 5.0  # in the air
        d.qpos[:], d.qvel[:] = Q, Qd
        mujoco.mj_forward(m, d)
        assert d.ncon == 0
        full = np.zeros((7, 7))
        mujoco.mj_fullM(m, d, full)
        M, r = _terms(model, Q, Qd)
        np.testing.assert_allclose(M, full, rtol=0, atol=5e-7)
        np.testing.assert_allclose(-r, d.qfrc_bias, rtol=1e-9, atol=1e-9)


# -- the servos' torque limit over four joints --------------------------------------------
def _structured(M):
    leg = [(M[0, j], M[1, j], M[2, j], M[0, j + 1], M[1, j + 1], M[2, j + 1], M[j, j],
            M[j, j + 1], M[j + 1, j + 1]) for j in (3, 5)]
    return (M[0, 0], M[0, 2], M[1, 2], M[2, 2]), leg[0], leg[1]


def _every_active_set(M, r, u, D, tmax, tol=1e-9):
    """Solutions of every one of the 3^4 active sets that satisfy the servo law."""
    found = []
    for held in itertools.product((0, 1, -1), repeat=4):
        d = np.array([D[j] if h == 0 else 0.0 for j, h in enumerate(held)])
        v = np.array([u[j] if h == 0 else h * tmax for j, h in enumerate(held)])
        a = np.linalg.solve(M + np.diag(np.r_[0, 0, 0, d]), r + np.r_[0, 0, 0, v])
        w = u - D * a[3:]
        ok = all(abs(w[j]) <= tmax * (1 + tol) if h == 0 else h * w[j] >= tmax * (1 - tol)
                 for j, h in enumerate(held))
        if ok:
            found.append((a, v - d * a[3:]))
    return found


def test_the_active_set_gives_the_one_exact_solution():
    """Random states, servo inputs past the limit on any number of joints, equal and unequal
    D: the solve matches the one consistent active set (there is exactly one solution, up to
    sets that tie on the limit) and needs no fallback."""
    rng = np.random.default_rng(4)
    model = _model()
    tmax = PARAMS.joint_pid.max_torque
    h = PARAMS.physics_dt
    solves = []
    for k in range(300):
        Q, Qd = _random_state(rng)
        M, r = _terms(model, Q, Qd, foot_force=rng.normal(0, 15, 2) + 1j * rng.normal(0, 15, 2))
        u = rng.normal(0.0, 2.5, 4)
        D = np.full(4, PARAMS.joint_pid.kd * h + PARAMS.joint_pid.kp * h * h)
        if k % 2:
            D = rng.uniform(0.0, 0.02, 4)  # unequal, up to 10x the knee's inertia
        a, tau, n = servo_solve4(*_structured(M), tuple(r), tuple(u), tuple(D), tmax)
        solves.append(n)
        found = _every_active_set(M, r, u, D, tmax)
        assert found
        for other, _ in found:
            assert np.allclose(other, found[0][0], rtol=1e-8, atol=1e-8)
        assert np.allclose(a, found[0][0], rtol=1e-8, atol=1e-8)
        assert np.allclose(tau, found[0][1], rtol=1e-9, atol=1e-9)
        assert np.all(np.abs(tau) <= tmax * (1 + 1e-12))
    assert max(solves) <= _MAX_ITER  # the exhaustive fallback never ran
    assert min(solves) == 1 and max(solves) >= 3  # some with several joints at the limit
    # No limit: one solve of the dense system.
    a, tau, n = servo_solve4(*_structured(M), tuple(r), tuple(u), tuple(D), math.inf)
    expected = np.linalg.solve(M + np.diag(np.r_[0, 0, 0, D]), r + np.r_[0, 0, 0, u])
    assert n == 1 and np.allclose(a, expected, rtol=1e-10, atol=1e-10)


# -- invariants of the step -----------------------------------------------------------------
def _momenta(plant):
    """Linear momentum [kg m/s] (complex) and angular momentum about the CoM [kg m^2/s]
    (counter-clockwise) of all the masses, from their positions and velocities."""
    s, mo = plant.state, plant.model
    x, v, m = mass_points(s.q, s.qd, s.pos, s.vel, s.roll, s.roll_rate, mo)
    p = v[0] @ m
    com, vcom = x[0] @ m / m.sum(), p / m.sum()
    spin = (np.conj(x[0] - com) * (v[0] - vcom)).imag @ m
    return p, spin - mo.body_inertia * s.roll_rate[0]  # roll is clockwise


def _free_floating(h, duration=0.4):
    """The gear in free space (g = 0, far above the ground, no thrust or wind), tumbling,
    its servos driving the joints toward references that swing by 0.8 rad at 7-17 rad/s
    (the PID at the torque limit part of the time). Returns the largest change of the
    linear and angular momentum, their initial sizes and the largest torque."""
    plant = Plant(MB)
    plant.model = plant.model._replace(g=0.0)
    s = plant.state
    s.pos[:] = 10j
    s.vel[:] = 0.3 + 0.2j
    s.roll_rate[:] = 0.5
    q0 = s.q.copy()
    phase = np.array([[0.0, 1.0], [2.0, 3.0]])
    omega = np.array([[7.0, 11.0], [13.0, 17.0]])
    p0, l0 = _momenta(plant)
    dp = dl = peak = 0.0
    for k in range(int(round(duration / h))):
        t = k * h
        q_ref = q0 + 0.8 * np.sin(omega * t + phase)
        qd_ref = 0.8 * omega * np.cos(omega * t + phase)[None]
        plant.step(h, q_ref, qd_ref, np.zeros((1, 2, 2)), np.zeros(1))
        p, spin = _momenta(plant)
        dp, dl = max(dp, abs(p - p0)), max(dl, abs(spin - l0))
        peak = max(peak, np.abs(s.tau).max())
    assert np.all(s.contact.ever == 0)
    return dp, dl, abs(p0), abs(l0), peak


def test_free_floating_gear_conserves_momentum_with_its_joints_moving():
    coarse, fine = _free_floating(5e-4), _free_floating(2.5e-4)
    dp, dl, p0, l0, peak = coarse
    assert peak == pytest.approx(PARAMS.joint_pid.max_torque)  # the limit was in play
    # Integration error only: first order in the step, well below the momenta's sizes.
    assert dp < 5e-3 * p0 and dl < 5e-3 * l0
    assert fine[0] < 0.6 * dp and fine[1] < 0.6 * dl


def test_point_mass_model_does_not_conserve_it():
    """The reason for the coupled model: with the legs' reactions left out, the same
    swinging legs move the gear's CoM (its base ignores them)."""
    plant = Plant(PARAMS)
    plant.model = plant.model._replace(g=0.0)
    s = plant.state
    s.pos[:] = 10j
    s.vel[:] = 0.0
    q0 = s.q.copy()
    mb = Plant(MB)
    mb.model = mb.model._replace(g=0.0)
    mb.state.pos[:] = 10j
    mb.state.vel[:] = 0.0
    h = PARAMS.physics_dt
    for k in range(400):
        q_ref = q0 + 0.5 * np.sin(20.0 * k * h)
        qd_ref = np.full_like(q0, 0.5 * 20.0 * np.cos(20.0 * k * h))
        for p in (plant, mb):
            p.step(h, q_ref, qd_ref, np.zeros((1, 2, 2)), np.zeros(1))
    p_point, _ = _momenta(plant)
    p_mb, _ = _momenta(mb)
    # (momentum of the masses as placed; the point-mass base moves as if they did not move)
    assert abs(p_point) > 10 * abs(p_mb)


def _passive(h, duration=0.3):
    """The gear with its servos off (zero gains), in the air, its thrust the whole weight:
    the base floats, the legs swing freely under gravity from initial joint rates. Returns
    the largest change of kinetic + potential energy (the thrust's potential included) and
    the initial kinetic energy."""
    plant = Plant(MB)
    plant.model = plant.model._replace(kp=0.0, kd=0.0)
    s, mo = plant.state, plant.model
    s.pos[:] = 10j
    s.vel[:] = 0.3 + 0.2j
    s.roll_rate[:] = 1.0
    s.qd[:] = np.array([[3.0, -5.0], [-2.0, 4.0]])
    thrust = mo.mass * mo.g

    def energy():
        x, v, m = mass_points(s.q, s.qd, s.pos, s.vel, s.roll, s.roll_rate, mo)
        kinetic = 0.5 * (np.abs(v[0]) ** 2 @ m) + 0.5 * mo.body_inertia * s.roll_rate[0] ** 2
        return kinetic + mo.g * (x[0].imag @ m) - thrust * s.pos[0].imag, kinetic

    e0, k0 = energy()
    worst = 0.0
    zero = np.zeros((1, 2, 2))
    for _ in range(int(round(duration / h))):
        plant.step(h, s.q.copy(), zero, zero, np.full(1, thrust))
        assert np.all(s.tau == 0.0)
        worst = max(worst, abs(energy()[0] - e0))
    return worst, k0


def test_passive_gear_conserves_energy_to_a_tolerance_that_shrinks_with_the_step():
    errors = [_passive(h)[0] for h in (5e-4, 2.5e-4, 1.25e-4)]
    kinetic = _passive(1e-3, duration=0.0)[1]
    assert errors[0] < 0.05 * kinetic
    assert errors[1] < 0.6 * errors[0] and errors[2] < 0.6 * errors[1]  # first order


def _settled_on_flat_ground(params):
    """A 3 s landing on level ground, frictionless (so that no stuck tangential spring
    from the touchdown stays in the joints): the last state."""
    p = params.with_overrides({"terrain.slope_rad": 0.0, "ground.mu_static": 0.0,
                               "ground.mu_dynamic": 0.0, "scenario.start_height_m": 0.2})
    stepper = LandingStepper(p)
    stepper.run(3000)
    return stepper.plant.state


def test_flat_ground_equilibrium_is_the_point_mass_models():
    """At rest both models carry the same weight on the same feet with the same joint
    torques: the coupling only acts while the masses accelerate."""
    point, coupled = _settled_on_flat_ground(PARAMS), _settled_on_flat_ground(MB)
    weight = PARAMS.base.mass * PARAMS.leg.g
    for s in (point, coupled):
        # (still creeping by the joint integrators against the ground spring)
        assert np.abs(s.vel).max() < 2e-4 and np.abs(s.qd).max() < 3e-3
        assert s.normal.sum() == pytest.approx(weight, rel=1e-4)
        assert s.normal[0, 0] == pytest.approx(s.normal[0, 1], rel=1e-4)
    assert coupled.normal == pytest.approx(point.normal, rel=1e-4)
    assert coupled.tau == pytest.approx(point.tau, rel=1e-3, abs=1e-4)
    assert coupled.q == pytest.approx(point.q, abs=1e-4)
    assert np.abs(point.tau).max() > 0.5  # the legs do carry the gear


# -- the closed loop -------------------------------------------------------------------------
@pytest.mark.parametrize("servo", ["pid", "ax18a"])
def test_the_papers_landing_levels_with_the_coupled_model(servo):
    s = run_landing(MB.with_overrides({"servo.model": servo}), record=False).summary()
    assert s["outcome"] == "levelled" and s["first_contact"] == "left"
    assert abs(s["final_roll_deg"]) <= 1.0 and s["max_abs_roll_deg"] > 2.0
    point = run_landing(PARAMS.with_overrides({"servo.model": servo}), record=False).summary()
    assert s["touchdown_s"] == pytest.approx(point["touchdown_s"], abs=0.005)
