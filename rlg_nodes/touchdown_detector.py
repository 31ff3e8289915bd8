"""touchdown_detector: landing detection from the servos' load feedback (paper Section V).

Subscribes ``joint_states`` (sensor_msgs/JointState, efforts in N m, from servo_bridge or
sim_plant) and runs rlg_sim.model.touchdown.TouchdownDetector on the hip (and optionally knee)
efforts: per-leg threshold on the departure from the in-flight baseline, hysteresis and a
debounce time. Publishes, with reliable transient-local QoS so late joiners see the state:
  - ``touchdown`` std_msgs/Bool, latched true at the first contact of either leg;
  - ``touchdown/left``, ``touchdown/right`` std_msgs/Bool, each leg's contact state.
Service ``touchdown/rearm`` (std_srvs/Trigger) forgets the landing for the next one.
A joint_states message is refused (a throttled warning per reason; nothing changes) when its
joint names repeat or miss a joint, its efforts or positions are not one per name or lie
outside what a servo reports (efforts beyond ``effort_limit_nm``, the load register's full
scale; positions beyond the servo's 300 degrees plus the largest calibration offset; NaN,
inf), or its stamp is not after the last accepted one or more than ``max_stamp_lead_s``
ahead of the node's clock (so one far-future stamp cannot lock out the valid ones after it).
``diagnostics`` (diagnostic_msgs/DiagnosticArray, every ``diagnostics_period_s`` of wall time,
also while a sim clock is paused): joint_states received, accepted and refused by reason, the
joint_states publishers matched, the last accepted stamp and the latched state, so what the
node did with its input can be read from outside.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import Trigger

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.ros.input_checks import Refusal, StampGate, joint_index, stamp_seconds, within
from rlg_nodes.ros.node_params import node_params
from rlg_nodes.ros.ros_util import StartupError, ThrottledLog, declare_parameters, run_node
from rlg_nodes.ros.topics import LATCHED_QOS, STATE_QOS
from rlg_nodes.ros.topics import TOUCHDOWN_STATE_LABELS as STATE_LABELS
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.model.touchdown import TouchdownDetector
from rlg_sim.params.params import touchdown_params

#: The node's name (its logger's too, also for a start-up failure before it exists).
NODE_NAME = "touchdown_detector"
PARAMS = node_params(NODE_NAME)
#: the largest |joint angle| [rad] a calibrated servo reports (a constant of the servo)
_JOINT_BOUND_RAD = ax.reportable_joint_bound_rad()

#: Why a joint_states message was refused: the keys of the diagnostics' refusal counters.
REFUSAL_REASONS = ("missing_joints", "duplicate_joints", "effort_count", "position_count",
                   "effort_range", "position_range", "stamp_future", "stamp_order")


def _thresholds(values: dict[str, Any]) -> str | None:
    if values["touchdown.effort_release_nm"] >= values["touchdown.effort_threshold_nm"]:
        return "touchdown.effort_release_nm must be below touchdown.effort_threshold_nm"
    return None


class TouchdownDetectorNode(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.warn = ThrottledLog(self.get_logger())
        self.p = declare_parameters(self, PARAMS, on_change=self._on_change)
        why = _thresholds(self.p)
        if why:
            raise StartupError(why)
        self._build()
        # The first update loads the compiled kernel (about 0.4 s): do it now on a throwaway
        # detector, not on the first joint_states of the landing.
        self._make_detector(self.p).update(np.zeros((1, 2, 2)), 0.0)
        self.pub_touchdown = self.create_publisher(Bool, "touchdown", LATCHED_QOS)
        self.pub_legs = [self.create_publisher(Bool, f"touchdown/{leg}", LATCHED_QOS)
                         for leg in ("left", "right")]
        self.pub_state = self.create_publisher(Float64MultiArray, "touchdown/state", STATE_QOS)
        self._state_msg = Float64MultiArray()
        self._state_msg.layout.dim = [MultiArrayDimension(label=",".join(STATE_LABELS),
                                                          size=len(STATE_LABELS), stride=1)]
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.sub_js = self.create_subscription(
            JointState, "joint_states", self._on_joint_states,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.create_service(Trigger, "touchdown/rearm", self._on_rearm)
        # Counters over the node's life (a re-arm does not reset them).
        self.received = 0
        self.accepted = 0
        self.refusals = dict.fromkeys(REFUSAL_REASONS, 0)
        # Wall clock: on sim time a paused /clock would stop the diagnostics.
        self.create_timer(self.p["diagnostics_period_s"], self._publish_diagnostics,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish(force=True)

    @staticmethod
    def _make_detector(p: dict[str, Any]) -> TouchdownDetector:
        return TouchdownDetector(touchdown_params(p.__getitem__), batch=1)

    def _build(self) -> None:
        self.detector = self._make_detector(self.p)
        self.stamps = StampGate(self.p["max_stamp_lead_s"], order="after")
        self._state: tuple[bool, bool, bool] | None = None
        self.refused = 0

    def _on_change(self, update: dict[str, Any]) -> str | None:
        merged = {**self.p, **update}
        why = _thresholds(merged)
        if why:
            return why
        self.p = merged
        self.stamps.max_lead_s = merged["max_stamp_lead_s"]
        # New thresholds apply from here on; contact memory and baseline are kept.
        old = self.detector
        self.detector = self._make_detector(merged)
        if old.baseline is not None and old.joints == self.detector.joints:
            self.detector.baseline = old.baseline
            self.detector.contact = old.contact
            self.detector.touchdown = old.touchdown
            self.detector.first_leg = old.first_leg
        return None

    def _refuse(self, refusal: Refusal) -> None:
        self.refused += 1
        self.refusals[refusal.reason] += 1
        # throttled per reason: a flood of one kind must not hide or count another
        self.warn.warning("refused", f"joint_states refused: {refusal.message}",
                          reason=refusal.reason)

    def _check(self, msg: JointState) -> Refusal | list[float]:
        """The efforts [N m] in JOINT_NAMES order, or why the message is refused."""
        index = joint_index(msg.name, JOINT_NAMES)
        if isinstance(index, Refusal):
            return index
        n = len(msg.name)
        if len(msg.effort) != n:
            return Refusal("effort_count", f"{n} names but {len(msg.effort)} efforts")
        if len(msg.position) not in (0, n):
            return Refusal("position_count", f"{n} names but {len(msg.position)} positions: "
                           "expected one per name, or none")
        effort = [msg.effort[index[j]] for j in JOINT_NAMES]
        bad = (within(effort, self.p["effort_limit_nm"], "efforts", "N m", "effort_range")
               or within(list(msg.position), _JOINT_BOUND_RAD, "positions",
                         "rad", "position_range")
               or self.stamps.check(stamp_seconds(msg.header.stamp.sec,
                                                  msg.header.stamp.nanosec),
                                    self.get_clock().now().nanoseconds * 1e-9))
        return bad if bad is not None else effort

    def _on_joint_states(self, msg: JointState) -> None:
        self.received += 1
        effort = self._check(msg)
        if isinstance(effort, Refusal):
            return self._refuse(effort)
        stamp = stamp_seconds(msg.header.stamp.sec, msg.header.stamp.nanosec)
        last = self.stamps.last
        dt = 0.0 if last is None else min(stamp - last, self.p["max_sample_gap_s"])
        self.stamps.accept(stamp)
        self.accepted += 1
        self.detector.update(np.asarray(effort, dtype=float).reshape(1, 2, 2), dt)
        self._publish()
        d = self.detector  # after the latched topics: a reader of both sees them first
        self._state_msg.data = [float(msg.header.stamp.sec), float(msg.header.stamp.nanosec),
                                float(d.touchdown[0]), float(d.contact[0, 0]),
                                float(d.contact[0, 1])]
        self.pub_state.publish(self._state_msg)

    def _publish_diagnostics(self) -> None:
        touchdown, left, right = self._state if self._state is not None else (False,) * 3
        refused = sum(self.refusals.values())
        st = DiagnosticStatus(
            level=DiagnosticStatus.OK, name="touchdown_detector",
            message="touchdown" if touchdown else "waiting for touchdown",
            hardware_id="touchdown_detector")
        last = "" if self.stamps.last is None else f"{self.stamps.last:.9f}"
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ("joint_states_received", self.received),
            ("joint_states_accepted", self.accepted),
            ("joint_states_refused", refused),
            *((f"refused_{r}", n) for r, n in self.refusals.items()),
            ("joint_states_publishers", self.sub_js.get_publisher_count()),
            ("last_stamp_s", last),
            ("touchdown", str(touchdown).lower()),
            ("left_contact", str(left).lower()),
            ("right_contact", str(right).lower()))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)

    def _publish(self, force: bool = False) -> None:
        d = self.detector
        state = (bool(d.touchdown[0]), bool(d.contact[0, 0]), bool(d.contact[0, 1]))
        if not force and state == self._state:
            return  # latched topics: publish on change only
        landed = self._state is not None and state[0] and not self._state[0]
        self._state = state
        self.pub_touchdown.publish(Bool(data=state[0]))
        for pub, value in zip(self.pub_legs, state[1:], strict=True):
            pub.publish(Bool(data=value))
        if landed:  # logged after publishing: a log call costs more than the message
            leg = ("left", "right")[int(d.first_leg[0])]
            self.get_logger().info(f"touchdown: {leg} leg first")

    def _on_rearm(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        self.detector.rearm()
        self.stamps.reset()
        self._publish(force=True)
        response.success = True
        response.message = "re-armed: waiting for the next touchdown"
        return response


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(TouchdownDetectorNode, args, name=NODE_NAME))


if __name__ == "__main__":
    main()
