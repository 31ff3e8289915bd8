"""The nodes' own parameters (ROS-free): the parameter table's part that only nodes read.

Each key is a :class:`rlg_sim.params.param_table.ParamDef` in its node's section, as the model's
keys are in rlg_sim.params.param_table; :func:`node_params` gives a node everything it declares
(its section, the ``/**`` model keys it reads, and the executor), and rlg_nodes.ros.ros_util turns
that into ROS parameter descriptors. `config/prototype.yaml` holds every key of both tables
(test/test_param_table.py checks it both ways).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from rlg_nodes.drivers import ax18_table as ax
from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_nodes.drivers.servo_supervisor import FAULT_ACTIONS
from rlg_sim.model.tilt_filter import (
    CLASSIC_Q_ANGLE_RAD2_PER_S,
    LANDING_Q_BIAS_RAD2_PER_S3,
    LANDING_R_MEASURE_RAD2,
)
from rlg_sim.params.config import KNOWN_SECTIONS, default_config_path, read_sections
from rlg_sim.params.param_table import (
    EXECUTORS,
    MODEL,
    NODE_MODEL,
    SIM_PLANT_NODE,
    ConfigError,
    ParamDef,
    table,
)

#: Sensor axes a mounting names (imu_node mount_forward_axis, mount_up_axis).
AXES = ("+x", "-x", "+y", "-y", "+z", "-z")
#: The joints in joint_states order (rlg_sim.model.plant_arrays.JOINT_NAMES), for per-joint lists.
_JOINTS = 4

#: Every node's `executor` parameter (declared by rlg_nodes.ros.ros_util.run_node).
EXECUTOR = ParamDef(
    "/**", "executor", "events", "callback dispatch: events (rclpy's EventsExecutor: no wait "
    "set rebuilt per wake-up; at 500 Hz about half the CPU and a third of the loop latency) "
    "or single (rclpy's SingleThreadedExecutor)", choices=EXECUTORS)

_I, _B, _T, _L, _R = ("imu_node", "servo_bridge", "touchdown_detector", "level_controller",
                      "bag_recorder")
_V = "gear_visualizer"

#: The topic contract of the node graph (relative names) plus /clock and the simulator's truth.
DEFAULT_BAG_TOPICS = [
    "imu/data_raw", "imu/data", "imu/roll", "imu/pitch",
    "joint_states", "joint_commands", "diagnostics",
    "touchdown", "touchdown/left", "touchdown/right",
    "level_controller/state",
    "sim/roll", "sim/base_pose", "sim/contact/left", "sim/contact/right", "sim/slip",
    "/clock",
    # the gear_visualizer's: with them (and the /tf the recorder builds) a bag replays in 3D
    "gear/markers", "gear/transforms", "robot_description",
]


def _stamp_lead(node: str, what: str) -> ParamDef:
    """`node`'s bound on how far ahead of its clock a stamp may be (rlg_nodes.ros.input_checks)."""
    return ParamDef(node, "max_stamp_lead_s", 1.0, f"{what} stamped more than this ahead of "
                    "this node's clock is refused (one such stamp would otherwise lock out the "
                    "valid messages after it); allow for clock offsets between machines and "
                    "a sim clock that lags its samples, s", 1e-3, 3600.0, dynamic=True)


def _autostart(node: str) -> ParamDef:
    """A hardware node's `autostart` (rlg_nodes.ros.managed_node.ManagedNode.start_up)."""
    return ParamDef(node, "autostart", True, "walk to active after start-up (configure: open "
                    "and check the device; activate: publish); false: stay unconfigured for "
                    "a lifecycle manager (rlg launch hardware)")


#: What servo_bridge does with the servos on deactivate.
DEACTIVATE_ACTIONS = ("relax", "hold")

NODES: dict[tuple[str, str], ParamDef] = table([
    # imu_node
    ParamDef(_I, "device", "i2c", "i2c: the chip on /dev/i2c-N; emulated: the register-level "
             "emulator", choices=("i2c", "emulated")),
    ParamDef(_I, "i2c_bus", 1, "I2C bus number (/dev/i2c-<n>)", 0, 255),
    ParamDef(_I, "i2c_device_path", "", "I2C device path ('' or /dev/...); overrides i2c_bus "
             "when not empty"),
    ParamDef(_I, "i2c_address", 0x68, "7-bit address: 104 (0x68, AD0 low) or 105 (0x69, AD0 "
             "high)", choices=(0x68, 0x69)),
    ParamDef(_I, "accept_clone", False, "accept boards whose WHO_AM_I is a known clone id "
             "(0x98)"),
    ParamDef(_I, "accel_range_g", 8, "accelerometer full scale, g", choices=(2, 4, 8, 16),
             dynamic=True),
    ParamDef(_I, "gyro_range_dps", 500, "gyroscope full scale, deg/s",
             choices=(250, 500, 1000, 2000), dynamic=True),
    ParamDef(_I, "dlpf_cfg", 2, "digital low-pass filter setting 0..6 (2: 94 Hz accel, 98 Hz "
             "gyro)", 0, 6, dynamic=True),
    ParamDef(_I, "sample_rate_div", 0, "chip output rate = 1 kHz / (1 + div) (8 kHz for "
             "DLPF 0)", 0, 255, dynamic=True),
    ParamDef(_I, "rate_hz", 200.0, "read and publish rate, Hz", 1.0, 1000.0, dynamic=True),
    ParamDef(_I, "frame_id", "imu_link", "frame of the published messages", nonempty=True,
             dynamic=True),
    ParamDef(_I, "mount_forward_axis", "+x", "sensor axis along the base's x (forward, roll "
             "axis)", choices=AXES, dynamic=True),
    ParamDef(_I, "mount_up_axis", "+z", "sensor axis along the base's z (up)", choices=AXES,
             dynamic=True),
    ParamDef(_I, "filter_q_angle_rad2_per_s", CLASSIC_Q_ANGLE_RAD2_PER_S, "Kalman angle "
             "process noise, rad^2/s", 1e-15, 1.0, dynamic=True),
    ParamDef(_I, "filter_q_bias_rad2_per_s3", LANDING_Q_BIAS_RAD2_PER_S3, "Kalman gyro-bias "
             "process noise, rad^2/s^3", 1e-15, 1.0, dynamic=True),
    ParamDef(_I, "filter_r_measure_rad2", LANDING_R_MEASURE_RAD2, "Kalman accelerometer-angle "
             "variance, rad^2", 1e-12, 10.0, dynamic=True),
    ParamDef(_I, "filter_r_rate_hz", 200.0, "sample rate filter_r_measure_rad2 applies at, "
             "Hz: the per-sample variance scales with the actual rate so the filter behaves "
             "the same at any rate_hz (0: per sample, the classic filter)", 0.0, 10000.0,
             dynamic=True),
    ParamDef(_I, "filter_trust_full_below", 0.1, "accelerometer fully trusted below this "
             "| |a|-g |/g", 0.0, 1.0, dynamic=True),
    ParamDef(_I, "filter_trust_none_above", 0.2, "accelerometer ignored above this "
             "| |a|-g |/g", 0.001, 2.0, dynamic=True),
    ParamDef(_I, "accel_noise_density_mps2_per_sqrt_hz",
             regs.ACCEL_NOISE_DENSITY_MPS2_PER_SQRT_HZ, "accelerometer noise density for the "
             "covariances, m/s^2/sqrt(Hz)", 0.0, 1.0, dynamic=True),
    ParamDef(_I, "gyro_noise_density_rad_s_per_sqrt_hz",
             regs.GYRO_NOISE_DENSITY_RAD_S_PER_SQRT_HZ, "gyroscope noise density for the "
             "covariances, rad/s/sqrt(Hz)", 0.0, 1.0, dynamic=True),
    ParamDef(_I, "accel_offset_mps2", [0.0, 0.0, 0.0], "accelerometer offset measured once "
             "on a level bench (sensor axes x, y, z), m/s^2", -5.0, 5.0, length=3,
             dynamic=True),
    ParamDef(_I, "calibration_samples", 500, "stationary gyro calibration window (0: none)",
             0, 100000, dynamic=True),
    ParamDef(_I, "calibration_attempts", 10, "calibration windows tried before giving up",
             1, 1000, dynamic=True),
    ParamDef(_I, "calibration_max_gyro_std_rad_s", 0.01, "window rejected above this gyro "
             "std, rad/s", 1e-6, 1.0, dynamic=True),
    ParamDef(_I, "calibration_max_accel_std_mps2", 0.2, "window rejected above this accel "
             "std, m/s^2", 1e-4, 10.0, dynamic=True),
    ParamDef(_I, "read_retries", 2, "repeats of a failed I2C transfer", 0, 10, dynamic=True),
    ParamDef(_I, "frozen_after_reads", 50, "identical samples in a row that mean a frozen "
             "sensor", 2, 100000, dynamic=True),
    ParamDef(_I, "diagnostics_period_s", 1.0, "diagnostics publish period, s", 0.1, 60.0,
             dynamic=True),
    ParamDef(_I, "emulated_seed", 0, "emulator noise seed", 0, 2**31 - 1),
    ParamDef(_I, "emulated_roll_rad", 0.0, "emulated base roll at rest, rad", -1.5, 1.5,
             dynamic=True),
    ParamDef(_I, "emulated_pitch_rad", 0.0, "emulated base pitch at rest, rad", -1.5, 1.5,
             dynamic=True),
    ParamDef(_I, "emulated_error_rate", 0.0, "fraction of emulated transfers failing with "
             "EIO", 0.0, 1.0, dynamic=True),
    _autostart(_I),
    # servo_bridge
    ParamDef(_B, "port", "/dev/ttyUSB0", "serial device of the servo bus (U2D2, "
             "USB2Dynamixel, FTDI to ArbotiX-M pass-through)", nonempty=True),
    ParamDef(_B, "baud_rate", 1_000_000, "bus baud rate, bit/s (one dynamixel_sdk accepts)",
             choices=ax.SDK_BAUD_RATES),
    ParamDef(_B, "servo_ids", [1, 2, 3, 4], "servo ids in joint order left_hip, left_knee, "
             "right_hip, right_knee", 0, 252, length=_JOINTS, unique=True),
    ParamDef(_B, "zero_offsets_rad", [0.0] * _JOINTS, "servo angle (0 at tick 512) where "
             "each joint reads 0, rad", -ax.MAX_ZERO_OFFSET_RAD, ax.MAX_ZERO_OFFSET_RAD,
             length=_JOINTS),
    ParamDef(_B, "directions", [1] * _JOINTS, "+1 or -1 per joint: joint = direction "
             "(servo - offset)", choices=(1, -1), length=_JOINTS),
    ParamDef(_B, "lower_limits_rad", [-2.5] * _JOINTS, "lower joint limits, joint frame, rad",
             -7.0, 7.0, length=_JOINTS),
    ParamDef(_B, "upper_limits_rad", [2.5] * _JOINTS, "upper joint limits, joint frame, rad",
             -7.0, 7.0, length=_JOINTS),
    ParamDef(_B, "rate_hz", 100.0, "cycle rate: read all servos, write goals, publish, Hz",
             1.0, 500.0, dynamic=True),
    ParamDef(_B, "return_delay_us", 0, "return delay written to every servo, us", 0, 508),
    ParamDef(_B, "torque_limit_fraction", 1.0, "torque limit written to every servo, share "
             "of the stall torque", 0.05, 1.0),
    ParamDef(_B, "retries", 1, "extra attempts per failed transaction", 0, 5),
    ParamDef(_B, "comm_fault_timeout_s", 0.5, "no reply from a servo this long is a comm "
             "fault, s", 0.01, 10.0),
    ParamDef(_B, "latency_timer_ms", 16, "dynamixel_sdk LATENCY_TIMER: only scales the SDK's "
             "reply timeout (2 L + 2 ms); lower it once the adapter's latency timer is 1 ms, "
             "ms", 1, 255),
    ParamDef(_B, "command_timeout_s", 0.5, "watchdog: no joint_commands this long -> hold "
             "present positions, s", 0.01, 60.0, dynamic=True),
    ParamDef(_B, "tracking_tolerance_rad", 0.1, "a joint farther than this from its "
             "setpoint ..., rad", 0.005, 1.0, dynamic=True),
    ParamDef(_B, "tracking_timeout_s", 1.0, "... for longer than this (plus the travel time "
             "at its speed limit) is a tracking fault, s", 0.05, 30.0, dynamic=True),
    ParamDef(_B, "fault_action", "relax", "after a fault: relax = torque off, hold = keep the "
             "present positions", choices=FAULT_ACTIONS, dynamic=True),
    ParamDef(_B, "torque_on_start", True, "enable torque (holding the present positions) "
             "on activate, after the checks of configure"),
    ParamDef(_B, "deactivate_action", "relax", "on deactivate: relax = torque off, hold = "
             "keep torque on at the present positions (the servos hold by themselves; nothing "
             "reads them until activate)", choices=DEACTIVATE_ACTIONS, dynamic=True),
    _autostart(_B),
    ParamDef(_B, "diagnostics_rate_hz", 2.0, "diagnostics publish rate, Hz", 0.1, 50.0,
             dynamic=True),
    _stamp_lead(_B, "a joint_commands message"),
    # touchdown_detector (its thresholds are the model's touchdown.* keys, and
    # watch_knees and baseline_tau_s the model's keys in this section)
    ParamDef(_T, "max_sample_gap_s", 0.1, "longer gaps between joint_states count as this "
             "long, s", 1e-3, 10.0, dynamic=True),
    ParamDef(_T, "diagnostics_period_s", 1.0, "diagnostics publish period (wall clock), s",
             0.05, 60.0),
    ParamDef(_T, "effort_limit_nm", round(ax.reportable_effort_bound_nm(), 3), "the largest "
             "effort servo_bridge can publish (full duty at the highest supply, against the "
             "fastest speed; ax18_table.reportable_effort_bound_nm): an effort beyond it is "
             "no servo's reading and its message is refused, N m", 0.1, 20.0, dynamic=True),
    _stamp_lead(_T, "a joint_states message"),
    # level_controller (its gains, posture and links are the model's keys, and
    # reach_margin_m the model's key in this section)
    ParamDef(_L, "rate_hz", 200.0, "command rate, Hz", 1.0, 2000.0, dynamic=True),
    ParamDef(_L, "imu_timeout_s", 0.05, "imu/data older than this stops the commands, s",
             1e-3, 10.0, dynamic=True),
    ParamDef(_L, "engage_on_touchdown", True, "switch on when touchdown turns true",
             dynamic=True),
    ParamDef(_L, "state_rate_hz", 200.0, "level_controller/state publish rate at most, Hz",
             1.0, 2000.0, dynamic=True),
    ParamDef(_L, "trigger", "imu", "imu: a command (descent posture or levelling) answers "
             "each imu/data sample, for the least latency, and the rate_hz timer only holds "
             "the posture and watches for a stale IMU while no samples arrive; timer: "
             "commands at rate_hz", choices=("imu", "timer"), dynamic=True),
    ParamDef(_L, "wait_for_detector", False, "answer each imu/data sample only once the "
             "detector's touchdown/state has covered its time (and, for pi_rate_load, "
             "joint_states have): with sim_plant's lockstep the landing then does not depend "
             "on the detector's latency either (rlg launch sim sets it). Needs joint_states at "
             "every IMU sample time"),
    ParamDef(_L, "detector_timeout_s", 2.0, "wait_for_detector: wall time to wait for the "
             "detector before answering without it (counted in the diagnostics), s",
             1e-3, 60.0),
    ParamDef(_L, "detector_silence_s", 0.1, "the detector counts as lost when its "
             "touchdown/state falls this far behind joint_states (stamps), or a "
             "wait_for_detector wait times out: the controller then reports ERROR and "
             "engages on its own copy of the detector's load rule, s", 0.005, 10.0,
             dynamic=True),
    _stamp_lead(_L, "an imu/data, joint_states or touchdown/state message"),
    # bag_recorder
    ParamDef(_R, "output_dir", "bags", "directory the bag directory is created in",
             nonempty=True),
    ParamDef(_R, "bag_name", "", "bag directory name; empty: rlg_YYYYMMDD-HHMMSS. Must not "
             "exist"),
    ParamDef(_R, "topics", DEFAULT_BAG_TOPICS, "topics to record (relative names resolve in "
             "the node's namespace)", nonempty=True),
    ParamDef(_R, "discovery_period_s", 0.5, "how often the graph is queried for new "
             "topics, s", 0.05, 10.0),
    ParamDef(_R, "flush_period_s", 0.25, "chunks are closed and synced at this period; a "
             "crash loses at most this much, s", 0.01, 60.0, dynamic=True),
    ParamDef(_R, "chunk_size_bytes", 1 << 20, "MCAP chunk size before a chunk is closed, "
             "bytes", 1024, 1 << 20),
    ParamDef(_R, "compression", "none", "MCAP chunk compression", choices=("none", "zstd")),
    ParamDef(_R, "fsync", True, "each flushed chunk is synced to the disk (survives a power "
             "loss)"),
    ParamDef(_R, "queue_depth", 1000, "messages queued per subscription before any drop",
             1, 100000),
    ParamDef(_R, "write_tf", True, "also write /tf (tf2_msgs/TFMessage, one per visualizer "
             "tick) built from the gear/transforms it records, so Foxglove and ros2 bag play "
             "see the gear's transforms (rclpy has no tf2_msgs; unless /tf itself is among "
             "the topics)"),
    # gear_visualizer
    ParamDef(_V, "rate_hz", 30.0, "markers and transforms publish rate (wall clock), Hz",
             1.0, 120.0, dynamic=True),
    ParamDef(_V, "config_file", "", "parameter file whose model (/** and sim_plant: the "
             "gear's geometry, the terrain) and servo_bridge limits give robot_description "
             "and the drawn ground, as for rlg urdf and sim_plant; empty: the package's "
             "config/prototype.yaml. The launch profiles pass the file they run"),
    ParamDef(_V, "force_scale_m_per_n", 0.005, "length of a contact-force arrow per newton, "
             "m/N", 0.0, 1.0, dynamic=True),
    ParamDef(_V, "ground_half_width_m", 0.08, "the ground is drawn this far either side of "
             "each foot, m", 0.005, 5.0, dynamic=True),
    ParamDef(_V, "diagnostics_period_s", 1.0, "diagnostics publish period (wall clock), s",
             0.05, 60.0),
    ParamDef(_V, "niceness", 10, "the process's nice value is raised by this at start-up "
             "(0: not), so on a busy machine the scheduler serves the control loop's nodes "
             "first", 0, 19),
])

#: Node names with a section of their own in the parameter file.
NODE_NAMES = tuple(s for s in KNOWN_SECTIONS if s != "/**")


def node_params(node: str) -> tuple[ParamDef, ...]:
    """Every parameter `node` declares: its own section's, then the ``/**`` model keys it
    reads (sim_plant: every model key), in table order. The executor is declared by run_node.
    """
    if node not in NODE_NAMES:
        raise ValueError(f"node {node!r}: expected one of {', '.join(NODE_NAMES)}")
    if node == "sim_plant":
        return tuple(SIM_PLANT_NODE.values()) + tuple(MODEL.values())
    own = tuple(d for d in (*NODES.values(), *NODE_MODEL.values()) if d.section == node)
    return own + tuple(d for d in MODEL.values() if d.section == "/**" and node in d.readers)


def all_params() -> dict[tuple[str, str], ParamDef]:
    """The whole table, {(section, key): definition}: model, sim_plant's, the nodes', the
    executor (what a parameter file may hold)."""
    return {**MODEL, **NODE_MODEL, **SIM_PLANT_NODE, **NODES,
            (EXECUTOR.section, EXECUTOR.key): EXECUTOR}


def section_values(path: str | Path | None, node: str,
                   sections: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """`node`'s own parameters as the file at `path` (None: the package's prototype file)
    sets them, the table's defaults for keys it leaves out: {key: value}, validated.

    For a node that acts on another node's section (sim_plant simulates the IMU of
    imu_node's and the servos of servo_bridge's). Raises ConfigError naming the file,
    section and key, and what was expected."""
    where = Path(path) if path is not None else default_config_path()
    given = (read_sections(where) if sections is None else sections).get(node, {})
    defs = {d.key: d for d in (*NODES.values(), *NODE_MODEL.values()) if d.section == node}
    unknown = sorted(set(given) - set(defs) - {"use_sim_time", EXECUTOR.key})
    if unknown:
        raise ConfigError(f"{where}: {node}: unknown key {unknown[0]!r} (expected one of "
                          + ", ".join(defs) + ")")
    try:
        return {key: d.check(given.get(key, d.default)) for key, d in defs.items()}
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def node_values(path: str | Path | None, node: str) -> dict[str, Any]:
    """Every parameter `node` would start with from the file at `path` (None: the package's
    prototype file): its own section's (section_values) and the ``/**`` keys it declares
    (node_params), validated, defaults where the file is silent. For tools that open a
    node's hardware without the node (`rlg calibrate`)."""
    from rlg_sim.params.config import load_flat

    where = Path(path) if path is not None else default_config_path()
    flat = load_flat(where)
    shared = {d.key: flat[("/**", d.key)] for d in node_params(node) if d.section == "/**"}
    return {**section_values(where, node), **shared}


def load_model_params(path: str | Path | None = None) -> Any:
    """The model's parameters of the file at `path` (rlg_sim.params.params.load_params; None: the
    package's prototype file) with the servo calibration its servo_bridge section gives the
    prototype's joints (zero_offsets_rad, directions; validated), so that the AX-18A model
    quantises on the prototype's position grid as sim_plant does. A file whose
    servo_bridge section sets no zero_offsets_rad (a run directory's params.yaml, a file
    for the model only) leaves the model's own grid. Raises ConfigError naming the key."""
    from dataclasses import replace

    from rlg_sim.params.params import load_params

    params = load_params(path)
    sections = read_sections(path if path is not None else default_config_path())
    if "zero_offsets_rad" not in sections.get("servo_bridge", {}):
        return params
    bridge = section_values(path, "servo_bridge", sections)
    return replace(params, servo_calibration=(
        tuple(float(v) for v in bridge["zero_offsets_rad"]),
        tuple(float(v) for v in bridge["directions"])))
