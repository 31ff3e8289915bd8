"""A node's command-line ROS arguments, read before rclpy is: parameter files, its name.

rcl reads ``--ros-args ... [--]`` when rclpy.init runs, and a parameter file it cannot open
or parse ends there in a traceback (``RCLError: failed to initialize rcl: Couldn't parse
params file ...``). :func:`params_file_errors` finds the same faults first and says them in
one line: missing, unreadable, or not YAML (with the line). :func:`rcl_init_error` shortens
what rcl says about the faults only it sees (a list that mixes types, a bad ``-p``).
No ROS imports: plain functions of the argument list and the files.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import yaml


def ros_arguments(args: Sequence[str]) -> list[str]:
    """The arguments inside ``--ros-args`` sections (each ends at ``--`` or the next one)."""
    out: list[str] = []
    inside = False
    for arg in args:
        if arg == "--ros-args":
            inside = True
        elif arg == "--":
            inside = False
        elif inside:
            out.append(arg)
    return out


def params_files(args: Sequence[str]) -> list[str]:
    """The paths given with ``--params-file PATH`` in the ROS arguments of `args`, in order."""
    ros = ros_arguments(args)
    return [ros[i + 1] for i, arg in enumerate(ros[:-1]) if arg == "--params-file"]


def params_file_error(path: str) -> str | None:
    """Why the parameter file `path` cannot be read as YAML (missing, unreadable, not valid
    YAML at a line), naming it, or None. Whether its keys are right is the nodes' check."""
    where = f"parameter file {path}"
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return f"{where}: missing (no such file)"
    except IsADirectoryError:
        return f"{where}: unreadable (it is a directory)"
    except PermissionError:
        return f"{where}: unreadable (permission denied)"
    except OSError as exc:
        return f"{where}: unreadable ({exc.strerror or exc})"
    try:
        yaml.safe_load(data)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = f" at line {mark.line + 1}" if mark is not None else ""
        what = exc.problem or exc.context or "invalid"
        if exc.context and exc.problem and exc.context_mark is not None:
            what += f" ({exc.context} from line {exc.context_mark.line + 1})"
        return f"{where}: not valid YAML{line}: {what}"
    except yaml.YAMLError as exc:  # not text in an encoding YAML reads
        return f"{where}: not valid YAML: {exc}"
    return None


def params_file_errors(args: Sequence[str]) -> list[str]:
    """params_file_error for each ``--params-file`` in `args` that has one."""
    return [why for why in map(params_file_error, params_files(args)) if why]


#: rcl's "Couldn't parse params file: '--params-file PATH'. Error: WHY" (WHY ends in the C
#: source locations ", at /path/file.c:123", which say nothing to the user).
_RCL_PARAMS = re.compile(r"Couldn't parse params file: '--params-file (?P<path>.*?)'\. "
                         r"Error: (?P<why>.*)", re.S)
_RCL_WHERE = re.compile(r"(, at \S+:\d+)+\s*$")


def rcl_init_error(text: str) -> str:
    """One line from the text of rclpy.init's RCLError: the file and rcl's reason."""
    text = _RCL_WHERE.sub("", text.strip())
    m = _RCL_PARAMS.search(text)
    if m:
        return f"parameter file {m.group('path')}: {m.group('why').strip()}"
    return " ".join(text.removeprefix("failed to initialize rcl: ").split())


def logger_name(args: Sequence[str], node_name: str) -> str:
    """The node's logger name as rclpy will make it: its name and namespace after the
    ``-r __node:=NAME`` / ``-r __ns:=/NS`` remaps in `args` (dots for slashes)."""
    name, namespace = node_name, ""
    ros = ros_arguments(args)
    for flag, rule in zip(ros, ros[1:], strict=False):
        if flag not in ("-r", "--remap") or ":=" not in rule:
            continue
        lhs, value = rule.split(":=", 1)
        target, _, key = lhs.rpartition(":")
        if target and target != node_name:
            continue  # a remap for another node
        if key in ("__node", "__name"):
            name = value
        elif key == "__ns":
            namespace = value
    return ".".join([*filter(None, namespace.split("/")), name])
