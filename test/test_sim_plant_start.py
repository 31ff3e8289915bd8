"""sim/start waits for DDS discovery: a landing never starts before its observers are matched.

DDS discovery runs at its own pace (seconds on a loaded machine): the tests wait for it with a
generous deadline and assert on what the plant did. The plant's own waits (start_match_timeout_s,
autostart_wait_s) are on its wall clock, time.monotonic; where a test is about them, a stepped
clock stands in for it and the test moves it, so they are exact and independent of load.
"""

import time
from types import SimpleNamespace

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from rlg_nodes import sim_plant
from rlg_nodes.sim_plant import SimPlant

DEADLINE_S = 60.0  # for discovery, in real time


class SteppedClock:
    """time.monotonic for sim_plant: stands still until the test moves it."""

    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def monotonic(self) -> float:
        return self.t


@pytest.fixture
def clock(monkeypatch):
    stepped = SteppedClock()
    # sim_plant reads the wall clock only as time.monotonic; anything else it asks of `time`
    # is the real thing
    real = {name: getattr(time, name) for name in dir(time) if not name.startswith("_")}
    monkeypatch.setattr(sim_plant, "time", SimpleNamespace(
        **{**real, "monotonic": stepped.monotonic}))
    return stepped


@pytest.fixture
def context(ros_env, monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", ros_env["ROS_DOMAIN_ID"])
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture
def graph(context):
    """make(**sim_plant parameters) -> (plant, watcher node, executor spinning both)."""
    made = []

    def make(**params):
        plant = SimPlant(context=context, parameter_overrides=[
            rclpy.parameter.Parameter(k, value=v) for k, v in params.items()])
        watcher = rclpy.create_node("watcher", context=context)
        executor = SingleThreadedExecutor(context=context)
        for n in (plant, watcher):
            executor.add_node(n)
        made.append((plant, watcher, executor))
        return plant, watcher, executor

    yield make
    for plant, watcher, executor in made:
        executor.shutdown()
        plant.destroy_node()
        watcher.destroy_node()


def _start(plant: SimPlant) -> Trigger.Response:
    return plant._on_start(Trigger.Request(), Trigger.Response())


def _spin_until(executor, cond, what: str, timeout_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, f"{what} within {timeout_s} s"
        executor.spin_once(timeout_sec=0.05)


def _count_ticks(plant: SimPlant) -> list[int]:
    """[n]: the plant's timer callbacks run so far (the executor calls timer.callback)."""
    ticks = [0]
    tick = plant.timer.callback

    def counted():
        ticks[0] += 1
        tick()

    plant.timer.callback = counted
    return ticks


def _record_looks(plant: SimPlant) -> list[list[str]]:
    """What the plant found missing each time it looked whether its observers are there."""
    looks: list[list[str]] = []
    observed = plant._observed

    def recorded():
        looks.append(observed())
        return looks[-1]

    plant._observed = recorded
    return looks


def test_sim_start_refuses_until_matched_then_times_out_into_a_start(graph, clock):
    plant, watcher, executor = graph(autostart=False, start_match_timeout_s=1.0)
    ticks = _count_ticks(plant)
    # A reliable reader never matches imu/data's best-effort writer: the graph shows it,
    # DDS does not match it.
    watcher.create_subscription(Imu, "imu/data", lambda m: None,
                                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    _spin_until(executor, lambda: plant.count_subscribers("imu/data") >= 1,
                "the plant never saw the reader")
    asked = clock.t
    first = _start(plant)
    assert not first.success and not plant.running
    assert "/imu/data: 0 of 1 subscribers matched" in first.message
    t0 = plant.t
    n = ticks[0]
    _spin_until(executor, lambda: ticks[0] >= n + 20, "20 ticks of the plant's timer")
    assert plant.t == t0  # its timer ran, the clock has not started
    # Asked again just before start_match_timeout_s: still unmatched, still refused ...
    clock.t = asked + 0.999
    again = _start(plant)
    assert not again.success and "/imu/data: 0 of 1 subscribers matched" in again.message
    # ... and at the timeout it gives discovery up and starts, the reader still unmatched.
    clock.t = asked + 1.0
    answer = _start(plant)
    assert answer.success and answer.message == "started" and plant.running
    assert "/imu/data: 0 of 1 subscribers matched" in plant._unmatched()
    _spin_until(executor, lambda: plant.t >= t0 + 0.05, "50 ms of sim time")
    assert _start(plant).message == "already running"


def test_sim_start_accepts_once_every_known_endpoint_is_matched(graph):
    # A start_match_timeout_s far beyond the deadline: only the match can let it start.
    plant, watcher, executor = graph(autostart=False, start_match_timeout_s=600.0)
    got = []
    watcher.create_subscription(Imu, "imu/data", got.append,
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    _spin_until(executor, lambda: plant.count_subscribers("imu/data") >= 1,
                "the plant never saw the reader")
    answers = []
    _spin_until(executor, lambda: answers.append(_start(plant)) or answers[-1].success,
                "sim/start never accepted")
    assert answers[-1].message == "started"
    assert plant.pub_imu.get_subscription_count() == 1
    # Matched before the start, so the very first samples reach the watcher.
    _spin_until(executor, lambda: len(got) >= 5, "5 IMU samples")
    first_stamp = got[0].header.stamp.sec + 1e-9 * got[0].header.stamp.nanosec
    assert first_stamp < 0.02


@pytest.mark.parametrize("observers", [True, False])
def test_autostart_waits_for_a_detector_and_a_controller(graph, clock, observers):
    plant, watcher, executor = graph(autostart_wait_s=3.0)
    begun = clock.t  # autostart_wait_s counts from here
    looks = _record_looks(plant)
    # 0.35 s on the plant's clock with nobody there: it looks every 0.05 s (8 times), the
    # sim clock must not run.
    for k in range(8):
        clock.t += 0.05 if k else 0.0
        _spin_until(executor, lambda k=k: len(looks) > k, "the plant's look for observers")
    assert len(looks) == 8
    assert all("no subscriber of /joint_states" in look for look in looks)
    assert not plant.running and plant.t == 0.0
    if observers:  # a detector's subscription and a controller's publisher appear
        watcher.create_subscription(JointState, "joint_states", lambda m: None, 10)
        watcher.create_publisher(
            JointState, "joint_commands",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        # The plant's clock stands still while DDS matches them (however long that takes;
        # checked the plant's own way, unrecorded): when the plant looks next, they are there.
        _spin_until(executor, lambda: not SimPlant._observed(plant), "observers matched")
        assert len(looks) == 8
        clock.t += 0.05
        _spin_until(executor, lambda: plant.running, "no start with the observers there")
        # It started at that look, 0.4 s into its 3 s wait: because they were there.
        assert len(looks) == 9 and looks[-1] == []
        assert clock.t - begun < 3.0
    else:
        # Just before autostart_wait_s it looks, finds nobody and waits on ...
        clock.t = begun + 2.95
        _spin_until(executor, lambda: len(looks) > 8, "the plant's look for observers")
        assert len(looks) == 9 and looks[-1] and not plant.running and plant.t == 0.0
        # ... and once autostart_wait_s is over it starts anyway, still without them.
        clock.t = begun + 3.05
        _spin_until(executor, lambda: plant.running, "no start after autostart_wait_s")
        assert len(looks) == 10 and "no subscriber of /joint_states" in looks[-1]
    _spin_until(executor, lambda: plant.t > 0.0, "sim time running")
