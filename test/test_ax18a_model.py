"""The AX-18A servo model (rlg_sim.model.ax18a): its law, motor, registers, overload, landings."""

import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import run_landing
from rlg_sim.model.ax18a import (
    AxServos,
    ax_goal,
    compliance_duty,
    joint_drive,
    load_register,
    motor_torque,
    position_ticks,
    register_value,
    settings_from_registers,
    speed_register,
    torque_from_registers,
    with_registers,
)
from rlg_sim.model.ax18a_registers import (
    DIRECTION_BIT,
    NO_LOAD_SPEED_RAD_S,
    RAD_PER_TICK,
    RAD_S_PER_SPEED_UNIT,
    STALL_TORQUE_NM,
    effective_slope,
)
from rlg_sim.model.conditions import Conditions

STALL = STALL_TORQUE_NM  # 18 kgf cm at 12 V
AX = load_params().with_overrides({"servo.model": "ax18a"})
AX_SETTINGS = settings_from_registers()  # the factory registers


def duty_at(error_ticks, **registers):
    ax = settings_from_registers(**registers)
    return compliance_duty(float(error_ticks), ax.margin_cw, ax.margin_ccw, ax.slope_cw,
                           ax.slope_ccw, ax.punch, ax.max_duty)


@pytest.mark.parametrize("margin,slope,punch", [(1, 32, 32), (0, 2, 32), (4, 64, 100),
                                                (2, 128, 0x3FF)])
def test_standstill_torque_against_position_error(margin, slope, punch):
    """Zero inside the margin, the ramp from punch to full over the slope, full beyond, toward
    the goal; the torque at standstill is the duty through the stall torque."""
    regs = dict(cw_margin=margin, ccw_margin=margin, cw_slope=slope, ccw_slope=slope,
                punch=punch, friction_nm=0.0)
    ax = settings_from_registers(**regs)
    full, p = 983 / 1023, punch / 1023
    span = effective_slope(slope)
    for e in range(-margin, margin + 1):
        assert duty_at(e, **regs) == 0.0
    assert duty_at(margin + 1, **regs) == pytest.approx(
        min(p + (full - p) / span, full) if p < full else full)
    assert duty_at(margin + span, **regs) == pytest.approx(full)
    assert duty_at(margin + span + 50, **regs) == pytest.approx(full)
    assert duty_at(-(margin + span + 50), **regs) == pytest.approx(-full)  # toward the goal
    if p < full:  # the ramp is linear in the error
        mid = duty_at(margin + span / 2, **regs)
        assert mid == pytest.approx(p + (full - p) / 2)
    # a joint standing still holds with the duty times the stall torque (direction +1)
    goal = (margin + span) * RAD_PER_TICK + 1e-6
    u, damping, duty = joint_drive(0.0, 0.0, goal, True, 0, ax, 5e-4, ax.slope_cw,
                                   ax.slope_ccw)
    assert duty == pytest.approx(full) and u == pytest.approx(STALL * full)
    assert damping == pytest.approx(5e-4 * STALL / NO_LOAD_SPEED_RAD_S)


def test_cw_and_ccw_registers_act_on_their_own_side():
    regs = dict(cw_margin=10, ccw_margin=0, cw_slope=2, ccw_slope=128, punch=32)
    assert duty_at(-5, **regs) == 0.0  # CW (goal clockwise of the present): margin 10
    assert duty_at(-12, **regs) == pytest.approx(-983 / 1023)  # and the 2-tick slope
    assert 0 < duty_at(5, **regs) < 0.1  # CCW: no margin, the slow 128-tick ramp


def test_slope_register_acts_in_seven_steps():
    assert [effective_slope(v) for v in (0, 1, 3, 4, 7, 8, 31, 32, 63, 64, 127, 128, 254)] == [
        2, 2, 2, 4, 4, 8, 16, 32, 32, 64, 64, 128, 128]
    with pytest.raises(ValueError, match="compliance slope 255"):
        effective_slope(255)


def test_torque_falls_with_speed_by_the_back_emf():
    """Full duty: the stall torque at rest, zero at the no-load speed, linear between; the
    supply voltage scales the stall torque."""
    ax = settings_from_registers(friction_nm=0.0)
    speeds = np.linspace(0.0, NO_LOAD_SPEED_RAD_S, 5)
    torque = [motor_torque(1.0, w, ax.stall_nm, ax.emf_nm_s, 0.0, 0.0) for w in speeds]
    assert torque == pytest.approx(STALL * (1.0 - speeds / NO_LOAD_SPEED_RAD_S), abs=1e-12)
    low = settings_from_registers(supply_v=11.1)
    assert low.stall_nm == pytest.approx(STALL * 11.1 / 12.0)
    assert low.emf_nm_s == pytest.approx(ax.emf_nm_s)  # the motor's constant, not the supply's
    # friction opposes the motion and vanishes at rest
    assert motor_torque(0.0, 1.0, STALL, 0.0, 0.03, 0.0) == pytest.approx(-0.03, rel=1e-6)
    assert motor_torque(0.0, 0.0, STALL, 0.0, 0.03, 0.0) == 0.0


def test_registers_encode_duty_not_torque():
    assert load_register(0.5) == 512 and load_register(-0.5) == 512 | DIRECTION_BIT
    assert load_register(1.2) == 1023  # saturates at the 10 bits
    assert register_value(load_register(-0.25)) == -256
    assert speed_register(-1.0) == round(1.0 / RAD_S_PER_SPEED_UNIT) | DIRECTION_BIT
    assert position_ticks(0.0) == 512 and position_ticks(10.0) == 1023
    assert position_ticks(-10.0) == 0
    # what the registers stand for: the duty's torque less the back-EMF of the speed
    ax = settings_from_registers()
    for duty, w in ((0.6, 0.0), (0.6, 3.0), (-0.3, -2.0)):
        t = torque_from_registers(load_register(duty), speed_register(w), ax.stall_nm,
                                  ax.emf_nm_s)
        assert t == pytest.approx(STALL * duty - ax.emf_nm_s * w, abs=STALL / 1023 + 0.02)
    # the load register alone reads the duty: at speed it differs from the torque
    moving = torque_from_registers(load_register(0.8), speed_register(5.0), ax.stall_nm,
                                   ax.emf_nm_s)
    assert moving < 0.6 * STALL * 0.8


def test_moving_speed_limits_the_goal():
    goal = np.zeros((1, 2, 2))
    q_ref = np.full((1, 2, 2), 1.0)
    for _ in range(100):
        ax_goal(goal, q_ref, 2.0, 0.001)  # 2 rad/s for 0.1 s
    assert goal == pytest.approx(np.full((1, 2, 2), 0.2))
    ax_goal(goal, q_ref, math.inf, 0.001)  # 0 in the register: no limit
    assert goal == pytest.approx(q_ref)


def test_overload_shuts_the_servo_down_only_when_alarm_shutdown_says_so():
    for alarm, expect in ((36, True), (4, False)):
        ax = settings_from_registers(overload_s=0.05, alarm_shutdown=alarm)
        servos = AxServos(ax, np.zeros((1, 2, 2)))
        servos.duty[0, 0, 0] = ax.max_duty  # the left hip at its limit
        for _ in range(60):
            servos.report(np.zeros((1, 2, 2)), 0.001)
        assert bool(servos.shutdown[0, 0, 0]) is expect
        assert not servos.shutdown[0, 0, 1]
        # a shut-down servo gives no duty, only what the open motor's friction does
        _, _, duty = joint_drive(0.0, 0.0, 1.0, not servos.shutdown[0, 0, 0], 0, ax, 5e-4,
                                 ax.slope_cw, ax.slope_ccw)
        assert (duty == 0.0) is expect


@pytest.fixture(scope="module")
def ax_landing():
    # 7 s: the factory compliance settles the paper's landing about 2.9 s after touchdown
    return run_landing(AX, duration_s=7.0)


def test_the_paper_landing_with_the_ax_servos(ax_landing):
    s = ax_landing.summary()
    pid = run_landing(load_params(), record=False).summary()
    assert abs(s["touchdown_s"] - pid["touchdown_s"]) < 0.01
    assert s["lc_trigger_s"] - s["touchdown_s"] < 0.02  # the detector fires on the registers
    assert s["outcome"] == "levelled" and abs(s["final_roll_deg"]) <= 1.0
    # the compliance law sags and reacts slower than Table 2's PID
    assert s["level_settle_s"] > pid["level_settle_s"]
    assert s["max_abs_roll_deg"] > pid["max_abs_roll_deg"]


def test_joints_hold_inside_the_compliance_band_at_rest(ax_landing):
    """At rest, each joint sits between the dead band and the end of the slope (margin +
    slope ticks) from its goal, where the duty holds the gear's weight below the limit."""
    ser = ax_landing.series
    last = slice(-500, None)  # the last 0.5 s
    error_ticks = np.abs(ser["q"][last, 0] - ser["q_ref"][last, 0]) / RAD_PER_TICK
    band = AX.servo.cw_compliance_margin + effective_slope(AX.servo.cw_compliance_slope)
    assert error_ticks.max() < band
    assert (error_ticks > AX.servo.cw_compliance_margin).any()  # loaded: it does sag
    assert np.abs(ser["duty"][last, 0]).max() < 983 / 1023  # not at the limit
    assert np.abs(ser["roll"][last, 0]).max() < math.radians(1.0)


def joint_rms_speed(run, last=1000):
    q = run.series["q"][-last:, 0]
    return float(np.sqrt(np.mean((np.diff(q, axis=0) / AX.control_dt) ** 2)))


def test_a_stiffer_slope_levels_sooner(ax_landing):
    """Factory slope 32 levels the paper's landing in about 2.9 s (the joints sag and the
    level loop waits on them); slope 16, which servo_bridge writes as well, within a second.
    At rest both hunt a tick or two on the soft ground (the quantised law with its punch), a
    small, bounded motion; in flight slope 16's hunting stays under the detector's
    threshold (slope 8's does not: README)."""
    stiff = run_landing(AX.with_overrides({"servo.cw_compliance_slope": 16,
                                           "servo.ccw_compliance_slope": 16}), duration_s=7.0)
    s, factory = stiff.summary(), ax_landing.summary()
    assert s["outcome"] == "levelled" and s["level_settle_s"] < 1.0
    assert factory["level_settle_s"] > 2 * s["level_settle_s"]
    for run in (stiff, ax_landing):
        summary = run.summary()
        assert 0 <= summary["lc_trigger_s"] - summary["touchdown_s"] < 0.02  # none in flight
        assert joint_rms_speed(run) < 0.2  # rad/s over the last second
        assert np.abs(np.degrees(run.series["roll"][-1000:, 0])).max() < 0.5


def test_each_entry_of_a_batch_lands_on_its_own_compliance_slopes():
    """Conditions.slope_cw / slope_ccw (rlg fit varies them): a batch of three entries with
    the slopes 16, 32 and 64 (cw and ccw apart in the last) lands as three runs of files
    with those registers do, to the last digit, and a servo bus writing the registers
    (AxServos.settings) gives every entry the written slopes."""
    pairs = [(16, 16), (32, 32), (64, 8)]
    cd = Conditions.from_params(AX, len(pairs))
    cd.slope_cw[...], cd.slope_ccw[...] = np.array(pairs, dtype=float).T
    batch = run_landing(AX, batch=len(pairs), conditions=cd, record=False, duration_s=2.0)
    for i, (cw, ccw) in enumerate(pairs):
        one = run_landing(AX.with_overrides({"servo.cw_compliance_slope": cw,
                                             "servo.ccw_compliance_slope": ccw}),
                          record=False, duration_s=2.0)
        for name in ("max_abs_roll_rad", "peak_joint_torque_nm", "lc_trigger_s",
                     "final_roll_rad", "leg_height_change_m"):
            assert np.array_equal(batch.metrics[name][i], one.metrics[name][0]), (name, cw,
                                                                                  ccw)
    # the entries differ: the slopes act
    assert len(set(batch.metrics["final_roll_rad"].tolist())) == len(pairs)
    servos = AxServos(AX_SETTINGS, np.zeros((3, 2, 2)), slope=np.array(pairs, dtype=float))
    assert servos.slope.tolist() == [list(map(float, p)) for p in pairs]
    servos.settings = with_registers(AX_SETTINGS, {"cw_compliance_slope": 128,
                                                   "ccw_compliance_slope": 4})
    assert servos.slope.tolist() == [[128.0, 4.0]] * 3


def test_touchdown_is_detected_at_descent_rates_from_0_1_to_1_m_s():
    rates = np.linspace(0.1, 1.0, 10)
    low = AX.with_overrides({"scenario.start_height_m": 0.3})  # 0.1 m/s: 1.5 s to land
    cd = Conditions.from_params(low, len(rates))
    cd.descent_rate[...] = rates
    run = run_landing(low, batch=len(rates), conditions=cd, record=False, duration_s=3.0)
    touchdown, trigger = run.metrics["touchdown_s"], run.metrics["lc_trigger_s"]
    assert np.isfinite(touchdown).all() and (trigger >= touchdown).all()
    late = trigger - touchdown
    # At 0.1 m/s the landing load builds up over the thrust release (0.3 s) and the law's
    # dead band: about 0.09 s late (the PID: 0.05 s); from 0.3 m/s within a few periods.
    assert (late < 0.12).all()
    assert (late[rates >= 0.3] < 0.015).all()


def test_the_emulator_and_the_plant_give_the_same_registers(tmp_path):
    """The same motion of the plant's AX-18A joints, read by the real SDK from the emulated
    servos on the pty: the same present position, speed and load registers as the model's,
    and the bridge's effort is the model's reported effort."""
    from rlg_nodes.drivers import ax18_table as t
    from rlg_nodes.drivers.dynamixel_bus import BusConfig, DynamixelBus
    from rlg_nodes.simulated_gear.servo_link import PtyServoLink

    cal = t.JointMap.from_parameters(
        ("left_hip", "left_knee", "right_hip", "right_knee"),
        {"servo_ids": [1, 2, 3, 4], "zero_offsets_rad": [-2.58, 1.29, 2.58, -1.29],
         "directions": [1, 1, -1, -1], "lower_limits_rad": [1.2, -2.6, 1.2, -2.6],
         "upper_limits_rad": [3.0, -0.2, 3.0, -0.2]})
    offsets = [c.zero_offset_rad for c in cal.joints]
    directions = [c.direction for c in cal.joints]
    plant_servos = AxServos(settings_from_registers(offset=offsets, direction=directions),
                            np.zeros((1, 2, 2)))
    rng = np.random.default_rng(3)
    q = np.array([2.6, -1.3, 2.5, -1.2]) + rng.uniform(-0.1, 0.1, 4)
    qd = rng.uniform(-3.0, 3.0, 4)
    plant_servos.duty[...] = rng.uniform(-0.9, 0.9, 4).reshape(1, 2, 2)
    effort = plant_servos.report(qd.reshape(1, 2, 2), 0.001).reshape(4)
    link = PtyServoLink(cal, str(tmp_path / "ttyAX"))
    link.open()
    bus = DynamixelBus(BusConfig(port=str(tmp_path / "ttyAX"), servo_ids=(1, 2, 3, 4)))
    try:
        link.sync(list(q), list(qd), [0.0] * 4, list(plant_servos.duty.reshape(4)))
        bus.open()
        readings = bus.read_feedback()
    finally:
        bus.close()
        link.close()
    for k, r in enumerate(readings):
        assert r.ok, r
        d = directions[k]
        assert r.feedback.position_ticks == position_ticks(offsets[k] + d * q[k])
        assert r.feedback.speed_raw == speed_register(d * qd[k])
        assert r.feedback.load_raw == load_register(plant_servos.duty.reshape(4)[k])
        assert d * r.feedback.effort_nm == pytest.approx(effort[k], abs=1e-12)
