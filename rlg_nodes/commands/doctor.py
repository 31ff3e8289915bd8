"""`rlg doctor`: the first command on the real gear (rlg_nodes.bringup.doctor); no ROS."""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "doctor", help="check the servo bus and the IMU against the parameter file",
        description="Finds the serial adapters and I2C buses, pings every servo id (0-253) "
        "at the AX-18A's baud rates through dynamixel_sdk (Protocol 1.0 has no broadcast "
        "ping: one ping per id and rate; an empty bus takes 6-13 s at a 1 ms latency "
        "timer, about 35 s at the FTDI default of 16 ms), reads each servo's control table, "
        "checks the FTDI latency timer, reads the MPU-6050's WHO_AM_I and a few samples at "
        "0x68/0x69, and prints what is right, what is wrong and how to fix it, and the "
        "parameter-file lines that match. Exit code 0: all right, 1: problems found, "
        "2: bad usage. Starts no ROS.")
    p.add_argument("--port", action="append", default=[], metavar="P",
                   help="a serial port to scan besides the listed adapters (repeatable)")
    p.add_argument("--i2c-bus", action="append", default=[], type=int, metavar="N",
                   help="an I2C bus number (/dev/i2c-N) to check besides the ones found "
                   "(repeatable)")
    p.add_argument("--only", action="store_true",
                   help="check only the --port and --i2c-bus given, not the ones found")
    p.add_argument("--ids", default="0-253", metavar="A-B",
                   help="servo ids to ping: a range A-B or a comma list (default: 0-253)")
    p.add_argument("--baud", action="append", type=int, default=[], metavar="BIT_S",
                   help="a baud rate to scan (repeatable; default: 1000000, 57600, 500000, "
                   "115200)")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file (default: the package's config/prototype.yaml)")
    p.add_argument("--json", action="store_true",
                   help="print exactly one JSON object (fields in the README) instead of the "
                   "table")
    p.set_defaults(func=run)


def parse_ids(text: str) -> list[int]:
    """'A-B' or 'a,b,c' -> the ids; ValueError naming what was wrong."""
    from rlg_nodes.drivers.ax18_table import MAX_SERVO_ID

    try:
        if "-" in text:
            lo, hi = (int(x) for x in text.split("-", 1))
            ids = list(range(lo, hi + 1))
        else:
            ids = [int(x) for x in text.split(",")]
    except ValueError:
        raise ValueError(f"--ids {text!r}: expected a range A-B or a comma list of ids "
                         f"0..{MAX_SERVO_ID}") from None
    if not ids or any(not 0 <= i <= MAX_SERVO_ID for i in ids):
        raise ValueError(f"--ids {text!r}: expected ids 0..{MAX_SERVO_ID}, at least one")
    return ids


def run(args: argparse.Namespace, **seams: Any) -> int:
    """Run the checks; `seams` go to run_doctor (port_factory, bus_factory, list_ports,
    i2c_dev_dir, latency_root, between_reads: the tests' emulated devices)."""
    from rlg_nodes.bringup import doctor
    from rlg_nodes.drivers.ax18_table import SDK_BAUD_RATES
    from rlg_nodes.ros.node_params import section_values
    from rlg_sim.params.config import ConfigError, default_config_path

    path = args.config if args.config is not None else default_config_path()
    try:
        ids = parse_ids(args.ids)
        for b in args.baud:
            if b not in SDK_BAUD_RATES:
                raise ValueError(f"--baud {b}: expected one dynamixel_sdk sets ("
                                 + ", ".join(map(str, SDK_BAUD_RATES)) + ")")
        for n in args.i2c_bus:
            if not 0 <= n <= 255:
                raise ValueError(f"--i2c-bus {n}: expected a bus number 0..255")
        if args.only and not (args.port or args.i2c_bus):
            raise ValueError("--only: expected at least one --port or --i2c-bus to check")
        expected = doctor.Expected.from_sections(section_values(path, "servo_bridge"),
                                                 section_values(path, "imu_node"))
    except (ConfigError, ValueError, OSError) as exc:
        print(f"rlg doctor: {exc}", file=sys.stderr)
        return 2
    between: Callable[[], None] = seams.pop("between_reads", lambda: time.sleep(0.005))
    report = doctor.run_doctor(
        expected, str(path), ports=args.port, i2c_buses=args.i2c_bus, discover=not args.only,
        ids=ids, bauds=args.baud or doctor.SCAN_BAUDS, between_reads=between, **seams)
    if args.json:
        print(json.dumps(report.to_json()))
    else:
        sys.stdout.write(doctor.format_report(report))
    return 0 if report.ok else 1
