"""Each node throttles its refusal warnings per reason: a count is never attached to a line
about another kind of bad input, and one kind never hides another.

The nodes run in the test's process and their input callbacks are called directly (the
refusal paths, not the transport, are under test); each node's ThrottledLog is given a clock
the test moves and a logger that collects the lines.
"""

from __future__ import annotations

import functools
import math
import re

import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from rlg_nodes import servo_bridge
from rlg_nodes.drivers.dynamixel_bus import DynamixelBus
from rlg_nodes.emulators.ax18 import ServoBusEmulator
from rlg_nodes.imu_node import ImuNode
from rlg_nodes.level_controller import LevelControllerNode
from rlg_nodes.ros.ros_util import ThrottledLog
from rlg_nodes.touchdown_detector import REFUSAL_REASONS, TouchdownDetectorNode
from rlg_sim.model.plant_arrays import JOINT_NAMES

SUFFIX = re.compile(r" \((\d+) more for reason (\w+) since the last such warning\)$")


class Lines:
    """A logger that keeps the lines."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


class FakeClock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def attach(node, attr: str = "warn") -> tuple[Lines, FakeClock]:
    """Give `node`'s ThrottledLog `attr` a collecting logger and a clock the test moves."""
    lines, clock = Lines(), FakeClock()
    old = getattr(node, attr)
    setattr(node, attr, ThrottledLog(lines, period_s=old.period_s, clock=clock))
    return lines, clock


def counts(lines: Lines, words: dict[str, str]) -> dict[str, list[int]]:
    """Per reason: the dropped counts of its lines (0 without a suffix). `words` maps each
    reason to text only its lines have; a suffix naming another reason fails the test."""
    out: dict[str, list[int]] = {r: [] for r in words}
    for line in lines.lines:
        mine = [r for r, w in words.items() if w in line]
        assert len(mine) == 1, f"which reason is {line!r}?"
        m = SUFFIX.search(line)
        if m:
            assert m.group(2) == mine[0], f"a count of {m.group(2)} on a {mine[0]} line: {line!r}"
        out[mine[0]].append(int(m.group(1)) if m else 0)
    return out


@pytest.fixture
def context(ros_env):
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    yield ctx
    rclpy.shutdown(context=ctx)


def _joint_states(stamp_s: float, names=JOINT_NAMES, effort=(0.1, 0.0, 0.1, 0.0)) -> JointState:
    msg = JointState(name=list(names), effort=list(effort)[:len(names)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp_s), round(stamp_s % 1 * 1e9)
    return msg


def test_detector_counts_each_refusal_reason_on_its_own(context):
    node = TouchdownDetectorNode(context=context)
    try:
        lines, clock = attach(node)
        node._on_joint_states(_joint_states(5.0))
        for _ in range(10):  # interleaved: missing joints, a stamp going back
            node._on_joint_states(_joint_states(6.0, names=JOINT_NAMES[:3]))
            node._on_joint_states(_joint_states(4.0))
        for _ in range(3):
            node._on_joint_states(_joint_states(6.0, effort=(math.nan, 0.0, 0.1, 0.0)))
        clock.now += 1.0
        node._on_joint_states(_joint_states(4.0))
        node._on_joint_states(_joint_states(6.0, names=JOINT_NAMES[:3]))
        node._on_joint_states(_joint_states(6.0, effort=(math.nan, 0.0, 0.1, 0.0)))
        assert counts(lines, {"missing_joints": "missing joints",
                              "stamp_order": "expected after the previous",
                              "effort_range": "outside what a servo reports"}) == {
            "missing_joints": [0, 9], "stamp_order": [0, 9], "effort_range": [0, 2]}
        assert node.refusals == {**dict.fromkeys(REFUSAL_REASONS, 0), "missing_joints": 11,
                                 "stamp_order": 11, "effort_range": 4}
    finally:
        node.destroy_node()


def _imu(q=(0.0, 0.0, 0.0, 1.0), stamp_s: float = 1.0, rate: float = 0.0) -> Imu:
    msg = Imu()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = q
    msg.angular_velocity.x = rate
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp_s), round(stamp_s % 1 * 1e9)
    return msg


def test_level_controller_counts_each_refusal_reason_on_its_own(context):
    node = LevelControllerNode(context=context)
    try:
        lines, clock = attach(node)
        for _ in range(4):
            node._on_imu(_imu(q=(math.nan, 0.0, 0.0, 1.0)))
            node._on_imu(_imu(q=(0.0, 0.0, 0.0, 2.0)))
            node._on_imu(_imu(rate=math.inf))
            node._on_joint_states(_joint_states(1.0, names=["left_hip", "left_hip"]))
            node._on_joint_states(_joint_states(1.0, names=["left_knee"]))
            node._on_joint_states(_joint_states(1.0, effort=(math.nan,) * 4))
        clock.now += 1.0
        node._on_imu(_imu(rate=math.inf))
        node._on_imu(_imu(q=(0.0, 0.0, 0.0, 2.0)))
        node._on_joint_states(_joint_states(1.0, effort=(math.nan,) * 4))
        assert counts(lines, {"orientation_non_finite": "orientation (nan",
                              "orientation_norm": "norm", "rate_non_finite": "angular_velocity",
                              "duplicate_joints": "repeat", "missing_joints": "missing joints",
                              "non_finite": "hip efforts"}) == {
            "orientation_non_finite": [0], "orientation_norm": [0, 3], "rate_non_finite": [0, 3],
            "duplicate_joints": [0], "missing_joints": [0], "non_finite": [0, 3]}
    finally:
        node.destroy_node()


def test_servo_bridge_counts_each_refusal_reason_on_its_own(context, monkeypatch):
    emu = ServoBusEmulator((1, 2, 3, 4), clock="stepped")
    monkeypatch.setattr(servo_bridge, "DynamixelBus",
                        functools.partial(DynamixelBus, port_factory=emu.served_port))
    bridge = servo_bridge.ServoBridge(context=context,
                                      parameter_overrides=[Parameter("port", value=emu.port)])
    try:
        bridge.start_up()  # autostart: configured and active, as run_node leaves it
        lines, clock = attach(bridge)

        def command(name: str, position: float) -> JointState:
            """A joint command stamped now (an unstamped one is refused as stale)."""
            msg = JointState(name=[name], position=[position])
            msg.header.stamp = bridge.get_clock().now().to_msg()
            return msg

        for _ in range(5):
            bridge._on_command(command("tail", 0.0))
            bridge._on_command(command("left_hip", math.nan))
        clock.now += 1.0
        bridge._on_command(command("left_hip", math.nan))
        bridge._on_command(command("tail", 0.0))
        assert counts(lines, {"unknown_joint": "unknown joint",
                              "non_finite_position": "not finite"}) == {
            "unknown_joint": [0, 4], "non_finite_position": [0, 4]}
    finally:
        bridge.destroy_node()
        emu.close()


def test_imu_node_counts_each_bus_fault_on_its_own(context):
    node = ImuNode(context=context, parameter_overrides=[
        Parameter("device", value="emulated"), Parameter("calibration_samples", value=0),
        Parameter("frozen_after_reads", value=2)])
    try:
        node.start_up()  # autostart: configured and active, as run_node leaves it
        lines, clock = attach(node, "_bus_warn")
        node.bus.freeze()
        node._tick()
        node._tick()  # the second identical read: frozen
        for _ in range(4):
            node.bus.fail_next(node.p["read_retries"] + 1)
            node._tick()  # every attempt fails: read failed
            node._tick()  # frozen again
        clock.now += 2.0
        node.bus.fail_next(node.p["read_retries"] + 1)
        node._tick()
        node._tick()
        assert counts(lines, {"frozen": "frozen", "read_failed": "read failed"}) == {
            "frozen": [0, 4], "read_failed": [0, 3]}
    finally:
        node.destroy_node()
