"""servo_bridge's lifecycle against the emulated servos (the real SDK on a pty).

The bridge runs in the test's process, unconfigured (autostart false), its bus served in step
with each write (no serving thread to wait for); a client node in the same context asks for
the transitions through the bridge's lifecycle services, as a manager would, and one
executor spins both. Each step is checked on the servos' registers.
"""

from __future__ import annotations

import functools

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_rig import LifecycleRig
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool

from rlg_nodes import servo_bridge
from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.drivers.dynamixel_bus import DynamixelBus
from rlg_nodes.emulators.ax18 import ServoBusEmulator

pytestmark = pytest.mark.ros

IDS = (1, 2, 3, 4)
#: A knee the test has moved by hand before activation: torque must come on holding it here.
KNEE_RAD = 0.5


class Rig(LifecycleRig):
    """The bridge, a client node on its context, and the servos, with the test's helpers."""

    def __init__(self, ros_env: dict, emu: ServoBusEmulator, monkeypatch, **params) -> None:
        self.emu = emu
        self.ports: list = []  # every PortHandler the bridge opened

        def factory(path: str):
            port = emu.served_port(path)
            self.ports.append(port)
            return port

        monkeypatch.setattr(servo_bridge, "DynamixelBus",
                            functools.partial(DynamixelBus, port_factory=factory))
        overrides = [Parameter("port", value=emu.port), Parameter("autostart", value=False),
                     Parameter("latency_timer_ms", value=50),
                     Parameter("command_timeout_s", value=30.0)]
        overrides += [Parameter(k, value=v) for k, v in params.items()]
        super().__init__(ros_env, lambda ctx: servo_bridge.ServoBridge(
            context=ctx, parameter_overrides=overrides), "lifecycle_test_client")
        self.bridge = self.node
        self.states: list[JointState] = []
        self.client.create_subscription(JointState, "joint_states", self.states.append, 100)
        self.torque = self.client.create_client(SetBool, "enable_torque")

    def torque_on(self) -> list[bool]:
        return [self.emu.command(i).torque_enabled for i in IDS]

    def stamps_between(self, lo_ns: int, hi_ns: int) -> list[int]:
        return LifecycleRig.stamps_between(self.states, lo_ns, hi_ns)


@pytest.fixture
def emu(tmp_path):
    e = ServoBusEmulator(IDS, link_path=tmp_path / "ttyDXL", clock="stepped")
    e.use_external_motion(True, [2])  # the knee is where the test puts it
    e.servo(2).set_present_state(KNEE_RAD, 0.0, 0.0)
    yield e
    e.close()


def test_each_transition_in_order_and_its_effect_on_the_servos(ros_env, emu, monkeypatch):
    rig = Rig(ros_env, emu, monkeypatch, **{"servo.cw_compliance_slope": 16,
                                            "servo.ccw_compliance_slope": 16})
    try:
        assert rig.state() == "unconfigured"
        assert rig.bridge.bus is None and rig.ports == [], "nothing opened before configure"
        goal_before = emu.register(2, "goal_position")
        assert goal_before != t.rad_to_ticks(KNEE_RAD)

        # configure: port open, servos checked and set, torque still off, nothing published
        assert rig.ask(Transition.TRANSITION_CONFIGURE)
        assert rig.state() == "inactive"
        assert rig.ports and rig.ports[-1].is_open
        assert [emu.register(i, "cw_compliance_slope") for i in IDS] == [16] * 4
        assert [emu.register(i, "ccw_compliance_slope") for i in IDS] == [16] * 4
        assert rig.torque_on() == [False] * 4
        assert rig.bridge.timer.is_canceled() and not rig.bridge.pub_js.is_activated
        configured_ns = rig.now_ns()
        rig.bridge._cycle()  # what the cycle would publish while inactive is dropped
        reply = rig.call(rig.torque, SetBool.Request(data=True))
        assert not reply.success and "inactive" in reply.message
        assert rig.torque_on() == [False] * 4

        # activate: goals = present positions first, then torque on; joint_states flow
        activated_ns = rig.now_ns()
        assert rig.ask(Transition.TRANSITION_ACTIVATE)
        assert rig.state() == "active"
        assert rig.torque_on() == [True] * 4
        assert emu.register(2, "goal_position") == emu.register(2, "present_position") \
            == t.rad_to_ticks(KNEE_RAD), "the knee held where it was, no jump"
        assert rig.spin_until(lambda: rig.stamps_between(activated_ns, 2 ** 63))
        assert rig.stamps_between(configured_ns, activated_ns) == [], "published inactive"

        # deactivate (relax): torque off, the cycle stops, commands refused
        assert rig.ask(Transition.TRANSITION_DEACTIVATE)
        assert rig.state() == "inactive" and rig.torque_on() == [False] * 4
        assert rig.bridge.timer.is_canceled()
        deactivated_ns = rig.now_ns()
        rig.bridge._cycle()
        cmd = JointState(name=["left_hip"], position=[0.3])
        cmd.header.stamp = rig.bridge.get_clock().now().to_msg()
        hip_goal = emu.register(1, "goal_position")
        rig.bridge._on_command(cmd)
        assert rig.bridge.sup.targets[0] is None or rig.bridge.sup.targets[0].position_rad != 0.3
        assert emu.register(1, "goal_position") == hip_goal

        # activate again, then deactivate with hold: torque stays on at the present positions
        reactivated_ns = rig.now_ns()
        assert rig.ask(Transition.TRANSITION_ACTIVATE) and rig.torque_on() == [True] * 4
        assert rig.spin_until(lambda: rig.stamps_between(reactivated_ns, 2 ** 63))
        assert rig.stamps_between(deactivated_ns, reactivated_ns) == []
        rig.bridge.set_parameters([Parameter("deactivate_action", value="hold")])
        assert rig.ask(Transition.TRANSITION_DEACTIVATE)
        assert rig.torque_on() == [True] * 4
        assert emu.register(2, "goal_position") == emu.register(2, "present_position")

        # cleanup: the port closed
        assert rig.ask(Transition.TRANSITION_CLEANUP)
        assert rig.state() == "unconfigured"
        assert rig.bridge.bus is None and not any(p.is_open for p in rig.ports)
    finally:
        rig.close()


def test_a_transition_in_the_wrong_state_is_refused_and_the_node_runs_on(
        ros_env, emu, monkeypatch):
    rig = Rig(ros_env, emu, monkeypatch)
    try:
        # rclpy itself raises for these (the service's request would end the spin)
        with pytest.raises(_rclpy.RCLError):
            rig.bridge.trigger_activate()
        for asked in (Transition.TRANSITION_ACTIVATE, Transition.TRANSITION_DEACTIVATE,
                      Transition.TRANSITION_CLEANUP, 99):
            assert not rig.ask(asked)
            assert rig.state() == "unconfigured"
        assert not rig.bridge.transition("activate")
        assert rig.ports == [] and rig.torque_on() == [False] * 4
        # and it still takes a right one
        assert rig.ask(Transition.TRANSITION_CONFIGURE) and rig.state() == "inactive"
        assert not rig.ask(Transition.TRANSITION_CONFIGURE)
        assert rig.state() == "inactive"
    finally:
        rig.close()


def test_servos_that_vanish_after_configure_fail_activate_cleanly(ros_env, emu, monkeypatch):
    rig = Rig(ros_env, emu, monkeypatch)
    try:
        assert rig.ask(Transition.TRANSITION_CONFIGURE)
        emu.hang_up()  # the adapter unplugged
        assert not rig.ask(Transition.TRANSITION_ACTIVATE)
        assert rig.state() == "inactive", "stays configured: activate may be asked again"
        assert "no reply from servo id" in rig.bridge.transition_error
        assert rig.torque_on() == [False] * 4
        assert not rig.bridge.sup.torque_enabled
        emu.reconnect()  # plugged back in: the next activate reopens and checks again
        assert rig.ask(Transition.TRANSITION_ACTIVATE)
        assert rig.state() == "active" and rig.torque_on() == [True] * 4
    finally:
        rig.close()


def test_a_failed_configure_leaves_the_port_closed(ros_env, emu, monkeypatch):
    emu.drop_servo(3)
    rig = Rig(ros_env, emu, monkeypatch)
    try:
        assert not rig.ask(Transition.TRANSITION_CONFIGURE)
        assert rig.state() == "unconfigured"
        assert "no reply from servo id 3" in rig.bridge.transition_error
        assert "baud_rate" in rig.bridge.transition_error  # and what to check
        assert rig.bridge.bus is None and not any(p.is_open for p in rig.ports)
        assert rig.torque_on() == [False] * 4
    finally:
        rig.close()


@pytest.mark.parametrize("fault_action, torque_after", [("relax", False), ("hold", True)])
def test_shutdown_from_active_leaves_the_gear_as_fault_action_says(
        ros_env, emu, monkeypatch, fault_action, torque_after):
    rig = Rig(ros_env, emu, monkeypatch, fault_action=fault_action)
    try:
        assert rig.bridge.transition("configure") and rig.bridge.transition("activate")
        assert rig.torque_on() == [True] * 4
        assert rig.bridge.transition("shutdown")
        assert rig.bridge.state_label == "finalized"
        assert rig.torque_on() == [torque_after] * 4
        assert rig.bridge.bus is None and not any(p.is_open for p in rig.ports)
        assert not rig.bridge.transition("configure"), "nothing after finalized"
    finally:
        rig.close()
