"""The tilt Kalman filter alone, on synthetic seeded sensor data (body axes, SI)."""

import math

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from rlg_sim.model.tilt_filter import (
    YAW_VARIANCE_UNOBSERVABLE_RAD2,
    TiltEstimator,
    accel_roll_pitch,
    accel_trust,
    quaternion_from_roll_pitch,
)
from rlg_sim.model.units import STANDARD_GRAVITY_M_S2

G = STANDARD_GRAVITY_M_S2
ACCEL_STD = 0.04  # m/s^2 per sample (MPU-6050 at 94 Hz bandwidth)
GYRO_STD = 9e-4  # rad/s per sample


def specific_force(roll, pitch, lateral=(0.0, 0.0, 0.0)):
    """Body-axes specific force of a body at (roll, pitch) with a world acceleration added."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    # R^T (a + g z) for R = Ry(pitch) Rx(roll) (yaw 0)
    fx, fy, fz = lateral[0], lateral[1], lateral[2] + G
    return (cp * fx - sp * fz,
            sr * sp * fx + cr * fy + sr * cp * fz,
            cr * sp * fx - sr * fy + cr * cp * fz)


def test_accelerometer_angles_and_quaternion_follow_rep_103():
    roll, pitch = 0.3, -0.2
    assert accel_roll_pitch(*specific_force(roll, pitch)) == pytest.approx((roll, pitch))
    x, y, z, w = quaternion_from_roll_pitch(roll, pitch)
    assert x * x + y * y + z * z + w * w == pytest.approx(1.0)
    # rotating world "up" into body axes with this quaternion gives the resting specific force
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert r.T @ np.array([0, 0, G]) == pytest.approx(specific_force(roll, pitch))


def test_trust_falls_linearly_between_the_limits():
    assert accel_trust(G * 1.05, G, 0.1, 0.2) == 1.0
    assert accel_trust(G * 0.85, G, 0.1, 0.2) == pytest.approx(0.5)
    assert accel_trust(G * 3.0, G, 0.1, 0.2) == 0.0


def test_one_step_is_the_textbook_filterpy_step():
    dt, q_a, q_b, r = 0.002, 1e-6, 1e-7, 1e-4
    est = TiltEstimator(q_a, q_b, r, initial_bias_std_rad_s=0.01)
    est.update(specific_force(0.1, 0.0), (0.0, 0.0, 0.0), dt)  # initialises at 0.1 rad
    f2 = specific_force(0.12, 0.0)
    est.update(f2, (0.5, 0.0, 0.0), dt)
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.array([[0.1], [0.0]])
    kf.P = np.diag([r, 0.01 ** 2 + 1e-12])
    kf.F = np.array([[1, -dt], [0, 1]])
    kf.B = np.array([[dt], [0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.Q = np.diag([q_a * dt, q_b * dt])
    kf.R = np.array([[r]])
    kf.predict(u=0.5)
    kf.update(math.atan2(f2[1], f2[2]))
    assert est.roll == pytest.approx(kf.x[0, 0], abs=1e-12)
    assert est.roll_covariance == pytest.approx(kf.P, abs=1e-15)


def test_both_axes_are_two_textbook_filters_over_many_steps():
    """The one 4-state filter is exactly two independent 2-state filters (roll, pitch),
    with the gyro's Euler-angle rates taken from their own estimates, over a seeded run
    with both axes tilting and a varying dt."""
    rng = np.random.default_rng(7)
    q_a, q_b, r, bias_std = 2e-6, 1e-7, 3e-4, 0.01
    est = TiltEstimator(q_a, q_b, r, initial_bias_std_rad_s=bias_std)
    est.update(specific_force(0.2, -0.1), (0.0, 0.0, 0.0), 0.005)  # starts at the angles
    twins = []
    for angle in (0.2, -0.1):
        kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
        kf.x = np.array([[angle], [0.0]])
        kf.P = np.diag([r, bias_std ** 2 + 1e-12])
        kf.H = np.array([[1.0, 0.0]])
        kf.R = np.array([[r]])
        twins.append(kf)
    for k in range(400):
        dt = 0.005 * (1.0 + 0.2 * rng.uniform(-1.0, 1.0))
        roll_true, pitch_true = 0.2 + 0.3 * math.sin(0.02 * k), -0.1 + 0.2 * math.cos(0.03 * k)
        accel = np.add(specific_force(roll_true, pitch_true), rng.normal(0.0, ACCEL_STD, 3))
        gyro = rng.normal(0.0, 0.3, 3)
        est.update(accel, gyro, dt)
        roll_kf, pitch_kf = twins
        roll, pitch = roll_kf.x[0, 0], pitch_kf.x[0, 0]
        rates = (gyro[0] + (math.sin(roll) * gyro[1] + math.cos(roll) * gyro[2])
                 * math.tan(pitch), math.cos(roll) * gyro[1] - math.sin(roll) * gyro[2])
        for kf, rate, z in zip(twins, rates, accel_roll_pitch(*accel), strict=True):
            kf.F = np.array([[1.0, -dt], [0.0, 1.0]])
            kf.B = np.array([[dt], [0.0]])
            kf.Q = np.diag([q_a * dt, q_b * dt])
            kf.predict(u=rate)
            kf.update(z)
    assert est.updates == 400
    assert (est.roll, est.pitch) == pytest.approx(
        (roll_kf.x[0, 0], pitch_kf.x[0, 0]), abs=1e-12)
    assert (est.roll_rate_bias, est.pitch_rate_bias) == pytest.approx(
        (roll_kf.x[1, 0], pitch_kf.x[1, 0]), abs=1e-12)
    assert est.roll_covariance == pytest.approx(roll_kf.P, rel=1e-9)
    assert est.pitch_variance == pytest.approx(pitch_kf.P[0, 0], rel=1e-9)


def test_converges_on_stationary_data_with_an_unknown_gyro_bias():
    rng = np.random.default_rng(1)
    roll, pitch = 0.1, -0.05
    bias = np.array([0.02, -0.015, 0.01])
    est = TiltEstimator(initial_bias_std_rad_s=0.05)
    f = np.array(specific_force(roll, pitch))
    dt = 0.005
    for _ in range(int(60 / dt)):
        est.update(f + rng.normal(0, ACCEL_STD, 3), bias + rng.normal(0, GYRO_STD, 3), dt)
    assert est.roll == pytest.approx(roll, abs=math.radians(0.2))
    assert est.pitch == pytest.approx(pitch, abs=math.radians(0.2))
    assert est.roll_rate_bias == pytest.approx(bias[0], abs=0.002)
    assert est.pitch_rate_bias == pytest.approx(bias[1], abs=0.002)
    cov = est.orientation_covariance()
    assert cov[0] == est.roll_variance and 0 < cov[0] < math.radians(0.2) ** 2
    assert cov[8] == YAW_VARIANCE_UNOBSERVABLE_RAD2 and not est.yaw_observable


def _run(est, times, roll_of_t, rng, spike=None):
    """Feed a roll trajectory sampled at `times`; returns the roll error (rad) per sample."""
    err = []
    prev_t, prev_roll = times[0], roll_of_t(times[0])
    est.start(specific_force(prev_roll, 0.0), 1e-8)
    for t in times[1:]:
        roll = roll_of_t(t)
        dt = t - prev_t
        rate = (roll - prev_roll) / dt  # the mean rate over the step integrates exactly
        lateral = spike(t) if spike else (0.0, 0.0, 0.0)
        f = np.array(specific_force(roll, 0.0, lateral)) + rng.normal(0, ACCEL_STD, 3)
        w = np.array([rate, 0.0, 0.0]) + rng.normal(0, GYRO_STD, 3)
        err.append(est.update(f, w, dt)[0] - roll)
        prev_t, prev_roll = t, roll
    return np.array(err)


def ramp(t):
    """Level, then a 20 degree ramp over 2 s, then held."""
    return math.radians(20.0) * min(max((t - 1.0) / 2.0, 0.0), 1.0)


def test_tracks_a_tilt_ramp():
    err = _run(TiltEstimator(), np.arange(0, 6, 0.001), ramp, np.random.default_rng(2))
    assert np.abs(err).max() < math.radians(0.5)


def test_varying_dt_from_sample_stamps():
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.0005, 0.004, 3000))
    err = _run(TiltEstimator(), times, ramp, rng)
    assert np.abs(err).max() < math.radians(0.5)
    with pytest.raises(ValueError, match="dt"):
        TiltEstimator().update((0, 0, G), (0, 0, 0), 0.0)


def impact(t):
    """A 5 g touchdown impact lasting 30 ms at t = 1 s, partly sideways."""
    s = (t - 1.0) / 0.03
    if 0.0 <= s <= 1.0:
        a = 5 * G * math.sin(math.pi * s)
        return (0.0, 0.6 * a, a)
    return (0.0, 0.0, 0.0)


def test_ignores_an_impact_spike():
    times = np.arange(0, 2, 0.001)
    level = lambda t: 0.05  # noqa: E731
    est = TiltEstimator()
    err = _run(est, times, level, np.random.default_rng(4), spike=impact)
    assert est.rejected_measurements >= 20
    assert np.abs(err).max() < math.radians(0.2)
    # the same spike with the accelerometer always trusted kicks the estimate: the gate matters
    naive = TiltEstimator(trust_full_below=100.0, trust_none_above=200.0)
    err_naive = _run(naive, times, level, np.random.default_rng(4), spike=impact)
    assert np.abs(err_naive).max() > 3 * np.abs(err).max()


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="q_angle"):
        TiltEstimator(q_angle=-1.0)
    with pytest.raises(ValueError, match="r_measure"):
        TiltEstimator(r_measure=math.nan)
    with pytest.raises(ValueError, match="full_below"):
        TiltEstimator(trust_full_below=0.3, trust_none_above=0.2)
    with pytest.raises(ValueError, match="r_rate_hz"):
        TiltEstimator(r_rate_hz=0.0)


def _time_to_follow(rate_hz, r_rate_hz, step=0.0873):
    """Seconds until the roll estimate covers 63 % of a step (rad) in the accelerometer angle
    (gyro silent: the tilt is seen by the accelerometer alone)."""
    f = TiltEstimator(r_measure=math.radians(3.0) ** 2, initial_bias_std_rad_s=1e-4,
                      r_rate_hz=r_rate_hz)
    dt = 1.0 / rate_hz
    for _ in range(int(2.0 * rate_hz)):  # settle level first
        f.update(specific_force(0.0, 0.0), (0.0, 0.0, 0.0), dt)
    for k in range(int(20.0 * rate_hz)):
        f.update(specific_force(step, 0.0), (0.0, 0.0, 0.0), dt)
        if f.roll >= 0.632 * step:
            return (k + 1) * dt
    return math.inf


def test_noise_density_makes_the_filter_independent_of_the_sample_rate():
    # Per-sample R (the classic filter): sampling faster trusts the accelerometer more.
    classic = [_time_to_follow(r, None) for r in (200.0, 1000.0)]
    assert classic[1] < 0.6 * classic[0]
    # R as a density (r_rate_hz): the same time constant at any rate, and the classic one at
    # the reference rate.
    density = [_time_to_follow(r, 200.0) for r in (100.0, 200.0, 500.0, 1000.0)]
    assert density[1] == pytest.approx(classic[0], rel=1e-9)
    assert max(density) - min(density) < 0.05 * density[1]
