"""sim_plant's runtime parameters take effect when set; every other one is read-only."""

import time

import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState

from rlg_nodes.sim_plant import NODE_PARAMS, SimPlant
from rlg_sim.model.plant_arrays import JOINT_NAMES

DEADLINE_S = 60.0


@pytest.fixture
def plant(ros_env, monkeypatch):
    """A running sim_plant (as fast as the machine allows) and a node to talk to it."""
    monkeypatch.setenv("ROS_DOMAIN_ID", ros_env["ROS_DOMAIN_ID"])
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = SimPlant(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter("real_time_factor", value=0.0)])
    peer = rclpy.create_node("peer", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(peer)

    def spin_until(cond, what: str) -> None:
        deadline = time.monotonic() + DEADLINE_S
        while not cond() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert cond(), f"not within {DEADLINE_S:g} s: {what}"

    yield node, peer, spin_until
    executor.shutdown()
    node.destroy_node()
    peer.destroy_node()
    rclpy.shutdown(context=ctx)


def _set(peer, spin_until, name: str, value: float):
    client = peer.create_client(SetParameters, "sim_plant/set_parameters")
    spin_until(client.service_is_ready, "sim_plant/set_parameters")
    msg = ParameterMsg(name=name, value=ParameterValue(
        type=ParameterType.PARAMETER_DOUBLE, double_value=value))
    future = client.call_async(SetParameters.Request(parameters=[msg]))
    spin_until(future.done, f"an answer to setting {name}")
    return future.result().results[0]


def test_real_time_factor_sets_the_pace_of_the_wall_timer(plant):
    node, peer, spin_until = plant
    period_per_rtf = node.params.control_dt * node.steps_per_tick  # wall s at 1x
    assert _set(peer, spin_until, "real_time_factor", 0.5).successful
    assert node.timer.timer_period_ns == pytest.approx(period_per_rtf / 0.5 * 1e9, rel=1e-6)
    assert _set(peer, spin_until, "real_time_factor", 4.0).successful
    assert node.timer.timer_period_ns == pytest.approx(period_per_rtf / 4.0 * 1e9, rel=1e-6)
    t = node.t
    spin_until(lambda: node.t > t + 0.05, "the plant simulating on the new timer")


def test_command_timeout_takes_effect_when_set(plant):
    node, peer, spin_until = plant
    assert _set(peer, spin_until, "command_timeout_s", 2.0).successful
    pub = peer.create_publisher(JointState, "joint_commands",
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    spin_until(lambda: pub.get_subscription_count() > 0, "joint_commands matched")
    q = [float(v) for v in node.gear.plant.state.q.reshape(4)]
    n = node.answers.received
    command = JointState(name=list(JOINT_NAMES), position=q)
    command.header.stamp = Time(nanoseconds=round(node.t * 1e9)).to_msg()  # fresh
    pub.publish(command)
    spin_until(lambda: node.answers.received > n, "the command taken")
    sent = node.t
    # Held beyond the old 0.5 s, tripped after the new 2 s (sim time).
    spin_until(lambda: node.t > sent + 1.5, "1.5 s of sim time")
    assert not node.gear.sup.watchdog_tripped
    spin_until(lambda: node.t > sent + 2.1, "2.1 s of sim time")
    assert node.gear.sup.watchdog_tripped


def test_every_other_parameter_is_read_only(plant):
    node, peer, spin_until = plant
    dynamic = sorted(p.name for p in NODE_PARAMS if p.dynamic)
    assert dynamic == ["command_timeout_s", "real_time_factor"]
    before = node.get_parameter("imu_rate_hz").value
    result = _set(peer, spin_until, "imu_rate_hz", 100.0)
    assert not result.successful and "read-only" in result.reason
    assert node.get_parameter("imu_rate_hz").value == before
    # The model's parameters too: the scenario is built once.
    result = _set(peer, spin_until, "ground.stiffness_n_m", 100.0)
    assert not result.successful


def test_the_imu_and_servos_are_built_from_the_files_sections(ros_env, monkeypatch, tmp_path):
    """As rlg sim builds it: chip range and rate from imu_node, not the defaults."""
    import yaml

    from rlg_sim.params.config import default_config_path

    config = yaml.safe_load(default_config_path().read_text())
    config["imu_node"]["ros__parameters"].update(accel_range_g=16, rate_hz=100.0)
    config["servo_bridge"]["ros__parameters"].update(lower_limits_rad=[1.3, -2.5, 1.3, -2.5],
                                                     servo_ids=[5, 6, 7, 8])
    path = tmp_path / "imu16g.yaml"
    path.write_text(yaml.safe_dump(config))
    monkeypatch.setenv("ROS_DOMAIN_ID", ros_env["ROS_DOMAIN_ID"])
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    try:
        node = SimPlant(context=ctx, parameter_overrides=[
            rclpy.parameter.Parameter("config_file", value=str(path)),
            rclpy.parameter.Parameter("autostart", value=False)])
        assert node.gear.imu.driver.accel_range_g == 16 and node.imu_rate_hz == 100.0
        # the servos are servo_bridge's, as the same file calibrates them
        assert [c.lower_rad for c in node.gear.joint_map.joints] == [1.3, -2.5, 1.3, -2.5]
        assert node.servo_cal.servo_ids == [5, 6, 7, 8]
        assert node.steps_per_tick == round(node.params.control_rate_hz / 100.0)
        node.destroy_node()
        default = SimPlant(context=ctx, parameter_overrides=[
            rclpy.parameter.Parameter("autostart", value=False)])
        assert default.gear.imu.driver.accel_range_g == 8 and default.imu_rate_hz == 200.0
        assert [c.lower_rad for c in default.gear.joint_map.joints] == [1.2, -2.6, 1.2, -2.6]
        default.destroy_node()
        with pytest.raises(Exception, match="config_file"):
            SimPlant(context=ctx, parameter_overrides=[
                rclpy.parameter.Parameter("config_file", value=str(tmp_path / "none.yaml"))])
    finally:
        rclpy.shutdown(context=ctx)
