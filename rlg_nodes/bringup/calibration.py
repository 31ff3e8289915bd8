"""The three calibrations of bring-up, as functions of what the devices reported (no ROS, no
device access: rlg_nodes/commands/calibrate.py reads the devices and calls these).

- IMU (``calibrate_imu``): the gear at rest on level ground. The mean specific force in sensor
  axes must be gravity along the mounting's up axis; what is left over is the accelerometer's
  offset (imu_node's ``accel_offset_mps2``, sensor axes, subtracted from every reading). The
  mean rate is the gyro's bias (informational: imu_node measures it again at every start).
  One orientation cannot tell an offset from a tilt, so the gear must be level: a tilt above
  ``max_tilt_rad`` is refused rather than written as an offset.
- Joints (``calibrate_joints``): the servos' present angles at a known pose give each joint's
  zero offset, with servo_bridge's convention joint = direction (servo - offset), so
  offset = servo - direction joint (direction +-1). A second known pose measures the
  directions (the sign of the servo's turn against the joint's). The limits are then checked:
  each must lie in the servo's 300 degrees, and the descent posture and the level
  controller's extreme targets (posture with the legs max_height_change longer and shorter)
  must lie inside them.
- Touchdown (``calibrate_touchdown``): the efforts with the gear hanging (servos holding, no
  contact) run through the detector itself (rlg_sim.model.touchdown); the largest departure of its
  signal from its own baseline is what flight noise looks like to it, and the suggested
  threshold keeps a margin above that and above the noise.

Every result lists its ``problems`` (each with the fix) and the parameter-file values it
found, ``values`` {section: {dotted key: value}}, for printing or rlg_sim.params.config_edit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rlg_nodes.drivers.ax18_table import servo_range_rad
from rlg_nodes.drivers.mpu6050 import Mounting
from rlg_sim.model.controllers import LevelController
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.model.touchdown import TouchdownDetector
from rlg_sim.params.params import Params

#: Sensor axes by index, for naming an axis with its sign ("+z", "-y").
AXES = "xyz"
#: CHOICE: 3 degrees: a spirit level does better; more tilt would write a visible roll offset.
MAX_TILT_RAD = math.radians(3.0)
#: CHOICE: a pose change below 0.2 rad (11 degrees) tells the direction too weakly.
MIN_POSE_CHANGE_RAD = 0.2
#: CHOICE: the servo's turn must match the joint's within 25 % (a joint that slipped on its
#: horn, or a wrong pose, is named rather than measured).
POSE_CHANGE_TOLERANCE = 0.25
#: CHOICE: the threshold sits at twice the largest in-flight departure and at least six
#: standard deviations of the efforts' noise, rounded up to 0.01 N m.
THRESHOLD_MARGIN = 2.0
THRESHOLD_MIN_SIGMAS = 6.0
#: CHOICE: never below 0.05 N m (about 30 steps of the load register): nearer its resolution
#: a threshold would trip on disturbances a hanging test does not show (a gust, a leg's swing).
THRESHOLD_FLOOR_NM = 0.05


class CalibrationRefusedError(ValueError):
    """The data cannot give a calibration: the gear moved, or too few samples."""


def axis_name(vector: ArrayLike) -> str:
    """The signed sensor axis (e.g. "-y") a vector (3,) points along most."""
    v = np.asarray(vector, dtype=float)
    k = int(np.argmax(np.abs(v)))
    return ("+" if v[k] >= 0 else "-") + AXES[k]


def axis_vector(name: str) -> NDArray:
    """The unit vector (3,) of a signed sensor axis name ("+z")."""
    v = np.zeros(3)
    v[AXES.index(name[1])] = 1.0 if name[0] == "+" else -1.0
    return v


# -- IMU ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImuCalibration:
    """What the gear at rest showed, sensor axes: means and standard deviations of the
    specific force [m/s^2] and the rate [rad/s] (3,) each, the axis gravity was found along,
    the tilt [rad] of gravity from the mounting's up axis, and the accelerometer offset
    [m/s^2] (3,) (None when the mounting or the tilt forbids one)."""

    samples: int
    accel_mean: NDArray
    accel_std: NDArray
    gyro_mean: NDArray
    gyro_std: NDArray
    up_axis_found: str
    up_axis_file: str
    tilt_rad: float
    accel_offset_mps2: NDArray | None
    problems: list[str] = field(default_factory=list)

    @property
    def values(self) -> dict[str, dict[str, object]]:
        out: dict[str, object] = {}
        if self.accel_offset_mps2 is not None:
            out["accel_offset_mps2"] = [round(float(v), 4) for v in self.accel_offset_mps2]
        if self.up_axis_found != self.up_axis_file:
            out["mount_up_axis"] = self.up_axis_found
        return {"imu_node": out} if out else {}


def calibrate_imu(accel: ArrayLike, gyro: ArrayLike, mounting: Mounting, gravity: float,
                  max_gyro_std_rad_s: float, max_accel_std_mps2: float,
                  max_tilt_rad: float = MAX_TILT_RAD) -> ImuCalibration:
    """The IMU's calibration from samples at rest: accel [m/s^2] and gyro [rad/s], (N, 3)
    each in sensor axes, read with no offset or bias applied; gravity [m/s^2].

    Raises CalibrationRefusedError when fewer than 10 samples came, or the gear moved (a standard
    deviation above the limits, imu_node's calibration_max_*_std)."""
    a = np.asarray(accel, dtype=float).reshape(-1, 3)
    w = np.asarray(gyro, dtype=float).reshape(-1, 3)
    if len(a) < 10 or len(a) != len(w):
        raise CalibrationRefusedError(f"{len(a)} accelerometer and {len(w)} gyro samples: expected "
                                 "as many of each, at least 10")
    a_std, w_std = a.std(axis=0), w.std(axis=0)
    for what, std, limit, unit in (("rate", w_std, max_gyro_std_rad_s, "rad/s"),
                                   ("specific force", a_std, max_accel_std_mps2, "m/s^2")):
        k = int(np.argmax(std))
        if std[k] > limit:
            raise CalibrationRefusedError(
                f"the gear moved: the {what} varied by {std[k]:.3g} {unit} (standard "
                f"deviation on sensor {AXES[k]}), expected at most {limit:g} {unit} at rest; "
                "keep the gear still and calibrate again")
    a_mean, w_mean = a.mean(axis=0), w.mean(axis=0)
    up_sensor = np.asarray(mounting.to_sensor((0.0, 0.0, 1.0)), dtype=float)
    up_file = axis_name(up_sensor)
    found = axis_name(a_mean)
    norm = float(np.linalg.norm(a_mean))
    tilt = math.acos(max(-1.0, min(1.0, float(a_mean @ up_sensor) / norm))) if norm else math.pi
    problems = []
    offset = None
    if found != up_file:
        problems.append(
            f"gravity is along sensor {found}, but mount_up_axis says {up_file}: set "
            f"mount_up_axis: \"{found}\" (and check mount_forward_axis), then calibrate again")
    elif tilt > max_tilt_rad:
        problems.append(
            f"the base is {math.degrees(tilt):.1f} deg from level (allowed "
            f"{math.degrees(max_tilt_rad):.0f}): level the gear, or the offset would hold the "
            "tilt and the estimate would be off by it")
    else:
        offset = a_mean - gravity * up_sensor
    if abs(norm - gravity) > 0.1 * gravity:
        problems.append(f"the specific force at rest is {norm:.2f} m/s^2, expected about "
                        f"{gravity:g}: check accel_range_g against the chip's range")
    return ImuCalibration(len(a), a_mean, a_std, w_mean, w_std, found, up_file, tilt, offset,
                          problems)


# -- joints ------------------------------------------------------------------------------------
def named_pose(name: str, params: Params) -> NDArray:
    """A pose's joint angles [rad] (4,) in JOINT_NAMES order, the model's angles:
    "straight-down" (each leg straight below its hip: theta1 = pi/2, theta2 = 0), "descent"
    (the posture the gear descends in), or four comma-separated angles in rad."""
    if name == "straight-down":
        return np.array([math.pi / 2, 0.0] * 2)
    if name == "descent":
        return np.tile(LevelController.joint_targets(
            np.zeros(1), params.foot_x, params.foot_y, params.leg,
            params.level.reach_margin_m)[0][0, 0], 2)
    try:
        angles = [float(v) for v in name.split(",")]
    except ValueError:
        angles = []
    if len(angles) != 4 or not all(math.isfinite(v) for v in angles):
        raise ValueError(f"pose {name!r}: expected straight-down, descent or four joint "
                         "angles in rad, e.g. 1.57,0,1.57,0 (" + ", ".join(JOINT_NAMES) + ")")
    return np.array(angles)


@dataclass(frozen=True)
class JointCalibration:
    """Zero offsets [rad] (4,) and directions (4,) in JOINT_NAMES order (servo_bridge's),
    whether each direction was measured (False: kept from the file), and the problems."""

    offsets: NDArray
    directions: NDArray
    measured_directions: NDArray
    problems: list[str] = field(default_factory=list)

    @property
    def values(self) -> dict[str, dict[str, object]]:
        return {"servo_bridge": {
            "zero_offsets_rad": [round(float(v), 4) for v in self.offsets],
            "directions": [int(v) for v in self.directions]}}


def calibrate_joints(servo_a: ArrayLike, pose_a: ArrayLike, directions: ArrayLike,
                     lower: ArrayLike, upper: ArrayLike, params: Params,
                     servo_b: ArrayLike | None = None,
                     pose_b: ArrayLike | None = None) -> JointCalibration:
    """Joint offsets from the servo angles [rad] (4,) read at pose_a (joint angles [rad],
    (4,)); directions from a second reading at pose_b when given (else the file's,
    `directions`); then servo_bridge's lower/upper limits [rad] (4,) checked (module
    docstring). params: the model (posture, leg, level controller's max height change)."""
    sa, qa = np.asarray(servo_a, dtype=float), np.asarray(pose_a, dtype=float)
    d = np.sign(np.asarray(directions, dtype=float))
    measured = np.zeros(4, dtype=bool)
    problems = []
    if servo_b is not None and pose_b is not None:
        sb, qb = np.asarray(servo_b, dtype=float), np.asarray(pose_b, dtype=float)
        for k, name in enumerate(JOINT_NAMES):
            dq, ds = qb[k] - qa[k], sb[k] - sa[k]
            if abs(dq) < MIN_POSE_CHANGE_RAD:
                continue  # this joint did not move between the poses: keep the file's
            if abs(abs(ds) - abs(dq)) > POSE_CHANGE_TOLERANCE * abs(dq):
                problems.append(
                    f"{name}: the poses differ by {dq:+.3f} rad but its servo turned "
                    f"{ds:+.3f} rad: check the pose (and that the horn does not slip)")
                continue
            d[k] = 1.0 if ds * dq > 0 else -1.0
            measured[k] = True
    offsets = sa - d * qa
    lo_servo, hi_servo = servo_range_rad()
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    for k, name in enumerate(JOINT_NAMES):
        for label, limit in (("lower", lower[k]), ("upper", upper[k])):
            servo = offsets[k] + d[k] * limit
            if not lo_servo <= servo <= hi_servo:
                problems.append(
                    f"{name}: its {label} limit {limit:+.3f} rad is servo angle {servo:+.3f} "
                    f"rad, outside the servo's [{lo_servo:+.3f}, {hi_servo:+.3f}]: remount "
                    "the horn nearer the middle of the range or narrow the limit")
    # The level controller's reach: the posture and its extreme height changes.
    extreme = params.level.max_height_change
    q_ref, _ = LevelController.joint_targets(np.array([0.0, extreme, -extreme]), params.foot_x,
                                             params.foot_y, params.leg,
                                             params.level.reach_margin_m)
    for row, what in zip(q_ref.reshape(3, 4), ("the descent posture",
                                               f"the left leg {extreme * 100:g} cm shorter",
                                               f"the left leg {extreme * 100:g} cm longer"),
                         strict=True):
        for k, name in enumerate(JOINT_NAMES):
            if not lower[k] <= row[k] <= upper[k]:
                problems.append(
                    f"{name}: {what} needs {row[k]:+.3f} rad, outside its limits "
                    f"[{lower[k]:+.3f}, {upper[k]:+.3f}]: widen lower_limits_rad/"
                    "upper_limits_rad or lower max_height_change")
    return JointCalibration(offsets, d, measured, problems)


# -- touchdown ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class TouchdownCalibration:
    """The hanging gear's efforts [N m], (4,) each in JOINT_NAMES order: mean and standard
    deviation; the detector's largest signal [N m] (its departure from its own baseline) per
    leg (2,); the suggested threshold and release [N m] and the problems."""

    samples: int
    mean: NDArray
    std: NDArray
    peak_signal: NDArray
    threshold: float
    release: float
    problems: list[str] = field(default_factory=list)

    @property
    def values(self) -> dict[str, dict[str, object]]:
        return {"/**": {"touchdown.effort_threshold_nm": self.threshold,
                        "touchdown.effort_release_nm": self.release}}


def calibrate_touchdown(efforts: ArrayLike, dt: float, params: Params,
                        watch_knees: bool = True, baseline_tau_s: float = 0.2
                        ) -> TouchdownCalibration:
    """The touchdown threshold from efforts [N m] (N, 4) (JOINT_NAMES order) sampled every
    dt [s] with the gear hanging, through the detector the nodes run. Raises
    CalibrationRefusedError for fewer than 1 s of samples, or if the load changed between
    the first and the last third of the recording (the gear was not hanging free)."""
    e = np.asarray(efforts, dtype=float).reshape(-1, 4)
    if len(e) * dt < 1.0:
        raise CalibrationRefusedError(f"{len(e)} samples of {dt:g} s: expected at least 1 s of "
                                 "the gear hanging")
    td = params.touchdown
    detector = TouchdownDetector(td, 1, (0, 1) if watch_knees else (0,), baseline_tau_s)
    peak = np.zeros(2)
    # The baseline settles over a few time constants: the first ones are not flight noise.
    settle = int(math.ceil(3 * baseline_tau_s / dt))
    for k, row in enumerate(e):
        detector.update(row.reshape(1, 2, 2), dt)
        if k >= settle:
            peak = np.maximum(peak, detector.signal[0])
    std = e[settle:].std(axis=0) if len(e) > settle + 1 else e.std(axis=0)
    watched = std.reshape(2, 2)[:, : (2 if watch_knees else 1)]
    suggested = max(THRESHOLD_MARGIN * float(peak.max()),
                    THRESHOLD_MIN_SIGMAS * float(watched.max()))
    threshold = math.ceil(suggested * 100.0 - 1e-9) / 100.0
    threshold = max(threshold, THRESHOLD_FLOOR_NM)
    release = round(threshold * td.release / td.threshold, 3)
    # A load that changed on the way (a foot on something, a hand on a leg) is no flight.
    third = len(e) // 3
    first = e[settle:settle + third]
    shift = np.abs(e[-third:].mean(axis=0) - first.mean(axis=0))
    # The noise from successive differences, which a step in the middle does not inflate
    # (for Gaussian noise the median |difference| is 0.954 sigma).
    noise = np.median(np.abs(np.diff(e[settle:], axis=0)), axis=0) / 0.954
    allowed = np.maximum(THRESHOLD_FLOOR_NM, THRESHOLD_MIN_SIGMAS * noise)
    k = int(np.argmax(shift - allowed))
    if shift[k] > allowed[k]:
        raise CalibrationRefusedError(
            f"the load on {JOINT_NAMES[k]} changed by {shift[k]:.3f} N m during the recording: "
            "was the gear touched, or did a foot touch something? Keep it hanging free")
    problems = []
    if td.threshold < threshold:
        problems.append(f"touchdown.effort_threshold_nm is {td.threshold:g} N m, below the "
                        f"{threshold:g} N m this noise needs: in-flight touchdowns are likely")
    return TouchdownCalibration(len(e), e.mean(axis=0), std, peak, threshold, release, problems)


def value_lines(values: dict[str, dict[str, object]]) -> list[str]:
    """The values as parameter-file lines to paste, section by section."""
    from rlg_sim.params.config_edit import format_value

    def emit(tree: dict, depth: int) -> None:
        for key, value in tree.items():
            pad = "    " + "  " * depth
            if isinstance(value, dict):
                out.append(f"{pad}{key}:")
                emit(value, depth + 1)
            else:
                out.append(f"{pad}{key}: {format_value(value)}")

    out: list[str] = []
    for section, keys in values.items():
        tree: dict = {}
        for key, value in keys.items():
            *groups, leaf = key.split(".")
            node = tree
            for g in groups:
                node = node.setdefault(g, {})
            node[leaf] = value
        out += [f"{section}:", "  ros__parameters:"]
        emit(tree, 0)
    return out


def as_floats(values: Sequence[float]) -> list[float]:
    """A vector as plain floats (for JSON)."""
    return [float(v) for v in values]
