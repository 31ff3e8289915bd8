"""What the nodes accept before acting (rlg_nodes.ros.input_checks): stamps and joint values."""

import math

import pytest

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.ros.input_checks import StampGate, joint_index, within

JOINTS = ("left_hip", "left_knee", "right_hip", "right_knee")


def test_one_future_stamp_is_refused_and_does_not_lock_out_the_next():
    gate = StampGate(max_lead_s=1.0)
    for t in (10.0, 10.005):
        assert gate.check(t, now=t) is None
        gate.accept(t)
    refusal = gate.check(1e6, now=10.01)
    assert refusal.reason == "stamp_future" and "at most 1 s ahead" in refusal.message
    # the outlier was not accepted: the valid samples after it are
    assert gate.check(10.01, now=10.01) is None
    assert gate.check(10.9, now=10.0) is None, "within the lead a clock may lag by"


def test_order_is_against_the_last_accepted_stamp_only():
    gate = StampGate(max_lead_s=1.0, order="after")
    gate.accept(5.0)
    assert gate.check(5.0, now=5.0).reason == "stamp_order"
    assert gate.check(4.0, now=5.0).reason == "stamp_order"
    assert gate.check(5.001, now=5.0) is None
    lenient = StampGate(max_lead_s=1.0, order="not_before")
    lenient.accept(5.0)
    assert lenient.check(5.0, now=5.0) is None and lenient.check(4.999, now=5.0) is not None
    unordered = StampGate(max_lead_s=1.0, order=None)
    unordered.accept(5.0)
    assert unordered.check(1.0, now=5.0) is None
    gate.reset()
    assert gate.check(1.0, now=1.0) is None


def test_stale_stamps_are_refused_with_their_age():
    gate = StampGate(max_lead_s=1.0, max_age_s=0.5, order=None)
    assert gate.check(9.6, now=10.0) is None
    for old in (0.0, 0.0 + 1e-9, 9.49):
        refusal = gate.check(old, now=10.0)
        assert refusal.reason == "stamp_stale" and "at most 0.5 s" in refusal.message
    assert gate.check(math.nan, now=10.0) is not None
    with pytest.raises(ValueError, match="order"):
        StampGate(1.0, order="sometimes")


def test_joint_names_must_name_each_joint_once():
    assert joint_index(["right_knee", *JOINTS[:3]], JOINTS) == {
        "right_knee": 0, "left_hip": 1, "left_knee": 2, "right_hip": 3}
    dup = joint_index(["left_hip", "left_hip", "left_knee", "right_hip", "right_knee"], JOINTS)
    assert dup.reason == "duplicate_joints" and "['left_hip']" in dup.message
    missing = joint_index(JOINTS[:3], JOINTS)
    assert missing.reason == "missing_joints" and "right_knee" in missing.message


def test_values_beyond_what_a_servo_reports_are_refused():
    effort = ax.reportable_effort_bound_nm()
    # the most a bridge can publish: the registers' extremes through Feedback.effort_nm
    # (full duty one way at the voltage register's 25 V, the fastest speed the other way)
    block = [0, 2, 0xFF, 0x07, 0xFF, 0x03, 250, 30]  # speed 1023 CW, load 1023 CCW, 25.0 V
    assert effort == pytest.approx(ax.decode_feedback(block).effort_nm)
    assert within([effort, -effort, 0.0], effort, "efforts", "N m", "effort_range") is None
    for bad in (1e30, 1e308, math.inf, math.nan, effort * 1.01):
        r = within([0.0, bad], effort, "efforts", "N m", "effort_range")
        assert r.reason == "effort_range" and "outside what a servo reports" in r.message
    bound = ax.reportable_joint_bound_rad()
    # the extreme a calibrated servo can read: tick 0 with the largest offset
    extreme = ax.ticks_to_rad(0) - ax.MAX_ZERO_OFFSET_RAD
    assert bound == pytest.approx(-extreme)
    assert within([extreme], bound, "positions", "rad", "position_range") is None
    assert within([math.inf], bound, "positions", "rad", "position_range") is not None
    assert within([7.0], bound, "positions", "rad", "position_range") is not None
