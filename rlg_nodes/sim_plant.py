"""sim_plant: the simulated landing gear, standing in for imu_node + servo_bridge.

Publishes what the hardware drivers publish, from rlg_sim's plant:
  - ``imu/data_raw``, ``imu/data``, ``imu/roll``, ``imu/pitch``: through the emulated
    MPU-6050, the real driver and the same Kalman filter (rlg_nodes.sim_imu.SimulatedImu),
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
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

import numpy as np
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
from rlg_nodes.drivers.servo_supervisor import SafetyConfig, Supervisor
from rlg_nodes.imu_msgs import ImuMessages, noise_variances
from rlg_nodes.latency import LatencyHistogram
from rlg_nodes.node_params import node_params, section_values
from rlg_nodes.ros_util import StartupError, ThrottledLog, declare_parameters, run_node
from rlg_nodes.sim_imu import SimulatedImu, imu_options_from_config
from rlg_sim.config import SPECS, ConfigError, validate_model_values
from rlg_sim.param_table import SIM_PLANT_NODE
from rlg_sim.params import Params, from_flat
from rlg_sim.plant import JOINT_NAMES, LEGS, Plant
from rlg_sim.stepper import LandingStepper

#: sim_plant's own parameters (the model's follow them in PARAMS).
NODE_PARAMS = tuple(SIM_PLANT_NODE.values())
PARAMS = node_params("sim_plant")


class SimPlant(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("sim_plant", **kwargs)
        self.warn = ThrottledLog(self.get_logger())
        if self.get_parameter("use_sim_time").value:
            raise StartupError("sim_plant is the clock source: run it without use_sim_time")
        self.p = declare_parameters(self, PARAMS, on_change=self._on_change)
        flat = {(sec, key): self.p[key] for (sec, key) in SPECS}
        try:
            self.params: Params = from_flat(validate_model_values(flat))
        except ConfigError as exc:
            raise StartupError(str(exc)) from exc
        # The IMU and the servos are imu_node's and servo_bridge's, as the file sets them up
        # (the same reading as rlg sim's and the drivers').
        config = self.p["config_file"] or None
        try:
            self.imu_options = imu_options_from_config(config)
            self.servo_cal = ax.JointMap.from_parameters(
                JOINT_NAMES, section_values(config, "servo_bridge"))
        except (OSError, ConfigError, ValueError) as exc:
            raise StartupError(f"config_file {self.p['config_file']!r}: {exc}") from exc
        # topics mode: the joints where servo_bridge would clamp them, zero in the middle
        self.joint_map = ax.JointMap([
            ax.JointCalibration(c.name, i + 1, zero_offset_rad=-0.5 * (c.lower_rad + c.upper_rad),
                                lower_rad=c.lower_rad, upper_rad=c.upper_rad)
            for i, c in enumerate(self.servo_cal.joints)])
        self.imu_rate_hz = float(self.p["imu_rate_hz"] or self.imu_options.get("rate_hz", 200.0))
        self.imu_options.pop("rate_hz", None)
        ratio = self.p["joint_states_rate_hz"] / self.imu_rate_hz
        if self.p["lockstep"] and abs(ratio - round(ratio)) > 1e-9:
            # a controller waiting for the detector waits for joint_states at the sample's time
            raise StartupError(f"lockstep: joint_states_rate_hz = "
                               f"{self.p['joint_states_rate_hz']:g} Hz must be a multiple of "
                               f"the IMU rate {self.imu_rate_hz:g} Hz (joint_states at every "
                               "IMU sample time)")

        self.bus = None
        if self.p["servo_interface"] == "pty":
            self._open_servo_bus()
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
        if self.bus is None:
            self.sub_cmd = self.create_subscription(
                JointState, "joint_commands", self._on_command,
                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.create_service(Trigger, "sim/reset", self._on_reset)
        self.create_service(Trigger, "sim/start", self._on_start)
        self.running = bool(self.p["autostart"]) and self.p["autostart_wait_s"] == 0.0
        self._start_asked: float | None = None
        # autostart after a wait: when to give up waiting, and when to look next
        self._autostart_by = (time.monotonic() + self.p["autostart_wait_s"]
                              if self.p["autostart"] and not self.running else None)
        self._next_look = 0.0

        self.t = 0.0  # sim time [s]; /clock never goes back, so resets keep counting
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
        self.reset_scenario()
        self._wall0 = time.monotonic()
        self._imu_wall: dict[tuple[int, int], float] = {}
        self.latency = LatencyHistogram()  # loop latency, wall seconds
        self.commands_received = 0
        self.commands_matched = 0  # commands that carry the stamp of one of our IMU samples
        self._awaiting: tuple[int, int] | None = None  # lockstep: the sample being answered
        self._await_since = 0.0
        self._answering = False  # lockstep: the controller answers samples (until a timeout)
        self.lockstep_timeouts = 0
        self.imu_published = 0
        self._imu_before_answers = 0
        self._steps = 0
        self._warm_up()
        self._steps = 0
        rtf = self.p["real_time_factor"]
        self.steps_per_tick = self.p["steps_per_tick"] or max(
            1, round(self.params.control_rate_hz / self.imu_rate_hz))
        self.timer = self.create_timer(self._tick_period(rtf), self._tick)
        self.create_timer(1.0, self._publish_diagnostics)

    # -- set-up ---------------------------------------------------------------------------
    def _open_servo_bus(self) -> None:
        """The simulated servos as AX-18As on a pty: servo_bridge drives them unchanged."""
        from rlg_nodes.emulators.ax18 import ServoBusEmulator

        ids = self.servo_cal.servo_ids
        self.bus = ServoBusEmulator(ids, return_delay_us=0, link_path=self.p["servo_link_path"],
                                    clock="stepped")
        self.bus.use_external_motion(True)
        self.bus.start()
        self.get_logger().info(f"simulated servos on {self.bus.port} ({self.bus.device})")

    def _sync_servo_bus(self, positions: list[float]) -> None:
        """Plant -> present state of each emulated servo; goals -> the plant's targets."""
        s = self.plant.state
        for j, cal in enumerate(self.servo_cal.joints):
            d = cal.direction
            self.bus.set_present_state(cal.servo_id, positions[j] / d + cal.zero_offset_rad,
                                       float(s.qd.reshape(4)[j]) / d,
                                       float(s.tau.reshape(4)[j]) / d)
            cmd = self.bus.command(cal.servo_id)
            if cmd.torque_enabled:  # a relaxed servo keeps its last goal (no limp model)
                self._bus_targets[j] = cal.clamp(d * (cmd.goal_rad - cal.zero_offset_rad))

    def destroy_node(self) -> None:
        if self.bus is not None:
            self.bus.close()
            self.bus = None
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
            self.sup.config.command_timeout_s = float(update["command_timeout_s"])
        return None

    def _tick_period(self, rtf: float) -> float:
        period = self.params.control_dt * self.steps_per_tick
        return period / rtf if rtf > 0 else 1e-5

    def _warm_up(self) -> None:
        """One control period and one IMU sample, unpublished, then the scenario afresh.

        The first call of each compiled kernel loads it (about 0.1 s): paid here, at start-up,
        rather than in the first tick of the landing.
        """
        self._step(publish=False)
        force, rate = self.plant.imu_motion()
        self.imu.step(1e-3, force[0], rate[0])
        self.t = 0.0
        self.reset_scenario()

    def reset_scenario(self) -> None:
        """The gear at its start height in the descent posture, descending; clock unchanged."""
        plant = Plant(self.params)
        s = plant.state
        if self.bus is not None:
            # Real servos rest on their 0.29 degree grid, and servo_bridge holds the grid
            # position it reads at start-up: start there, or that first goal is a torque step.
            for j, cal in enumerate(self.servo_cal.joints):
                servo = ax.ticks_to_rad(ax.rad_to_ticks(s.q.reshape(4)[j] / cal.direction
                                                        + cal.zero_offset_rad))
                s.q.reshape(4)[j] = cal.direction * (servo - cal.zero_offset_rad)
        # The loop of `rlg sim`, its controller half (detector, level law) in other nodes:
        # this node advances it with the commanded references.
        self.stepper = LandingStepper(self.params, plant=plant)
        self.q_posture = self.stepper.q_posture
        self._bus_targets = list(self.q_posture.reshape(4))
        self.t0 = self.t
        self.imu = SimulatedImu(seed=self.p["imu_seed"], **self.imu_options)
        self._next_imu = self.t
        self._next_js = self.t
        self._next_truth = self.t
        self.sup = Supervisor(self.joint_map, SafetyConfig(
            command_timeout_s=self.p["command_timeout_s"], tracking_timeout_s=1e9))
        self.sup.update(list(s.q.reshape(4)), [[] for _ in JOINT_NAMES], self.t)
        self.sup.set_torque(True, self.t)
        if self.bus is not None:
            self._sync_servo_bus(list(s.q.reshape(4)))

    @property
    def plant(self) -> Plant:
        """The simulated gear (the stepper's plant)."""
        return self.stepper.plant

    # -- callbacks ------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        sent = self._imu_wall.get(key)
        if key == self._awaiting:
            self._awaiting = None
        if sent is not None:  # built on one of our IMU samples: loop latency, wall clock
            self.latency.add(time.monotonic() - sent)
            if self.commands_matched == 0:  # the controller answers samples from here on
                self._imu_before_answers = self.imu_published - 1
            self.commands_matched += 1
            self._answering = True
        self.commands_received += 1
        outcome = self.sup.command(list(msg.name), list(msg.position), list(msg.velocity),
                                   self.t)
        if not outcome.accepted:
            self.warn.warning("refused", f"joint_commands refused: {outcome.reason}")
        elif outcome.clamped:
            self.warn.warning("clamped", f"joint_commands clamped: {outcome.clamped}")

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

    def _autostart_when_observed(self) -> None:
        now = time.monotonic()
        if now < self._next_look:
            return
        self._next_look = now + 0.05  # graph queries are not free: 20 looks a second
        missing = self._observed()
        if missing and now < self._autostart_by:
            return
        if missing:
            self.get_logger().warning(f"starting after autostart_wait_s = "
                                      f"{self.p['autostart_wait_s']:g} s without: "
                                      + "; ".join(missing))
        else:
            self.get_logger().info("detector and controller connected: starting")
        self._autostart_by = None
        self.running = True

    def _on_start(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.running:
            response.success, response.message = True, "already running"
            return response
        now = time.monotonic()
        self._start_asked = self._start_asked if self._start_asked is not None else now
        unmatched = self._unmatched()
        if unmatched and now - self._start_asked < self.p["start_match_timeout_s"]:
            response.success = False
            response.message = "discovery still running, ask again: " + "; ".join(unmatched)
            return response
        if unmatched:
            self.get_logger().warning("starting with endpoints still unmatched after "
                                      f"{self.p['start_match_timeout_s']:g} s: "
                                      + "; ".join(unmatched))
        self.running = True
        response.success, response.message = True, "started"
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.reset_scenario()
        response.success = True
        response.message = f"scenario restarted at sim time {self.t:.3f} s"
        return response

    # -- the loop -------------------------------------------------------------------------
    def _tick(self) -> None:
        """One wall-timer tick: `steps_per_tick` control periods, then /clock."""
        if not self.running:
            if self.bus is not None:  # the bridge must see the real posture before the start
                self._sync_servo_bus(list(self.plant.state.q.reshape(4)))
            if self._autostart_by is not None:
                self._autostart_when_observed()
            return
        stepped = False
        for _ in range(self.steps_per_tick):
            if not self._step():
                break
            stepped = True
        if stepped and self.t + 1e-9 >= self._next_clock:
            self._next_clock = self.t + 1.0 / self.p["clock_rate_hz"] - 1e-9
            self.pub_clock.publish(Clock(clock=Time(nanoseconds=int(round(self.t * 1e9)))
                                         .to_msg()))

    def _step(self, publish: bool = True) -> bool:
        """One control period of the plant; False when lockstep holds the clock."""
        if self._awaiting is not None:  # lockstep: hold the clock for the answer
            if time.monotonic() - self._await_since < self.p["lockstep_timeout_s"]:
                return False
            self._awaiting = None
            self._answering = False
            self.lockstep_timeouts += 1
            self.warn.warning("lockstep", f"no joint_commands for the IMU sample within "
                              f"lockstep_timeout_s = {self.p['lockstep_timeout_s']:g} s: "
                              "running on until the controller answers again")
        s = self.plant.state
        # Servo targets (held at the present position by the watchdog when commands stop).
        if self.bus is not None:
            q_ref = np.array(self._bus_targets).reshape(1, 2, 2)
        else:
            q_ref = np.array([tg.position_rad if tg is not None else q0 for tg, q0 in
                              zip(self.sup.targets, self.q_posture.reshape(4), strict=True)])
            q_ref = q_ref.reshape(1, 2, 2)
        self.stepper.advance(q_ref)
        self.t += self.params.control_dt
        self._steps += 1
        stamp = Time(nanoseconds=int(round(self.t * 1e9))).to_msg()
        positions = list(s.q.reshape(4))
        self.sup.update(positions, [[] for _ in JOINT_NAMES], self.t)
        if self.bus is not None:
            self._sync_servo_bus(positions)
        if not publish:
            return True
        if self.t + 1e-9 >= self._next_imu:
            self._next_imu += 1.0 / self.imu_rate_hz
            self._publish_imu(stamp)
        if self.t + 1e-9 >= self._next_js:
            self._next_js += 1.0 / self.p["joint_states_rate_hz"]
            self._publish_states(stamp, positions)
        if self.t + 1e-9 >= self._next_truth:
            self._next_truth += 1.0 / self.p["truth_rate_hz"]
            self._publish_truth(stamp)
        return True

    def _publish_imu(self, stamp: Any) -> None:
        force, rate = self.plant.imu_motion()
        sample, roll, pitch = self.imu.step(self.t - self.t0 + 1e-3, force[0], rate[0])
        if sample is None:
            return
        self._imu_msgs.fill(stamp, self.p["imu_frame_id"], sample.accel, sample.gyro, roll,
                            pitch, self.imu.filter.orientation_covariance())
        self._imu_wall[(stamp.sec, stamp.nanosec)] = time.monotonic()
        self.imu_published += 1
        if self.p["lockstep"] and self._answering:
            self._awaiting = (stamp.sec, stamp.nanosec)
            self._await_since = time.monotonic()
        if len(self._imu_wall) > 2000:
            self._imu_wall.pop(next(iter(self._imu_wall)))
        self.pub_imu_raw.publish(self._imu_msgs.raw)
        self.pub_imu.publish(self._imu_msgs.data)
        self.pub_roll_est.publish(Float64(data=roll))
        self.pub_pitch_est.publish(Float64(data=pitch))

    def _publish_states(self, stamp: Any, positions: list[float]) -> None:
        if self.bus is not None:
            return  # servo_bridge publishes joint_states from the emulated servos
        s = self.plant.state
        js = self._js
        js.header.stamp = stamp
        # What the servos report: position on the tick grid, effort via the load register.
        js.position = [round(q / ax.RAD_PER_TICK) * ax.RAD_PER_TICK for q in positions]
        js.velocity = [float(v) for v in s.qd.reshape(4)]
        js.effort = [ax.load_to_nm(ax.nm_to_load(float(tq))) for tq in s.tau.reshape(4)]
        self.pub_js.publish(js)

    def _publish_truth(self, stamp: Any) -> None:
        """What only a simulator knows: true roll, base pose, foot forces, slip."""
        s = self.plant.state
        self.pub_roll.publish(Float64(data=float(s.roll[0])))
        pose = self._pose
        pose.header.stamp = stamp
        pose.pose.position.y = -float(s.pos[0].real)  # planar x (right) is -y (left)
        pose.pose.position.z = float(s.pos[0].imag)
        half = 0.5 * float(s.roll[0])
        pose.pose.orientation.x, pose.pose.orientation.w = math.sin(half), math.cos(half)
        self.pub_pose.publish(pose)
        for i, (msg, pub) in enumerate(zip(self._contact, self.pub_contact, strict=True)):
            msg.header.stamp = stamp
            msg.wrench.force.x = float(s.friction[0, i])
            msg.wrench.force.z = float(s.normal[0, i])
            pub.publish(msg)
        self.pub_slip.publish(Float64MultiArray(data=[
            *(float(v) for v in s.contact.net_slip()[0]),
            *(float(v) for v in s.contact.slip_path[0])]))

    def _unanswered(self) -> int:
        if self.commands_matched == 0:
            return 0
        return max(self.imu_published - self._imu_before_answers - self.commands_matched, 0)

    def _latency_stats(self) -> list[tuple[str, str]]:
        """IMU sample published -> joint_commands built on it received, wall seconds."""
        lat = self.latency
        if not lat.count:
            return []
        return [("loop_latency_samples", str(lat.count)),
                ("loop_latency_median_s", f"{lat.quantile(0.5):.6f}"),
                ("loop_latency_p99_s", f"{lat.quantile(0.99):.6f}"),
                ("loop_latency_max_s", f"{lat.max_s:.6f}")]

    def _publish_diagnostics(self) -> None:
        wall = time.monotonic() - self._wall0
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name="sim_plant",
                              message="simulating", hardware_id="sim_plant")
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("sim_time_s", f"{self.t:.3f}"),
            ("scenario_time_s", f"{self.t - self.t0:.3f}"),
            ("achieved_real_time_factor", f"{self.t / wall:.3f}" if wall > 0 else "n/a"),
            ("control_steps", self._steps),
            ("commands_refused", self.sup.refused),
            ("commands_received", self.commands_received),
            ("commands_matched", self.commands_matched),
            ("lockstep_timeouts", self.lockstep_timeouts),
            ("imu_published", self.imu_published),
            # samples since the controller began answering them that no command came back
            # for (the newest may still be in flight): missed control periods
            ("imu_unanswered", self._unanswered()),
            *self._latency_stats(),
            ("watchdog_holding", self.sup.watchdog_tripped))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = Time(nanoseconds=int(round(self.t * 1e9))).to_msg()
        self.pub_diag.publish(msg)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(SimPlant, args))


if __name__ == "__main__":
    main()

