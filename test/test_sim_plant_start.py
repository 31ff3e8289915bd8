"""sim/start waits for DDS discovery: a landing never starts before its observers are matched."""

import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, JointState
from std_srvs.srv import Trigger

from rlg_nodes.sim_plant import SimPlant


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


def test_sim_start_refuses_until_matched_then_times_out_into_a_start(graph):
    plant, watcher, executor = graph(autostart=False, start_match_timeout_s=1.0)
    # A reliable reader never matches imu/data's best-effort writer: the graph shows it,
    # DDS does not match it.
    watcher.create_subscription(Imu, "imu/data", lambda m: None,
                                QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
    deadline = time.monotonic() + 20.0
    while plant.count_subscribers("imu/data") < 1:
        assert time.monotonic() < deadline, "the plant never saw the reader"
        executor.spin_once(timeout_sec=0.05)
    asked = time.monotonic()
    first = _start(plant)
    assert not first.success and not plant.running
    assert "/imu/data: 0 of 1 subscribers matched" in first.message
    t0 = plant.t
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    assert plant.t == t0  # the clock has not started
    while not (answer := _start(plant)).success:
        executor.spin_once(timeout_sec=0.05)
    waited = time.monotonic() - asked
    assert answer.message == "started" and plant.running
    assert 0.9 <= waited < 5.0  # it gave discovery start_match_timeout_s, then went on
    while plant.t < t0 + 0.05:
        executor.spin_once(timeout_sec=0.05)
    assert _start(plant).message == "already running"


def test_sim_start_accepts_once_every_known_endpoint_is_matched(graph):
    plant, watcher, executor = graph(autostart=False)
    got = []
    watcher.create_subscription(Imu, "imu/data", got.append,
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    deadline = time.monotonic() + 20.0
    while plant.count_subscribers("imu/data") < 1:
        assert time.monotonic() < deadline, "the plant never saw the reader"
        executor.spin_once(timeout_sec=0.05)
    while not (answer := _start(plant)).success:
        assert time.monotonic() < deadline, answer.message
        executor.spin_once(timeout_sec=0.05)
    assert answer.message == "started"
    assert plant.pub_imu.get_subscription_count() == 1
    # Matched before the start, so the very first samples reach the watcher.
    while len(got) < 5:
        assert time.monotonic() < deadline
        executor.spin_once(timeout_sec=0.05)
    first_stamp = got[0].header.stamp.sec + 1e-9 * got[0].header.stamp.nanosec
    assert first_stamp < 0.02


@pytest.mark.parametrize("observers", [True, False])
def test_autostart_waits_for_a_detector_and_a_controller(graph, observers):
    plant, watcher, executor = graph(autostart_wait_s=3.0)
    started = time.monotonic()
    for _ in range(40):  # 0.4 s: nobody is there yet, the clock must not run
        executor.spin_once(timeout_sec=0.01)
    assert not plant.running and plant.t == 0.0
    if observers:  # a detector's subscription and a controller's publisher appear
        watcher.create_subscription(JointState, "joint_states", lambda m: None, 10)
        watcher.create_publisher(
            JointState, "joint_commands",
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    while not plant.running:
        assert time.monotonic() - started < 10.0
        executor.spin_once(timeout_sec=0.01)
    waited = time.monotonic() - started
    # With observers it starts once they are matched; without, after autostart_wait_s.
    assert waited < 2.5 if observers else 2.9 <= waited < 5.0
