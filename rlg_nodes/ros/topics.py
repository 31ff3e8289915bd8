"""What the nodes that talk over a topic must agree on beyond its type: the QoS of the latched
and the per-sample touchdown topics and the layout of touchdown/state (the detector publishes
them, the level controller and the monitors subscribe), and the table of every topic the
nodes publish or subscribe to (:data:`TOPICS`)."""

from __future__ import annotations

from dataclasses import dataclass

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

#: Reliable + transient local: the touchdown state is latched for subscribers that join late.
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: touchdown/state (std_msgs/Float64MultiArray, one per accepted joint_states): the stamp of
#: the joint_states it has processed (sec, nanosec, exact in doubles) and the state after it.
TOUCHDOWN_STATE_LABELS = ("stamp_sec", "stamp_nanosec", "touchdown", "left_contact",
                          "right_contact")
#: touchdown/state's QoS: every sample, in order (the level controller may wait for one).
STATE_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class Topic:
    """One topic of the node graph's contract (the documentation's topic page is built from
    :data:`TOPICS`; test/test_docs.py checks it against the nodes' publishers and
    subscriptions)."""

    #: the name as the nodes create it: relative (moved by a namespace), except /clock
    name: str
    #: the message type, "pkg/msg/Type"
    type: str
    #: the nodes that publish it
    publishers: tuple[str, ...]
    #: the nodes that subscribe to it (bag_recorder: when among its `topics`)
    subscribers: tuple[str, ...]
    #: the QoS, in words
    qos: str
    #: what it carries: fields, units, frames
    carries: str


_HW_OR_SIM = ("imu_node", "sim_plant")
_JS_FROM = ("servo_bridge", "sim_plant")
_VIS = "gear_visualizer"
_REC = "bag_recorder"

#: The topic contract: every topic a node of rlg_nodes publishes or subscribes to, in the
#: order of the documentation's table. imu_node's and servo_bridge's topics carry messages
#: only while the node is active (lifecycle).
TOPICS: tuple[Topic, ...] = (
    Topic("imu/data_raw", "sensor_msgs/msg/Imu", _HW_OR_SIM, (_REC,), "sensor data",
          "the MPU-6050's specific force (m/s^2) and bias-corrected rate (rad/s), no "
          "orientation (REP 145); frame imu_link, the base's REP 103 axes"),
    Topic("imu/data", "sensor_msgs/msg/Imu", _HW_OR_SIM,
          ("level_controller", _VIS, _REC), "sensor data",
          "as imu/data_raw, plus the Kalman filter's orientation (roll, pitch; yaw 0, "
          "variance 1e6 rad^2); frame imu_link"),
    Topic("imu/roll", "std_msgs/msg/Float64", _HW_OR_SIM, (_REC,), "sensor data",
          "the filter's base roll, rad (positive clockwise seen from behind: REP 103 roll)"),
    Topic("imu/pitch", "std_msgs/msg/Float64", _HW_OR_SIM, (_REC,), "sensor data",
          "the filter's base pitch, rad"),
    Topic("joint_states", "sensor_msgs/msg/JointState", _JS_FROM,
          ("touchdown_detector", "level_controller", _VIS, _REC),
          "reliable, depth 10 (subscribers: best effort)",
          "left_hip, left_knee, right_hip, right_knee: position rad, velocity rad/s, effort "
          "N m (the joint torque the load and speed registers stand for: the duty at the "
          "present voltage less the back-EMF of the present speed; friction not in it)"),
    Topic("joint_commands", "sensor_msgs/msg/JointState", ("level_controller",),
          ("servo_bridge", "sim_plant", _REC), "best effort, depth 10",
          "the same joint names, positions rad (velocities: optional speed limits, rad/s); "
          "stamped with the IMU sample it answers: refused as stale when older than the "
          "receiver's command_timeout_s, and when ahead of its clock (servo_bridge: by more "
          "than max_stamp_lead_s; sim_plant: by more than one control period)"),
    Topic("touchdown", "std_msgs/msg/Bool", ("touchdown_detector",),
          ("level_controller", _REC), "reliable, transient local, depth 1 (latched)",
          "true from the first detected contact until touchdown/rearm"),
    Topic("touchdown/left", "std_msgs/msg/Bool", ("touchdown_detector",), (_REC,),
          "reliable, transient local, depth 1 (latched)", "the left leg's contact state"),
    Topic("touchdown/right", "std_msgs/msg/Bool", ("touchdown_detector",), (_REC,),
          "reliable, transient local, depth 1 (latched)", "the right leg's contact state"),
    Topic("touchdown/state", "std_msgs/msg/Float64MultiArray", ("touchdown_detector",),
          ("level_controller",), "reliable, depth 50",
          "one per accepted joint_states: " + ", ".join(TOUCHDOWN_STATE_LABELS)
          + " (the stamp it decided on, then touchdown and each leg's contact as 0/1); the "
          "level controller's heartbeat of the detector"),
    Topic("level_controller/state", "std_msgs/msg/Float64MultiArray", ("level_controller",),
          (_REC,), "reliable, depth 10",
          "roll error rad, integral rad s, height change m, foot targets m, active, clamped "
          "(labels in the layout)"),
    Topic("diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
          ("imu_node", "servo_bridge", "touchdown_detector", "level_controller", "sim_plant",
           _VIS), (_REC,), "reliable, depth 10",
          "per node: counters, refusals by reason, device state, achieved rates"),
    Topic("sim/roll", "std_msgs/msg/Float64", ("sim_plant",), (_VIS, _REC),
          "reliable, depth 10",
          "the true base roll, rad (unstamped, for plotting: time it by sim/base_pose)"),
    Topic("sim/base_pose", "geometry_msgs/msg/PoseStamped", ("sim_plant",), (_VIS, _REC),
          "reliable, depth 10",
          "the base's true pose in world (REP 103: x forward, y left, z up), m, stamped with "
          "the sim time of the state"),
    Topic("sim/contact/left", "geometry_msgs/msg/WrenchStamped", ("sim_plant",), (_VIS, _REC),
          "reliable, depth 10",
          "the ground's force on the left foot in left_foot_ground: force.z normal, force.x "
          "friction along the ground, N; stamped with the sim time"),
    Topic("sim/contact/right", "geometry_msgs/msg/WrenchStamped", ("sim_plant",),
          (_VIS, _REC), "reliable, depth 10",
          "as sim/contact/left, for the right foot (right_foot_ground)"),
    Topic("sim/slip", "std_msgs/msg/Float64MultiArray", ("sim_plant",), (_REC,),
          "reliable, depth 10",
          "net slip of the left and right foot, then the distance each has slid in all, m"),
    Topic("/clock", "rosgraph_msgs/msg/Clock", ("sim_plant",), (_REC,), "reliable, depth 10",
          "sim time (the other nodes run with use_sim_time)"),
    Topic("robot_description", "std_msgs/msg/String", (_VIS,), (_REC,),
          "reliable, transient local, depth 1 (latched)",
          "the URDF of `rlg urdf` for the parameter file the graph runs"),
    Topic("gear/markers", "visualization_msgs/msg/MarkerArray", (_VIS,), (_REC,),
          "reliable, depth 2",
          "in world, m: namespaces base, links, joints, feet, ground (0 left, 1 right), "
          "contact (N times force_scale_m_per_n), roll_lines (0 estimate, 1 true), roll "
          "(text, degrees)"),
    Topic("gear/transforms", "geometry_msgs/msg/TransformStamped", (_VIS,), (_REC,),
          "reliable, depth 20",
          "per tick one per edge of the URDF's tree, parent to child: world -> base_link "
          "(stamped as sim/base_pose), base_link -> imu_link, base_link -> <leg>_upper -> "
          "<leg>_lower -> <leg>_foot (stamped as joint_states), m"),
)
