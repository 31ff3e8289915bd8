"""imu_node as a separate process on the emulated chip: topics, parameters, faults, shutdown.

The node runs in real time (its emulator on the wall clock); the tests wait for what it
publishes with a generous deadline and assert on the messages, never on how fast they came.
"""

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nodeproc import stop
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64

from rlg_sim.model.units import STANDARD_GRAVITY_M_S2

REPO = Path(__file__).resolve().parent.parent
ROLL, PITCH = 0.2, -0.1
#: For start-up, discovery and services: seconds on a loaded machine.
DEADLINE_S = 60.0


def start_node(env, tmp_path, overrides):
    """The node with config/prototype.yaml and `overrides` on top; its output goes to
    tmp_path/imu_node.log (a file: a pipe nobody reads could fill and stall the node).

    The overrides go in a second parameter file: `-p` is a wildcard override and loses to the
    node's own section of the first file."""
    extra = tmp_path / "overrides.yaml"
    extra.write_text(yaml.safe_dump({"imu_node": {"ros__parameters": overrides}}))
    with (tmp_path / "imu_node.log").open("w") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "rlg_nodes.imu_node", "--ros-args", "--params-file",
             str(REPO / "config" / "prototype.yaml"), "--params-file", str(extra)],
            env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)


@pytest.fixture
def client(ros_env):
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    node = rclpy.create_node("imu_node_test", context=ctx)
    node.executor_for_test = SingleThreadedExecutor(context=ctx)
    node.executor_for_test.add_node(node)
    yield node
    node.executor_for_test.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def spin_until(node, done, timeout_s=DEADLINE_S):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not done():
        node.executor_for_test.spin_once(timeout_sec=0.05)
    return done()


def set_param(node, name, value):
    cli = node.create_client(SetParameters, "/imu_node/set_parameters")
    assert cli.wait_for_service(timeout_sec=DEADLINE_S)
    if isinstance(value, float):
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    fut = cli.call_async(SetParameters.Request(parameters=[ParameterMsg(name=name, value=pv)]))
    assert spin_until(node, fut.done)
    node.destroy_client(cli)
    return fut.result().results[0]


def get_param(node, name):
    cli = node.create_client(GetParameters, "/imu_node/get_parameters")
    assert cli.wait_for_service(timeout_sec=DEADLINE_S)
    fut = cli.call_async(GetParameters.Request(names=[name]))
    assert spin_until(node, fut.done)
    node.destroy_client(cli)
    return fut.result().values[0]


def test_node_publishes_correct_imu_data_refuses_bad_parameters_and_survives_faults(
        ros_env, client, tmp_path):
    proc = start_node(ros_env, tmp_path, {
        "device": "emulated", "emulated_roll_rad": ROLL, "emulated_pitch_rad": PITCH,
        "calibration_samples": 100, "diagnostics_period_s": 0.5,
        # the board sits with its y axis forward: the node must rotate into base axes
        "mount_forward_axis": "+y", "mount_up_axis": "+z"})
    try:
        data, raw, rolls, diags = [], [], [], []
        client.create_subscription(Imu, "imu/data", data.append, qos_profile_sensor_data)
        client.create_subscription(Imu, "imu/data_raw", raw.append, qos_profile_sensor_data)
        client.create_subscription(Float64, "imu/roll", rolls.append, qos_profile_sensor_data)
        client.create_subscription(DiagnosticArray, "diagnostics", diags.append, 10)
        assert spin_until(client, lambda: len(data) >= 50 and raw and rolls and diags), (
            proc.poll(), len(data))

        m = data[-1]
        assert m.header.frame_id == "imu_link"
        q = m.orientation
        roll = math.atan2(2 * (q.w * q.x + q.y * q.z), 1 - 2 * (q.x ** 2 + q.y ** 2))
        pitch = math.asin(2 * (q.w * q.y - q.z * q.x))
        assert roll == pytest.approx(ROLL, abs=0.01)
        assert pitch == pytest.approx(PITCH, abs=0.01)
        assert 0 < m.orientation_covariance[0] < 1e-3
        assert m.orientation_covariance[8] >= 1e5  # yaw unobservable
        g = STANDARD_GRAVITY_M_S2  # the node's emulated chip rests under standard gravity
        a = m.linear_acceleration
        assert (a.x, a.y, a.z) == pytest.approx(
            (-g * math.sin(PITCH), g * math.sin(ROLL) * math.cos(PITCH),
             g * math.cos(ROLL) * math.cos(PITCH)), abs=0.2)
        assert abs(m.angular_velocity.x) < 0.01  # calibrated gyro at rest
        assert rolls[-1].data == pytest.approx(ROLL, abs=0.01)
        r = raw[-1]
        assert r.orientation_covariance[0] == -1.0
        assert r.linear_acceleration_covariance[0] > 0
        assert r.angular_velocity_covariance[4] > 0

        def diag_values(k=-1):
            return {kv.key: kv.value for kv in diags[k].status[0].values} if diags else {}

        def window_published():
            """Samples published in the last diagnostics window (after calibration)."""
            if len(diags) < 2:
                return 0
            return int(diag_values(-1)["published"]) - int(diag_values(-2)["published"])

        # a full diagnostics window after calibration, with samples published in it
        diags.clear()
        assert spin_until(client, lambda: window_published() > 0)
        values = diag_values()
        assert values["sensor_present"] == "true" and values["calibration"] == "done"
        assert float(values["achieved_rate_hz"]) > 0
        assert 15 < float(values["temperature_c"]) < 35

        # bad values are refused with a reason; the node keeps the old ones and keeps running
        res = set_param(client, "rate_hz", 5000.0)
        assert not res.successful and "rate_hz" in res.reason
        res = set_param(client, "accel_range_g", 3)
        assert not res.successful and "2, 4, 8, 16" in res.reason
        assert get_param(client, "accel_range_g").integer_value == 8
        res = set_param(client, "gyro_range_dps", 1000)
        assert res.successful

        # injected bus errors are counted and retried ...
        assert diag_values()["transfer_errors"] == "0"
        assert set_param(client, "emulated_error_rate", 0.3).successful
        assert spin_until(client, lambda: int(diag_values()["transfer_errors"]) > 0
                          and int(diag_values()["retries"]) > 0), diag_values()
        # ... and do not stop the data: 50 more samples after the errors were counted
        n = len(data)
        assert spin_until(client, lambda: len(data) > n + 50), (proc.poll(), len(data) - n)
        assert proc.poll() is None
    finally:
        code = stop(proc)
    assert code == 0, (tmp_path / "imu_node.log").read_text()


def test_bad_start_parameter_stops_the_node_with_a_reason(ros_env, tmp_path):
    proc = start_node(ros_env, tmp_path, {"device": "emulated", "accel_range_g": 3})
    try:
        proc.wait(timeout=DEADLINE_S)
    finally:
        stop(proc)
    assert proc.returncode == 2
    assert "accel_range_g" in (tmp_path / "imu_node.log").read_text()
