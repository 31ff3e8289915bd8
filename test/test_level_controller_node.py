"""level_controller as a process: posture before touchdown, levelling after, stale IMU, params."""

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nodeproc import Client, start, stop
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool

from rlg_nodes.touchdown_detector import LATCHED_QOS
from rlg_sim import load_params
from rlg_sim.model.leg import inverse_kinematics
from rlg_sim.model.tilt_filter import quaternion_from_roll_pitch

P = load_params()


@pytest.fixture
def graph(ros_env, tmp_path):
    proc = start("rlg_nodes.level_controller", ros_env, tmp_path, "level_controller")
    client = Client(ros_env)
    commands = []
    client.node.create_subscription(JointState, "joint_commands",
                                    lambda m: commands.append(list(m.position)), 10)
    imu = client.node.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
    touchdown = client.node.create_publisher(Bool, "touchdown", LATCHED_QOS)
    # Up and connected: the timer's posture arrives, and our samples reach the node.
    assert client.spin_until(lambda: len(commands) > 3 and imu.get_subscription_count() > 0
                             and touchdown.get_subscription_count() > 0, 60)
    yield proc, client, commands, imu, touchdown
    client.close()
    assert stop(proc) == 0


def _imu(pub, roll):
    msg = Imu()
    msg.orientation.x, msg.orientation.y, msg.orientation.z, msg.orientation.w = \
        quaternion_from_roll_pitch(roll, 0.0)
    pub.publish(msg)


def _feed_until(client, pub, roll, cond, timeout_s=60.0) -> bool:
    """Samples every 5 ms until cond() holds (False after timeout_s of wall time)."""
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        _imu(pub, roll)
        client.spin_for(0.005)
    return cond()


def test_holds_posture_then_levels_after_touchdown(graph):
    proc, client, commands, imu, touchdown = graph
    t1, t2 = inverse_kinematics(P.foot_x, P.foot_y, P.leg)
    posture = [float(t1), float(t2)] * 2
    # Before touchdown a tilt changes nothing: the descent posture is held, sample after sample.
    n = len(commands)
    assert _feed_until(client, imu, math.radians(5.0), lambda: len(commands) > n + 30)
    for command in commands[n:]:
        assert command == pytest.approx(posture, abs=1e-9)
    touchdown.publish(Bool(data=True))
    assert _feed_until(client, imu, math.radians(5.0),
                       lambda: abs(commands[-1][0] - posture[0]) > 0.01)
    # Right side down: the left leg shortens (theta1 up), the right lengthens.
    left_hip, right_hip = commands[-1][0], commands[-1][2]
    assert left_hip > posture[0] + 0.01 and right_hip < posture[2] - 0.01
    assert proc.poll() is None


def test_each_imu_sample_is_answered_with_its_stamp(ros_env, tmp_path):
    proc = start("rlg_nodes.level_controller", ros_env, tmp_path, "level_controller")
    client = Client(ros_env)
    try:
        stamps = []
        client.node.create_subscription(
            JointState, "joint_commands",
            lambda m: stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec), 50)
        imu = client.node.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        touchdown = client.node.create_publisher(Bool, "touchdown", LATCHED_QOS)
        # The timer's posture (no IMU yet), and our samples reach the node.
        assert client.spin_until(lambda: len(stamps) > 3 and imu.get_subscription_count() > 0
                                 and touchdown.get_subscription_count() > 0, 60)
        sent = []
        for phase in range(2):  # before and after touchdown
            if phase:
                touchdown.publish(Bool(data=True))
            for _ in range(100):
                msg = Imu()
                msg.orientation.w = 1.0
                t = 100.0 + 0.005 * len(sent)  # sample stamps, far from the wall clock's
                msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), round(t % 1 * 1e9)
                imu.publish(msg)
                sent.append(round(t, 6))
                # Paced by the answers (a loaded machine would otherwise overflow the node's
                # 5-sample sensor queue); a lost sample only costs the wait.
                client.spin_until(lambda t=t: stamps and round(stamps[-1], 6) == round(t, 6), 5)
        answered = [round(t, 6) for t in stamps if t < 1000.0]
        # One command per sample, in order (loopback best-effort may drop one or two).
        assert len(answered) >= 0.97 * len(sent)
        assert answered == sorted(answered) and set(answered) <= set(sent)
        assert proc.poll() is None
    finally:
        client.close()
        assert stop(proc) == 0


def test_one_far_future_sample_does_not_lock_out_the_valid_ones(ros_env, tmp_path):
    """A sample stamped 10^6 s ahead of the node's clock is refused by itself; the valid
    samples after it are each answered (not refused as "before the previous")."""
    proc = start("rlg_nodes.level_controller", ros_env, tmp_path, "level_controller")
    client = Client(ros_env)
    try:
        stamps, diag = [], []
        client.node.create_subscription(
            JointState, "joint_commands",
            lambda m: stamps.append(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec), 50)
        client.node.create_subscription(DiagnosticArray, "diagnostics", lambda m: diag.extend(
            {kv.key: kv.value for kv in st.values} for st in m.status
            if st.name == "level_controller"), 10)
        imu = client.node.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        touchdown = client.node.create_publisher(Bool, "touchdown", LATCHED_QOS)
        assert client.spin_until(lambda: len(stamps) > 3 and imu.get_subscription_count() > 0
                                 and touchdown.get_subscription_count() > 0, 60)
        touchdown.publish(Bool(data=True))
        t0 = 1000.0  # sample stamps, far behind the node's clock (the system's)

        def sample(t: float) -> None:
            msg = Imu()
            msg.orientation.w = 1.0
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(t * 1e9), 10**9)
            imu.publish(msg)

        sample(t0)
        assert client.spin_until(lambda: stamps and abs(stamps[-1] - t0) < 1e-6, 10)
        sample(time.time() + 1e6)  # 10^6 s ahead of the node's clock
        sent = []
        for k in range(1, 201):
            t = t0 + 0.005 * k
            sample(t)
            sent.append(round(t, 6))
            client.spin_until(lambda t=t: stamps and abs(stamps[-1] - t) < 1e-6, 5)
        answered = {round(t, 6) for t in stamps} & set(sent)
        assert len(answered) >= 0.97 * len(sent), "valid samples locked out"
        assert not any(t > time.time() + 1e5 for t in stamps), "the outlier was acted on"
        assert client.spin_until(lambda: diag and int(diag[-1]["imu_refused"]) == 1, 60)
        assert proc.poll() is None
    finally:
        client.close()
        assert stop(proc) == 0


def test_stale_imu_stops_the_commands(graph):
    proc, client, commands, imu, touchdown = graph
    status = []  # (commands received by then, level_controller's diagnostics message)
    client.node.create_subscription(DiagnosticArray, "diagnostics", lambda m: status.extend(
        (len(commands), st.message) for st in m.status if st.name == "level_controller"), 10)
    touchdown.publish(Bool(data=True))
    # Levelling on the samples (its diagnostics say so), each answered with a command.
    assert _feed_until(client, imu, 0.0, lambda: status and status[-1][1] == "levelling")
    n = len(commands)
    assert _feed_until(client, imu, 0.0, lambda: len(commands) > n + 20)
    n = len(commands)
    # No imu/data: wait until the node, whose timer keeps running, reports it stale.
    seen = len(status)
    assert client.spin_until(lambda: any("stale" in m for _, m in status[seen:]), 60)
    # Only what was queued when the samples stopped may still come: at most the node's
    # sensor-data queue (5 samples) and our joint_commands queue (10 commands).
    stopped = len(commands)
    assert stopped - n <= 15
    # A further report, still stale, and nothing more was built on old data in between.
    seen = len(status)
    assert client.spin_until(lambda: len(status) > seen, 60)
    assert "stale" in status[-1][1] and len(commands) == stopped
    assert _feed_until(client, imu, 0.0, lambda: len(commands) > stopped)  # fresh data: resumes
    # The enable service switches it off and on.
    assert client.call(SetBool, "level_controller/enable", SetBool.Request(data=False)).success


def test_bad_gain_is_refused_and_the_node_keeps_running(graph):
    proc, client, commands, imu, touchdown = graph
    bad = ParameterMsg(name="level_controller.kp_m_per_rad", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0))
    res = client.call(SetParameters, "level_controller/set_parameters",
                      SetParameters.Request(parameters=[bad]))
    assert not res.results[0].successful and "kp_m_per_rad" in res.results[0].reason
    good = ParameterMsg(name="level_controller.kp_m_per_rad", value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=0.2))
    res = client.call(SetParameters, "level_controller/set_parameters",
                      SetParameters.Request(parameters=[good]))
    assert res.results[0].successful
    assert client.spin_until(lambda: len(commands) > 3, 10) and proc.poll() is None


def test_pi_rate_load_law_acts_on_the_gyro_and_the_hip_loads(ros_env, tmp_path):
    """The node runs the file's second law: rate and hip-load terms, as rlg sim's."""
    proc = start("rlg_nodes.level_controller", ros_env, tmp_path, "level_controller",
                 overrides={"level_controller.law": "pi_rate_load"})
    client = Client(ros_env)
    try:
        commands, status = [], []
        node = client.node
        node.create_subscription(JointState, "joint_commands",
                                 lambda m: commands.append(list(m.position)), 10)
        node.create_subscription(DiagnosticArray, "diagnostics", lambda m: status.extend(
            {kv.key: kv.value for kv in st.values} for st in m.status
            if st.name == "level_controller"), 10)
        imu = node.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        js = node.create_publisher(JointState, "joint_states", qos_profile_sensor_data)
        touchdown = node.create_publisher(Bool, "touchdown", LATCHED_QOS)
        assert client.spin_until(lambda: len(commands) > 3 and imu.get_subscription_count() > 0
                                 and js.get_subscription_count() > 0
                                 and touchdown.get_subscription_count() > 0, 60)
        t1, _ = inverse_kinematics(P.foot_x, P.foot_y, P.leg)
        touchdown.publish(Bool(data=True))
        sent = [0]  # samples so far: their stamps are 5 ms apart (the law's time step)

        def level_with(rate, hips):
            """Feed level samples with this gyro rate and these hip efforts until the left
            hip command settles; returns its change from the posture [rad]."""
            n = len(commands)

            def feed():
                state = JointState(name=["left_hip", "left_knee", "right_hip", "right_knee"],
                                   position=[0.0] * 4, effort=[hips[0], 0.0, hips[1], 0.0])
                js.publish(state)
                msg = Imu()
                msg.orientation.w = 1.0
                msg.angular_velocity.x = rate
                sent[0] += 1
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(5_000_000 * sent[0],
                                                                        10**9)
                imu.publish(msg)
                client.spin_for(0.005)
                return len(commands) > n + 40

            deadline = time.monotonic() + 60.0
            while not feed() and time.monotonic() < deadline:
                pass
            return commands[-1][0] - float(t1)

        # Level and still: nothing to do. Rolling right side down at 1 rad/s: the rate term
        # (0.01 m per rad/s) shortens the left leg at once (theta1 up), with no roll yet.
        assert abs(level_with(0.0, (-0.45, -0.45))) < 1e-3
        assert level_with(1.0, (-0.45, -0.45)) > 0.01
        # The left hip carrying more (more negative effort): the left leg shortens too.
        assert level_with(0.0, (-0.9, -0.45)) > 0.005
        # A joint_states with a name twice is refused, counted, and the node runs on.
        js.publish(JointState(name=["left_hip", "left_hip", "right_hip", "right_knee"],
                              position=[0.0] * 4, effort=[0.0] * 4))
        assert client.spin_until(lambda: status and int(status[-1]["joint_states_refused"]) >= 1,
                                 60)
        assert proc.poll() is None
    finally:
        client.close()
        assert stop(proc) == 0


def test_waiting_for_the_detector_holds_each_answer_until_its_verdict(ros_env, tmp_path):
    """wait_for_detector (rlg launch sim in lockstep): a sample is answered only once the
    detector's touchdown/state has reached its time, so touchdown cannot arrive late; a
    silent detector costs detector_timeout_s (wall) and is counted."""
    from std_msgs.msg import Float64MultiArray

    from rlg_nodes.touchdown_detector import STATE_QOS

    proc = start("rlg_nodes.level_controller", ros_env, tmp_path, "level_controller",
                 # the timeout long enough that the held sample is seen held (diagnostics at
                 # 1 Hz) before it could expire
                 overrides={"wait_for_detector": True, "detector_timeout_s": 5.0,
                            # wall time here: a held sample must not go stale meanwhile
                            "imu_timeout_s": 10.0})
    client = Client(ros_env)
    try:
        stamps, diag = [], []
        client.node.create_subscription(
            JointState, "joint_commands",
            lambda m: stamps.append(round(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec,
                                          6)), 50)
        client.node.create_subscription(DiagnosticArray, "diagnostics", lambda m: diag.extend(
            {kv.key: kv.value for kv in st.values} for st in m.status
            if st.name == "level_controller"), 10)
        imu = client.node.create_publisher(Imu, "imu/data", qos_profile_sensor_data)
        state = client.node.create_publisher(Float64MultiArray, "touchdown/state", STATE_QOS)
        assert client.spin_until(lambda: stamps and diag and imu.get_subscription_count() > 0
                                 and state.get_subscription_count() > 0, 60)

        def sample(t):
            msg = Imu()
            msg.orientation.w = 1.0
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), round(t % 1 * 1e9)
            imu.publish(msg)

        sample(100.0)
        # received and held (its diagnostics count the wait), not answered
        assert client.spin_until(lambda: diag and int(diag[-1]["detector_waits"]) >= 1, 60)
        assert 100.0 not in stamps and diag[-1]["active"] == "False"
        # the detector's verdict for that time: touchdown; the sample is answered, levelling
        state.publish(Float64MultiArray(data=[100.0, 0.0, 1.0, 1.0, 0.0]))
        assert client.spin_until(lambda: 100.0 in stamps, 60)
        assert client.spin_until(lambda: diag[-1]["active"] == "True", 60)
        assert int(diag[-1]["detector_timeouts"]) == 0
        # a silent detector: the next sample is answered after detector_timeout_s, counted
        sample(100.005)
        assert client.spin_until(lambda: 100.005 in stamps, 60)
        assert client.spin_until(lambda: int(diag[-1]["detector_timeouts"]) == 1, 60)
        # a malformed verdict is refused and changes nothing
        state.publish(Float64MultiArray(data=[100.01, 0.0]))
        sample(100.01)
        assert client.spin_until(lambda: int(diag[-1]["detector_timeouts"]) == 2, 60)
        assert proc.poll() is None
    finally:
        client.close()
        assert stop(proc) == 0
