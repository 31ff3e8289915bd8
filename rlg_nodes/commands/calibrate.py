"""`rlg calibrate imu|joints|touchdown`: bring-up calibrations on the real gear (or the
emulated devices), printed as parameter-file lines or written into the file (--write).

The devices are opened as the nodes open them, from the file's imu_node and servo_bridge
sections; the arithmetic is rlg_nodes.bringup.calibration's. No ROS: run it with the nodes
stopped (they would hold the bus). Exit status: 0 calibrated, 1 refused or problems found
(nothing written), 2 bad usage, parameter file or device.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

#: What each calibration reads, for --help.
KINDS = {
    "imu": "the gear at rest on level ground: accelerometer offsets, gyro bias, the mounting",
    "joints": "the legs at a known pose: zero offsets (and directions with --then), limits",
    "touchdown": "the gear hanging, servos holding: in-flight load noise, a threshold",
}


class DeviceError(RuntimeError):
    """A device that cannot be opened or does not answer as expected."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="calibrate the IMU, the joints or the touchdown threshold",
        description="Bring-up calibrations on the gear, with the nodes stopped: "
        + "; ".join(f"{k}: {v}" for k, v in KINDS.items())
        + ". Prints what it measured and the parameter-file lines to paste, or writes them "
        "into a parameter file with --write (its comments and layout kept). Exit status 0 "
        "calibrated, 1 refused or problems found (nothing written), 2 bad usage or device.")
    p.add_argument("kind", choices=tuple(KINDS), help="what to calibrate")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file the devices are opened from (default: the package's "
                   "config/prototype.yaml)")
    p.add_argument("--write", type=Path, default=None, metavar="FILE",
                   help="write the values into this parameter file (e.g. the --config file)")
    p.add_argument("--json", action="store_true", help="print exactly one JSON object")
    p.add_argument("--port", default=None, help="servo port (default: servo_bridge's port)")
    p.add_argument("--samples", type=int, default=None,
                   help="imu: samples to average (default: imu_node's calibration_samples)")
    p.add_argument("--duration", type=float, default=5.0,
                   help="touchdown: seconds of the hanging gear to record (default 5)")
    p.add_argument("--pose", default="straight-down",
                   help="joints: the pose the legs are in: straight-down, descent, or four "
                   "joint angles in rad (left_hip,left_knee,right_hip,right_knee)")
    p.add_argument("--then", default=None, metavar="POSE",
                   help="joints: a second pose to measure the directions: after the first "
                   "reading it waits for Enter while the legs are moved there")
    p.set_defaults(func=run)


def run(args: argparse.Namespace, wait: Callable[[str], None] | None = None,
        imu_bus: Any = None) -> int:
    """The command; `wait` shows a prompt and returns when the user is ready (default: Enter
    on stdin), `imu_bus` replaces the IMU's bus (an I2cBus: tests pass an emulator)."""
    from rlg_nodes.bringup.calibration import CalibrationRefusedError
    from rlg_sim.params.config import ConfigError, default_config_path

    args.config = args.config if args.config is not None else default_config_path()
    wait = wait if wait is not None else _wait_for_enter
    try:
        _check_args(args)
        if args.kind == "imu":
            result, measured = _imu(args, imu_bus)
        elif args.kind == "joints":
            result, measured = _joints(args, wait)
        else:
            result, measured = _touchdown(args)
    except CalibrationRefusedError as exc:
        return _report(args, None, {}, [f"refused: {exc}"], code=1)
    except (ConfigError, ValueError, DeviceError) as exc:
        print(f"rlg calibrate {args.kind}: {exc}", file=sys.stderr)
        return 2
    problems = list(result.problems)
    written = None
    if args.write is not None and not problems and result.values:
        try:
            written = _write(args.write, result.values, args.kind)
        except (OSError, ValueError, ConfigError) as exc:
            print(f"rlg calibrate {args.kind}: --write {args.write}: {exc}", file=sys.stderr)
            return 2
    return _report(args, result, measured, problems, code=1 if problems else 0,
                   written=written)


def _check_args(args: argparse.Namespace) -> None:
    if args.samples is not None and args.samples < 10:
        raise ValueError(f"--samples {args.samples}: expected at least 10")
    if not args.duration >= 1.0:
        raise ValueError(f"--duration {args.duration}: expected at least 1 s")


def _wait_for_enter(prompt: str) -> None:
    print(prompt + " Press Enter when ready.", file=sys.stderr, flush=True)
    sys.stdin.readline()


# -- IMU --------------------------------------------------------------------------------------
@contextlib.contextmanager
def _imu_driver(p: dict[str, Any], bus: Any) -> Iterator[Any]:
    """The MPU-6050 of imu_node's parameters, with no offset or bias applied (raw means)."""
    from rlg_nodes.drivers import mpu6050_registers as regs
    from rlg_nodes.drivers.mpu6050 import Mounting, Mpu6050, Mpu6050Error
    from rlg_sim.model.tilt_filter import specific_force_at_rest

    own = bus is None
    name = p["i2c_device_path"] or f"/dev/i2c-{p['i2c_bus']}"
    if own and p["device"] == "emulated":
        from rlg_nodes.emulators.mpu6050 import Mpu6050Emulator

        bus = Mpu6050Emulator(address=p["i2c_address"], seed=p["emulated_seed"],
                              time_mode="clock", clock=time.monotonic, name="emulated")
        mounting = Mounting(p["mount_forward_axis"], p["mount_up_axis"])
        bus.set_motion(mounting.to_sensor(specific_force_at_rest(
            p["emulated_roll_rad"], p["emulated_pitch_rad"], regs.STANDARD_GRAVITY_M_S2)),
            (0.0, 0.0, 0.0))
        name = "emulated"
    elif own:
        import smbus2

        try:
            bus = smbus2.SMBus(name)
        except OSError as exc:
            raise DeviceError(f"cannot open I2C bus {name}: {exc} (is I2C enabled, and this "
                              "user in the i2c group?)") from exc
    try:
        yield Mpu6050(bus, p["i2c_address"], accel_range_g=p["accel_range_g"],
                      gyro_range_dps=p["gyro_range_dps"], dlpf_cfg=p["dlpf_cfg"],
                      sample_rate_div=p["sample_rate_div"],
                      accept_who_am_i=regs.KNOWN_CLONE_WHO_AM_I if p["accept_clone"] else (),
                      bus_name=name, read_retries=p["read_retries"],
                      frozen_after_reads=p["frozen_after_reads"])
    except Mpu6050Error as exc:
        raise DeviceError(str(exc)) from exc
    finally:
        if own:
            with contextlib.suppress(OSError):
                bus.close()


def _imu(args: argparse.Namespace, bus: Any) -> tuple[Any, dict[str, Any]]:
    import numpy as np  # start-up time: `rlg --help` lists this command without numpy

    from rlg_nodes.bringup.calibration import as_floats, calibrate_imu
    from rlg_nodes.drivers.mpu6050 import Mounting, Mpu6050Error
    from rlg_nodes.ros.node_params import node_values
    from rlg_sim.params.params import load_params

    p = node_values(args.config, "imu_node")
    gravity = load_params(args.config).leg.g
    n = args.samples if args.samples is not None else max(p["calibration_samples"], 10)
    period = 1.0 / p["rate_hz"]
    accel, gyro = np.empty((n, 3)), np.empty((n, 3))
    with _imu_driver(p, bus) as driver:
        try:
            # CHOICE: 0.2 s discarded first: the chip's start-up (its data registers read 0
            # until the first sample) and the DLPF's settling take less.
            for _ in range(int(0.2 / period) + 1):
                driver.read()
                time.sleep(period)
            for k in range(n):
                sample = driver.read()
                accel[k], gyro[k] = sample.accel, sample.gyro
                time.sleep(period)
        except Mpu6050Error as exc:
            raise DeviceError(str(exc)) from exc
        who = driver.who_am_i
    result = calibrate_imu(accel, gyro, Mounting(p["mount_forward_axis"], p["mount_up_axis"]),
                           gravity, p["calibration_max_gyro_std_rad_s"],
                           p["calibration_max_accel_std_mps2"])
    measured = {
        "samples": result.samples, "who_am_i": who,
        "accel_mean_mps2": as_floats(result.accel_mean),
        "accel_std_mps2": as_floats(result.accel_std),
        "gyro_bias_rad_s": as_floats(result.gyro_mean),
        "gyro_std_rad_s": as_floats(result.gyro_std),
        "gravity_axis": result.up_axis_found, "tilt_rad": result.tilt_rad,
    }
    return result, measured


# -- servos -----------------------------------------------------------------------------------
@contextlib.contextmanager
def _servo_bus(args: argparse.Namespace) -> Iterator[tuple[Any, Any, dict[str, Any]]]:
    """servo_bridge's bus, open and checked (ping and model of every servo), and its
    parameters; torque off when it closes (the servos' safe state, fault_action aside). The
    file's offsets and limits are not checked here: they are what is being calibrated."""
    from rlg_nodes.drivers.dynamixel_bus import BusConfig, BusError, DynamixelBus
    from rlg_nodes.ros.node_params import node_values

    p = node_values(args.config, "servo_bridge")
    if args.port is not None:
        p["port"] = args.port
    bus = DynamixelBus(BusConfig.from_parameters(p))
    try:
        bus.open()
        bus.check_servos()
    except BusError as exc:
        bus.close()
        raise DeviceError(str(exc)) from exc
    try:
        yield bus, p
    finally:
        with contextlib.suppress(BusError):
            bus.torque_off_all()
        bus.close()


def _feedback(bus: Any, ids: list[int]) -> list[Any]:
    """One cycle's feedback (ax18_table.Feedback) of the servos `ids`, in that order."""
    by_id = {r.servo_id: r for r in bus.read_feedback()}
    missing = [i for i in ids if not by_id.get(i) or not by_id[i].ok]
    if missing:
        raise DeviceError(f"servo(s) {missing} stopped answering")
    return [by_id[i].feedback for i in ids]


def _joints(args: argparse.Namespace, wait: Callable[[str], None]) -> tuple[Any, dict]:
    import numpy as np  # start-up time: `rlg --help` lists this command without numpy

    from rlg_nodes.bringup.calibration import as_floats, calibrate_joints, named_pose
    from rlg_sim.params.params import load_params

    params = load_params(args.config)
    pose_a = named_pose(args.pose, params)
    pose_b = named_pose(args.then, params) if args.then is not None else None
    with _servo_bus(args) as (bus, p):
        ids = list(p["servo_ids"])
        bus.torque_off_all()  # the legs are posed by hand
        wait(f"Torque is off: put the legs in the pose {args.pose}.")
        servo_a = np.array([f.position_rad for f in _feedback(bus, ids)])
        servo_b = None
        if pose_b is not None:
            wait(f"Now move the legs to the pose {args.then}.")
            servo_b = np.array([f.position_rad for f in _feedback(bus, ids)])
    result = calibrate_joints(servo_a, pose_a, p["directions"], p["lower_limits_rad"],
                              p["upper_limits_rad"], params, servo_b, pose_b)
    measured = {"pose": args.pose, "pose_rad": as_floats(pose_a),
                "servo_rad": as_floats(servo_a),
                "directions_measured": [bool(v) for v in result.measured_directions]}
    if servo_b is not None:
        measured |= {"then": args.then, "then_servo_rad": as_floats(servo_b)}
    return result, measured


def _touchdown(args: argparse.Namespace) -> tuple[Any, dict]:
    import numpy as np  # start-up time: `rlg --help` lists this command without numpy

    from rlg_nodes.bringup.calibration import as_floats, calibrate_touchdown
    from rlg_nodes.drivers.dynamixel_bus import BusError
    from rlg_nodes.ros.node_params import node_values
    from rlg_sim.params.params import load_params

    params = load_params(args.config)
    detector = node_values(args.config, "touchdown_detector")
    with _servo_bus(args) as (bus, p):
        ids, direction = list(p["servo_ids"]), np.array(p["directions"], dtype=float)
        try:
            bus.configure()  # the servos' compliance as servo_bridge sets it
        except BusError as exc:
            raise DeviceError(str(exc)) from exc
        # Hold where they are (goal = present position: nothing jumps), then read.
        bus.write_goals({i: f.position_ticks for i, f in zip(ids, _feedback(bus, ids),
                                                             strict=True)})
        bus.set_torque(True)
        period = 1.0 / p["rate_hz"]
        n = int(round(args.duration / period))
        efforts = np.empty((n, 4))
        for k in range(n):
            # joint frame: the servo's effort times the joint's direction (servo_bridge's)
            efforts[k] = direction * [f.effort_nm for f in _feedback(bus, ids)]
            time.sleep(period)
    result = calibrate_touchdown(efforts, period, params, detector["watch_knees"],
                                 detector["baseline_tau_s"])
    measured = {"samples": result.samples, "period_s": period,
                "effort_mean_nm": as_floats(result.mean),
                "effort_std_nm": as_floats(result.std),
                "peak_signal_nm": as_floats(result.peak_signal)}
    return result, measured


# -- output -----------------------------------------------------------------------------------
def _write(path: Path, values: dict[str, dict[str, object]], kind: str) -> Path:
    """Set the values in the parameter file at path, then check it still loads."""
    from rlg_nodes.ros.node_params import section_values
    from rlg_sim.params.config_edit import set_values
    from rlg_sim.params.params import load_params

    text = path.read_text()
    note = f"rlg calibrate {kind}, {time.strftime('%Y-%m-%d %H:%M')}"
    for section, keys in values.items():
        text = set_values(text, section, keys, note=note)
    tmp = path.with_name(path.name + ".rlg-tmp")
    tmp.write_text(text)
    try:
        load_params(tmp)
        for section in values:
            if section != "/**":
                section_values(tmp, section)
    except Exception:
        tmp.unlink()
        raise
    tmp.replace(path)
    return path


def _report(args: argparse.Namespace, result: Any, measured: dict, problems: list[str],
            code: int, written: Path | None = None) -> int:
    from rlg_nodes.bringup.calibration import value_lines

    values = result.values if result is not None else {}
    if args.json:
        print(json.dumps({"kind": args.kind, "ok": code == 0, "measured": measured,
                          "values": values, "problems": problems,
                          "written": str(written) if written else None}))
        return code
    for key, value in measured.items():
        if isinstance(value, float):
            value = f"{value:.5g}"
        elif isinstance(value, list):
            value = "[" + ", ".join(f"{v:.5g}" if isinstance(v, float) else str(v)
                                    for v in value) + "]"
        print(f"{key}: {value}")
    for problem in problems:
        print(f"PROBLEM: {problem}")
    if values:
        print("\nparameter-file lines:" if not problems else
              "\nwhat it found (not written: fix the problems first):")
        print("\n".join(value_lines(values)))
    if written:
        print(f"\nwritten into {written}")
    return code
