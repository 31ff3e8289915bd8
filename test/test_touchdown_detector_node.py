"""touchdown_detector as a process: fires on a load step, latches, refuses bad input, re-arms."""

import math

import pytest
from nodeproc import Client, start, stop
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger

from rlg_nodes.touchdown_detector import LATCHED_QOS
from rlg_sim.plant import JOINT_NAMES


@pytest.fixture
def graph(ros_env, tmp_path):
    proc = start("rlg_nodes.touchdown_detector", ros_env, tmp_path, "touchdown_detector")
    client = Client(ros_env)
    yield proc, client
    client.close()
    assert stop(proc) == 0


def _publisher(client):
    return client.node.create_publisher(
        JointState, "joint_states", QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))


def _feed(client, pub, t0, seconds, efforts, names=JOINT_NAMES, rate=200.0):
    n = int(seconds * rate)
    for k in range(n):
        t = t0 + k / rate
        msg = JointState(name=list(names), position=[0.0] * len(names),
                         effort=list(efforts))
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
        pub.publish(msg)
        client.spin_for(0.002)
    return t0 + n / rate


def test_fires_on_the_landing_load_latches_and_rearms(graph):
    proc, client = graph
    states = {"touchdown": [], "left": [], "right": []}
    for key, topic in (("touchdown", "touchdown"), ("left", "touchdown/left"),
                       ("right", "touchdown/right")):
        client.node.create_subscription(Bool, topic, lambda m, k=key: states[k].append(m.data),
                                        LATCHED_QOS)
    pub = _publisher(client)
    assert client.spin_until(lambda: pub.get_subscription_count() > 0, 20)
    flight = [0.15, -0.04, 0.15, -0.04]
    t = _feed(client, pub, 10.0, 0.5, flight)
    # Servo noise of +-0.05 N m and one bad sample do not trigger it.
    t = _feed(client, pub, t, 0.2, [0.2, 0.0, 0.1, -0.08])
    bad = [math.nan, 0.0, 0.0, 0.0]
    t = _feed(client, pub, t, 0.02, bad)
    client.spin_for(0.3)
    assert True not in states["touchdown"]
    # The left leg takes the load.
    t = _feed(client, pub, t, 0.1, [-0.3, 0.9, 0.15, -0.04])
    assert client.spin_until(lambda: states["touchdown"][-1:] == [True], 5)
    assert states["left"][-1] is True and states["right"][-1] is False
    # Lifting off releases the leg but touchdown stays latched.
    t = _feed(client, pub, t, 0.1, flight)
    assert client.spin_until(lambda: states["left"][-1:] == [False], 5)
    assert states["touchdown"][-1] is True
    # A late subscriber still sees it (transient local).
    late = []
    client.node.create_subscription(Bool, "touchdown", lambda m: late.append(m.data),
                                    LATCHED_QOS)
    assert client.spin_until(lambda: late == [True], 5)
    res = client.call(Trigger, "touchdown/rearm", Trigger.Request())
    assert res.success
    assert client.spin_until(lambda: states["touchdown"][-1:] == [False], 5)
    assert proc.poll() is None


def test_missing_joints_and_backward_stamps_are_refused(graph):
    proc, client = graph
    states = []
    client.node.create_subscription(Bool, "touchdown", lambda m: states.append(m.data),
                                    LATCHED_QOS)
    pub = _publisher(client)
    assert client.spin_until(lambda: pub.get_subscription_count() > 0, 20)
    t = _feed(client, pub, 5.0, 0.3, [0.15, -0.04, 0.15, -0.04])
    # Big efforts, but from a message without the right legs, or stamped in the past.
    _feed(client, pub, t, 0.1, [2.0, 2.0], names=["left_hip", "left_knee"])
    _feed(client, pub, 1.0, 0.1, [2.0, 2.0, 2.0, 2.0])
    client.spin_for(0.3)
    assert True not in states
    assert proc.poll() is None


@pytest.mark.parametrize("executor", ["single", "bogus"])
def test_executor_parameter(ros_env, tmp_path, executor):
    """Every node takes `executor`: single runs it on rclpy's SingleThreadedExecutor, an
    unknown one stops start-up naming the parameter and the choices."""
    proc = start("rlg_nodes.touchdown_detector", ros_env, tmp_path, "touchdown_detector",
                 overrides={"executor": executor})
    if executor == "bogus":
        assert proc.wait(30) == 2
        log = (tmp_path / "touchdown_detector.log").read_text()
        assert "executor = 'bogus'" in log and "one of events, single" in log
        return
    client = Client(ros_env)
    try:
        seen = []
        client.node.create_subscription(Bool, "touchdown", lambda m: seen.append(m.data),
                                        LATCHED_QOS)
        pub = _publisher(client)
        assert client.spin_until(lambda: seen == [False], 20)
        t = _feed(client, pub, 0.0, 0.2, [0.0] * 4)
        _feed(client, pub, t, 0.1, [-0.6, 0.0, 0.0, 0.0])  # the left hip takes load
        assert client.spin_until(lambda: seen[-1:] == [True], 5)
        assert "ready (single executor)" in (tmp_path / "touchdown_detector.log").read_text()
    finally:
        client.close()
        assert stop(proc) == 0
