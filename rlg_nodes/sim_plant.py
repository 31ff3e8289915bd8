"""sim_plant: the simulated landing gear, standing in for imu_node + servo_bridge.

Publishes what the hardware drivers publish, from rlg_sim's plant:
  - ``imu/data_raw``, ``imu/data``, ``imu/roll``, ``imu/pitch``: through the emulated
    MPU-6050, the real driver and the same Kalman filter
    (rlg_nodes.simulated_gear.imu.SimulatedImu),
    set up from the imu_node section of ``config_file`` (as `rlg sim` sets it up), at its
    rate (or ``imu_rate_hz``), sensor-data QoS, frame ``imu_link``;
  - ``joint_states`` (sensor_msgs/JointState): positions on the servos' 0.29 degree grid and
    efforts through the AX-18A load register (the emulated load feedback), at
    ``joint_states_rate_hz``;
  - ``diagnostics``;
and follows ``joint_commands`` (sensor_msgs/JointState positions) through the servos' joint
controllers, with servo_bridge's safety rules (rlg_nodes.drivers.servo_supervisor: refusal of
bad commands, clamping to the joint limits, hold position when commands stop).
Only a simulator knows, so on its own topics: ``sim/roll`` (std_msgs/Float64, true roll rad),
``sim/base_pose`` (geometry_msgs/PoseStamped in ``world``: REP 103, x forward, y left, z up),
``sim/contact/left`` and ``sim/contact/right`` (geometry_msgs/WrenchStamped in the ground
frame under that foot, ``<leg>_foot_ground``: force.x the friction along the ground toward
world +x in the figure, force.z the normal force, N) and ``sim/slip`` (net slip of the left
and right foot, then the distance each has slid in all, m). The stamped truth (base pose,
contact) carries the sim time of its state: a reader times it by the stamp, not by arrival.
With ``servo_interface: pty`` the simulated servos are instead exposed as emulated AX-18As
(rlg_nodes.emulators.ax18) on a pseudo-terminal at ``servo_link_path``, driven by the plant's
joint positions, rates and torques, and the real servo_bridge runs against them unchanged
(it then publishes joint_states and takes joint_commands).
It publishes ``/clock`` (sim time): run the other nodes with ``use_sim_time:=true``. The
physics advances ``steps_per_tick`` control periods (default: one IMU period) per tick of a
wall timer, at ``real_time_factor`` times real time (0: as fast as the machine allows);
with ``autostart_wait_s`` it starts once a detector and a controller are connected (or after
that long); with ``autostart: false`` it waits for ``sim/start`` (std_srvs/Trigger), so a
launcher can start the clock once every node is up; it refuses (success false, saying what)
while DDS has not yet matched an endpoint the graph shows on its topics, for at most
``start_match_timeout_s``.
``lockstep: true`` holds the clock after each IMU sample until the command built on it has
arrived, so a landing through the graph does not depend on latency or load (`rlg launch sim`
uses it). ``sim/reset`` (std_srvs/Trigger) starts the
scenario again (the clock keeps running forward). The scenario (terrain, descent rate, start
height) and every model parameter come from the parameter file's ``/**`` and ``sim_plant``
sections, validated as `rlg sim` validates them.

The node only translates: the gear, the start gate, the sample answers and the pty servo
link are ROS-free parts in rlg_nodes.simulated_gear; this node gives them the wall clock,
parameters and messages.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.ros.imu_msgs import ImuMessages, noise_variances
from rlg_nodes.ros.input_checks import stamp_seconds
from rlg_nodes.ros.node_params import node_params, section_values
from rlg_nodes.ros.ros_util import StartupError, ThrottledLog, declare_parameters, run_node
from rlg_nodes.simulated_gear.answers import Hold, SampleAnswers
from rlg_nodes.simulated_gear.gear import Due, ImuReading, SimulatedGear, joint_limits
from rlg_nodes.simulated_gear.imu import imu_options_from_config
from rlg_nodes.simulated_gear.servo_link import PtyServoLink
from rlg_nodes.simulated_gear.start_gate import Decision, StartGate
from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS
from rlg_sim.params.config import (
    MODEL_SECTIONS,
    SPECS,
    ConfigError,
    default_config_path,
    model_keys_of_nodes,
    read_sections,
    validate_model_values,
)
from rlg_sim.params.param_table import SIM_PLANT_NODE
from rlg_sim.params.params import Params, from_flat

#: sim_plant's own parameters (the model's follow them in PARAMS).
NODE_PARAMS = tuple(SIM_PLANT_NODE.values())
NODE_NAME = "sim_plant"
PARAMS = node_params(NODE_NAME)


def _stamp(t: float) -> Any:
    """builtin_interfaces/Time of sim time t [s]."""
    return Time(nanoseconds=int(round(t * 1e9))).to_msg()


class SimPlant(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.warn = ThrottledLog(self.get_logger())
        if self.get_parameter("use_sim_time").value:
            raise StartupError("sim_plant is the clock source: run it without use_sim_time")
        self.p = p = declare_parameters(self, PARAMS, on_change=self._on_change)
        config = p["config_file"] or None
        flat = {(sec, key): p[key] for (sec, key) in SPECS if sec in MODEL_SECTIONS}
        # The IMU and the servos are imu_node's and servo_bridge's, as the file sets them up
        # (the same reading as rlg sim's and the drivers'), and so are the model's keys in
        # the other nodes' sections (the detector's baseline, the level law's reach margin).
        try:
            flat.update(model_keys_of_nodes(read_sections(config or default_config_path())))
        except (OSError, ConfigError) as exc:
            raise StartupError(f"config_file {p['config_file']!r}: {exc}") from exc
        try:
            self.params: Params = from_flat(validate_model_values(flat))
        except ConfigError as exc:
            raise StartupError(str(exc)) from exc
        try:
            imu_options = imu_options_from_config(config)
            self.servo_cal = servo_cal = ax.JointMap.from_parameters(
                JOINT_NAMES, section_values(config, "servo_bridge"))
        except (OSError, ConfigError, ValueError) as exc:
            raise StartupError(f"config_file {p['config_file']!r}: {exc}") from exc
        self.imu_rate_hz = float(p["imu_rate_hz"] or imu_options.pop("rate_hz", 200.0))
        imu_options.pop("rate_hz", None)
        ratio = p["joint_states_rate_hz"] / self.imu_rate_hz
        if p["lockstep"] and abs(ratio - round(ratio)) > 1e-9:
            # a controller waiting for the detector waits for joint_states at the sample's time
            raise StartupError(f"lockstep: joint_states_rate_hz = "
                               f"{p['joint_states_rate_hz']:g} Hz must be a multiple of "
                               f"the IMU rate {self.imu_rate_hz:g} Hz (joint_states at every "
                               "IMU sample time)")

        self.servo_link = None
        if p["servo_interface"] == "pty":
            self.servo_link = PtyServoLink(servo_cal, p["servo_link_path"])
            self.get_logger().info(self.servo_link.open())
        self.gear = SimulatedGear(
            self.params, imu_options=imu_options, imu_rate_hz=self.imu_rate_hz,
            imu_seed=p["imu_seed"], joint_map=joint_limits(servo_cal),
            servo_calibration=servo_cal,
            command_timeout_s=p["command_timeout_s"],
            joint_states_rate_hz=p["joint_states_rate_hz"], truth_rate_hz=p["truth_rate_hz"],
            servo_link=self.servo_link)
        self.gear.warm_up()

        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        self.pub_js = self.create_publisher(JointState, "joint_states", 10)
        self.pub_imu_raw = self.create_publisher(Imu, "imu/data_raw", qos_profile_sensor_data)
        self.pub_imu = self.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        self.pub_roll_est = self.create_publisher(Float64, "imu/roll", qos_profile_sensor_data)
        self.pub_pitch_est = self.create_publisher(Float64, "imu/pitch", qos_profile_sensor_data)
        self.pub_roll = self.create_publisher(Float64, "sim/roll", 10)
        self.pub_pose = self.create_publisher(PoseStamped, "sim/base_pose", 10)
        self.pub_contact = [self.create_publisher(WrenchStamped, f"sim/contact/{leg}", 10)
                            for leg in LEGS]
        self.pub_slip = self.create_publisher(Float64MultiArray, "sim/slip", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.sub_cmd = None
        if self.servo_link is None:
            self.sub_cmd = self.create_subscription(
                JointState, "joint_commands", self._on_command,
                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.create_service(Trigger, "sim/reset", self._on_reset)
        self.create_service(Trigger, "sim/start", self._on_start)

        self.gate = StartGate(p["autostart"], p["autostart_wait_s"], p["start_match_timeout_s"],
                              time.monotonic())
        self.answers = SampleAnswers(lockstep=p["lockstep"])
        self._next_clock = 0.0
        self._imu_msgs = ImuMessages()
        self._imu_msgs.set_covariances(*noise_variances(
            2, regs.ACCEL_NOISE_DENSITY_MPS2_PER_SQRT_HZ,
            regs.GYRO_NOISE_DENSITY_RAD_S_PER_SQRT_HZ))
        self._js = JointState(name=list(JOINT_NAMES))
        self._pose = PoseStamped()
        self._pose.header.frame_id = "world"
        self._contact = [WrenchStamped() for _ in LEGS]
        for msg, leg in zip(self._contact, LEGS, strict=True):
            msg.header.frame_id = f"{leg}_foot_ground"
        self._wall0 = time.monotonic()
        self.steps_per_tick = p["steps_per_tick"] or max(
            1, round(self.params.control_rate_hz / self.imu_rate_hz))
        self.timer = self.create_timer(self._tick_period(p["real_time_factor"]), self._tick)
        self.create_timer(1.0, self._publish_diagnostics)

    def destroy_node(self) -> None:
        if self.servo_link is not None:
            self.servo_link.close()
            self.servo_link = None
        super().destroy_node()

    def _on_change(self, update: dict[str, Any]) -> str | None:
        """The runtime parameters take effect at once (the rest are read-only)."""
        self.p = {**self.p, **update}
        if "real_time_factor" in update:  # the wall timer's period sets the pace
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(self._tick_period(update["real_time_factor"]),
                                           self._tick)
        if "command_timeout_s" in update:
            self.gear.set_command_timeout(float(update["command_timeout_s"]))
        return None

    def _tick_period(self, rtf: float) -> float:
        period = self.params.control_dt * self.steps_per_tick
        return period / rtf if rtf > 0 else 1e-5

    @property
    def t(self) -> float:
        """Sim time [s] (it never goes back: a reset scenario starts at gear.t0)."""
        return self.gear.t

    # -- starting -------------------------------------------------------------------------
    def _unmatched(self) -> list[str]:
        """Endpoints the graph shows on our topics that DDS has not matched to ours yet.

        Discovery finishes at its own pace (seconds on a loaded machine); a message sent
        before the match is lost, so a landing started then could touch down unobserved.
        """
        out = []
        for pub in (self.pub_clock, self.pub_js, self.pub_imu, self.pub_imu_raw):
            known, matched = self.count_subscribers(pub.topic_name), pub.get_subscription_count()
            if matched < known:
                out.append(f"{pub.topic_name}: {matched} of {known} subscribers matched")
        if self.sub_cmd is not None:
            known = self.count_publishers(self.sub_cmd.topic_name)
            matched = self.sub_cmd.get_publisher_count()
            if matched < known:
                out.append(f"{self.sub_cmd.topic_name}: {matched} of {known} publishers matched")
        return out

    def _observed(self) -> list[str]:
        """What is still missing before a landing would be observed; empty when none."""
        missing = []
        if self.count_subscribers(self.pub_js.topic_name) < 1:
            missing.append(f"no subscriber of {self.pub_js.topic_name}")
        if self.sub_cmd is not None and self.count_publishers(self.sub_cmd.topic_name) < 1:
            missing.append(f"no publisher of {self.sub_cmd.topic_name}")
        return missing + self._unmatched()

    def _log(self, decision: Decision) -> None:
        if decision.warning:
            self.get_logger().warning(decision.warning)
        elif decision.started:
            self.get_logger().info(decision.message)

    @property
    def running(self) -> bool:
        """Whether the landing has started (the clock runs)."""
        return self.gate.running

    # -- callbacks ------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        stamp = msg.header.stamp
        self.answers.command_received((stamp.sec, stamp.nanosec), time.monotonic())
        outcome = self.gear.command(msg.name, msg.position, msg.velocity,
                                    stamp_seconds(stamp.sec, stamp.nanosec))
        if not outcome.accepted:  # each kind throttled and counted alone
            self.warn.warning("refused", f"joint_commands refused: {outcome.reason}",
                              reason=outcome.kind)
        elif outcome.clamped:
            self.warn.warning("clamped", f"joint_commands clamped: {outcome.clamped}")

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        was_running = self.gate.running
        decision = self.gate.ask(time.monotonic(), [] if was_running else self._unmatched())
        if not was_running:
            self._log(decision)
        response.success, response.message = decision.started, decision.message
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.gear.reset()
        response.success = True
        response.message = f"scenario restarted at sim time {self.t:.3f} s"
        return response

    # -- the loop -------------------------------------------------------------------------
    def _tick(self) -> None:
        """One wall-timer tick: `steps_per_tick` control periods, then /clock."""
        if not self.gate.running:
            if self.servo_link is not None:  # the bridge must see the posture before the start
                self.gear.sync_servo_link()
            now = time.monotonic()
            if self.gate.wants_look(now):
                decision = self.gate.look(now, self._observed())
                if decision.started:
                    self._log(decision)
            return
        stepped = False
        for _ in range(self.steps_per_tick):
            if not self._step():
                break
            stepped = True
        if stepped and self.t + 1e-9 >= self._next_clock:
            self._next_clock = self.t + 1.0 / self.p["clock_rate_hz"] - 1e-9
            self.pub_clock.publish(Clock(clock=_stamp(self.t)))

    def _step(self) -> bool:
        """One control period of the gear, published; False when lockstep holds the clock."""
        hold = self.answers.hold(time.monotonic(), self.p["lockstep_timeout_s"])
        if hold is Hold.WAIT:
            return False
        if hold is Hold.TIMED_OUT:
            self.warn.warning("lockstep", f"no joint_commands for the IMU sample within "
                              f"lockstep_timeout_s = {self.p['lockstep_timeout_s']:g} s: "
                              "running on until the controller answers again")
        due: Due = self.gear.step()
        stamp = _stamp(self.t)
        if due.imu is not None:
            self._publish_imu(stamp, due.imu)
        if due.joint_states:
            self._publish_states(stamp)
        if due.truth:
            self._publish_truth(stamp)
        return True

    def _publish_imu(self, stamp: Any, imu: ImuReading) -> None:
        self._imu_msgs.fill(stamp, self.p["imu_frame_id"], imu.sample.accel, imu.sample.gyro,
                            imu.roll, imu.pitch, self.gear.imu.filter.orientation_covariance())
        self.answers.sample_published((stamp.sec, stamp.nanosec), time.monotonic())
        self.pub_imu_raw.publish(self._imu_msgs.raw)
        self.pub_imu.publish(self._imu_msgs.data)
        self.pub_roll_est.publish(Float64(data=imu.roll))
        self.pub_pitch_est.publish(Float64(data=imu.pitch))

    def _publish_states(self, stamp: Any) -> None:
        js = self._js
        js.header.stamp = stamp
        js.position, js.velocity, js.effort = self.gear.reported_joints()
        self.pub_js.publish(js)

    def _publish_truth(self, stamp: Any) -> None:
        """What only a simulator knows: true roll, base pose, foot forces, slip."""
        truth = self.gear.truth()
        self.pub_roll.publish(Float64(data=truth.roll))
        pose = self._pose
        pose.header.stamp = stamp
        pose.pose.position.y, pose.pose.position.z = truth.y_left, truth.z_up
        half = 0.5 * truth.roll
        pose.pose.orientation.x, pose.pose.orientation.w = math.sin(half), math.cos(half)
        self.pub_pose.publish(pose)
        for i, (msg, pub) in enumerate(zip(self._contact, self.pub_contact, strict=True)):
            msg.header.stamp = stamp
            msg.wrench.force.x = truth.friction[i]
            msg.wrench.force.z = truth.normal[i]
            pub.publish(msg)
        self.pub_slip.publish(Float64MultiArray(data=[*truth.net_slip, *truth.slip_path]))

    def _publish_diagnostics(self) -> None:
        wall = time.monotonic() - self._wall0
        gear, answers = self.gear, self.answers
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name="sim_plant",
                              message="simulating", hardware_id="sim_plant")
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("sim_time_s", f"{gear.t:.3f}"),
            ("scenario_time_s", f"{gear.t - gear.t0:.3f}"),
            ("achieved_real_time_factor", f"{gear.t / wall:.3f}" if wall > 0 else "n/a"),
            ("control_steps", gear.steps),
            ("commands_refused", gear.sup.refused + gear.stamp_refused),
            ("commands_refused_stamp", gear.stamp_refused),
            ("commands_received", answers.received),
            ("commands_matched", answers.matched),
            ("lockstep_timeouts", answers.timeouts),
            ("imu_published", answers.published),
            ("imu_unanswered", answers.unanswered()),
            *answers.latency_stats(),
            ("watchdog_holding", gear.sup.watchdog_tripped))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = _stamp(gear.t)
        self.pub_diag.publish(msg)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(SimPlant, args, name=NODE_NAME))


if __name__ == "__main__":
    main()
