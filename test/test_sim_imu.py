"""SimulatedImu on a landing-like trajectory: the issue's accuracy bounds on the roll estimate.

The trajectory stands in for the landing model (which the lead wires in): level descent, a
touchdown impact of 3 g for 30 ms (partly sideways), the base rolling 12 degrees in 0.3 s
onto the slope, decaying lateral/vertical oscillations of the base (bouncing, sliding) and
the level controller bringing it back. Roll is about body x (REP 103).
"""

import math

import numpy as np
import pytest

from rlg_nodes.drivers.mpu6050 import Mounting
from rlg_nodes.simulated_gear.imu import SimulatedImu
from rlg_sim.model.units import STANDARD_GRAVITY_M_S2

G = STANDARD_GRAVITY_M_S2
DT = 0.001
TOUCHDOWN_S = 1.7


def landing(lateral_mps2):
    ts = np.arange(1, 5001) * DT
    s = ts - TOUCHDOWN_S
    tilt = math.radians(12.0)
    roll = np.where(s < 0, 0.0,
                    np.where(s < 0.3, tilt * 0.5 * (1 - np.cos(np.pi * s / 0.3)), tilt))
    back = (s >= 0.5) & (s < 1.2)
    roll = np.where(back, tilt * 0.5 * (1 + np.cos(np.pi * (s - 0.5) / 0.7)), roll)
    roll = np.where(s >= 1.2, 0.0, roll)
    # mean rate over each step (what a gyro integrates)
    rate = np.diff(np.concatenate([[0.0], roll])) / DT
    spike = np.where((s >= 0) & (s < 0.03), 3 * G * np.sin(np.pi * np.clip(s, 0, 0.03) / 0.03), 0)
    env = np.where((s >= 0) & (s < 1.0), lateral_mps2 * np.exp(-np.clip(s, 0, None) / 0.3), 0.0)
    ay = 0.5 * spike + env * np.sin(2 * np.pi * 3 * s)
    az = spike + env * np.cos(2 * np.pi * 5 * s)
    f = np.zeros((len(ts), 3))
    f[:, 1] = np.cos(roll) * ay + np.sin(roll) * (az + G)
    f[:, 2] = -np.sin(roll) * ay + np.cos(roll) * (az + G)
    w = np.zeros((len(ts), 3))
    w[:, 0] = rate
    return ts, roll, f, w


@pytest.mark.parametrize("lateral_mps2", [0.0, 2.0])
def test_roll_estimate_meets_the_landing_accuracy_target(lateral_mps2):
    ts, roll, f, w = landing(lateral_mps2)
    worst_rms = worst_max = 0.0
    for seed in range(2):
        imu = SimulatedImu(seed=seed)
        est = np.array([imu.step(ts[i], f[i], w[i])[1] for i in range(len(ts))])
        err = np.degrees(est - roll)
        during = (ts >= TOUCHDOWN_S) & (ts < TOUCHDOWN_S + 1.0)
        worst_rms = max(worst_rms, math.sqrt(np.mean(err ** 2)))
        worst_max = max(worst_max, np.abs(err[during]).max())
    assert worst_rms <= 0.5
    assert worst_max <= 2.0


def test_classic_tuning_would_miss_it():
    """The landing tuning is what meets the bound: the classic R lets lateral motion pull."""
    ts, roll, f, w = landing(2.0)
    imu = SimulatedImu(seed=0, r_measure=math.radians(1) ** 2 * 0.03,
                       q_bias=math.radians(1) ** 2 * 0.003)
    est = np.array([imu.step(ts[i], f[i], w[i])[1] for i in range(len(ts))])
    assert np.abs(np.degrees(est - roll)).max() > 2.0


def test_mounting_and_calibration_are_applied():
    # the board is mounted with its y axis forward and its x axis down
    m = Mounting(forward="+y", up="-x")
    # The tilt appears without a rotation, so only the accelerometer can bring the estimate
    # there: a 1 deg^2 measurement noise at the 1 kHz steps below lets it do so within 2 s.
    imu = SimulatedImu(seed=3, mounting=m, r_measure=math.radians(1) ** 2, r_rate_hz=1000.0,
                       emulator_options={"gyro_bias_rad_s": (0.05, -0.04, 0.03)})
    assert imu.calibration.accepted
    roll = 0.1
    f = (0.0, G * math.sin(roll), G * math.cos(roll))
    t = 0.0
    for _ in range(2000):
        t += imu.sample_period_s
        sample, r, p = imu.step(t, f, (0.0, 0.0, 0.0))
    assert sample.accel == pytest.approx(f, abs=0.2)
    assert sample.gyro == pytest.approx((0, 0, 0), abs=0.005)
    assert r == pytest.approx(roll, abs=math.radians(0.3))
    assert p == pytest.approx(0.0, abs=math.radians(0.3))
    with pytest.raises(ValueError, match="t_s"):
        imu.step(t, f, (0.0, 0.0, 0.0))


def test_read_failures_hold_the_estimate():
    imu = SimulatedImu(seed=4, calibration_samples=50)
    imu.emulator.fail_next(3)
    sample, r, p = imu.step(0.001, (0.0, 0.0, G), (0.0, 0.0, 0.0))
    assert sample is None and imu.read_errors == 1
    assert r == pytest.approx(0.0, abs=0.01)
