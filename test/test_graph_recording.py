"""A landing through the node graph recorded as a rosbag2 bag, read back and plotted; its
/tf and /robot_description replay the gear in 3D."""

import io
import json
import math
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yourdfpy
from rosbags.highlevel import AnyReader

from rlg_nodes.bags import bag_info, read_landing, repair
from rlg_nodes.ros.robot_description import urdf_for_file
from rlg_sim import load_params
from rlg_sim.model.gear_geometry import link_poses
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.params.config import default_config_path, read_sections
from rlg_sim.views.scene import FRAME_PARENTS, WORLD

CONTRACT = {
    "imu/data_raw": "sensor_msgs/msg/Imu", "imu/data": "sensor_msgs/msg/Imu",
    "imu/roll": "std_msgs/msg/Float64", "joint_states": "sensor_msgs/msg/JointState",
    "joint_commands": "sensor_msgs/msg/JointState", "touchdown": "std_msgs/msg/Bool",
    "level_controller/state": "std_msgs/msg/Float64MultiArray",
    "sim/roll": "std_msgs/msg/Float64", "sim/base_pose": "geometry_msgs/msg/PoseStamped",
    "sim/contact/left": "geometry_msgs/msg/WrenchStamped",
    "sim/contact/right": "geometry_msgs/msg/WrenchStamped",
    "/clock": "rosgraph_msgs/msg/Clock",
    "gear/markers": "visualization_msgs/msg/MarkerArray",
    "gear/transforms": "geometry_msgs/msg/TransformStamped",
    "robot_description": "std_msgs/msg/String", "tf": "tf2_msgs/msg/TFMessage",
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
                     "fig7_joint_torques.png", "params.yaml", "summary.json"]
    assert json.loads((out / "summary.json").read_text()) == summary
    # the run's own model parameters, as rlg sim --out keeps them (rlg animate reads them)
    from rlg_sim.params.config import default_config_path
    from rlg_sim.params.params import load_params

    assert load_params(out / "params.yaml") == load_params(default_config_path())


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
                                     "gear_visualizer": 0, "bag_recorder": 0}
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


def _matrix(t, r) -> np.ndarray:
    x, y, z, w = r
    out = np.eye(4)
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    out[:3, 3] = t
    return out


def _ns(stamp) -> int:
    return stamp.sec * 10**9 + stamp.nanosec


def test_tf_is_the_forward_kinematics_of_the_recorded_state(recorded):
    """Every /tf message is one visualizer tick: the URDF's tree, each edge stamped with the
    recorded state it shows (world -> base_link: sim/base_pose; the rest: joint_states),
    and equal to the URDF's own forward kinematics (yourdfpy, on the URDF the bag carries in
    /robot_description) and to rlg_sim's (link_poses) at those states."""
    bag = recorded[0] / "bag"
    js, poses, tfs, descriptions = {}, {}, [], []
    with AnyReader([bag]) as reader:
        wanted = [c for c in reader.connections if c.topic in (
            "/joint_states", "/sim/base_pose", "/tf", "/robot_description")]
        for conn, _, raw in reader.messages(connections=wanted):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/joint_states":
                index = {n: i for i, n in enumerate(msg.name)}
                js[_ns(msg.header.stamp)] = np.array(
                    [msg.position[index[n]] for n in JOINT_NAMES]).reshape(2, 2)
            elif conn.topic == "/sim/base_pose":
                p, o = msg.pose.position, msg.pose.orientation
                roll = math.atan2(2 * (o.w * o.x + o.y * o.z), 1 - 2 * (o.x ** 2 + o.y ** 2))
                poses[_ns(msg.header.stamp)] = (np.array([-p.y, p.z]), roll, msg)
            elif conn.topic == "/tf":
                tfs.append(msg.transforms)
            else:
                descriptions.append(msg.data)
    # /robot_description: latched, recorded once, the URDF of the file the graph ran
    assert descriptions == [urdf_for_file(default_config_path())]
    robot = yourdfpy.URDF.load(io.StringIO(descriptions[0]), load_meshes=False,
                               build_collision_scene_graph=False)
    params = load_params()
    # 3 s of sim time at 0.5x real time, 30 ticks a second of wall time: about 180, but a
    # loaded machine delays the visualizer's wall-clock timer (85 under a flaky-hunt's load);
    # a tick per 0.1 s of sim time is plenty for what follows
    assert len(tfs) > 30
    checked = 0
    first_pose, last_pose = min(poses), max(poses)
    for k, transforms in enumerate(tfs):
        edges = {t.child_frame_id: t for t in transforms}
        assert len(transforms) == len(edges)
        if k in (0, len(tfs) - 1) and len(edges) < len(FRAME_PARENTS):
            # the recorder joined or stopped in the middle of a tick: part of one
            assert {c: t.header.frame_id for c, t in edges.items()}.items() \
                <= FRAME_PARENTS.items()
            continue
        assert len(edges) == len(FRAME_PARENTS)
        assert {c: t.header.frame_id for c, t in edges.items()} == FRAME_PARENTS
        base_ns = _ns(edges["base_link"].header.stamp)
        leg_ns = {_ns(t.header.stamp) for c, t in edges.items() if c != "base_link"}
        assert len(leg_ns) == 1
        leg_ns = leg_ns.pop()
        # The recorder has every state from its first: only a tick before that can miss one.
        if base_ns < first_pose:
            continue
        assert base_ns <= last_pose and base_ns in poses and leg_ns in js
        base_xy, roll, pose = poses[base_ns]
        if not checked and abs(edges["base_link"].transform.translation.z
                               - pose.pose.position.z) > 1e-6:
            # before the visualizer's first sim/base_pose (it came after a joint_states, on a
            # loaded machine) it draws the gear resting on its feet, as for the prototype
            continue
        q = js[leg_ns]
        world = {WORLD: np.eye(4)}
        robot.update_cfg(dict(zip(JOINT_NAMES, q.reshape(-1), strict=True)))
        for child, parent in FRAME_PARENTS.items():
            tr = edges[child].transform
            edge = _matrix((tr.translation.x, tr.translation.y, tr.translation.z),
                           (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w))
            if parent == WORLD:
                p, o = pose.pose.position, pose.pose.orientation
                np.testing.assert_allclose(edge, _matrix((p.x, p.y, p.z),
                                                         (o.x, o.y, o.z, o.w)), atol=1e-9)
            else:
                np.testing.assert_allclose(edge, robot.get_transform(child, parent),
                                           atol=1e-9, err_msg=child)
            world[child] = world[parent] @ edge
        for frame, (pos, rot) in link_poses(params, base_xy, roll, q).items():
            np.testing.assert_allclose(world[frame], _matrix(pos, rot), atol=1e-9)
        checked += 1
    assert checked >= 0.9 * len(tfs)
    # the gear moved: the ticks show the landing, not one state over and over
    heights = [poses[_ns(t[0].header.stamp)][0][1] for t in tfs
               if _ns(t[0].header.stamp) in poses]
    assert max(heights) - min(heights) > 0.3


def test_a_repaired_bag_keeps_the_3d_topics(recorded, tmp_path):
    """bag repair (after a crash: no metadata.yaml) rewrites /tf, /robot_description and the
    markers with the rest, and the landing reads the same."""
    bag = tmp_path / "bag"
    shutil.copytree(recorded[0] / "bag", bag)
    (bag / "metadata.yaml").unlink()
    report = repair(bag)
    before = bag_info(recorded[0] / "bag").topics
    after = bag_info(bag).topics
    for topic in ("/tf", "/robot_description", "/gear/markers", "/gear/transforms"):
        assert after[topic] == before[topic] and before[topic][1] > 0, topic
    assert report.counts["/tf"] == before["/tf"][1]
    np.testing.assert_array_equal(read_landing(bag).roll, read_landing(recorded[0] / "bag").roll)
