"""The IMU of the simulated landing gear: emulated MPU-6050 + the real driver + tilt filter.

The landing simulation (and the simulated-plant node) hand :class:`SimulatedImu` the true
motion of the base at the sensor, once per IMU sample, and get back what the prototype's
software would see: the decoded sample and the filter's roll and pitch. Everything between is
the production code path (register writes, 14-byte block reads, big-endian decoding, scaling,
gyro calibration, mounting, Kalman filter), so the simulated level controller is fed by the
same estimator as on hardware. ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050 import ImuSample, Mounting, Mpu6050, Mpu6050Error
from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator
from rlg_nodes.ros.node_params import section_values
from rlg_sim.model.tilt_filter import (
    CLASSIC_Q_ANGLE_RAD2_PER_S,
    LANDING_Q_BIAS_RAD2_PER_S3,
    LANDING_R_MEASURE_RAD2,
    TiltEstimator,
)
from rlg_sim.params.config import default_config_path, read_sections
from rlg_sim.params.param_table import MODEL

#: Residual bias uncertainty right after a stationary calibration, rad/s (0.02 deg/s).
CALIBRATED_BIAS_STD_RAD_S = math.radians(0.02)


class SimulatedImu:
    """One MPU-6050 on the simulated base, sampled with :meth:`step` at the IMU sample rate.

    mounting: sensor axes on the base (REP 103 body axes: x forward = roll axis, y left, z up).
    seed: the emulator's noise (and drawn gyro bias) seed. accel_range_g / gyro_range_dps /
    dlpf_cfg / sample_rate_div: the chip configuration written by the driver (8 g: touchdown
    impacts clip 2 g). q_angle, q_bias, r_measure, r_rate_hz: filter noises (SI, see
    TiltEstimator; r_measure applies at r_rate_hz, None: per sample).
    calibration_samples: stationary gyro calibration before the first step, with the base at
    rest under ``initial_specific_force_body_mps2`` [m/s^2] (0 skips it and leaves the raw
    zero-rate offset to the filter's bias state); the default, standard gravity, is a chip at
    rest on a bench, and a landing passes its model's gravity (imu_options_from_config).
    gravity_mps2 stays standard gravity: it is the prototype software's g (the filter's trust
    test, the calibration's angle noise), which does not know the model's.
    emulator_options: extra Mpu6050Emulator keywords (gyro_bias_rad_s, accel_bias_mps2, noise,
    error_rate, ...).
    """

    def __init__(
        self,
        *,
        mounting: Mounting | None = None,
        seed: int = 0,
        accel_range_g: int = 8,
        gyro_range_dps: int = 500,
        dlpf_cfg: int = 2,
        sample_rate_div: int = 0,
        q_angle: float = CLASSIC_Q_ANGLE_RAD2_PER_S,
        q_bias: float = LANDING_Q_BIAS_RAD2_PER_S3,
        r_measure: float = LANDING_R_MEASURE_RAD2,
        r_rate_hz: float | None = 200.0,
        trust_full_below: float = 0.1,
        trust_none_above: float = 0.2,
        gravity_mps2: float = regs.STANDARD_GRAVITY_M_S2,
        calibration_samples: int = 500,
        initial_specific_force_body_mps2: Sequence[float] = (0.0, 0.0, regs.STANDARD_GRAVITY_M_S2),
        emulator_options: dict[str, Any] | None = None,
    ) -> None:
        self.mounting = mounting if mounting is not None else Mounting()
        self.emulator = Mpu6050Emulator(seed=seed, time_mode="manual", **(emulator_options or {}))
        self.driver = Mpu6050(
            self.emulator,
            accel_range_g=accel_range_g,
            gyro_range_dps=gyro_range_dps,
            dlpf_cfg=dlpf_cfg,
            sample_rate_div=sample_rate_div,
            bus_name="simulated",
        )
        self.sample_period_s = 1.0 / self.driver.sample_rate_hz
        if calibration_samples > 0:
            # the gear waits on the pad (or in a steady hover) while the gyro is averaged
            self.emulator.set_motion(self.mounting.to_sensor(initial_specific_force_body_mps2),
                                     (0.0, 0.0, 0.0))

            def wait_one_sample() -> None:
                self.emulator.advance(self.sample_period_s)

            self.calibration = self.driver.calibrate_gyro(
                calibration_samples, between_reads=wait_one_sample)
        else:
            self.calibration = None
        # uncalibrated, the bias can be as large as the chip's zero-rate tolerance
        bias_std = CALIBRATED_BIAS_STD_RAD_S if self.calibration else math.radians(10.0)
        self.filter = TiltEstimator(q_angle, q_bias, r_measure, gravity_mps2=gravity_mps2,
                                    trust_full_below=trust_full_below,
                                    trust_none_above=trust_none_above,
                                    initial_bias_std_rad_s=bias_std, r_rate_hz=r_rate_hz)
        if self.calibration is not None:
            # start from the window's mean specific force: the mean of N samples is sqrt(N)
            # times less noisy than the first one
            cal = self.calibration
            angle_std = max(cal.accel_std_mps2) / gravity_mps2 / math.sqrt(cal.samples)
            self.filter.start(self.mounting.to_body(cal.mean_accel_mps2),
                              max(angle_std, 1e-4) ** 2)
        self._t_prev: float | None = None
        self.read_errors = 0

    def step(
        self,
        t_s: float,
        specific_force_body_mps2: Sequence[float],
        angular_rate_body_rad_s: Sequence[float],
    ) -> tuple[ImuSample | None, float, float]:
        """Advance to time t_s (s, increasing) under the given true motion at the sensor
        (body axes: specific force m/s^2, +g up at rest; angular rate rad/s), read one sample
        and update the filter. Returns (sample in body axes, roll rad, pitch rad); the sample is
        None when the read failed (only with injected faults; the estimate then holds)."""
        dt = self.sample_period_s if self._t_prev is None else t_s - self._t_prev
        if not dt > 0.0:
            raise ValueError(f"t_s = {t_s!r}: expected a time after the previous step "
                             f"({self._t_prev!r} s)")
        self._t_prev = t_s
        m = self.mounting
        emu = self.emulator
        emu.set_motion(m.to_sensor(specific_force_body_mps2), m.to_sensor(angular_rate_body_rad_s))
        emu.advance(dt)
        try:
            s = self.driver.read()
        except Mpu6050Error:
            self.read_errors += 1
            return None, self.filter.roll, self.filter.pitch
        accel = m.to_body(s.accel)
        gyro = m.to_body(s.gyro)
        roll, pitch = self.filter.update(accel, gyro, dt)
        return ImuSample(accel, gyro, s.temperature_c, s.raw), roll, pitch


class ImuRollSensor:
    """The roll the simulated gear's software sees: one SimulatedImu per landing of a batch.

    Called by rlg_sim.loop.landing.run_landing once per control period with (t, plant); it takes
    a new IMU sample whenever t reaches the next sample time of `rate_hz` (the imu_node's
    read rate) and returns the filter's roll [rad], shape (B,), held between samples.
    The sensor sits at the base's CoM (no lever arm). `imu_options` go to SimulatedImu.
    phase: where in the first period the first sample is taken, as a fraction [0, 1) of
    the period (0: at t = 0, as imu_node starts on the sim clock).
    """

    def __init__(self, batch: int = 1, rate_hz: float = 200.0, seed: int = 0,
                 phase: float = 0.0, **imu_options: Any) -> None:
        if not rate_hz > 0:
            raise ValueError(f"rate_hz = {rate_hz!r}: expected > 0")
        if not 0.0 <= phase < 1.0:
            raise ValueError(f"phase = {phase!r}: expected a fraction of the period in [0, 1)")
        self.period_s = 1.0 / rate_hz
        self.imus = [SimulatedImu(seed=seed + i, **imu_options) for i in range(batch)]
        self.roll = [0.0] * batch
        self.rate = [0.0] * batch
        #: the gyro's roll rate [rad/s], (B,), of the last sample (None before the first)
        self.roll_rate = None
        self._next_t = phase * self.period_s
        self._roll_array = np.zeros(batch)

    @property
    def next_sample_s(self) -> float:
        """Time [s] of the next sample: until then calls return the held estimate."""
        return self._next_t

    def __call__(self, t: float, plant: Any) -> Any:
        if t + 1e-12 >= self._next_t:
            # Python floats: numpy scalars would carry through the emulator, the driver and
            # the filter's scalar arithmetic at several times the cost.
            force, rate = (a.tolist() for a in plant.imu_motion())
            # IMU time starts one period in, so the first sample has a positive dt.
            for i, imu in enumerate(self.imus):
                sample, self.roll[i], _ = imu.step(t + self.period_s, force[i], rate[i])
                if sample is not None:
                    self.rate[i] = sample.gyro[0]  # body x: the roll axis (REP 103)
            self._next_t += self.period_s
            self._roll_array = np.array(self.roll)
            self.roll_rate = np.array(self.rate)
        return self._roll_array


def imu_options_from_config(path: str | None) -> dict[str, Any]:
    """SimulatedImu options (and rate_hz) from the parameter file's imu_node section, as
    imu_node reads it (validated, the table's defaults for keys the file leaves out).

    Only the settings that shape the simulated measurement are taken: chip ranges, DLPF,
    rate, mounting, the filter noises and its accelerometer trust; the rest (bus, address,
    retries) are hardware. The gyro calibration's rest specific force is the model's gravity
    (``gravity_m_s2`` of the ``/**`` section, when the file has it): the gear waits on the
    pad, or hovers, in the
    simulated world, where the accelerometer feels that gravity and not the unit g the chip
    counts in (9.81 against 9.80665 m/s^2). Raises ConfigError naming the key.
    """
    sections = read_sections(path if path is not None else default_config_path())
    section = section_values(path, "imu_node", sections)
    names = {
        "rate_hz": "rate_hz",
        "accel_range_g": "accel_range_g",
        "gyro_range_dps": "gyro_range_dps",
        "dlpf_cfg": "dlpf_cfg",
        "sample_rate_div": "sample_rate_div",
        "filter_q_angle_rad2_per_s": "q_angle",
        "filter_q_bias_rad2_per_s3": "q_bias",
        "filter_r_measure_rad2": "r_measure",
        "filter_r_rate_hz": "r_rate_hz",
        "filter_trust_full_below": "trust_full_below",
        "filter_trust_none_above": "trust_none_above",
    }
    out = {mine: section[key] for key, mine in names.items()}
    out["r_rate_hz"] = out["r_rate_hz"] or None  # 0: per sample
    out["mounting"] = Mounting(forward=section["mount_forward_axis"], up=section["mount_up_axis"])
    gravity = sections.get("/**", {}).get("gravity_m_s2")
    if gravity is not None:
        gravity = MODEL[("/**", "gravity_m_s2")].check(gravity)
        out["initial_specific_force_body_mps2"] = (0.0, 0.0, gravity)
    return out
