"""rlg_nodes.ros.detector_watch.DetectorWatch: the level controller's view of the detector,
without ROS: heartbeat, lockstep wait, the fallback's load rule."""

import time

import pytest

from rlg_nodes.ros.detector_watch import DetectorWatch
from rlg_sim import load_params

TD = load_params().touchdown


def _watch(**kw) -> DetectorWatch:
    return DetectorWatch(TD, silence_s=kw.get("silence_s", 0.1),
                         timeout_s=kw.get("timeout_s", 0.05), max_gap_s=0.1)


def test_the_heartbeat_is_the_verdicts_lag_behind_joint_states():
    w = _watch()
    assert w.lag() == 0.0 and w.alive()  # nothing seen yet
    w.on_joint_states(1.0, None)
    w.on_joint_states(1.05, None)
    assert w.lag() == pytest.approx(0.05) and w.alive()  # since the first joint_states
    w.on_joint_states(1.2, None)
    assert not w.alive()  # 0.2 s without a verdict, more than silence_s
    w.on_verdict(1.2)
    assert w.lag() == 0.0 and w.alive()


def test_a_sample_waits_for_the_detector_and_for_joint_states_when_the_law_needs_them():
    w = _watch()
    w.on_joint_states(2.0, None)
    w.on_verdict(1.99)
    assert not w.caught_up(2.0, needs_joint_states=False)
    w.hold()
    assert not w.release(2.0, needs_joint_states=False) and w.waits == 1
    w.on_verdict(2.0)
    assert w.caught_up(2.0, needs_joint_states=True)
    assert not w.caught_up(2.005, needs_joint_states=True)  # joint_states not there yet
    assert w.release(2.0, needs_joint_states=False)
    assert w.pending_since is None and not w.release(2.0, needs_joint_states=False)


def test_a_wait_times_out_on_the_wall_clock_and_the_detector_counts_as_lost():
    w = _watch(timeout_s=5.0)
    w.on_joint_states(3.0, None)
    w.on_verdict(3.0)
    w.hold()
    assert not w.timed_out()  # (5 s: no scheduler delay under load reaches it)
    w.pending_since = time.monotonic() - 6.0  # as if the wait had begun 6 s ago
    assert w.timed_out() and w.timeouts == 1 and w.lost and not w.alive()
    assert not w.timed_out()  # one timeout per wait
    # lost, a sample waits for joint_states alone (the fallback's input)
    assert w.caught_up(3.0, needs_joint_states=False)
    w.on_verdict(3.01)
    assert not w.lost


def test_the_fallback_may_switch_the_law_on_only_while_the_detector_is_lost():
    quiet, load = [0.0, 0.0, 0.0, 0.0], [2.0 * TD.threshold, 0.0, 0.0, 0.0]
    for lost in (False, True):
        w = _watch()
        t = 0.0
        for _ in range(20):
            t += 0.005
            assert not w.on_joint_states(t, quiet)
            w.on_verdict(t)
        if lost:
            w.lost = True
        said = [w.on_joint_states(t + 0.005 * (k + 1), load) for k in range(10)]
        assert w.fallback.touchdown[0]  # the load rule fires either way
        assert any(said) == lost
