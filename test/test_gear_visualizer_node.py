"""gear_visualizer as a process: its transform tree and markers are the forward kinematics of
what it is fed, with and without the simulator's truth; bad input and bad parameters are
refused and it draws on.

The node takes only the newest message of each topic (best effort, depth 1) at its next
tick, so the tests publish a state again and again until the node's output shows
that state's stamp.
"""

from __future__ import annotations

import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
import yourdfpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TransformStamped, WrenchStamped
from nodeproc import Client, start, stop
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, String
from visualization_msgs.msg import Marker, MarkerArray

from rlg_nodes.gear_visualizer import DESCRIPTION_QOS, MARKERS_QOS, TRANSFORMS_QOS
from rlg_sim import load_params
from rlg_sim.model.gear_geometry import link_poses
from rlg_sim.model.plant import Plant
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.model.terrain import terrain_from_params
from rlg_sim.model.tilt_filter import quaternion_from_roll_pitch
from rlg_sim.views.scene import FRAME_PARENTS, WORLD, contact_forces, resting_base

#: Generous: process start-up and DDS discovery take seconds on a loaded machine.
DEADLINE_S = 60.0
PARAMS = load_params()
POSTURE = Plant(PARAMS).posture_angles()
#: joint angles (leg, joint) [rad]: the descent posture, the right leg a little longer
Q = np.array([POSTURE, POSTURE + [-0.15, 0.2]])


def _matrix(t, r) -> np.ndarray:
    x, y, z, w = r
    out = np.eye(4)
    out[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    out[:3, 3] = t
    return out


def _stamp(t: float) -> Time:
    return Time(sec=int(t), nanosec=int(round((t - int(t)) * 1e9)))


class Viewer:
    """The test's side: publishers of the node's inputs, its outputs as they come."""

    def __init__(self, client: Client, proc) -> None:
        self.client, self.proc = client, proc
        node = client.node
        self.transforms: dict[str, TransformStamped] = {}
        self.markers: dict[tuple[str, int], Marker] = {}
        self.diag: dict[str, str] = {}
        node.create_subscription(TransformStamped, "gear/transforms",
                                 lambda m: self.transforms.__setitem__(m.child_frame_id, m),
                                 TRANSFORMS_QOS)
        node.create_subscription(MarkerArray, "gear/markers", self._on_markers, MARKERS_QOS)
        node.create_subscription(DiagnosticArray, "diagnostics", self._on_diag, 10)
        self.pub_js = node.create_publisher(JointState, "joint_states", 10)
        self.pub_imu = node.create_publisher(Imu, "imu/data", 10)
        self.pub_pose = node.create_publisher(PoseStamped, "sim/base_pose", 10)
        self.pub_roll = node.create_publisher(Float64, "sim/roll", 10)
        self.pub_contact = [node.create_publisher(WrenchStamped, f"sim/contact/{leg}", 10)
                            for leg in ("left", "right")]

    def _on_markers(self, msg: MarkerArray) -> None:
        for m in msg.markers:
            self.markers[(m.ns, m.id)] = m

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == "gear_visualizer":
                self.diag = {kv.key: kv.value for kv in st.values}

    def wait(self, cond, what: str, publish=None) -> None:
        def step() -> bool:
            if publish is not None:
                publish()
            return cond()

        assert self.client.spin_until(step, DEADLINE_S), (
            f"{what} within {DEADLINE_S} s; node alive: {self.proc.poll() is None}; "
            f"diagnostics {self.diag}; transforms {sorted(self.transforms)}")

    def joint_states(self, t: float, q=Q, names=JOINT_NAMES) -> JointState:
        msg = JointState(name=list(names), position=[float(v) for v in np.ravel(q)])
        msg.header.stamp = _stamp(t)
        return msg

    def imu(self, t: float, roll: float) -> Imu:
        msg = Imu()
        msg.header.stamp, msg.header.frame_id = _stamp(t), "imu_link"
        o = msg.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quaternion_from_roll_pitch(roll, 0.0))
        return msg

    def pose(self, t: float, y: float, z: float, roll: float, frame: str = WORLD
             ) -> PoseStamped:
        msg = PoseStamped()
        msg.header.stamp, msg.header.frame_id = _stamp(t), frame
        msg.pose.position.y, msg.pose.position.z = y, z
        msg.pose.orientation.x, msg.pose.orientation.w = math.sin(roll / 2), math.cos(roll / 2)
        return msg

    def at(self, stamp: float) -> bool:
        """Every edge of the tree received, the leg edges stamped `stamp`."""
        return set(self.transforms) == set(FRAME_PARENTS) and all(
            abs(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec - stamp) < 1e-9
            for c, m in self.transforms.items() if FRAME_PARENTS[c] != WORLD)

    def world_poses(self) -> dict[str, np.ndarray]:
        """The frames' poses in world, composed along the received tree."""
        world = {WORLD: np.eye(4)}
        for child, parent in FRAME_PARENTS.items():  # tree order: parents first
            tr = self.transforms[child].transform
            assert self.transforms[child].header.frame_id == parent
            world[child] = world[parent] @ _matrix(
                (tr.translation.x, tr.translation.y, tr.translation.z),
                (tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w))
        return world

    def count(self, key: str) -> int:
        return int(self.diag.get(key, "0"))


@pytest.fixture
def viewer(ros_env, tmp_path):
    proc = start("rlg_nodes.gear_visualizer", ros_env, tmp_path, "gear_visualizer",
                 overrides={"rate_hz": 50.0, "diagnostics_period_s": 0.2})
    client = Client(ros_env)
    try:
        yield Viewer(client, proc)
    finally:
        client.close()
        assert stop(proc) == 0, (tmp_path / "gear_visualizer.log").read_text()


def _check_tree(viewer: Viewer, base_xy, roll, q) -> dict[str, np.ndarray]:
    world = viewer.world_poses()
    for frame, (pos, rot) in link_poses(PARAMS, base_xy, roll, q).items():
        np.testing.assert_allclose(world[frame], _matrix(pos, rot), atol=1e-9, err_msg=frame)
    np.testing.assert_allclose(world["imu_link"], world["base_link"], atol=1e-12)
    return world


def test_the_prototype_stands_on_its_lowest_foot_rolled_by_the_imu(viewer):
    roll = 0.1
    send = lambda: (viewer.pub_js.publish(viewer.joint_states(3.5)),  # noqa: E731
                    viewer.pub_imu.publish(viewer.imu(3.5, roll)))
    viewer.wait(lambda: viewer.at(3.5) and viewer.markers.get(("roll", 0)) is not None
                and "estimated +5.73" in viewer.markers[("roll", 0)].text,
                "a tick drawing the joint_states and imu/data sent", send)
    world = _check_tree(viewer, resting_base(PARAMS, roll, Q), roll, Q)
    # a display gives way to the loop: the nice value of each of its threads (rclpy's and
    # the DDS's as well as the main one) is the file's niceness above ours
    tasks = sorted(Path(f"/proc/{viewer.proc.pid}/task").iterdir())
    assert len(tasks) > 1  # (the DDS runs threads of its own)
    for task in tasks:
        fields = (task / "stat").read_text().rsplit(")", 1)[1].split()
        assert int(fields[16]) == min(os.nice(0) + 10, 19), task
    feet_z = [world[f"{leg}_foot"][2, 3] for leg in ("left", "right")]
    assert min(feet_z) == pytest.approx(0.0, abs=1e-9) and max(feet_z) > 1e-3
    # no base pose measured: world -> base_link carries the joint_states stamp too
    assert viewer.transforms["base_link"].header.stamp == _stamp(3.5)
    m = viewer.markers
    assert {ns for ns, _ in m} == {"base", "links", "joints", "feet", "ground", "roll_lines",
                                   "roll"}
    assert all(x.header.frame_id == WORLD and x.action == Marker.ADD for x in m.values())
    feet = np.array([[p.x, p.y, p.z] for p in m[("feet", 0)].points])
    np.testing.assert_allclose(feet, [world[f"{leg}_foot"][:3, 3] for leg in ("left", "right")],
                               atol=1e-9)
    assert len(m[("links", 0)].points) == 8 and len(m[("joints", 0)].points) == 4
    for i in range(2):  # the prototype's ground: the plane the lower foot was put on
        line = np.array([[p.x, p.y, p.z] for p in m[("ground", i)].points])
        assert np.all(line[:, 2] == 0.0)
        assert line[:, 1].min() < feet[i, 1] < line[:, 1].max()
    line = m[("roll_lines", 0)].points
    assert math.atan2(line[1].z - line[0].z, line[1].y - line[0].y) == pytest.approx(roll)
    # robot_description: latched, so a subscriber that joins now still gets it
    got: list[str] = []
    viewer.client.node.create_subscription(String, "robot_description",
                                           lambda msg: got.append(msg.data), DESCRIPTION_QOS)
    viewer.wait(lambda: bool(got), "robot_description (transient local)")
    robot = yourdfpy.URDF.load(io.StringIO(got[0]), load_meshes=False,
                               build_collision_scene_graph=False)
    assert set(robot.link_map) == set(FRAME_PARENTS)
    assert set(robot.actuated_joint_names) == set(JOINT_NAMES)


def test_the_simulation_is_drawn_where_its_truth_puts_it(viewer):
    y, z, roll, est = 0.02, 0.25, 0.05, 0.04
    normal, friction = (12.0, 0.0), (1.5, 0.0)  # the right foot in the air

    def send() -> None:
        viewer.pub_js.publish(viewer.joint_states(2.0))
        viewer.pub_imu.publish(viewer.imu(2.0, est))
        viewer.pub_pose.publish(viewer.pose(1.995, y, z, roll))
        viewer.pub_roll.publish(Float64(data=roll))
        for i, pub in enumerate(viewer.pub_contact):
            msg = WrenchStamped()
            msg.header.stamp = _stamp(1.995)
            msg.header.frame_id = ("left_foot_ground", "right_foot_ground")[i]
            msg.wrench.force.x, msg.wrench.force.z = friction[i], normal[i]
            pub.publish(msg)

    def drawn() -> bool:
        text = viewer.markers.get(("roll", 0))
        return (viewer.at(2.0) and ("contact", 0) in viewer.markers
                and viewer.transforms["base_link"].header.stamp == _stamp(1.995)
                and text is not None and "true +2.86" in text.text
                and "estimated +2.29" in text.text)

    viewer.wait(drawn, "a tick drawing the simulator's truth", send)
    base_xy = np.array([-y, z])
    world = _check_tree(viewer, base_xy, roll, Q)
    m = viewer.markers
    left, right = m[("contact", 0)], m[("contact", 1)]
    assert left.action == Marker.ADD and right.action == Marker.DELETE
    start_, end = (np.array([p.x, p.y, p.z]) for p in left.points)
    np.testing.assert_allclose(start_, world["left_foot"][:3, 3], atol=1e-9)
    feet_planar = np.array([[-world[f][1, 3], world[f][2, 3]]
                            for f in ("left_foot", "right_foot")])
    force = contact_forces(terrain_from_params(PARAMS.terrain), feet_planar, 2.0, friction,
                           normal)[0]
    np.testing.assert_allclose(end - start_, 0.005 * force, atol=1e-9)  # the file's scale
    for i in range(2):  # the file's terrain: the 12 degree slope, rising to the left (+y)
        line = np.array([[p.x, p.y, p.z] for p in m[("ground", i)].points])
        np.testing.assert_allclose(line[:, 2], line[:, 1] * math.tan(PARAMS.terrain.slope),
                                   atol=1e-12)
    lines = [m[("roll_lines", i)].points for i in range(2)]
    for line, value in zip(lines, (est, roll), strict=True):
        assert math.atan2(line[1].z - line[0].z, line[1].y - line[0].y) == pytest.approx(value)


def _set(viewer: Viewer, name: str, value: ParameterValue):
    res = viewer.client.call(SetParameters, "gear_visualizer/set_parameters",
                             SetParameters.Request(parameters=[ParameterMsg(name=name,
                                                                            value=value)]))
    return res.results[0]


def test_bad_input_and_parameters_are_refused_and_it_draws_on(viewer):
    viewer.wait(lambda: "joint_states_taken" in viewer.diag, "the node's diagnostics")
    bad_js = [
        viewer.joint_states(1.0, names=JOINT_NAMES[:3], q=Q.ravel()[:3]),  # missing a joint
        viewer.joint_states(1.0, names=(JOINT_NAMES[0],) * 4),  # one joint four times
        viewer.joint_states(1.0, q=[math.nan, 0.0, 0.0, 0.0]),
        JointState(name=list(JOINT_NAMES), position=[0.0, 0.0]),  # two positions for four
    ]
    bad_imu = viewer.imu(1.0, 0.1)
    bad_imu.orientation.w = 3.0  # not a unit quaternion
    bad_pose = viewer.pose(1.0, 0.0, 0.3, 0.0, frame="map")
    reasons = ("missing_joints", "duplicate_joints", "position_range", "position_count",
               "orientation_norm", "frame", "non_finite")

    sent = [0]

    def send_bad() -> None:  # one at a time: the node checks the newest at each tick
        viewer.pub_js.publish(bad_js[sent[0] % len(bad_js)])
        sent[0] += 1
        viewer.pub_imu.publish(bad_imu)
        viewer.pub_pose.publish(bad_pose)
        viewer.pub_roll.publish(Float64(data=math.inf))

    viewer.wait(lambda: all(viewer.count(f"refused_{r}") > 0 for r in reasons),
                "every kind of bad message refused", send_bad)
    assert viewer.count("ticks_published") == 0 and not viewer.transforms  # nothing drawn
    assert viewer.proc.poll() is None
    # a parameter out of range, of the wrong type, read-only: refused with the reason
    res = _set(viewer, "rate_hz", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                 double_value=0.0))
    assert not res.successful and "rate_hz" in res.reason
    res = _set(viewer, "force_scale_m_per_n", ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value="big"))
    assert not res.successful
    res = _set(viewer, "config_file", ParameterValue(type=ParameterType.PARAMETER_STRING,
                                                     string_value="/tmp/other.yaml"))
    assert not res.successful
    res = _set(viewer, "rate_hz", ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                 double_value=20.0))
    assert res.successful
    # and it draws the next good state, with the new rate's timer
    viewer.wait(lambda: viewer.at(4.0) and viewer.count("ticks_published") > 0,
                "a good state drawn after the bad ones",
                lambda: viewer.pub_js.publish(viewer.joint_states(4.0)))
    _check_tree(viewer, resting_base(PARAMS, 0.0, Q), 0.0, Q)
    assert viewer.proc.poll() is None
