"""level_controller: the PI level controller of eq. 25-27 as a node.

Subscribes ``imu/data`` (sensor_msgs/Imu; the base roll is taken from its orientation,
REP 103) and ``touchdown`` (std_msgs/Bool, latched). Before touchdown it commands the descent
posture; from touchdown on it runs rlg_sim.model.controllers.LevelController on the roll, turns the
foot targets into joint targets with the inverse kinematics (clamped to the leg's reach, with
anti-windup) and publishes ``joint_commands`` (sensor_msgs/JointState positions, rad): with
``trigger: imu`` (the default) one for each imu/data sample, carrying that sample's stamp, and
at ``rate_hz`` from a timer while no samples arrive; with ``trigger: timer`` at ``rate_hz``.
``level_controller/enable`` (std_srvs/SetBool) forces it on or off.
The detector's ``touchdown/state`` (one verdict per joint_states it took) is its heartbeat:
when it falls ``detector_silence_s`` behind ``joint_states`` (or a wait_for_detector wait
times out), the detector counts as lost, the diagnostics say so at ERROR, and the controller
engages on its own copy of the detector's load rule (rlg_sim.model.touchdown.TouchdownDetector
on the same touchdown.* thresholds, fed all along from joint_states), so a gear whose
detector died before touchdown still levels.
``level_controller.law`` picks the law as in `rlg sim`: ``pi`` (eq. 25) or ``pi_rate_load``,
which also takes the gyro's roll rate from imu/data and subscribes ``joint_states`` for the
hip efforts (rlg_sim.model.controllers.LevelController, the same code).
``level_controller/state`` (std_msgs/Float64MultiArray, labelled) carries error, integral,
height change, foot targets, active and clamped (output pinned or a foot target pulled inside
the reach) for plotting; ``diagnostics`` says why it is not commanding.
A stale or missing IMU (older than ``imu_timeout_s``) stops the commands: nothing is built on
old data. A sample stamped before the last one taken, or more than ``max_stamp_lead_s`` ahead
of the node's clock, is refused (so one far-future stamp cannot lock out the valid samples
after it); so is a touchdown/state or joint_states stamped that far ahead. Gains and rate
can be changed while running; bad values are refused.
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool

from rlg_nodes.ros.detector_watch import DetectorWatch
from rlg_nodes.ros.imu_msgs import roll_from_quaternion
from rlg_nodes.ros.input_checks import (
    Refusal,
    StampGate,
    joint_index,
    stamp_seconds,
    unit_quaternion,
)
from rlg_nodes.ros.node_params import NODES, node_params
from rlg_nodes.ros.ros_util import StartupError, ThrottledLog, declare_parameters, run_node
from rlg_nodes.ros.topics import LATCHED_QOS, STATE_QOS
from rlg_nodes.ros.topics import TOUCHDOWN_STATE_LABELS as DETECTOR_LABELS
from rlg_sim.model.controllers import LevelController
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.params.param_table import NODE_MODEL
from rlg_sim.params.params import (
    LegParams,
    LevelParams,
    TouchdownParams,
    level_params,
    touchdown_params,
)

#: The joints whose efforts the pi_rate_load law balances (left, right).
HIPS = ("left_hip", "right_hip")

STATE_LABELS = ("error_rad", "integral_rad_s", "height_change_m", "left_foot_x_m",
                "left_foot_y_m", "right_foot_x_m", "right_foot_y_m", "active", "clamped")

#: The node's name (its logger's too, also for a start-up failure before it exists).
NODE_NAME = "level_controller"
PARAMS = node_params(NODE_NAME)
#: the fallback detector's longest time step [s]: the detector node's own default
_DETECTOR_MAX_GAP_S = NODES[("touchdown_detector", "max_sample_gap_s")].default

#: Why an imu/data sample was refused (each kind is throttled and counted on its own).
IMU_REFUSAL_REASONS = ("orientation_non_finite", "orientation_norm", "stamp_order",
                       "stamp_future", "rate_non_finite")
#: Why a joint_states message was refused (pi_rate_load reads the hip efforts from it).
JS_REFUSAL_REASONS = ("duplicate_joints", "missing_joints", "effort_count", "non_finite",
                      "stamp_future")


class LevelControllerNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.p = declare_parameters(self, PARAMS, on_change=self._on_change)
        p = self.p
        self.leg = LegParams(m1=0.0, m2=0.0, L1=p["leg.l1_m"], L2=p["leg.l2_m"], g=0.0)
        reach = math.hypot(p["posture.foot_x_m"], p["posture.foot_y_m"])
        if not self.leg.reach_min < reach < self.leg.reach_max:
            raise StartupError(
                f"posture ({p['posture.foot_x_m']:g}, {p['posture.foot_y_m']:g}) m is "
                f"{reach:.4f} m from the hip: expected inside ({self.leg.reach_min:.4f}, "
                f"{self.leg.reach_max:.4f}) m")
        self.lc = LevelController(self._gains(p), batch=1)
        self.warn = ThrottledLog(self.get_logger())
        # The first calls load the compiled kernels (about 0.3 s): do that now, not in the
        # first command period.
        LevelController(self._gains(p), batch=1).update(np.zeros(1), 0.0)
        self.lc.joint_targets(np.zeros(1), p["posture.foot_x_m"], p["posture.foot_y_m"],
                              self.leg, margin=p["reach_margin_m"])
        self.roll: float | None = None
        self.roll_rate = np.zeros(1)  # the gyro's roll rate [rad/s] of the latest sample
        self.hip_effort: np.ndarray | None = None  # (1, 2) left, right hip [N m]
        self.roll_time: float | None = None
        self.roll_stamp: float | None = None
        lead = p["max_stamp_lead_s"]
        # imu/data: not before the last sample taken; the others: not from the future
        self.imu_stamps = StampGate(lead, order="not_before")
        self.other_stamps = StampGate(lead, order=None)
        self.roll_header_stamp = None
        self.missed_periods = 0
        self._next_state = -math.inf
        self.last_tick: float | None = None  # node clock of the last timer command
        self.last_sample_stamp: float | None = None  # stamp of the last sample answered
        self.status = "waiting for imu/data"
        self.refused = 0
        self.js_refused = 0
        self.clamped_ticks = 0
        self.commands_sent = 0
        # the detector's heartbeat, the lockstep wait on it, the fallback on its load rule
        self.watch = DetectorWatch(self._touchdown_params(p), p["detector_silence_s"],
                                   p["detector_timeout_s"], _DETECTOR_MAX_GAP_S)
        self.fallback_engaged = False

        self.pub_cmd = self.create_publisher(JointState, "joint_commands", 10)
        self.pub_state = self.create_publisher(Float64MultiArray, "level_controller/state", 10)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.create_subscription(Imu, "imu/data", self._on_imu, qos_profile_sensor_data)
        self.create_subscription(Bool, "touchdown", self._on_touchdown, LATCHED_QOS)
        # joint_states: the hips' loads (pi_rate_load) and the fallback detector's input;
        # touchdown/state: the detector's verdicts, and its heartbeat
        self.create_subscription(JointState, "joint_states", self._on_joint_states,
                                 qos_profile_sensor_data)
        self.create_subscription(Float64MultiArray, "touchdown/state",
                                 self._on_detector_state, STATE_QOS)
        if p["wait_for_detector"]:
            # wall clock: in lockstep the sim clock stands still while we wait
            self.create_timer(0.01, self._check_wait, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_service(SetBool, "level_controller/enable", self._on_enable)
        self.timer = self.create_timer(1.0 / p["rate_hz"], self._tick)
        self.create_timer(1.0, self._publish_diagnostics)
        self._cmd = JointState(name=list(JOINT_NAMES))
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [MultiArrayDimension(label=",".join(STATE_LABELS),
                                                          size=len(STATE_LABELS), stride=1)]

    @staticmethod
    def _gains(p: dict[str, Any]) -> LevelParams:
        return level_params(p.__getitem__)

    @staticmethod
    def _touchdown_params(p: dict[str, Any]) -> TouchdownParams:
        # The fallback runs the detector's load rule; the node does not read the detector's
        # own section, so its baseline and joints are the table's defaults for those keys.
        return touchdown_params(lambda key: p[key] if key in p else
                                NODE_MODEL[("touchdown_detector", key)].default)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_change(self, update: dict[str, Any]) -> str | None:
        self.p = {**self.p, **update}
        self.lc.set_gains(self._gains(self.p))
        self.imu_stamps.max_lead_s = self.other_stamps.max_lead_s = self.p["max_stamp_lead_s"]
        w = self.watch
        w.fallback.params = self._touchdown_params(self.p)
        w.silence_s, w.timeout_s = self.p["detector_silence_s"], self.p["detector_timeout_s"]
        if "rate_hz" in update:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / self.p["rate_hz"], self._tick)
        return None

    def _refuse(self, reason: str, why: str) -> None:
        """Count and warn (throttled per reason, one of IMU_REFUSAL_REASONS)."""
        self.refused += 1
        self.warn.warning("refused", f"imu/data refused: {why}", reason=reason)

    def _on_imu(self, msg: Imu) -> None:
        q = msg.orientation
        values = (q.x, q.y, q.z, q.w)
        bad = unit_quaternion(values)
        if bad is not None:
            return self._refuse(bad.reason, bad.message)
        stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        late = self.imu_stamps.check(stamp, self._now())
        if late is not None:
            return self._refuse(late.reason, late.message)
        rate = msg.angular_velocity.x  # REP 103: about x, the roll axis
        if not math.isfinite(rate):
            return self._refuse("rate_non_finite", f"angular_velocity.x {rate!r} is not finite")
        self.imu_stamps.accept(stamp)
        self.roll = roll_from_quaternion(*values)
        self.roll_rate[0] = rate
        self.roll_stamp = stamp
        self.roll_header_stamp = msg.header.stamp
        self.roll_time = self._now()
        if self.p["trigger"] == "imu":
            if self.p["wait_for_detector"] and not self.watch.caught_up(
                    self.roll_stamp, self._needs_joint_states()):
                self.watch.hold()  # answered in _release or _check_wait
                return
            self.watch.pending_since = None
            self._step(sample=True)

    def _needs_joint_states(self) -> bool:
        """pi_rate_load acts on the hip efforts: a sample waits for joint_states too."""
        return self.p["level_controller.law"] == "pi_rate_load"

    def _release(self) -> None:
        if self.roll_stamp is not None and self.watch.release(self.roll_stamp,
                                                              self._needs_joint_states()):
            self._step(sample=True)

    def _check_wait(self) -> None:
        """A sample waiting longer than detector_timeout_s is answered without the detector."""
        if self.watch.timed_out():  # the detector is lost until it answers again
            self.warn.warning("detector", "no touchdown/state for the IMU sample within "
                              f"detector_timeout_s = {self.p['detector_timeout_s']:g} s: "
                              "answering without it, on the controller's own load rule")
            self._step(sample=True)

    def _on_detector_state(self, msg: Float64MultiArray) -> None:
        if len(msg.data) != len(DETECTOR_LABELS) or not all(math.isfinite(v) for v in msg.data):
            return self._refuse_detector(f"expected {len(DETECTOR_LABELS)} finite values "
                                         f"({', '.join(DETECTOR_LABELS)}), got "
                                         f"{list(msg.data)}")
        sec, nanosec, touchdown = msg.data[0], msg.data[1], msg.data[2]
        stamp = sec + 1e-9 * nanosec
        ahead = self.other_stamps.check(stamp, self._now())
        if ahead is not None:
            return self._refuse_detector(ahead.message)
        self.watch.on_verdict(stamp)
        if touchdown > 0.5:
            self._on_touchdown(Bool(data=True))
        self._release()

    def _refuse_detector(self, why: str) -> None:
        self.refused += 1
        self.warn.warning("refused_detector", f"touchdown/state refused: {why}")

    def _on_joint_states(self, msg: JointState) -> None:
        index = joint_index(msg.name, HIPS)
        if isinstance(index, Refusal):
            return self._refuse_js(index.reason, index.message)
        if len(msg.effort) != len(msg.name):
            return self._refuse_js("effort_count",
                                   f"{len(msg.name)} names but {len(msg.effort)} efforts")
        effort = [msg.effort[index[n]] for n in HIPS]
        if not all(math.isfinite(e) for e in effort):
            return self._refuse_js("non_finite", f"hip efforts {effort} are not finite")
        stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        ahead = self.other_stamps.check(stamp, self._now())
        if ahead is not None:
            return self._refuse_js(ahead.reason, ahead.message)
        self.hip_effort = np.array([effort])
        if (self.watch.on_joint_states(stamp, self._all_efforts(msg))
                and not self.lc.active[0] and self.p["engage_on_touchdown"]):
            self.lc.engage(True)
            self.fallback_engaged = True
            self.get_logger().error(
                "touchdown by the controller's own load rule: touchdown_detector lost "
                f"(its touchdown/state {self.watch.lag():.3f} s behind joint_states); "
                "level controller on")
        self._release()

    @staticmethod
    def _all_efforts(msg: JointState) -> list[float] | None:
        """The four joints' efforts [N m] in JOINT_NAMES order, for the fallback's load rule;
        None when a servo did not answer this cycle or a value is not finite."""
        index = joint_index(msg.name, JOINT_NAMES)
        if isinstance(index, Refusal):
            return None
        effort = [msg.effort[index[n]] for n in JOINT_NAMES]
        return effort if all(math.isfinite(e) for e in effort) else None

    def _refuse_js(self, reason: str, why: str) -> None:
        """Count and warn (throttled per reason, one of JS_REFUSAL_REASONS)."""
        self.js_refused += 1
        self.warn.warning("refused_js", f"joint_states refused: {why}", reason=reason)

    def _on_touchdown(self, msg: Bool) -> None:
        if msg.data and self.p["engage_on_touchdown"] and not self.lc.active[0]:
            self.lc.engage(True)
            self.get_logger().info("touchdown: level controller on")

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        if request.data:
            self.lc.engage(True)
        else:
            self.lc.active[:] = False
            self.lc.integral[:] = 0.0
        response.success = True
        response.message = "level controller " + ("on" if request.data else "off")
        return response

    def _tick(self) -> None:
        if self.p["trigger"] == "imu":
            # Commands answer the IMU samples; the timer steps in only while they are missing:
            # it holds the descent posture, and once levelling it refuses (in _step).
            fresh = (self.roll_time is not None
                     and self._now() - self.roll_time <= self.p["imu_timeout_s"])
            if fresh:
                return
        self._step()

    def _step(self, sample: bool = False) -> None:
        """One command. sample: it answers the newest IMU sample, and the law's time step is
        the time between the samples' stamps (not between their arrivals: on sim time the
        node's /clock may lag the samples, and a landing in lockstep must not depend on it)."""
        now = self._now()
        if sample:
            last = self.last_sample_stamp
            dt = 0.0 if last is None else max(self.roll_stamp - last, 0.0)
            if dt > self.p["imu_timeout_s"]:
                dt = 0.0  # samples resume after a gap: the law does not integrate over it
            self.last_sample_stamp = self.roll_stamp
        else:
            dt = 0.0 if self.last_tick is None else max(now - self.last_tick, 0.0)
            if dt > 1.5 / self.p["rate_hz"]:
                self.missed_periods += 1
            self.last_tick = now
        active = bool(self.lc.active[0])
        fresh = self.roll_time is not None and now - self.roll_time <= self.p["imu_timeout_s"]
        if active and not fresh:
            self.status = ("no imu/data yet" if self.roll_time is None else
                           f"imu/data stale ({now - self.roll_time:.3f} s old)")
            self.warn.warning("stale", f"not commanding: {self.status}")
            return
        roll = self.roll if fresh else 0.0
        y_inc = self.lc.update(np.array([roll]), dt if active else 0.0,
                               roll_rate=self.roll_rate if fresh else None,
                               hip_effort=self.hip_effort)
        p = self.p
        q_ref, clamped = self.lc.joint_targets(y_inc, p["posture.foot_x_m"],
                                               p["posture.foot_y_m"], self.leg,
                                               margin=p["reach_margin_m"])
        if clamped.any() or self.lc.clamped[0]:
            self.clamped_ticks += 1
            self.warn.warning("clamped", "foot targets clamped to the reach / height limit")
        self.status = "levelling" if active else "holding the descent posture"
        # Stamped with the IMU sample it is built on (or, with trigger imu, answers), so the
        # plant can measure the loop latency.
        answers = fresh and (active or self.p["trigger"] == "imu")
        self._cmd.header.stamp = (self.roll_header_stamp if answers
                                  else self.get_clock().now().to_msg())
        self._cmd.position = [float(v) for v in q_ref.reshape(4)]
        self.pub_cmd.publish(self._cmd)
        self.commands_sent += 1
        if now + 1e-9 >= self._next_state:  # the plotting topic needs no more than its rate
            self._next_state = now + 1.0 / p["state_rate_hz"]
            fx, fy = self.lc.foot_targets(y_inc, p["posture.foot_x_m"], p["posture.foot_y_m"])
            self._state_msg.data = [float(self.lc.error[0]), float(self.lc.integral[0]),
                                    float(y_inc[0]), float(fx[0, 0]), float(fy[0, 0]),
                                    float(fx[0, 1]), float(fy[0, 1]), float(active),
                                    float(bool(clamped.any() or self.lc.clamped[0]))]
            self.pub_state.publish(self._state_msg)

    def _publish_diagnostics(self) -> None:
        ok = self.status in ("levelling", "holding the descent posture")
        level = DiagnosticStatus.OK if ok else DiagnosticStatus.WARN
        message = self.status
        alive = self.watch.alive()
        if not alive:
            level = DiagnosticStatus.ERROR
            message = (f"{self.status}; touchdown_detector lost (touchdown/state "
                       f"{self.watch.lag():.3f} s behind joint_states): touchdown by the "
                       "controller's own load rule")
        st = DiagnosticStatus(level=level, name="level_controller", message=message,
                              hardware_id="level_controller")
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("active", bool(self.lc.active[0])), ("commands_sent", self.commands_sent),
            ("missed_periods", self.missed_periods),
            ("imu_refused", self.refused), ("joint_states_refused", self.js_refused),
            ("clamped_ticks", self.clamped_ticks),
            ("detector_waits", self.watch.waits),
            ("detector_timeouts", self.watch.timeouts),
            ("detector_alive", alive),
            ("detector_lag_s", f"{self.watch.lag():.4f}"),
            ("fallback_touchdown", bool(self.watch.fallback.touchdown[0])),
            ("fallback_engaged", self.fallback_engaged),
            ("height_change_m", f"{float(self.lc.y_inc[0]):.5f}"))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(LevelControllerNode, args, name=NODE_NAME))


if __name__ == "__main__":
    main()
