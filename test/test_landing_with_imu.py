"""The paper's landing with the level controller fed by the emulated MPU-6050 + Kalman filter."""

import numpy as np
import pytest

from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config
from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing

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
    from rlg_sim.model.plant import Plant

    plant = Plant(PARAMS)
    plant.state.roll[:] = 0.2
    plant.state.roll_rate[:] = 0.5
    force, rate = plant.imu_motion()
    g = PARAMS.leg.g
    # At constant velocity the specific force is g "up" the tilted body: atan2(fy, fz) = roll.
    assert np.arctan2(force[0, 1], force[0, 2]) == pytest.approx(0.2)
    assert np.hypot(force[0, 1], force[0, 2]) == pytest.approx(g)
    assert rate[0].tolist() == [0.5, 0.0, 0.0]


def test_the_gyro_is_calibrated_under_the_models_gravity():
    """The gear waits for its gyro calibration in the simulated world, so the accelerometer
    feels the model's gravity (the file's gravity_m_s2, 9.81), not the unit g (9.80665)."""
    from rlg_nodes.simulated_gear.imu import SimulatedImu
    from rlg_sim.model.units import STANDARD_GRAVITY_M_S2

    options = imu_options_from_config(None)
    options.pop("rate_hz")
    assert options["initial_specific_force_body_mps2"] == (0.0, 0.0, PARAMS.leg.g)
    # The mean of 5000 noisy samples is good to about 1e-3 m/s^2, a third of the difference.
    imu = SimulatedImu(**options, calibration_samples=5000)
    z = imu.calibration.mean_accel_mps2[2]
    assert abs(z - PARAMS.leg.g) < 1.5e-3 < abs(z - STANDARD_GRAVITY_M_S2)


def test_a_file_with_only_the_imu_section_still_gives_imu_options(tmp_path):
    """Without the model's gravity in the file, the calibration rests under the default; the
    keys the section leaves out are imu_node's defaults (the parameter table's)."""
    path = tmp_path / "imu_only.yaml"
    path.write_text("imu_node:\n  ros__parameters:\n    rate_hz: 100.0\n")
    options = imu_options_from_config(str(path))
    assert "initial_specific_force_body_mps2" not in options
    assert options["rate_hz"] == 100.0 and options["accel_range_g"] == 8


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


def test_the_imu_samples_start_at_the_given_phase_of_their_period():
    """rlg fit runs its IMU chains at several sampling phases: phase 0.6 of the 5 ms
    period takes the first sample at 3 ms (the estimate level until then), then every
    5 ms; a phase outside [0, 1) is refused, naming it."""
    from rlg_sim.model.plant import Plant

    plant = Plant(PARAMS)
    sensor = ImuRollSensor(phase=0.6, **imu_options_from_config(None))
    assert sensor.next_sample_s == pytest.approx(0.003)
    assert sensor(0.0, plant).tolist() == [0.0] and sensor.roll_rate is None
    sensor(0.003, plant)
    assert sensor.next_sample_s == pytest.approx(0.008) and sensor.roll_rate is not None
    with pytest.raises(ValueError, match="phase = 1.0"):
        ImuRollSensor(phase=1.0)
