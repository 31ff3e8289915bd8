"""`rlg urdf`: the gear's URDF, built from the parameter file, on stdout (rlg_sim.views.urdf)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "urdf", help="print the gear's URDF, built from the parameter file",
        description="Print the gear's URDF built from the parameter file: base_link (x "
        "forward, y left, z up; REP 103) with imu_link at the base's CoM, per leg an upper "
        "and a lower link and a foot, and the revolute joints left_hip, left_knee, "
        "right_hip, right_knee whose angles are the model's (as joint_states reports "
        "them), limited to servo_bridge's lower/upper limits in the file. The package's "
        "urdf/rlg.urdf is this for the default file.")
    p.add_argument("--config", type=Path, default=None,
                   help="parameter file (default: the package's config/prototype.yaml)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # start-up time: the URDF builder loads numpy, which `rlg --help` does without
    from rlg_nodes.ros.robot_description import urdf_for_file
    from rlg_sim.params.config import ConfigError

    try:
        text = urdf_for_file(args.config)
    except (ConfigError, ValueError) as exc:
        print(f"rlg urdf: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0
