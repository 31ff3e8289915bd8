"""A landing through the node graph recorded as a rosbag2 bag, read back and plotted."""

import json
import subprocess
import sys

import pytest
from rosbags.highlevel import AnyReader

from rlg_nodes.bags import bag_info, read_landing
from rlg_sim.config import default_config_path, read_sections

CONTRACT = {
    "imu/data_raw": "sensor_msgs/msg/Imu", "imu/data": "sensor_msgs/msg/Imu",
    "imu/roll": "std_msgs/msg/Float64", "joint_states": "sensor_msgs/msg/JointState",
    "joint_commands": "sensor_msgs/msg/JointState", "touchdown": "std_msgs/msg/Bool",
    "level_controller/state": "std_msgs/msg/Float64MultiArray",
    "sim/roll": "std_msgs/msg/Float64", "sim/base_pose": "geometry_msgs/msg/PoseStamped",
    "sim/contact/left": "geometry_msgs/msg/WrenchStamped",
    "sim/contact/right": "geometry_msgs/msg/WrenchStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, ros_env_module):
    """`rlg launch sim --out DIR`, the README's main command, on a 3 s landing."""
    out = tmp_path_factory.mktemp("graph_out")
    res = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "launch", "sim", "--out",
                          str(out), "--duration", "3", "--real-time-factor", "0.5", "--json",
                          "--log-dir", str(out / "logs")],
                         capture_output=True, text=True, timeout=300, env=ros_env_module)
    logs = "".join(f"\n--- {log.name}\n{log.read_text()[-2000:]}"
                   for log in sorted((out / "logs").glob("*.log")))
    assert res.returncode == 0, f"stdout: {res.stdout[-2000:]}\nstderr: {res.stderr}{logs}"
    summary = json.loads(res.stdout)
    return out, summary


def test_launch_out_writes_the_bag_figures_and_summary(recorded):
    out, summary = recorded
    assert summary["outcome"] == "levelled" and summary["bag"] == str(out / "bag")
    names = sorted(p.name for p in out.iterdir() if p.is_file())
    assert names == ["fig5_inclination_legs.png", "fig6_joint_angles.png",
                     "fig7_joint_torques.png", "summary.json"]
    assert json.loads((out / "summary.json").read_text()) == summary


@pytest.fixture(scope="module")
def ros_env_module(tmp_path_factory):
    import os

    from conftest import _next_domain_id

    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(_next_domain_id()),
               ROS_LOG_DIR=str(tmp_path_factory.mktemp("roslog")))
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_LOG_DIR")}
    os.environ["ROS_DOMAIN_ID"], os.environ["ROS_LOG_DIR"] = env["ROS_DOMAIN_ID"], env[
        "ROS_LOG_DIR"]
    yield env
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


def test_every_node_stopped_cleanly_and_the_bag_is_whole(recorded):
    out, summary = recorded
    bag = out / "bag"
    assert summary["exit_codes"] == {"sim_plant": 0, "touchdown_detector": 0, "level_controller": 0,
                     "bag_recorder": 0}
    assert (bag / "metadata.yaml").is_file()


def test_independent_reader_sees_the_contract_topics(recorded):
    out, summary = recorded
    bag = out / "bag"
    with AnyReader([bag]) as reader:
        types = {c.topic.lstrip("/") if c.topic != "/clock" else c.topic: c.msgtype
                 for c in reader.connections}
        counts = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        stamps = [t for _, t, _ in reader.messages(
            connections=[c for c in reader.connections if c.topic.endswith("sim/roll")])]
    for topic, msgtype in CONTRACT.items():
        assert types.get(topic) == msgtype, topic
    roll_topic = next(t for t in counts if t.endswith("sim/roll"))
    # Sim time stamps, increasing, to the landing's end; recorded from before touchdown.
    assert stamps == sorted(stamps) and stamps[-1] / 1e9 == pytest.approx(3.0, abs=0.2)
    assert stamps[0] / 1e9 < 1.6
    # Nothing lost while recording: every sample of sim/roll (sim_plant's truth_rate_hz)
    # between the first and the last one recorded. (Not against the monitor's count: under
    # a flaky-hunt's load the recorder once subscribed 0.17 s of sim time after it.)
    rate = read_sections(default_config_path())["sim_plant"]["truth_rate_hz"]
    expected = round((stamps[-1] - stamps[0]) / 1e9 * rate) + 1
    assert counts[roll_topic] >= 0.98 * expected
    assert counts[roll_topic] >= 0.9 * summary["samples"]["roll"]
    assert bag_info(bag).message_count == sum(counts.values())


def test_project_reader_finds_the_landing(recorded):
    bag = recorded[0] / "bag"
    sig = read_landing(bag)
    assert sig.first_contact_s == pytest.approx(1.66, abs=0.02)
    assert sig.touchdown_s - sig.first_contact_s < 0.05
    assert sig.roll.max() > 0.05  # the tilt onto the slope, in rad
    assert abs(sig.roll[-1]) < 0.03
    assert sig.leg_length[-1, 1] - sig.leg_length[-1, 0] > 0.03


def test_figures_from_the_recorded_bag(recorded, tmp_path):
    bag = recorded[0] / "bag"
    res = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "plot", str(bag), "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == ["fig5_inclination_legs.png", "fig6_joint_angles.png",
                    "fig7_joint_torques.png"]
    info = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "bag", "info", str(bag),
                           "--json"], capture_output=True, text=True, timeout=120)
    assert info.returncode == 0 and json.loads(info.stdout)
