"""The bridge's safety logic alone: refusal, clamping, watchdog, tracking and fault latching."""

import math

import pytest

from rlg_nodes.drivers import ax18_table as t
from rlg_nodes.drivers.servo_supervisor import REFUSAL_KINDS, SafetyConfig, Supervisor

NAMES = ["left_hip", "left_knee", "right_hip", "right_knee"]
NONE = [(), (), (), ()]


def make(**kw):
    joints = t.JointMap([t.JointCalibration(n, i + 1, lower_rad=-1.0, upper_rad=1.0,
                                            direction=1 if i < 2 else -1)
                         for i, n in enumerate(NAMES)])
    sup = Supervisor(joints, SafetyConfig(command_timeout_s=0.5, tracking_tolerance_rad=0.05,
                                          tracking_timeout_s=0.3, **kw))
    sup.update([0.0] * 4, NONE, 0.0)
    assert sup.set_torque(True, 0.0) is None
    return sup


@pytest.mark.parametrize("names, positions, velocities, why, kind", [
    (["left_hip"], [math.nan], [], "not finite", "non_finite_position"),
    (["left_hip"], [math.inf], [], "not finite", "non_finite_position"),
    (["tail"], [0.1], [], "unknown joint 'tail'", "unknown_joint"),
    (["left_hip", "left_hip"], [0.1, 0.2], [], "repeated", "repeated_joint"),
    (["left_hip", "left_knee"], [0.1], [], "3 names but 2 positions", "position_count"),
    (["left_hip"], [0.1], [0.0], "speed limit", "bad_speed_limit"),
    (["left_hip"], [0.1], [math.nan], "speed limit", "bad_speed_limit"),
    (["left_hip"], [0.1], [1.0, 2.0], "velocities", "velocity_count"),
    ([], [], [], "no joint names", "no_names"),
])
def test_bad_commands_refused_whole_and_nothing_moves(names, positions, velocities, why, kind):
    """Refused with the reason in words and its kind (a node throttles each kind alone)."""
    sup = make()
    before = sup.goals()
    if names:  # a good joint in front: the whole message is refused, not just the bad part
        names, positions = ["right_knee", *names], [0.5, *positions]
        velocities = [1.0, *velocities] if velocities else []
    out = sup.command(names, positions, velocities, 0.1)
    assert not out.accepted and why in out.reason
    assert out.kind == kind and kind in REFUSAL_KINDS
    assert sup.goals() == before and sup.refused == 1


def test_out_of_limit_commands_clamped_and_reported():
    sup = make()
    out = sup.command(["left_hip", "right_hip"], [2.0, -3.0], [], 0.1)
    assert out.accepted and out.clamped == (("left_hip", 2.0, 1.0), ("right_hip", -3.0, -1.0))
    goals = sup.goals()
    assert goals[1][0] == t.rad_to_ticks(1.0) and goals[3][0] == t.rad_to_ticks(1.0), "dir -1"
    assert goals[2] == (512, 0), "joints not named hold their target, no speed limit"


def test_speed_limits_become_moving_speed():
    sup = make()
    sup.command(["left_knee"], [0.3], [1.0], 0.1)
    assert sup.goals()[2] == (t.rad_to_ticks(0.3), t.rad_s_to_speed(1.0))


def test_watchdog_holds_present_positions():
    sup = make()
    sup.command(["left_hip"], [0.8], [0.5], 0.0)
    sup.update([0.2, 0.0, 0.0, 0.0], NONE, 0.4)
    assert sup.goals()[1][0] == t.rad_to_ticks(0.8)
    sup.update([0.25, 0.0, 0.0, 0.0], NONE, 0.6)
    assert sup.watchdog_tripped and sup.goals()[1] == (t.rad_to_ticks(0.25), 0)
    assert sup.fault is None
    assert sup.command(["left_hip"], [0.1], [], 0.7).accepted and not sup.watchdog_tripped


def test_tracking_fault_after_tolerance_and_time_and_travel_allowance():
    sup = make()
    sup.command(["left_hip"], [0.9], [1.0], 0.0)  # 0.9 rad at 1 rad/s: 0.9 s of travel allowed
    for k in range(12):
        assert sup.update([0.0] * 4, NONE, 0.1 * k) is None
        sup.command(["left_hip"], [0.9], [1.0], 0.1 * k)  # same setpoint: no reset
    fault = sup.update([0.0] * 4, NONE, 1.25)
    assert fault is not None and fault.kind == "tracking" and fault.joint == "left_hip"
    assert "0.900 rad from its setpoint" in fault.message
    assert not sup.torque_enabled and sup.goals() == {}, "relax: torque off"
    assert sup.command(["left_hip"], [0.0], [], 1.3).kind == "fault", "refused over a fault"
    assert sup.set_torque(True, 1.3) is not None, "cannot enable over a fault"
    assert sup.clear_fault(NONE, [], 1.4) is None and sup.fault is None
    assert sup.command(["left_hip"], [0.0], [], 1.4).kind == "torque_disabled"
    assert sup.set_torque(True, 1.4) is None and sup.goals()[1] == (512, 0)


def test_tracking_within_tolerance_is_fine():
    sup = make()
    sup.command(["left_knee"], [0.5], [], 0.0)
    for k in range(20):
        assert sup.update([0.0, 0.47, 0.0, 0.0], NONE, 0.1 * k) is None
        sup.command(["left_knee"], [0.5], [], 0.1 * k)


def test_overload_fault_hold_keeps_torque_and_clear_waits_for_the_cause():
    sup = make(fault_action="hold")
    sup.command(["right_hip"], [0.5], [], 0.0)
    errors = [(), (), ("overload",), ()]
    fault = sup.update([0.0, 0.0, 0.1, 0.0], errors, 0.1)
    assert fault.kind == "overload" and fault.joint == "right_hip"
    assert sup.torque_enabled and sup.goals()[3][0] == t.rad_to_ticks(-0.1), "holds here"
    assert "still reports overload" in sup.clear_fault(errors, [], 0.2)
    assert sup.clear_fault(NONE, [], 0.3) is None


def test_comm_fault_and_overheating():
    sup = make()
    assert sup.update([0.0, None, 0.0, 0.0], NONE, 0.1, ["left_knee"]).kind == "comm"
    assert "still no reply from left_knee" in sup.clear_fault(NONE, ["left_knee"], 0.2)
    assert sup.clear_fault(NONE, [], 0.3) is None
    assert sup.set_torque(True, 0.3) is not None, "no feedback from left_knee yet"
    sup.update([0.0] * 4, [(), ("overheating", "input_voltage"), (), ()], 0.4)
    assert sup.fault.kind == "overheating"
