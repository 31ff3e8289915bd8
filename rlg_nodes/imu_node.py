"""imu_node: the base's MPU-6050 (real over I2C, or emulated) and its Kalman tilt filter.

Publishes (sensor-data QoS, frame ``frame_id``, default ``imu_link``: at the sensor, with the
base's REP 103 axes, i.e. the mounting parameters already applied):
  - ``imu/data_raw`` sensor_msgs/Imu: specific force (m/s^2) and bias-corrected rate (rad/s),
    covariances from the noise densities over the DLPF bandwidth; orientation_covariance[0] = -1
    (no orientation, REP 145);
  - ``imu/data`` sensor_msgs/Imu: the same plus the filter's orientation (roll, pitch, yaw = 0),
    with the filter's roll/pitch variances and a yaw variance of 1e6 rad^2 (unobservable);
  - ``imu/roll``, ``imu/pitch`` std_msgs/Float64: the filter's angles in rad, for plotting;
  - ``diagnostics`` diagnostic_msgs/DiagnosticArray (reliable): presence, temperature, error,
    retry and re-initialisation counts, frozen flag, calibration, achieved rate.

The sensor is read by a timer at ``rate_hz`` (one 14-byte block read a tick, never a loop).
At start the gyro is calibrated over ``calibration_samples`` samples taken while the base is
still (windows showing motion are rejected and retried); nothing is published before that.
I2C errors are counted and retried, a sensor that stops answering is re-initialised when it
answers again; neither stops the node. ``device: emulated`` runs the register-level emulator
instead of ``/dev/i2c-N`` (tests, demos), held at rest at ``emulated_roll_rad`` /
``emulated_pitch_rad``.

A lifecycle node (rlg_nodes.ros.managed_node): configure opens the bus and checks the chip
(WHO_AM_I, the ranges, DLPF and divider written and read back; a failure names the fix and
leaves the bus closed), then reads it and calibrates the gyro while inactive, publishing
nothing; activate checks the chip again and starts publishing (once calibrated); deactivate
stops publishing (the filter keeps running on the samples); cleanup and shutdown close the
bus. ``autostart`` (default true) configures and activates at start-up.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.lifecycle import LifecycleState, TransitionCallbackReturn
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.mpu6050 import (
    GyroCalibrator,
    Mounting,
    Mpu6050,
    Mpu6050Error,
    Mpu6050IOError,
    SensorFrozenError,
    WhoAmIError,
)
from rlg_nodes.ros.imu_msgs import ImuMessages, noise_variances
from rlg_nodes.ros.managed_node import SUCCESS, ManagedNode, transition_callback
from rlg_nodes.ros.node_params import node_params
from rlg_nodes.ros.ros_util import StartupError, ThrottledLog, declare_parameters, run_node
from rlg_nodes.simulated_gear.imu import (
    CALIBRATED_BIAS_STD_RAD_S,
)
from rlg_sim.model.tilt_filter import TiltEstimator, specific_force_at_rest

#: The node's name (its logger's too, also for a start-up failure before it exists).
NODE_NAME = "imu_node"
PARAMS = node_params(NODE_NAME)

_FILTER_KEYS = ("filter_q_angle_rad2_per_s", "filter_q_bias_rad2_per_s3", "filter_r_measure_rad2",
                "filter_r_rate_hz", "filter_trust_full_below", "filter_trust_none_above")
_CHIP_KEYS = ("accel_range_g", "gyro_range_dps", "dlpf_cfg", "sample_rate_div")


class ImuNode(ManagedNode):
    """The MPU-6050 lifecycle node; see the module docstring for topics and behaviour."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = declare_parameters(self, PARAMS, self._on_change)
        why = self._cross_check(self.p)
        if why:
            raise StartupError(why)
        self.mounting = Mounting(self.p["mount_forward_axis"], self.p["mount_up_axis"])
        self.bus: Any = None
        self.driver: Mpu6050 | None = None
        self.bus_name = (self.p["i2c_device_path"] or f"/dev/i2c-{self.p['i2c_bus']}"
                         if self.p["device"] == "i2c" else "emulated")
        self.filter: TiltEstimator | None = None
        self.calibrator: GyroCalibrator | None = None
        self.calibration_state = "pending"
        self.calibration_rejects = 0
        self.last_error = ""
        self.read_failures = 0
        self.frozen_reads = 0
        self.published = 0
        self._window_start = time.monotonic()
        self._window_count = 0
        self.achieved_rate_hz = 0.0
        self._last_t: float | None = None
        self._bus_warn = ThrottledLog(self.get_logger(), period_s=2.0)
        self._msgs = ImuMessages()
        self._update_covariances()
        # made by configure, destroyed by cleanup
        self.pub_raw: Any = None
        self.pub_data: Any = None
        self.pub_roll: Any = None
        self.pub_pitch: Any = None
        self.pub_diag: Any = None
        self.timer: Any = None
        self.diag_timer: Any = None

    # -- lifecycle -----------------------------------------------------------------------

    @transition_callback("configure")
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Open the bus and check the chip; then read (and calibrate) without publishing."""
        why = self.open()
        if why:
            return self.failed("configure", why, self.close)
        self.pub_raw = self.create_lifecycle_publisher(Imu, "imu/data_raw",
                                                       qos_profile_sensor_data)
        self.pub_data = self.create_lifecycle_publisher(Imu, "imu/data", qos_profile_sensor_data)
        self.pub_roll = self.create_lifecycle_publisher(Float64, "imu/roll",
                                                        qos_profile_sensor_data)
        self.pub_pitch = self.create_lifecycle_publisher(Float64, "imu/pitch",
                                                         qos_profile_sensor_data)
        self.pub_diag = self.create_lifecycle_publisher(DiagnosticArray, "diagnostics", 10)
        self.timer = self.create_timer(1.0 / self.p["rate_hz"], self._tick)
        self.diag_timer = self.create_timer(self.p["diagnostics_period_s"],
                                            self._publish_diagnostics)
        return SUCCESS

    @transition_callback("activate")
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Check the chip still answers (WHO_AM_I, configuration read back), then publish."""
        try:
            self.driver.initialize()
        except Mpu6050Error as exc:
            return self.failed("activate", f"{exc} (did the sensor lose power or its cable "
                               "since configure?); not publishing")
        self._window_start, self._window_count = time.monotonic(), 0
        return super().on_activate(state)

    @transition_callback("deactivate")
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop publishing; the sensor is still read, so the filter stays current."""
        return super().on_deactivate(state)

    @transition_callback("cleanup")
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_interfaces()
        self.close()
        return SUCCESS

    @transition_callback("shutdown")
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_interfaces()
        self.close()
        return SUCCESS

    @transition_callback("error")
    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: close, back to unconfigured."""
        self._destroy_interfaces()
        self.close()
        return SUCCESS

    def _destroy_interfaces(self) -> None:
        for timer in (self.timer, self.diag_timer):
            if timer is not None:
                self.destroy_timer(timer)
        for pub in (self.pub_raw, self.pub_data, self.pub_roll, self.pub_pitch, self.pub_diag):
            if pub is not None:
                self.destroy_lifecycle_publisher(pub)
        self.timer = self.diag_timer = None
        self.pub_raw = self.pub_data = self.pub_roll = self.pub_pitch = self.pub_diag = None

    @property
    def publishing(self) -> bool:
        """True while active (the lifecycle publishers enabled)."""
        return self.pub_data is not None and self.pub_data.is_activated

    # -- hardware: explicit open / close ------------------------------------------------

    def open(self) -> str | None:
        """Open the bus (or build the emulator) and bring the sensor up (WHO_AM_I, the
        configuration written and read back); why it failed, with the fix, or None."""
        p = self.p
        if p["device"] == "emulated":
            from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator

            self.bus = Mpu6050Emulator(
                address=0x68, seed=p["emulated_seed"], time_mode="clock", clock=time.monotonic,
                error_rate=p["emulated_error_rate"], name="emulated")
            self._set_emulated_motion()
        else:
            import smbus2

            try:
                self.bus = smbus2.SMBus(self.bus_name)
            except OSError as exc:
                return (f"cannot open I2C bus {self.bus_name}: {exc} (is I2C enabled, and is "
                        "this user in the i2c group?)")
        try:
            self._connect()
        except WhoAmIError as exc:
            return str(exc) + "; set accept_clone: true for a known clone"
        except Mpu6050IOError as exc:
            return (f"{exc} (check the sensor's power and wiring, and i2c_address: 0x68 with "
                    "AD0 low, 0x69 high)")
        return None

    def close(self) -> None:
        """Close the bus; the node stops reading."""
        self.driver = None
        if self.bus is not None:
            with contextlib.suppress(OSError):
                self.bus.close()
            self.bus = None

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()

    def _connect(self) -> None:
        """Create the driver: checks WHO_AM_I, writes the configuration and reads it back.
        Raises WhoAmIError (another device) or Mpu6050IOError (not answering)."""
        p = self.p
        self.driver = Mpu6050(
            self.bus, p["i2c_address"],
            accel_range_g=p["accel_range_g"], gyro_range_dps=p["gyro_range_dps"],
            dlpf_cfg=p["dlpf_cfg"], sample_rate_div=p["sample_rate_div"],
            accept_who_am_i=regs.KNOWN_CLONE_WHO_AM_I if p["accept_clone"] else (),
            bus_name=self.bus_name, read_retries=p["read_retries"],
            frozen_after_reads=p["frozen_after_reads"],
            accel_offset_mps2=p["accel_offset_mps2"],
        )
        self.get_logger().info(
            f"MPU-6050 on {self.bus_name} 0x{p['i2c_address']:02x} (WHO_AM_I "
            f"0x{self.driver.who_am_i:02x}): +-{p['accel_range_g']} g, "
            f"+-{p['gyro_range_dps']} deg/s, DLPF {p['dlpf_cfg']}, "
            f"{self.driver.sample_rate_hz:g} Hz output, read at {p['rate_hz']:g} Hz; "
            "configuration read back")
        self._start_calibration()

    def _start_calibration(self) -> None:
        p = self.p
        self._last_t = None
        if p["calibration_samples"] > 0:
            self.calibrator = GyroCalibrator(
                p["calibration_samples"], p["calibration_max_gyro_std_rad_s"],
                p["calibration_max_accel_std_mps2"])
            self.calibration_state = "calibrating"
        else:
            self.calibrator = None
            self.calibration_state = "skipped"
            self._make_filter(math.radians(10.0))

    def _make_filter(self, bias_std_rad_s: float) -> None:
        p = self.p
        self.filter = TiltEstimator(
            p["filter_q_angle_rad2_per_s"], p["filter_q_bias_rad2_per_s3"],
            p["filter_r_measure_rad2"], trust_full_below=p["filter_trust_full_below"],
            trust_none_above=p["filter_trust_none_above"], initial_bias_std_rad_s=bias_std_rad_s,
            r_rate_hz=p["filter_r_rate_hz"] or None)

    def _set_emulated_motion(self) -> None:
        f_body = specific_force_at_rest(self.p["emulated_roll_rad"], self.p["emulated_pitch_rad"],
                                        regs.STANDARD_GRAVITY_M_S2)
        self.bus.set_motion(self.mounting.to_sensor(f_body), (0.0, 0.0, 0.0))

    # -- the sample timer ---------------------------------------------------------------

    def _warn(self, reason: str, text: str) -> None:
        """A bus warning, throttled per reason (not_answering, who_am_i, frozen, read_failed):
        a failing bus must not flood the log, nor one kind of failure hide another."""
        self._bus_warn.warning("bus", text, reason=reason)

    def _tick(self) -> None:
        now = time.monotonic()
        if self.driver is None:  # (configure made it; only a failed start leaves none)
            return
        try:
            s = self.driver.read()
        except SensorFrozenError as exc:
            self.frozen_reads += 1
            self.last_error = str(exc)
            self._warn("frozen", str(exc))
            return
        except Mpu6050Error as exc:
            self.read_failures += 1
            self.last_error = str(exc)
            self._warn("read_failed", f"IMU read failed (will retry): {exc}")
            return
        stamp = self.get_clock().now().to_msg()
        accel = self.mounting.to_body(s.accel)
        gyro = self.mounting.to_body(s.gyro)
        if self.calibrator is not None:
            self._calibrate(s, accel)
            return
        dt = 1.0 / self.p["rate_hz"] if self._last_t is None else now - self._last_t
        self._last_t = now
        if dt <= 0.0:
            return
        roll, pitch = self.filter.update(accel, gyro, dt)
        self._publish(stamp, accel, gyro, roll, pitch)

    def _calibrate(self, sample: Any, accel_body: tuple[float, float, float]) -> None:
        result = self.calibrator.add(sample)
        if result is None:
            return
        p = self.p
        if result.accepted:
            self.driver.apply_gyro_calibration(result)
            self.calibrator = None
            self.calibration_state = "done"
            self._make_filter(CALIBRATED_BIAS_STD_RAD_S)
            angle_std = max(result.accel_std_mps2) / regs.STANDARD_GRAVITY_M_S2
            self.filter.start(self.mounting.to_body(result.mean_accel_mps2),
                              max(angle_std / math.sqrt(result.samples), 1e-4) ** 2)
            b = result.mean_gyro_rad_s
            self.get_logger().info(
                f"gyro calibrated: bias ({b[0]:.5f}, {b[1]:.5f}, {b[2]:.5f}) rad/s")
            return
        self.calibration_rejects += 1
        self.get_logger().warning(
            f"gyro calibration window {self.calibration_rejects} rejected: {result.reason}")
        if self.calibration_rejects >= p["calibration_attempts"]:
            # publish anyway: the filter's bias state takes over, with a wide prior
            self.calibrator = None
            self.calibration_state = "failed"
            self._make_filter(math.radians(10.0))
            self.get_logger().error(
                f"gyro calibration gave up after {self.calibration_rejects} windows; running "
                "uncalibrated (keep the base still at start-up)")

    def _publish(self, stamp: Any, accel: tuple[float, float, float],
                 gyro: tuple[float, float, float], roll: float, pitch: float) -> None:
        if not self.publishing:  # inactive: the filter ran, nothing goes out
            return
        self._msgs.fill(stamp, self.p["frame_id"], accel, gyro, roll, pitch,
                        self.filter.orientation_covariance())
        self.pub_raw.publish(self._msgs.raw)
        self.pub_data.publish(self._msgs.data)
        self.pub_roll.publish(Float64(data=roll))
        self.pub_pitch.publish(Float64(data=pitch))
        self.published += 1
        self._window_count += 1

    def _update_covariances(self) -> None:
        """Accel/gyro variances: noise density^2 times the DLPF bandwidth (diagonal)."""
        self._msgs.set_covariances(*noise_variances(
            self.p["dlpf_cfg"], self.p["accel_noise_density_mps2_per_sqrt_hz"],
            self.p["gyro_noise_density_rad_s_per_sqrt_hz"]))

    # -- diagnostics --------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        now = time.monotonic()
        span = now - self._window_start
        if span > 0:
            self.achieved_rate_hz = self._window_count / span
        self._window_start, self._window_count = now, 0
        d = self.driver
        stats = d.stats if d is not None else None
        present = d is not None and d.responding
        st = DiagnosticStatus()
        st.name = "imu_node: MPU-6050"
        st.hardware_id = f"{self.bus_name} 0x{self.p['i2c_address']:02x}"
        if d is None:
            st.level, st.message = DiagnosticStatus.ERROR, "sensor not present"
        elif stats.frozen:
            st.level, st.message = DiagnosticStatus.ERROR, "sensor frozen"
        elif not present:
            st.level, st.message = DiagnosticStatus.ERROR, "sensor not answering"
        elif self.calibration_state == "calibrating":
            st.level, st.message = DiagnosticStatus.WARN, "calibrating gyro: keep still"
        elif self.calibration_state == "failed":
            st.level, st.message = DiagnosticStatus.WARN, "running without gyro calibration"
        elif self.achieved_rate_hz < 0.9 * self.p["rate_hz"]:
            st.level, st.message = DiagnosticStatus.WARN, "publish rate below target"
        else:
            st.level, st.message = DiagnosticStatus.OK, "ok"
        values = {
            "sensor_present": str(present).lower(),
            "who_am_i": f"0x{d.who_am_i:02x}" if d is not None and d.who_am_i is not None else "",
            "temperature_c": "",
            "calibration": self.calibration_state,
            "calibration_rejects": str(self.calibration_rejects),
            "target_rate_hz": f"{self.p['rate_hz']:g}",
            "achieved_rate_hz": f"{self.achieved_rate_hz:.1f}",
            "published": str(self.published),
            "read_failures": str(self.read_failures),
            "frozen_reads": str(self.frozen_reads),
            "last_error": self.last_error,
        }
        if stats is not None:
            values.update({
                "reads": str(stats.reads),
                "transfer_errors": str(stats.transfer_errors),
                "retries": str(stats.retries),
                "failed_reads": str(stats.failed_reads),
                "reinits": str(stats.reinits),
                "frozen": str(stats.frozen).lower(),
                "frozen_events": str(stats.frozen_events),
                "gyro_bias_rad_s": ", ".join(f"{b:.5f}" for b in d.gyro_bias_rad_s),
            })
            if d.last_sample is not None:
                values["temperature_c"] = f"{d.last_sample.temperature_c:.2f}"
        if self.filter is not None and self.filter.initialized:
            values["roll_rad"] = f"{self.filter.roll:.5f}"
            values["pitch_rad"] = f"{self.filter.pitch:.5f}"
            values["yaw"] = "unobservable"
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.pub_diag.publish(arr)

    # -- parameters ---------------------------------------------------------------------

    @staticmethod
    def _cross_check(p: dict[str, Any]) -> str | None:
        path = p["i2c_device_path"]
        if path and not path.startswith("/dev/"):
            return f"i2c_device_path = {path!r}: expected '' or a /dev/ path"
        if p["mount_forward_axis"][1] == p["mount_up_axis"][1]:
            return (f"mount_forward_axis = {p['mount_forward_axis']!r} and mount_up_axis = "
                    f"{p['mount_up_axis']!r} name the same sensor axis; expected two different")
        if not p["filter_trust_full_below"] < p["filter_trust_none_above"]:
            return (f"filter_trust_full_below = {p['filter_trust_full_below']} must be below "
                    f"filter_trust_none_above = {p['filter_trust_none_above']}")
        return None

    def _on_change(self, update: dict[str, Any]) -> str | None:
        """Apply validated changes; refuse (old values kept) what cannot be applied."""
        new = {**self.p, **update}
        why = self._cross_check(new)
        if why:
            return why
        if self.driver is not None and any(k in update for k in _CHIP_KEYS):
            try:
                self.driver.configure(**{k: new[k] for k in _CHIP_KEYS})
            except (Mpu6050Error, ValueError) as exc:
                # put the chip back the way it was
                with contextlib.suppress(Mpu6050Error, ValueError):
                    self.driver.configure(**{k: self.p[k] for k in _CHIP_KEYS})
                return f"cannot configure the MPU-6050: {exc}"
        self.p = new
        if "rate_hz" in update and self.timer is not None:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / new["rate_hz"], self._tick)
            self._last_t = None
        if "diagnostics_period_s" in update and self.diag_timer is not None:
            self.destroy_timer(self.diag_timer)
            self.diag_timer = self.create_timer(new["diagnostics_period_s"],
                                                self._publish_diagnostics)
        if any(k in update for k in _FILTER_KEYS) and self.filter is not None:
            self.filter.set_noise(new["filter_q_angle_rad2_per_s"],
                                  new["filter_q_bias_rad2_per_s3"], new["filter_r_measure_rad2"])
            self.filter.trust_full_below = new["filter_trust_full_below"]
            self.filter.trust_none_above = new["filter_trust_none_above"]
            self.filter.r_rate_hz = new["filter_r_rate_hz"] or None
        if "mount_forward_axis" in update or "mount_up_axis" in update:
            self.mounting = Mounting(new["mount_forward_axis"], new["mount_up_axis"])
            if self.filter is not None:
                self.filter.reset()  # the state was in the old axes
        if any(k.startswith(("accel_noise", "gyro_noise", "dlpf")) for k in update):
            self._update_covariances()
        if self.driver is not None:
            self.driver.read_retries = new["read_retries"]
            self.driver.frozen_after_reads = new["frozen_after_reads"]
            self.driver.accel_offset_mps2 = tuple(new["accel_offset_mps2"])
        if new["device"] == "emulated" and self.bus is not None:
            self.bus.error_rate = new["emulated_error_rate"]
            self._set_emulated_motion()
        return None


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(ImuNode, args, name=NODE_NAME))


if __name__ == "__main__":
    main()
