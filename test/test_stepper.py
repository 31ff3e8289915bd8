"""The one closed loop (rlg_sim.loop.stepper) and the one set of landing metrics
(rlg_sim.loop.metrics)."""

import math

import numpy as np
import pytest

from rlg_sim import load_params
from rlg_sim.loop.landing import OUTCOMES, run_landing
from rlg_sim.loop.metrics import (
    settle_from_last,
    settle_time,
    summarize,
    time_where,
)
from rlg_sim.loop.stepper import LandingStepper

PARAMS = load_params()
DURATION = 3.0


@pytest.fixture(scope="module")
def landing():
    return run_landing(PARAMS, duration_s=DURATION)


def _same(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_hand_driven_stepper_is_run_landing(landing):
    n = int(round(DURATION / PARAMS.control_dt))
    stepper = LandingStepper(PARAMS, record=1)  # too little room: the series grow
    for _ in range(n):
        stepper.advance(stepper.control())
    assert stepper.k == n and stepper.t == pytest.approx(DURATION)
    _same(stepper.series(), landing.series)
    _same(stepper.finish(), landing.metrics)


def test_references_from_outside_drive_the_same_gear(landing):
    """sim_plant's use: the detector and the level law elsewhere, their q_ref commanded."""
    stepper = LandingStepper(PARAMS, record=len(landing.series["t"]))
    for q_ref in landing.series["q_ref"]:
        stepper.advance(q_ref.reshape(1, 2, 2))
    ours = stepper.series()
    for key in ("q", "tau", "roll", "normal", "friction", "base", "thrust", "leg_length"):
        np.testing.assert_array_equal(ours[key], landing.series[key], err_msg=key)
    m = stepper.finish()
    for key in ("touchdown_s", "level_settle_s", "final_roll_rad", "peak_joint_torque_nm",
                "leg_height_change_m", "slip_m", "torque_saturated_s"):
        np.testing.assert_array_equal(m[key], landing.metrics[key], err_msg=key)
    # Without the level law here, its trigger and pinned time are the commanding side's.
    assert math.isinf(m["lc_trigger_s"][0]) and m["reach_saturated_s"][0] == 0.0


def _from_series(run, **extra):
    s, m, dt = run.series, run.metrics, run.params.control_dt
    active = s["lc_active"][:, 0]
    return summarize(
        run.params, roll_t=s["t"], roll=s["roll"][:, 0],
        contact_t=(s["t"], s["t"]), normal=(s["normal"][:, 0, 0], s["normal"][:, 0, 1]),
        joint_t=s["t"], q=s["q"][:, 0], effort=s["tau"][:, 0],
        # row k is the state after period k; the law switched on at that period's start
        lc_trigger_s=s["t"][np.argmax(active)] - dt if active.any() else math.inf,
        slip=m["slip_m"][0], slide_path=m["slide_path_m"][0],
        final_height_change=s["y_inc"][-1, 0],
        lc_t=s["t"], lc_pinned=active & s["lc_clamped"][:, 0], **extra)


def test_summary_from_recorded_series_is_the_streaming_one(landing):
    head = landing.summary()
    from_series = _from_series(landing)
    assert head["outcome"] == "levelled"
    for key, value in from_series.items():
        if key.endswith("_saturated_s"):  # sums of dt against count * dt
            assert value == pytest.approx(head[key], abs=1e-9), key
        else:
            assert value == head[key], key
    assert head["level_settle_s"] > 0.1 and head["leg_height_change_m"]["left"] < -0.01


def test_summary_from_series_of_a_landing_on_the_imu():
    from rlg_nodes.simulated_gear.imu import ImuRollSensor

    run = run_landing(PARAMS, duration_s=DURATION, roll_sensor=ImuRollSensor())
    s = run.series
    # roll_measured of row k was read at the period's start, a period before the row's time
    out = _from_series(run, estimate_t=s["t"] - PARAMS.control_dt,
                       estimate=s["roll_measured"][:, 0])
    head = run.summary()
    for key in ("roll_estimate_rms_error_deg", "roll_estimate_max_error_deg",
                "roll_estimate_touchdown_max_error_deg"):
        assert out[key] == pytest.approx(head[key], rel=0.02, abs=1e-4), key
    assert out["level_settle_s"] == head["level_settle_s"]


def test_settle_time_definition():
    t = np.arange(1, 11) * 0.1
    x = np.array([5, 5, 0.5, 3, 0.5, 0.2, 0.1, 0.0, 0.0, 0.0])
    # Last outside the band at t = 0.4: settled 0.4 - since, never below 0.
    assert settle_time(t, x, 1.0, since=0.1) == pytest.approx(0.3)
    assert settle_time(t, x, 1.0, since=0.6) == 0.0
    assert settle_time(t, x, 10.0) == 0.0  # never outside
    assert math.isinf(settle_time(t, x[::-1], 1.0))  # outside at the end
    assert math.isinf(settle_time(t, x, 1.0, since=math.inf))  # no touchdown
    assert math.isinf(settle_time(t[:0], x[:0], 1.0))
    # target None: around the final value
    assert settle_time(t, x + 7.0, 1.0, target=None) == pytest.approx(0.4)
    # the streaming form says the same from the last outside time
    np.testing.assert_array_equal(
        settle_from_last(np.array([0.4, -np.inf, 1.0]), 1.0, np.array([0.1, 0.2, 0.1])),
        [0.4 - 0.1, 0.0, np.inf])


def test_time_where_counts_the_interval_ending_at_each_sample():
    t = np.array([0.01, 0.02, 0.03, 0.05])
    assert time_where(t, np.array([True, False, False, True])) == pytest.approx(0.03)
    assert time_where(t[:1], np.array([True])) == 0.0


def test_the_compiled_loop_is_control_then_advance_bit_for_bit():
    """stepper.run(n) (one compiled call, what the sweep and --true-roll landings run) gives
    the very metrics of n Python periods of control() + advance(), over a batch that mixes
    laws, terrains (slope, rough, deck, step), descent rates that saturate the torque and
    wind, and in chunks as run_landing calls it."""
    from rlg_sim.studies.sweep import SweepSpec, build_batch, expand_grid

    params = PARAMS.with_overrides({"wind.gust_force_n": 3.0})
    grid, _ = expand_grid(params, SweepSpec(slopes_deg=[4.0, 20.0], descent_rates=[0.5, 1.6],
                                            terrains=["slope", "rough", "deck", "step"],
                                            laws=["pi", "pi_rate_load"]))
    terrain, conditions = build_batch(params, grid)
    n = int(round(2.5 / params.control_dt))
    python = LandingStepper(params, batch=len(grid), terrain=terrain, conditions=conditions)
    for _ in range(n):
        python.advance(python.control())
    terrain, conditions = build_batch(params, grid)
    compiled = LandingStepper(params, batch=len(grid), terrain=terrain, conditions=conditions)
    for chunk in (1, 999, n - 1000):
        compiled.run(chunk)
    assert compiled.k == python.k == n
    a, b = compiled.finish(), python.finish()
    _same(a, b)
    # the batch covers what it claims: saturated, levelled and engaged entries
    assert (a["torque_saturated_s"] > 0).any()
    assert (a["outcome"] == OUTCOMES.index("levelled")).any()
    np.testing.assert_array_equal(compiled.plant.state.q, python.plant.state.q)
    assert compiled.plant.time == python.plant.time


def test_with_the_imu_in_the_loop_only_the_samples_run_in_python():
    """run_landing on an IMU (what `rlg sim --json` runs): the sensor is called once per
    sample and the periods in between run compiled on its held estimate, with the very
    metrics (estimate errors included) of calling it every period."""
    from rlg_nodes.simulated_gear.imu import ImuRollSensor, imu_options_from_config

    class Counted(ImuRollSensor):
        calls = 0

        def __call__(self, t, plant):
            Counted.calls += 1
            return super().__call__(t, plant)

    options = imu_options_from_config(None)
    duration = 2.5
    fast = run_landing(PARAMS, roll_sensor=Counted(**options), record=False,
                       duration_s=duration)
    assert Counted.calls == round(duration * options["rate_hz"])  # once per sample
    sensor = ImuRollSensor(**options)
    stepper = LandingStepper(PARAMS, record=1)
    for _ in range(int(round(duration / PARAMS.control_dt))):
        before = sensor.next_sample_s
        roll = sensor(stepper.t, stepper.plant)
        # the law answers each sample, as level_controller does, and holds in between
        law_dt = sensor.period_s if sensor.next_sample_s != before else 0.0
        stepper.advance(stepper.control(roll, sensor.roll_rate, law_dt=law_dt))
    _same(fast.metrics, stepper.finish())
    assert "roll_estimate_rms_error_rad" in fast.metrics
    # levelling, the references change only in the periods that brought a sample
    ser = stepper.series()
    changed = np.flatnonzero(np.any(np.diff(ser["q_ref"][:, 0], axis=0) != 0.0, axis=1)) + 1
    assert len(changed) > 50, len(changed)  # (the law acted)
    period = round(sensor.period_s / PARAMS.control_dt)
    assert np.all(changed % period == 0), changed[changed % period != 0][:5]


@pytest.mark.parametrize("servo", ["pid", "ax18a"])
def test_the_loop_state_follows_what_python_periods_change(servo):
    """run() keeps its compiled LoopState between calls; Python periods in between (which
    rebind the references: advance() handed a q_ref of the caller's) and a re-armed detector
    (new arrays) must reach it. Alternating chunks give the very landing of Python periods
    alone, to the last bit; a stale state would run on the old arrays and differ."""
    params = PARAMS.with_overrides({"servo.model": servo})
    n = int(round(2.5 / params.control_dt))
    python = LandingStepper(params)
    for _ in range(n):
        python.advance(python.control())
    mixed = LandingStepper(params)
    mixed.run(300)
    for _ in range(50):  # the caller's own references: a new array each period
        mixed.advance(np.array(mixed.control(), copy=True))
    det = mixed.detector
    assert not det.touchdown.any()  # (re-arming before touchdown keeps the landing)
    baseline = det.baseline.copy()
    det.rearm()  # new arrays for every detector state ...
    det.baseline = baseline  # ... and the baseline it had: the same landing
    mixed.run(n - mixed.k)
    _same(mixed.finish(), python.finish())
    np.testing.assert_array_equal(mixed.plant.state.q, python.plant.state.q)
    # what the Python objects hold is what the compiled loop wrote: the references, the
    # detector's latch (touchdown happens in the last run), the law's state
    assert python.detector.touchdown.all()
    for name in ("touchdown", "first_leg", "contact", "baseline"):
        np.testing.assert_array_equal(getattr(mixed.detector, name),
                                      getattr(python.detector, name), err_msg=name)
    np.testing.assert_array_equal(mixed.q_ref, python.q_ref)
    np.testing.assert_array_equal(mixed.level.integral, python.level.integral)
