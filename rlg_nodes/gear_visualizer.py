"""gear_visualizer: the gear for RViz and Foxglove, from the topics of either profile.

Subscribes (best effort, depth 1, serialized, on a second node ``gear_visualizer_inputs``
that no executor spins: DDS keeps the newest sample of each topic and the timer takes,
decodes, checks and draws it, so the plant's 200-1000 Hz topics never wake this process;
its first version, woken by each message, slowed the free-running 500 Hz loop on a busy
machine):
  - ``joint_states`` (sensor_msgs/JointState): the four joint angles [rad];
  - ``imu/data`` (sensor_msgs/Imu): the estimated base roll [rad] from its orientation;
  - when present (sim_plant publishes them): ``sim/base_pose`` (geometry_msgs/PoseStamped in
    ``world``, REP 103: the base's true position and roll), ``sim/roll`` (std_msgs/Float64,
    the true roll [rad]), ``sim/contact/left``, ``sim/contact/right``
    (geometry_msgs/WrenchStamped, force.x the friction along the ground, force.z the normal
    force [N], in the ground frame under that foot).
The gear's geometry and its terrain come from ``config_file`` (the parameter file the launch
profiles run: its model and terrain, servo_bridge's joint limits), read as `rlg sim` and
`rlg urdf` read it. It publishes:
  - ``robot_description`` (std_msgs/String, reliable, transient local, depth 1): the URDF of
    `rlg urdf` for that file, once at start-up (late subscribers get it);
  - ``gear/markers`` (visualization_msgs/MarkerArray, frame ``world``, reliable, depth 2) at
    ``rate_hz`` (wall clock; a tick with no new input since the last publishes nothing):
    namespaces ``base`` (a box at base_link), ``links`` (hip-knee
    and knee-foot segments), ``joints`` (hips and knees), ``feet``, ``ground`` (id 0 left,
    1 right: a line strip over the terrain ``ground_half_width_m`` either side of each
    foot, at the stamp's time for the moving deck), ``contact`` (id 0 left, 1 right: the
    ground force on each foot, ``force_scale_m_per_n`` long per newton; deleted while the
    foot is in the air and absent without sim/contact), ``roll_lines`` (id 0 the estimate
    from imu/data, blue; id 1 the true roll, green: short lines along the rolled base, in
    front of it) and ``roll`` (a text: both rolls in degrees). Stable ids, ADD (= modify);
  - ``gear/transforms`` (geometry_msgs/TransformStamped, reliable, depth 20): per tick one
    message per edge of the URDF's tree, parent to child as in the URDF (rlg_sim.views.scene.
    FRAME_PARENTS): ``world`` -> ``base_link``, base_link -> imu_link, base_link ->
    <leg>_upper -> <leg>_lower -> <leg>_foot. Foxglove reads TransformStamped topics as
    transforms (no tf2 needed), and the tree reaches every frame of robot_description.
    world -> base_link is stamped with the base pose's stamp, the others with the
    joint_states stamp, so each edge is the state at its stamp.
Without ``sim/base_pose`` (the prototype) the base's position is not measured. CHOICE: the
base sits at world y = 0 at the height that puts its lowest foot on z = 0, rolled by the
IMU's estimate (rlg_sim.views.scene.resting_base); the ground drawn is then the plane z = 0 under
each foot (the prototype's real ground is unknown), and world -> base_link carries the
joint_states stamp. With sim/base_pose the base is where the simulator has it and the
ground is the parameter file's terrain. The deck's motion is taken at the joint_states
stamp (sim time; exact until a sim/reset restarts the scenario).
All geometry is rlg_sim.views.scene's (itself rlg_sim.model.gear_geometry's forward
kinematics); this
node only turns it into messages. Timers run on the wall clock, so a sim clock at any rate
(or paused) does not change what the node costs, and it never holds the control loop: it
publishes nothing the loop waits for, and it raises the nice value of all its threads (the
DDS's too) by ``niceness`` (10), so on a busy machine the loop's processes are scheduled
first. The launch profiles run it on wall time also in the sim (everything it publishes
carries its inputs' stamps; on sim time it would wake for each /clock message).
The newest message of a topic is refused (counted per reason, a throttled warning; the node
runs on and draws the last state it accepted) when its joint names repeat or miss a joint,
its positions are not one per name or not what a servo reports (NaN, inf, beyond the
servo's range), an orientation is not a finite unit quaternion, the base pose is not in
``world`` or not finite, or a force or roll is not finite. ``diagnostics`` every
``diagnostics_period_s`` (wall clock): messages taken per topic and refused by reason,
ticks published.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PoseStamped, TransformStamped, WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import ColorRGBA, Float64, String
from visualization_msgs.msg import Marker, MarkerArray

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.ros.cdr_template import CdrTemplate
from rlg_nodes.ros.imu_msgs import roll_from_quaternion
from rlg_nodes.ros.input_checks import Refusal, joint_index, unit_quaternion, within
from rlg_nodes.ros.node_params import node_params
from rlg_nodes.ros.priority import lower_priority
from rlg_nodes.ros.robot_description import urdf_for_file
from rlg_nodes.ros.ros_util import StartupError, ThrottledLog, declare_parameters, run_node
from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS
from rlg_sim.model.terrain import terrain_from_params
from rlg_sim.params.config import ConfigError
from rlg_sim.params.params import load_params
from rlg_sim.views.scene import (
    FRAME_PARENTS,
    WORLD,
    contact_forces,
    figure,
    frame_poses,
    ground_polylines,
    resting_base,
    roll_line,
    tree_transforms,
)
from rlg_sim.views.urdf import BASE_DEPTH_M, BASE_HEIGHT_M, FOOT_RADIUS_M, LINK_RADIUS_M

NODE_NAME = "gear_visualizer"
PARAMS = node_params(NODE_NAME)
#: the largest |joint angle| [rad] a calibrated servo reports (as the detector checks it)
_JOINT_BOUND_RAD = ax.reportable_joint_bound_rad()

#: robot_description: latched, so Foxglove, robot_state_publisher and the recorder get it
#: whenever they join.
DESCRIPTION_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Markers: reliable (RViz's default subscription), and only the newest matters.
MARKERS_QOS = QoSProfile(depth=2, reliability=ReliabilityPolicy.RELIABLE)
#: Transforms: one tick's worth and one more, reliable (a tree with a missing edge breaks).
TRANSFORMS_QOS = QoSProfile(depth=20, reliability=ReliabilityPolicy.RELIABLE)
#: Inputs: only the newest message is kept, and best effort never makes a publisher resend.
LATEST_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)

#: Why a message was refused (each kind counted and throttled on its own).
REFUSAL_REASONS = ("missing_joints", "duplicate_joints", "position_count", "position_range",
                   "orientation_non_finite", "orientation_norm", "frame", "non_finite")
#: Ground samples per foot strip (8 mm apart over the default 16 cm: a dozen per bump
#: wavelength of the rough ground; each point costs the tick a Point message).
GROUND_POINTS = 21
#: Roll lines: half length [m] and how far in front of the base (+x) they are drawn.
ROLL_LINE_HALF_M = 0.08
ROLL_LINE_AHEAD_M = BASE_DEPTH_M
#: Each marker's slot in GearVisualizer._all_markers, the index a tick's layout names it by
#: (the ground strips, contact arrows and roll lines take two slots each, left/estimated
#: first).
BASE_SLOT, LINKS_SLOT, JOINTS_SLOT, FEET_SLOT = 0, 1, 2, 3
GROUND_SLOT, CONTACT_SLOT, ROLL_LINE_SLOT, TEXT_SLOT = 4, 6, 8, 10


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _points(xyz: np.ndarray) -> list[Point]:
    return [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in xyz]


def _never_called(msg: Any) -> None:
    """The inputs' subscription callback: no executor runs it (their samples are taken)."""


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


class GearVisualizer(Node):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.warn = ThrottledLog(self.get_logger())
        self.p = declare_parameters(self, PARAMS, on_change=self._on_change)
        if self.p["niceness"]:  # the loop's nodes first, DDS threads included
            lower_priority(self.p["niceness"])
        path = self.p["config_file"] or None
        try:
            self.params = load_params(path)
            description = urdf_for_file(path)
        except (OSError, ConfigError, ValueError) as exc:
            raise StartupError(f"config_file {self.p['config_file']!r}: {exc}") from exc
        self.terrain = terrain_from_params(self.params.terrain)
        # Load the compiled ground kernels now, not in the first tick.
        contact_forces(self.terrain, np.zeros((2, 2)), 0.0, np.zeros(2), np.zeros(2))
        ground_polylines(self.terrain, np.zeros(2), 0.0, 0.01, 3)

        self.pub_description = self.create_publisher(String, "robot_description",
                                                     DESCRIPTION_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, "gear/markers", MARKERS_QOS)
        self.pub_transforms = self.create_publisher(TransformStamped, "gear/transforms",
                                                    TRANSFORMS_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "diagnostics", 10)
        self.pub_description.publish(String(data=description))

        # the newest accepted input (None: none yet)
        self.q: np.ndarray | None = None  # (2, 2) rad
        self.js_stamp: Any = None
        self.roll_estimate: float | None = None
        self.base: tuple[np.ndarray, float, Any] | None = None  # planar xy, roll, stamp
        self.true_roll: float | None = None
        self.contact: list[tuple[float, float] | None] = [None, None]  # friction, normal
        self.taken = dict.fromkeys(("joint_states", "imu/data", "sim/base_pose",
                                    "sim/roll", *(f"sim/contact/{leg}" for leg in LEGS)), 0)
        self.refusals = dict.fromkeys(REFUSAL_REASONS, 0)
        self.ticks = 0
        self._fresh = False  # an input accepted since the last tick

        #: {topic: (message type, what takes the decoded message)}, in the order taken
        self._inputs: dict[str, tuple[type, Callable[[Any], None]]] = {
            "joint_states": (JointState, self._on_joint_states),
            "imu/data": (Imu, self._on_imu),
            "sim/base_pose": (PoseStamped, self._on_base_pose),
            "sim/roll": (Float64, self._on_true_roll),
            **{f"sim/contact/{leg}": (WrenchStamped, partial(self._on_contact, i))
               for i, leg in enumerate(LEGS)}}
        # The inputs' node is never spun: its subscriptions' newest samples wait in DDS.
        self._reader = Node(f"{NODE_NAME}_inputs", context=self.context)
        self._subs = {topic: self._reader.create_subscription(kind, topic, _never_called,
                                                              LATEST_QOS, raw=True)
                      for topic, (kind, _) in self._inputs.items()}

        self._build_messages()
        # Wall clock: a display's rate, whatever the sim clock does.
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = self.create_timer(1.0 / self.p["rate_hz"], self._tick, clock=self._wall)
        self.create_timer(self.p["diagnostics_period_s"], self._publish_diagnostics,
                          clock=self._wall)

    # -- parameters -------------------------------------------------------------------------
    def _on_change(self, update: dict[str, Any]) -> str | None:
        self.p = {**self.p, **update}
        if "rate_hz" in update:
            self.timer.cancel()
            self.destroy_timer(self.timer)
            self.timer = self.create_timer(1.0 / update["rate_hz"], self._tick,
                                           clock=self._wall)
        return None

    def destroy_node(self) -> None:
        self._reader.destroy_node()
        super().destroy_node()

    # -- input: the newest of each topic, taken at the tick -----------------------------------
    def _take_latest(self) -> None:
        """Take, decode and check the newest message of each topic that came since the last
        tick (the executor's own take, on a subscription no executor waits on)."""
        for topic, (kind, take) in self._inputs.items():
            sub = self._subs[topic]
            data = None
            with sub.handle:  # depth 1: one sample at most; take until empty all the same
                while (got := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                    data = got[0]
            if data is not None:
                self.taken[topic] += 1
                take(deserialize_message(data, kind))

    def _refuse(self, topic: str, refusal: Refusal) -> None:
        self.refusals[refusal.reason] += 1
        self.warn.warning(topic, f"{topic} refused: {refusal.message}", reason=refusal.reason)

    def _on_joint_states(self, msg: JointState) -> None:
        index = joint_index(msg.name, JOINT_NAMES)
        if isinstance(index, Refusal):
            return self._refuse("joint_states", index)
        if len(msg.position) != len(msg.name):
            return self._refuse("joint_states", Refusal(
                "position_count", f"{len(msg.name)} names but {len(msg.position)} positions: "
                "expected one per name"))
        q = [msg.position[index[j]] for j in JOINT_NAMES]
        bad = within(q, _JOINT_BOUND_RAD, "positions", "rad", "position_range")
        if bad is not None:
            return self._refuse("joint_states", bad)
        self.q = np.array(q, dtype=float).reshape(2, 2)
        self.js_stamp = msg.header.stamp
        self._fresh = True

    def _on_imu(self, msg: Imu) -> None:
        o = msg.orientation
        bad = unit_quaternion((o.x, o.y, o.z, o.w))
        if bad is not None:
            return self._refuse("imu/data", bad)
        self.roll_estimate = roll_from_quaternion(o.x, o.y, o.z, o.w)
        self._fresh = True

    def _on_base_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != WORLD:
            return self._refuse("sim/base_pose", Refusal(
                "frame", f"frame {msg.header.frame_id!r}: expected {WORLD!r}"))
        p, o = msg.pose.position, msg.pose.orientation
        if not _finite(p.x, p.y, p.z):
            return self._refuse("sim/base_pose", Refusal(
                "non_finite", f"position {(p.x, p.y, p.z)} is not finite"))
        bad = unit_quaternion((o.x, o.y, o.z, o.w))
        if bad is not None:
            return self._refuse("sim/base_pose", bad)
        # REP 103 world -> the planar world: x right = -y, y up = z
        self.base = (np.array([-p.y, p.z]), roll_from_quaternion(o.x, o.y, o.z, o.w),
                     msg.header.stamp)
        self._fresh = True

    def _on_true_roll(self, msg: Float64) -> None:
        if not math.isfinite(msg.data):
            return self._refuse("sim/roll", Refusal("non_finite",
                                                    f"roll {msg.data!r} is not finite"))
        self.true_roll = msg.data
        self._fresh = True

    def _on_contact(self, i: int, msg: WrenchStamped) -> None:
        f = msg.wrench.force
        if not _finite(f.x, f.z):
            return self._refuse(f"sim/contact/{LEGS[i]}", Refusal(
                "non_finite", f"force {(f.x, f.y, f.z)} N is not finite"))
        self.contact[i] = (f.x, f.z)
        self._fresh = True

    # -- output -----------------------------------------------------------------------------
    def _build_messages(self) -> None:
        """The messages, built once: a tick only fills in poses, points and stamps."""
        self._transforms = []
        for child, parent in FRAME_PARENTS.items():
            msg = TransformStamped()
            msg.header.frame_id, msg.child_frame_id = parent, child
            self._transforms.append(msg)

        def marker(ns: str, kind: int, color: ColorRGBA, scale: tuple[float, float, float],
                   id_: int = 0) -> Marker:
            m = Marker(ns=ns, id=id_, type=kind, action=Marker.ADD, color=color)
            m.header.frame_id = WORLD
            m.scale.x, m.scale.y, m.scale.z = scale
            m.pose.orientation.w = 1.0
            return m

        length = self.params.base.length
        self.m_base = marker("base", Marker.CUBE, _color(0.3, 0.3, 0.35),
                             (BASE_DEPTH_M, length, BASE_HEIGHT_M))
        self.m_links = marker("links", Marker.LINE_LIST, _color(0.75, 0.75, 0.8),
                              (2 * LINK_RADIUS_M, 0.0, 0.0))
        self.m_joints = marker("joints", Marker.SPHERE_LIST, _color(0.9, 0.6, 0.1),
                               (0.018, 0.018, 0.018))
        self.m_feet = marker("feet", Marker.SPHERE_LIST, _color(0.1, 0.1, 0.1),
                             (2 * FOOT_RADIUS_M,) * 3)
        self.m_ground = [marker("ground", Marker.LINE_STRIP, _color(0.45, 0.3, 0.15),
                                (0.004, 0.0, 0.0), i) for i in range(2)]
        self.m_contact = [marker("contact", Marker.ARROW, _color(0.85, 0.1, 0.1),
                                 (0.006, 0.012, 0.02), i) for i in range(2)]
        self.m_roll_lines = [marker("roll_lines", Marker.LINE_STRIP, c, (0.005, 0.0, 0.0), i)
                             for i, c in enumerate((_color(0.1, 0.3, 0.9),
                                                    _color(0.1, 0.7, 0.2)))]
        self.m_text = marker("roll", Marker.TEXT_VIEW_FACING, _color(1.0, 1.0, 1.0),
                             (0.0, 0.0, 0.02))
        #: in their slots (BASE_SLOT ... TEXT_SLOT)
        self._all_markers = [self.m_base, self.m_links, self.m_joints, self.m_feet,
                             *self.m_ground, *self.m_contact, *self.m_roll_lines, self.m_text]
        assert self._all_markers.index(self.m_text) == TEXT_SLOT
        self._transform_templates = [self._transform_template(k)
                                     for k in range(len(self._transforms))]
        #: {layout: CdrTemplate}: one per combination of markers and text length met
        self._marker_templates: dict[tuple, CdrTemplate] = {}

    def _tick(self) -> None:
        self._take_latest()
        # Nothing to draw before the first joint_states, nothing new while the inputs pause
        # (a paused sim clock): markers and transforms stay where they are until replaced.
        if self.q is None or not self._fresh:
            return
        self._fresh = False
        q, stamp = self.q, self.js_stamp
        if self.base is not None:
            base_xy, roll, base_stamp = self.base
        else:
            roll = self.roll_estimate if self.roll_estimate is not None else 0.0
            base_xy, base_stamp = resting_base(self.params, roll, q), stamp
        poses = frame_poses(self.params, base_xy, roll, q)
        # Published as bytes from templates (rlg_nodes.ros.cdr_template): rclpy's conversion of
        # each message cost the loop's latency more than anything else the tick does.
        for k, edge in enumerate(tree_transforms(poses)):
            s = base_stamp if edge.parent == WORLD else stamp
            self.pub_transforms.publish(self._transform_templates[k].fill(
                np.concatenate((edge.translation, edge.rotation)), (s.sec, s.nanosec)))
        layout, floats, text = self._marker_frame(poses, stamp)
        template = self._marker_templates.get(layout)
        if template is None:
            template = self._marker_templates[layout] = CdrTemplate(
                partial(self.marker_array, layout), len(floats), 2 * len(layout[0]),
                len(text.encode()))
        ints = np.tile((stamp.sec, stamp.nanosec), len(layout[0]))
        self.pub_markers.publish(template.fill(floats, ints, text))
        self.ticks += 1

    def _transform_template(self, k: int) -> CdrTemplate:
        msg = self._transforms[k]

        def build(floats: np.ndarray, ints: np.ndarray, text: str) -> TransformStamped:
            t, r = msg.transform.translation, msg.transform.rotation
            t.x, t.y, t.z, r.x, r.y, r.z, r.w = (float(v) for v in floats)
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(ints[0]), int(ints[1])
            return msg
        return CdrTemplate(build, 7, 2)

    def _marker_frame(self, poses: dict[str, tuple[np.ndarray, np.ndarray]],
                      stamp: Any) -> tuple[tuple, np.ndarray, str]:
        """One tick's markers as numbers: (layout, floats, text). layout: the markers in
        publication order as (marker index, field kind, value count), and each one's action;
        floats: their values in that order (base pose, points in the world frame [m], the
        text's position); text: the roll label. marker_array(layout, floats, ...) builds them."""
        fig = figure(poses)
        pos, rot = poses["base_link"]
        entries: list[tuple[int, str, np.ndarray]] = [
            (BASE_SLOT, "pose", np.concatenate((pos, rot)))]
        for i, points in ((LINKS_SLOT, fig.links), (JOINTS_SLOT, fig.joints),
                          (FEET_SLOT, fig.feet)):
            entries.append((i, "points", points))
        t = stamp.sec + 1e-9 * stamp.nanosec
        feet_x = fig.feet_planar[:, 0]
        half = self.p["ground_half_width_m"]
        if self.base is not None:
            ground = ground_polylines(self.terrain, feet_x, t, half, GROUND_POINTS)
        else:  # the prototype: the plane its lowest foot was put on
            ground = np.zeros((2, GROUND_POINTS, 3))
            ground[..., 1] = -(feet_x[:, None] + np.linspace(-half, half, GROUND_POINTS))
        entries += [(GROUND_SLOT + k, "points", line) for k, line in enumerate(ground)]
        actions = []
        if all(c is not None for c in self.contact):
            friction, normal = zip(*self.contact, strict=True)
            forces = contact_forces(self.terrain, fig.feet_planar, t, friction, normal)
            for k, (foot, force, fn) in enumerate(zip(fig.feet, forces, normal, strict=True)):
                entries.append((CONTACT_SLOT + k, "points", np.stack(
                    [foot, foot + self.p["force_scale_m_per_n"] * force])))
                actions.append(Marker.ADD if fn > 0.0 else Marker.DELETE)
        ahead = fig.centre + np.array([ROLL_LINE_AHEAD_M, 0.0, 0.0])
        words = []
        for k, (value, name) in enumerate(zip((self.roll_estimate, self.true_roll),
                                              ("estimated", "true"), strict=True)):
            if value is None:
                continue
            entries.append((ROLL_LINE_SLOT + k, "points",
                            roll_line(ahead, value, ROLL_LINE_HALF_M)))
            words.append(f"{name} {math.degrees(value):+.2f} deg")
        entries.append((TEXT_SLOT, "position", fig.centre + np.array([0.0, 0.0, 0.1])))
        text = "roll: " + (", ".join(words) if words else "no imu/data")
        layout = (tuple((i, kind, v.size) for i, kind, v in entries), tuple(actions))
        return layout, np.concatenate([np.ravel(v) for _, _, v in entries]), text

    def marker_array(self, layout: tuple, floats: np.ndarray, ints: np.ndarray,
                     text: str) -> MarkerArray:
        """The MarkerArray of a _marker_frame (layout, floats, text), each marker stamped
        with its pair of ints (sec, nanosec): what a tick publishes, as a message."""
        entries, actions = layout
        markers = self._all_markers
        out, at = [], 0
        for k, (i, kind, n) in enumerate(entries):
            m, v = markers[i], floats[at:at + n]
            at += n
            if kind == "pose":
                p, o = m.pose.position, m.pose.orientation
                p.x, p.y, p.z, o.x, o.y, o.z, o.w = (float(x) for x in v)
            elif kind == "position":
                m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(x) for x in v)
            else:
                m.points = _points(np.reshape(v, (-1, 3)))
            m.header.stamp.sec, m.header.stamp.nanosec = int(ints[2 * k]), int(ints[2 * k + 1])
            out.append(m)
        for m, action in zip(self.m_contact, actions, strict=False):
            m.action = action
        self.m_text.text = text
        return MarkerArray(markers=out)

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus(level=DiagnosticStatus.OK, name=NODE_NAME,
                              message="drawing" if self.q is not None else
                              "waiting for joint_states", hardware_id=NODE_NAME)
        st.values = [KeyValue(key=k, value=str(v)) for k, v in (
            *((f"{topic}_taken", n) for topic, n in self.taken.items()),
            ("refused", sum(self.refusals.values())),
            *((f"refused_{r}", n) for r, n in self.refusals.items()),
            ("ticks_published", self.ticks),
            ("base_pose", "sim/base_pose" if self.base is not None else "placed on its feet"))]
        msg = DiagnosticArray(status=[st])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(msg)


def main(args: list[str] | None = None) -> None:
    sys.exit(run_node(GearVisualizer, args, name=NODE_NAME))


if __name__ == "__main__":
    main()
