"""sim_plant's lockstep: the clock waits for each answer, and runs on once when none comes.

A stepped clock stands in for sim_plant's wall clock (time.monotonic), so the lockstep
timeout is exact and independent of load; a test-side controller answers the IMU samples.
"""

import time
from types import SimpleNamespace

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from rlg_nodes import sim_plant
from rlg_nodes.sim_plant import SimPlant
from rlg_sim.model.plant_arrays import JOINT_NAMES

DEADLINE_S = 60.0


@pytest.fixture
def lockstep(ros_env, monkeypatch):
    wall = SimpleNamespace(t=1000.0)
    real = {name: getattr(time, name) for name in dir(time) if not name.startswith("_")}
    monkeypatch.setattr(sim_plant, "time", SimpleNamespace(**{**real,
                                                              "monotonic": lambda: wall.t}))
    monkeypatch.setenv("ROS_DOMAIN_ID", ros_env["ROS_DOMAIN_ID"])
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    plant = SimPlant(context=ctx, parameter_overrides=[
        rclpy.parameter.Parameter(k, value=v) for k, v in (
            ("real_time_factor", 0.0), ("lockstep", True), ("lockstep_timeout_s", 2.0))])
    peer = rclpy.create_node("controller", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(plant)
    executor.add_node(peer)
    ctl = SimpleNamespace(answering=True, samples=[])
    pub = peer.create_publisher(JointState, "joint_commands",
                                QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    q = [float(v) for v in plant.gear.q_posture.reshape(4)]

    def on_imu(msg: Imu) -> None:
        ctl.samples.append(msg.header.stamp)
        if ctl.answering:
            answer = JointState(name=list(JOINT_NAMES), position=q)
            answer.header.stamp = msg.header.stamp
            pub.publish(answer)

    peer.create_subscription(Imu, "imu/data", on_imu, qos_profile_sensor_data)

    def spin_until(cond, what: str) -> None:
        deadline = time.monotonic() + DEADLINE_S
        while not cond() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert cond(), f"not within {DEADLINE_S:g} s: {what}"

    yield plant, ctl, wall, spin_until, executor
    executor.shutdown()
    plant.destroy_node()
    peer.destroy_node()
    rclpy.shutdown(context=ctx)


def _falls_silent(plant, ctl, spin_until, executor) -> float:
    """The controller stops answering: the clock holds at the unanswered sample; its time."""
    ctl.answering = False
    n = len(ctl.samples)
    spin_until(lambda: len(ctl.samples) > n, "a sample that goes unanswered")
    held = plant.t
    for _ in range(200):
        executor.spin_once(timeout_sec=0.001)
    assert plant.t == held
    return held


def test_lockstep_holds_for_each_answer_and_runs_on_after_a_timeout(lockstep):
    plant, ctl, wall, spin_until, executor = lockstep
    # Answered: the clock moves on sample after sample (its wall clock never moves).
    spin_until(lambda: plant.answers.matched > 20, "20 samples answered")
    assert plant.answers.timeouts == 0
    # Silent: the clock holds at the sample waiting for its answer.
    held = _falls_silent(plant, ctl, spin_until, executor)
    assert plant.answers.timeouts == 0
    # Past lockstep_timeout_s the clock goes on, and does not wait for every later sample.
    wall.t += 2.01
    spin_until(lambda: plant.t > held + 0.5, "0.5 s of sim time after the timeout")
    assert plant.answers.timeouts == 1
    # Answers again: lockstep again.
    ctl.answering = True
    m = plant.answers.matched
    spin_until(lambda: plant.answers.matched > m + 20, "20 more samples answered")
    _falls_silent(plant, ctl, spin_until, executor)
    assert plant.answers.timeouts == 1
