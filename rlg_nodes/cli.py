"""`rlg`: the project's command-line front end (simulation, emulators, launch, bags, plots).

Each subcommand lives in its own module under rlg_nodes.commands and registers itself; the
modules import heavy dependencies (rclpy, matplotlib) only inside the command they serve.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: Modules under rlg_nodes.commands, one per subcommand, in --help order.
COMMAND_MODULES = (
    "sim",
    "emulate_servos",
    "sweep",
    "campaign",
    "launch",
    "bag",
    "plot",
    "compare",
    "animate",
    "urdf",
    "doctor",
    "calibrate",
    "fit",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rlg", description="Robotic helicopter landing gear: simulation and ROS 2 tools."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(f"rlg_nodes.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
