"""sim_plant's ROS-free parts (rlg_nodes.simulated_gear): the gear, the start gate, the
sample answers and the pty servo link, each driven with an explicit wall clock."""

import math

import dynamixel_sdk as sdk
import numpy as np
import pytest

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.ros.node_params import section_values
from rlg_nodes.simulated_gear.answers import Hold, SampleAnswers
from rlg_nodes.simulated_gear.gear import SimulatedGear, joint_limits
from rlg_nodes.simulated_gear.imu import imu_options_from_config
from rlg_nodes.simulated_gear.servo_link import PtyServoLink
from rlg_nodes.simulated_gear.start_gate import StartGate
from rlg_sim import load_params
from rlg_sim.loop.stepper import LandingStepper
from rlg_sim.model.plant_arrays import JOINT_NAMES

PARAMS = load_params()
#: the limits of the default file's servo_bridge section, as sim_plant builds them
LIMITS = joint_limits(ax.JointMap.from_parameters(JOINT_NAMES,
                                                  section_values(None, "servo_bridge")))


def _gear(**kw) -> SimulatedGear:
    options = imu_options_from_config(None)
    options.pop("rate_hz", None)
    args = dict(imu_options=options, imu_rate_hz=200.0, imu_seed=0, joint_map=LIMITS,
                command_timeout_s=0.5, joint_states_rate_hz=200.0, truth_rate_hz=100.0)
    return SimulatedGear(PARAMS, **{**args, **kw})


# -- the start gate ------------------------------------------------------------------------
def test_autostart_without_a_wait_runs_from_the_start():
    gate = StartGate(autostart=True, wait_s=0.0, match_timeout_s=10.0, now0=0.0)
    assert gate.running and not gate.wants_look(100.0)


def test_autostart_waits_for_the_observers_then_for_its_wait():
    gate = StartGate(autostart=True, wait_s=2.0, match_timeout_s=10.0, now0=100.0)
    assert not gate.running
    assert gate.wants_look(100.0) and not gate.wants_look(100.01), "20 looks a second at most"
    assert not gate.look(100.01, ["no subscriber of /joint_states"]).started
    assert gate.wants_look(100.06)
    started = gate.look(100.5, [])
    assert started.started and gate.running and started.warning is None
    # a second gate whose observers never come starts at the deadline, saying what was missing
    late = StartGate(autostart=True, wait_s=2.0, match_timeout_s=10.0, now0=100.0)
    assert not late.look(101.99, ["no publisher of /joint_commands"]).started
    decision = late.look(102.0, ["no publisher of /joint_commands"])
    assert decision.started and "autostart_wait_s = 2 s" in decision.warning
    assert "no publisher of /joint_commands" in decision.warning


def test_start_request_refuses_while_unmatched_until_its_timeout():
    gate = StartGate(autostart=False, wait_s=0.0, match_timeout_s=1.0, now0=0.0)
    assert not gate.wants_look(5.0), "without autostart only sim/start starts it"
    unmatched = ["/imu/data: 0 of 1 subscribers matched"]
    first = gate.ask(50.0, unmatched)
    assert not first.started and "ask again" in first.message and unmatched[0] in first.message
    assert not gate.ask(50.99, unmatched).started, "the timeout counts from the first ask"
    last = gate.ask(51.0, unmatched)
    assert last.started and gate.running and unmatched[0] in last.warning
    assert gate.ask(60.0, []).message == "already running"


# -- the sample answers --------------------------------------------------------------------
def test_lockstep_holds_from_the_first_answer_and_times_out_once():
    ans = SampleAnswers(lockstep=True)
    ans.sample_published((0, 5_000_000), now=10.0)
    assert ans.hold(now=99.0, timeout_s=2.0) is Hold.GO, "nothing awaited before answers"
    ans.command_received((0, 5_000_000), now=10.004)
    ans.sample_published((0, 10_000_000), now=10.01)
    assert ans.hold(now=11.0, timeout_s=2.0) is Hold.WAIT
    ans.command_received((0, 10_000_000), now=11.0)
    assert ans.hold(now=11.0, timeout_s=2.0) is Hold.GO
    ans.sample_published((0, 15_000_000), now=11.0)
    assert ans.hold(now=12.99, timeout_s=2.0) is Hold.WAIT
    assert ans.hold(now=13.0, timeout_s=2.0) is Hold.TIMED_OUT and ans.timeouts == 1
    # after a timeout it runs on without waiting until answers come again
    ans.sample_published((0, 20_000_000), now=13.0)
    assert ans.hold(now=13.0, timeout_s=2.0) is Hold.GO
    assert ans.matched == 2 and ans.received == 2
    assert ans.latency.count == 2 and ans.latency.max_s == pytest.approx(0.99)
    assert ans.unanswered() == 2, "samples 15 ms and 20 ms went unanswered"


def test_without_lockstep_nothing_holds_and_stray_stamps_do_not_match():
    ans = SampleAnswers(lockstep=False, remember=3)
    for k in range(5):
        ans.sample_published((0, k), now=float(k))
        assert ans.hold(now=1e9, timeout_s=0.1) is Hold.GO
    ans.command_received((0, 0), now=10.0)  # forgotten: only the last 3 are kept
    ans.command_received((7, 0), now=10.0)  # never published
    assert ans.received == 2 and ans.matched == 0 and ans.latency_stats() == []
    ans.command_received((0, 4), now=4.5)
    stats = dict(ans.latency_stats())
    assert stats["loop_latency_samples"] == "1" and float(stats["loop_latency_max_s"]) == 0.5


# -- the gear ------------------------------------------------------------------------------
def test_the_gear_is_the_stepper_with_the_servos_references():
    """Commanded references pass through the supervisor into the one loop unchanged."""
    gear, ref = _gear(), LandingStepper(PARAMS)
    np.testing.assert_array_equal(gear.plant.state.q, ref.plant.state.q)
    rng = np.random.default_rng(3)
    for k in range(400):
        if k % 5 == 0:
            q = ref.q_posture.reshape(4) + rng.normal(0.0, 0.05, 4)
            assert gear.command(JOINT_NAMES, list(q), [], stamp=gear.t).accepted
        gear.step()
        ref.advance(q.reshape(1, 2, 2))
    np.testing.assert_array_equal(gear.plant.state.q, ref.plant.state.q)
    np.testing.assert_array_equal(gear.plant.state.pos, ref.plant.state.pos)
    assert gear.t == pytest.approx(400 * PARAMS.control_dt) and gear.steps == 400


def test_what_is_due_follows_the_rates_and_reset_keeps_the_clock():
    gear = _gear()
    dues = [gear.step() for _ in range(100)]  # 0.1 s at 1 kHz
    # one at the first period, then every 5 ms (10 ms for the truth) on the sim-time grid
    times = [round(gear.t0 + (k + 1) * PARAMS.control_dt, 6) for k, d in enumerate(dues)
             if d.imu is not None]
    assert times == [0.001] + [round(0.005 * i, 6) for i in range(1, 21)]
    assert sum(d.joint_states for d in dues) == 21 and sum(d.truth for d in dues) == 11
    first = next(d.imu for d in dues if d.imu is not None)
    assert first.sample.accel[2] == pytest.approx(PARAMS.leg.g, abs=0.5), "falling at 1 g " \
        "with the thrust holding the weight: the IMU senses about +g up"
    t = gear.t
    gear.reset()
    assert gear.t == t and gear.t0 == t
    assert gear.step().imu is not None, "a reset scenario samples at once"


def test_reported_joints_and_truth_are_what_servos_and_a_simulator_see():
    gear = _gear()
    for _ in range(50):
        gear.step()
    pos, vel, eff = gear.reported_joints()
    s = gear.plant.state
    for j, q in enumerate(s.q.reshape(4)):
        assert pos[j] / ax.RAD_PER_TICK == pytest.approx(round(pos[j] / ax.RAD_PER_TICK))
        assert abs(pos[j] - q) <= ax.RAD_PER_TICK / 2 + 1e-12
        assert eff[j] == ax.load_to_nm(ax.nm_to_load(float(s.tau.reshape(4)[j])))
    assert vel == [float(v) for v in s.qd.reshape(4)]
    truth = gear.truth()
    assert truth.roll == float(s.roll[0])
    assert truth.y_left == -float(s.pos[0].real) and truth.z_up == float(s.pos[0].imag) > 0.0
    assert truth.normal == (0.0, 0.0), "still in the air"


def test_the_watchdog_holds_after_the_command_timeout_set_at_runtime():
    gear = _gear()
    q = list(gear.q_posture.reshape(4) + 0.1)
    assert gear.command(JOINT_NAMES, q, [], stamp=gear.t).accepted
    gear.set_command_timeout(0.05)
    for _ in range(40):
        gear.step()
    assert not gear.sup.watchdog_tripped
    for _ in range(20):
        gear.step()
    assert gear.sup.watchdog_tripped, "no command for 0.06 s against a 0.05 s timeout"


def test_stale_and_future_commands_move_nothing():
    """A command answers a published sample: one older than the command timeout, stamped
    at 0 late in a landing, or stamped after the sim time is refused."""
    gear = _gear(command_timeout_s=0.5)
    for _ in range(1000):  # 1 s
        gear.step()
    q = list(gear.q_posture.reshape(4) + 0.3)
    for stamp in (0.0, gear.t - 0.51, gear.t + 10.0, gear.t + 1e6):
        outcome = gear.command(JOINT_NAMES, q, [], stamp=stamp)
        assert not outcome.accepted and "stamp" in outcome.reason
    assert gear.stamp_refused == 4 and all(tg is None or tg.position_rad != q[j]
                                           for j, tg in enumerate(gear.sup.targets))
    assert gear.command(JOINT_NAMES, q, [], stamp=gear.t - 0.004).accepted
    assert [tg.position_rad for tg in gear.sup.targets] == pytest.approx(q)
    gear.set_command_timeout(2.0)  # the shelf life follows the timeout
    assert gear.command(JOINT_NAMES, q, [], stamp=gear.t - 1.5).accepted


# -- the pty servo link --------------------------------------------------------------------
def test_pty_link_serves_the_plant_to_the_real_sdk_and_its_goals_become_targets(tmp_path):
    cal = ax.JointMap([ax.JointCalibration(n, i + 1, zero_offset_rad=0.1 * i,
                                           direction=-1 if i % 2 else 1,
                                           lower_rad=-2.0, upper_rad=2.0)
                       for i, n in enumerate(JOINT_NAMES)])
    link = PtyServoLink(cal, str(tmp_path / "servos"))
    q = np.array([0.3, -1.2, 0.301, 1.0])
    link.on_grid(q)
    for j, c in enumerate(cal.joints):
        servo = q[j] / c.direction + c.zero_offset_rad
        assert servo == pytest.approx(ax.ticks_to_rad(ax.rad_to_ticks(servo)), abs=1e-12)
    assert "servos" in link.open()
    try:
        gear = _gear(servo_link=link)
        assert gear.step().joint_states is False, "servo_bridge publishes them in pty mode"
        port, ph = sdk.PortHandler(link.link_path), sdk.PacketHandler(1.0)
        assert port.openPort()
        for j, c in enumerate(cal.joints):
            ticks, res, _ = ph.read2ByteTxRx(port, c.servo_id,
                                             ax.BY_NAME["present_position"].address)
            assert res == sdk.COMM_SUCCESS
            joint = c.direction * (ax.ticks_to_rad(ticks) - c.zero_offset_rad)
            assert joint == pytest.approx(float(gear.plant.state.q.reshape(4)[j]),
                                          abs=ax.RAD_PER_TICK)
        # a goal written through the SDK, with torque on, is the plant's next reference
        c = cal.joints[1]
        goal = c.direction * (-0.5) + c.zero_offset_rad  # joint angle -0.5 rad
        assert ph.write1ByteTxRx(port, c.servo_id, ax.BY_NAME["torque_enable"].address, 1)[0] == 0
        assert ph.write2ByteTxRx(port, c.servo_id, ax.BY_NAME["goal_position"].address,
                                 ax.rad_to_ticks(goal))[0] == 0
        gear.step()
        assert link.targets[1] == pytest.approx(-0.5, abs=ax.RAD_PER_TICK)
        port.closePort()
    finally:
        link.close()
    assert link.bus is None and not math.isnan(link.targets[0])
