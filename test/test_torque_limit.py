"""The joint servos' torque limit: a joint held at the limit does not hold the other one.

The servo law within a physics step is tau = clip(u - D qdd, -tmax, tmax) for each joint
(rlg_sim.model.plant: the PD implicit in the step). When one joint of a leg saturates, the other
stays on its implicit PD unless it really needs more than the limit; otherwise it loses its
damping, chatters between the limits and the landing depends on the physics step.
"""

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import holding_torque, run_landing
from rlg_sim.model.plant import Plant

PARAMS = load_params()
TMAX = PARAMS.joint_pid.max_torque
KP, KD = PARAMS.joint_pid.kp, PARAMS.joint_pid.kd

#: The paper's 12 degree slope with the level controller off (zero gains): the downhill
#: knee saturates at touchdown and the gear rolls onto the slope.
UNLEVELLED = PARAMS.with_overrides({"level_controller.kp_m_per_rad": 0.0,
                                    "level_controller.ki_m_per_rad_s": 0.0})


def _leg_mass_matrix(plant: Plant, q2: float) -> np.ndarray:
    c, m = np.cos(q2), plant.model
    return np.array([[m.Ma + 2 * m.Mc * c, m.Md + m.Mc * c], [m.Md + m.Mc * c, m.Me]])


def test_saturating_landing_converges_with_the_step():
    """Halving the step (0.5 -> 0.25 ms) moves the roll trace by < 2 %: max |roll_h - roll_h/2|
    over the first 0.5 s after touchdown, over max |roll| there (the gear rolls to about
    31 degrees). With every over-limit joint held the hips chattered and it moved by 2.7 %."""
    assert PARAMS.physics_substeps == 2  # 0.5 ms at 1 kHz control
    runs = [run_landing(UNLEVELLED.with_overrides({"physics_substeps": n}), duration_s=2.2)
            for n in (2, 4)]
    coarse, fine = runs
    td = coarse.summary()["touchdown_s"]
    assert fine.summary()["touchdown_s"] == td
    t = coarse.series["t"]
    window = (t >= td) & (t <= td + 0.5)
    assert t[window][-1] == pytest.approx(td + 0.5)
    roll_c, roll_f = coarse.series["roll"][window, 0], fine.series["roll"][window, 0]
    # It really saturates: the right (downhill) knee sits at the limit for much of the window.
    tau_knee = coarse.series["tau"][window, 0, 3]
    assert np.mean(np.abs(tau_knee) >= TMAX * (1 - 1e-9)) > 0.3
    assert np.degrees(np.max(np.abs(roll_f))) > 20.0
    change = np.max(np.abs(roll_c - roll_f)) / np.max(np.abs(roll_f))
    assert change < 0.02, f"roll trace moves by {100 * change:.2f} % when the step is halved"


def test_plant_step_holds_the_knee_but_not_the_hip():
    """A hanging leg whose knee reference jumps by 0.5 rad: the knee is held at the limit;
    both joints implicit would put the hip over the limit too (D M12 / det of the knee's
    37 N m), but with the knee held the hip needs about 1.2 N m and keeps its implicit PD."""
    plant = Plant(PARAMS)
    s = plant.state
    h = PARAMS.physics_dt
    q_ref = s.q.copy()
    q_ref[0, 1, 1] += 0.5  # right knee
    qd_ref = np.zeros_like(q_ref)
    tau_i = holding_torque(plant)
    q0, qd0 = s.q.copy(), s.qd.copy()
    u = KP * (q_ref - q0 - h * qd0) + KD * (qd_ref - qd0) + tau_i
    D = KD * h + KP * h * h
    plant.step(h, q_ref, qd_ref, tau_i, np.full(1, PARAMS.base.mass * PARAMS.leg.g))
    qdd = (s.qd - qd0) / h
    pd = u - D * qdd  # each joint's PD torque at the accelerations it got
    knee, hip = (0, 1, 1), (0, 1, 0)
    assert s.tau[knee] == pytest.approx(TMAX, rel=1e-12)
    assert pd[knee] > TMAX  # held because it pushes past the limit
    assert abs(s.tau[hip]) < 0.9 * TMAX, "the hip was held at the limit with the knee"
    assert s.tau[hip] == pytest.approx(pd[hip], rel=1e-9, abs=1e-12)
    # The other leg is untouched: both joints implicit.
    assert np.allclose(s.tau[0, 0], pd[0, 0], rtol=1e-9, atol=1e-12)
    # Both implicit, the hip would have been over the limit: the case the old solve got wrong.
    M = _leg_mass_matrix(plant, q0[0, 1, 1])
    r = M @ qdd[0, 1] - s.tau[0, 1]  # the leg's other generalised forces
    qdd_free = np.linalg.solve(M + D * np.eye(2), u[0, 1] + r)
    assert abs(u[hip] - D * qdd_free[0]) > TMAX


def test_servo_solve_is_the_saturated_servo_law():
    """servo_solve returns M a = r + tau with tau = clip(u - D a) exactly (the solution is
    unique), over random loads and steps that reach every branch of the active set."""
    from rlg_sim.model.plant import servo_solve

    plant = Plant(PARAMS)
    rng = np.random.default_rng(12)
    seen = set()
    for _ in range(4000):
        M = _leg_mass_matrix(plant, rng.uniform(-2.9, -0.1))
        h = 10 ** rng.uniform(-5.0, -2.5)
        D = KD * h + KP * h * h
        u = rng.uniform(-1, 1, 2) * 10 ** rng.uniform(-1, 1.5, 2)
        r = rng.uniform(-1, 1, 2) * 10 ** rng.uniform(-1, 1.5, 2)
        a1, a2, t1, t2 = servo_solve(M[0, 0], M[0, 1], M[1, 1], D, D, u[0], u[1], r[0], r[1],
                                     TMAX)
        a, tau = np.array([a1, a2]), np.array([t1, t2])
        assert np.allclose(M @ a, r + tau, rtol=0, atol=1e-12 * (np.abs(r).max() + TMAX))
        assert np.allclose(tau, np.clip(u - D * a, -TMAX, TMAX), rtol=0, atol=1e-12 * TMAX)
        # Which branch: compare with both joints implicit.
        free = u - D * np.linalg.solve(M + D * np.eye(2), u + r)
        held = np.abs(tau) >= TMAX * (1 - 1e-12)
        worst = int(np.argmax(np.abs(free)))
        if np.all(np.abs(free) <= TMAX):
            seen.add("both implicit")
        elif held.all():
            seen.add("both held")
        elif held[worst]:
            seen.add("worst held, other implicit")
        else:
            seen.add("worst released again")  # the other one's held torque pulled it back
    assert seen == {"both implicit", "both held", "worst held, other implicit",
                    "worst released again"}


def test_servo_solve_below_the_limit_is_the_implicit_pd():
    """Within the limit the torque is u - D a of the implicit PD, as before."""
    from rlg_sim.model.plant import servo_solve

    M = _leg_mass_matrix(Plant(PARAMS), -1.29)
    D = KD * 5e-4 + KP * 2.5e-7
    u, r = np.array([0.3, -0.2]), np.array([-0.1, 0.05])
    a1, a2, t1, t2 = servo_solve(M[0, 0], M[0, 1], M[1, 1], D, D, u[0], u[1], r[0], r[1], TMAX)
    a = np.linalg.solve(M + D * np.eye(2), u + r)
    assert np.allclose([a1, a2], a, rtol=1e-12)
    assert np.allclose([t1, t2], u - D * a, rtol=1e-12)
