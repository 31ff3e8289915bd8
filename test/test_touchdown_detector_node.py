"""touchdown_detector as a process: fires on a load step, latches, refuses bad input, re-arms.

The node's diagnostics count the joint_states it received, accepted and refused: the tests
feed it in chunks and wait until it has received every message sent before they look at
what it did, so "nothing fired" is only ever concluded about input the node processed.
"""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nodeproc import Client, start, stop
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray
from std_srvs.srv import Trigger

from rlg_nodes.touchdown_detector import LATCHED_QOS, STATE_QOS
from rlg_sim.model.plant_arrays import JOINT_NAMES

#: Generous: process start-up and DDS discovery take seconds on a loaded machine.
DEADLINE_S = 60.0
#: Messages in flight at most: half the node's best-effort joint_states queue (depth 50),
#: so a node that falls behind never has one overwritten before it takes it.
CHUNK = 25
FLIGHT = [0.15, -0.04, 0.15, -0.04]


class Detector:
    """The test's side of one detector: its outputs, its diagnostics, a joint_states feed."""

    def __init__(self, client: Client, proc) -> None:
        self.client, self.proc = client, proc
        self.states = {"touchdown": [], "left": [], "right": []}
        for key, topic in (("touchdown", "touchdown"), ("left", "touchdown/left"),
                           ("right", "touchdown/right")):
            client.node.create_subscription(
                Bool, topic, lambda m, k=key: self.states[k].append(m.data), LATCHED_QOS)
        self.diag: dict[str, str] = {}
        client.node.create_subscription(DiagnosticArray, "diagnostics", self._on_diag, 10)
        self.verdicts: list[tuple[float, float]] = []  # touchdown/state: (stamp, touchdown)
        client.node.create_subscription(
            Float64MultiArray, "touchdown/state",
            lambda m: self.verdicts.append((m.data[0] + 1e-9 * m.data[1], m.data[2])), STATE_QOS)
        self.pub = client.node.create_publisher(
            JointState, "joint_states",
            QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
        self.sent = 0

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "touchdown_detector":
                self.diag = {kv.key: kv.value for kv in st.values}

    def count(self, key: str) -> int:
        return int(self.diag.get(key, "0"))

    def wait(self, cond, what: str) -> None:
        assert self.client.spin_until(cond, DEADLINE_S), (
            f"{what} within {DEADLINE_S} s; node alive: {self.proc.poll() is None}; "
            f"diagnostics {self.diag}; outputs {self.states}")

    def wait_connected(self) -> None:
        """Both ends of joint_states matched (ours and, by its diagnostics, the node's)."""
        self.wait(lambda: self.pub.get_subscription_count() > 0
                  and self.count("joint_states_publishers") > 0,
                  "joint_states not matched on both sides")

    def wait_received(self) -> None:
        self.wait(lambda: self.count("joint_states_received") >= self.sent,
                  f"the node did not report all {self.sent} joint_states sent")

    def feed(self, t0: float, seconds: float, efforts, names=JOINT_NAMES,
             rate: float = 200.0, positions=None) -> float:
        """Publish `seconds` of joint_states stamped from t0 at `rate`; return the next stamp.

        Returns once the node has received every message sent so far."""
        n = int(round(seconds * rate))
        for k in range(n):
            ns = round((t0 + k / rate) * 1e9)
            msg = JointState(name=list(names), effort=list(efforts),
                             position=[0.0] * len(names) if positions is None
                             else list(positions))
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 10**9)
            self.pub.publish(msg)
            self.sent += 1
            if self.sent % CHUNK == 0:
                self.wait_received()
        self.wait_received()
        return t0 + n / rate

    def node_state(self) -> tuple[str, str, str]:
        """The latched state as the node reports it, after everything it received."""
        return self.diag["touchdown"], self.diag["left_contact"], self.diag["right_contact"]


@pytest.fixture
def detector(ros_env, tmp_path):
    proc = start("rlg_nodes.touchdown_detector", ros_env, tmp_path, "touchdown_detector",
                 overrides={"diagnostics_period_s": 0.1})
    client = Client(ros_env)
    det = Detector(client, proc)
    yield det
    client.close()
    assert stop(proc) == 0


def test_fires_on_the_landing_load_latches_and_rearms(detector):
    det = detector
    det.wait_connected()
    t = det.feed(10.0, 0.5, FLIGHT)
    # Servo noise of +-0.05 N m and one bad sample do not trigger it.
    t = det.feed(t, 0.2, [0.2, 0.0, 0.1, -0.08])
    t = det.feed(t, 0.02, [math.nan, 0.0, 0.0, 0.0])
    assert det.count("joint_states_accepted") == 140  # flight and noise: processed
    assert det.count("refused_effort_range") == 4  # the NaN sample: processed and refused
    assert det.node_state() == ("false", "false", "false")
    assert True not in det.states["touchdown"]
    # The left leg takes the load.
    t = det.feed(t, 0.1, [-0.3, 0.9, 0.15, -0.04])
    det.wait(lambda: det.states["touchdown"][-1:] == [True] and det.states["left"][-1:] == [True],
             "no touchdown on the left leg's load")
    assert det.node_state() == ("true", "true", "false")
    assert det.states["right"] and True not in det.states["right"]
    # Lifting off releases the leg but touchdown stays latched.
    t = det.feed(t, 0.1, FLIGHT)
    det.wait(lambda: det.states["left"][-1:] == [False], "the left leg was not released")
    assert det.node_state() == ("true", "false", "false")
    assert det.states["touchdown"][-1] is True
    # A late subscriber still sees it (transient local).
    late = []
    det.client.node.create_subscription(Bool, "touchdown", lambda m: late.append(m.data),
                                        LATCHED_QOS)
    det.wait(lambda: late == [True], "a late subscriber did not get the latched touchdown")
    res = det.client.call(Trigger, "touchdown/rearm", Trigger.Request(), timeout_s=DEADLINE_S)
    assert res.success
    det.wait(lambda: det.states["touchdown"][-1:] == [False], "re-arming did not clear it")
    assert det.count("joint_states_refused") == 4
    assert det.proc.poll() is None


def test_missing_joints_and_backward_stamps_are_refused(detector):
    det = detector
    det.wait_connected()
    t = det.feed(5.0, 0.3, FLIGHT)
    # Big efforts, but from a message without the right legs, or stamped in the past.
    det.feed(t, 0.1, [1.5, 1.5], names=["left_hip", "left_knee"])
    det.feed(1.0, 0.1, [1.5, 1.5, 1.5, 1.5])
    # Every message reached the node and each bad one was refused for its reason.
    assert det.count("joint_states_received") == 100
    assert det.count("joint_states_accepted") == 60
    assert det.count("refused_missing_joints") == 20
    assert det.count("refused_stamp_order") == 20
    assert det.count("joint_states_refused") == 40
    assert det.node_state() == ("false", "false", "false")
    assert True not in det.states["touchdown"]
    # The refusals left the detector intact: the next valid load is acted upon.
    det.feed(t, 0.1, [-0.3, 0.9, 0.15, -0.04])
    det.wait(lambda: det.states["touchdown"][-1:] == [True], "no touchdown after the refusals")
    assert det.count("joint_states_accepted") == 80
    assert det.proc.poll() is None


def test_future_stamps_repeated_names_and_impossible_values_decide_nothing(detector):
    """Each is refused for its reason, and none of them moves the detector: the valid
    samples after a far-future stamp are taken, and a real landing is still seen."""
    det = detector
    det.wait_connected()
    t = det.feed(time.time() - 10.0, 0.2, FLIGHT)  # 40, stamped 10 s ago (wall clock node)
    landing = [-0.3, 0.9, 0.15, -0.04]
    det.feed(t + 1e6, 0.005, landing)  # one sample 10^6 s ahead of the node's clock
    det.feed(t, 0.05, [*landing, 0.9], names=[*JOINT_NAMES, "left_hip"])
    det.feed(t, 0.05, [1e30, 0.9, 0.15, -0.04])
    det.feed(t, 0.05, [1e308, 0.9, 0.15, -0.04])
    det.feed(t, 0.05, landing, positions=[math.inf, 0.0, 0.0, 0.0])
    det.feed(t, 0.05, landing, positions=[0.0, 0.0])
    assert det.count("refused_stamp_future") == 1
    assert det.count("refused_duplicate_joints") == 10
    assert det.count("refused_effort_range") == 20
    assert det.count("refused_position_range") == 10
    assert det.count("refused_position_count") == 10
    assert det.count("joint_states_accepted") == 40
    assert det.node_state() == ("false", "false", "false")
    # the stamps after the outlier (not after it: it was never accepted) are taken
    t = det.feed(t, 0.1, FLIGHT)
    assert det.count("joint_states_accepted") == 60
    det.feed(t, 0.1, landing)
    det.wait(lambda: det.states["touchdown"][-1:] == [True], "the real landing was missed")
    assert det.proc.poll() is None


def test_each_accepted_sample_gets_a_stamped_verdict(detector):
    """touchdown/state answers every accepted joint_states with its stamp and the state after
    it (the level controller's wait_for_detector waits on it); refused ones get none."""
    det = detector
    det.wait_connected()
    t = det.feed(20.0, 0.2, FLIGHT)
    det.feed(t, 0.05, [math.nan, 0.0, 0.0, 0.0])  # refused: no verdict
    t = det.feed(t + 0.05, 0.1, [-0.3, 0.9, 0.15, -0.04])  # the left leg lands
    det.wait(lambda: len(det.verdicts) >= det.count("joint_states_accepted") == 60,
             "a verdict for every accepted sample")
    stamps = [round(s, 6) for s, _ in det.verdicts]
    expected = [round(20.0 + k / 200.0, 6) for k in range(40)] + [
        round(20.25 + k / 200.0, 6) for k in range(20)]
    assert stamps == expected
    flags = [v for _, v in det.verdicts]
    first = flags.index(1.0)  # landed: touchdown from then on, not before the load
    assert set(flags[:first]) == {0.0} and set(flags[first:]) == {1.0}
    assert stamps[first] >= 20.25 - 1e-9 and det.states["touchdown"][-1] is True


@pytest.mark.parametrize("executor", ["single", "bogus"])
def test_executor_parameter(ros_env, tmp_path, executor):
    """Every node takes `executor`: single runs it on rclpy's SingleThreadedExecutor, an
    unknown one stops start-up naming the parameter and the choices."""
    proc = start("rlg_nodes.touchdown_detector", ros_env, tmp_path, "touchdown_detector",
                 overrides={"executor": executor, "diagnostics_period_s": 0.1})
    if executor == "bogus":
        assert proc.wait(DEADLINE_S) == 2
        log = (tmp_path / "touchdown_detector.log").read_text()
        assert "executor = 'bogus'" in log and "one of events, single" in log
        return
    client = Client(ros_env)
    try:
        det = Detector(client, proc)
        det.wait(lambda: det.states["touchdown"] == [False], "no initial touchdown state")
        det.wait_connected()
        t = det.feed(0.0, 0.2, [0.0] * 4)
        det.feed(t, 0.1, [-0.6, 0.0, 0.0, 0.0])  # the left hip takes load
        det.wait(lambda: det.states["touchdown"][-1:] == [True], "no touchdown")
        assert "ready (single executor)" in (tmp_path / "touchdown_detector.log").read_text()
    finally:
        client.close()
        assert stop(proc) == 0


def test_a_running_node_writes_its_stacks_on_sigusr1_and_runs_on(ros_env, tmp_path):
    """What stop_nodes asks of a node before it SIGKILLs it: every thread's Python stack in
    the node's log (faulthandler, from run_node), and the node unharmed by the asking."""
    import signal

    from rlg_nodes.ros.ros_util import DUMP_STACKS_SIGNAL

    proc = start("rlg_nodes.touchdown_detector", ros_env, tmp_path, "touchdown_detector")
    log = tmp_path / "touchdown_detector.log"
    try:
        deadline = time.monotonic() + DEADLINE_S
        while "]: ready (" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        assert DUMP_STACKS_SIGNAL == signal.SIGUSR1
        proc.send_signal(DUMP_STACKS_SIGNAL)
        while "most recent call first" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        text = log.read_text()
        assert "Current thread" in text and "spin_guarded" in text  # where the main one is
        time.sleep(0.3)
        assert proc.poll() is None  # it runs on
    finally:
        assert stop(proc) == 0
