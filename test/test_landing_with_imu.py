"""The paper's landing with the level controller fed by the emulated MPU-6050 + Kalman filter."""

import numpy as np
import pytest

from rlg_nodes.sim_imu import ImuRollSensor, imu_options_from_config
from rlg_sim import load_params
from rlg_sim.landing import run_landing

PARAMS = load_params()


@pytest.fixture(scope="module", params=[0, 1])
def landing(request):
    sensor = ImuRollSensor(seed=request.param, **imu_options_from_config(None))
    return run_landing(PARAMS, roll_sensor=sensor)


def test_roll_estimate_meets_the_accuracy_target(landing):
    s = landing.summary()
    assert s["roll_source"] == "imu"
    assert s["roll_estimate_rms_error_deg"] <= 0.5
    assert s["roll_estimate_touchdown_max_error_deg"] <= 2.0
    assert s["roll_estimate_max_error_deg"] <= 2.0
    # The estimate is what the controller used, and it is not the truth itself.
    se = landing.series
    assert not np.array_equal(se["roll_measured"], se["roll"])


def test_landing_still_levels_on_the_estimate(landing):
    s = landing.summary()
    assert not s["tipped_over"] and s["first_contact"] == "left"
    assert s["level_settle_s"] is not None and s["level_settle_s"] < 1.0
    assert s["peak_joint_torque_nm"] <= PARAMS.joint_pid.max_torque


def test_imu_sees_gravity_and_the_roll_rate():
    from rlg_sim.plant import Plant

    plant = Plant(PARAMS)
    plant.state.roll[:] = 0.2
    plant.state.roll_rate[:] = 0.5
    force, rate = plant.imu_motion()
    g = PARAMS.leg.g
    # At constant velocity the specific force is g "up" the tilted body: atan2(fy, fz) = roll.
    assert np.arctan2(force[0, 1], force[0, 2]) == pytest.approx(0.2)
    assert np.hypot(force[0, 1], force[0, 2]) == pytest.approx(g)
    assert rate[0].tolist() == [0.5, 0.0, 0.0]


def test_a_faster_imu_estimates_the_roll_at_least_as_well():
    """With the filter's R a noise density (filter_r_rate_hz), raising the IMU rate from
    200 Hz to 1 kHz does not degrade the roll estimate; with a per-sample R it does."""
    options = imu_options_from_config(None)
    assert options["r_rate_hz"] == 200.0

    def rms(rate_hz, r_rate_hz):
        sensor = ImuRollSensor(**{**options, "rate_hz": rate_hz, "r_rate_hz": r_rate_hz})
        return run_landing(PARAMS, roll_sensor=sensor, duration_s=4.0).summary()[
            "roll_estimate_rms_error_deg"]

    base = rms(200.0, 200.0)
    assert rms(1000.0, 200.0) <= 1.2 * base
    assert rms(1000.0, None) > 2.0 * base
