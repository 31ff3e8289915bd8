"""A node that cannot start says why in one line and exits 2: a parameter file missing,
unreadable or not YAML (checked before rclpy starts), or one only rcl refuses; the line is
logged under the node's name, as a hardware node's failure at configure is. The node executables
run as processes, as installed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rlg_nodes.ros.ros_args import (
    logger_name,
    params_file_error,
    params_files,
    rcl_init_error,
)

REPO = Path(__file__).resolve().parent.parent
BIN = Path(sys.executable).parent
CONFIG = REPO / "config" / "prototype.yaml"
NODES = ("touchdown_detector", "level_controller", "imu_node", "servo_bridge", "sim_plant",
         "bag_recorder")
#: A flow sequence left open: PyYAML stops at line 4 (the first line it cannot take).
BAD_YAML = "level_controller:\n  ros__parameters:\n    gains: [1, 2\n    rate_hz: 3\n"


def test_params_files_are_read_from_the_ros_arguments_only():
    args = ["node", "--params-file", "app.yaml", "--ros-args", "-p", "a:=1", "--params-file",
            "one.yaml", "--", "--params-file", "app2.yaml", "--ros-args", "--params-file",
            "two.yaml"]
    assert params_files(args) == ["one.yaml", "two.yaml"]
    assert params_files(["node", "--ros-args", "--params-file"]) == []  # rcl's to refuse


def test_a_parameter_file_fault_is_named_in_words(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_YAML)
    tab = tmp_path / "tab.yaml"
    tab.write_text("a:\n\tb: 1\n")
    assert params_file_error(str(tmp_path / "none.yaml")) == (
        f"parameter file {tmp_path / 'none.yaml'}: missing (no such file)")
    assert params_file_error(str(tmp_path)) == (
        f"parameter file {tmp_path}: unreadable (it is a directory)")
    assert params_file_error(str(bad)).startswith(f"parameter file {bad}: not valid YAML at "
                                                  "line 4: expected ',' or ']'")
    assert "not valid YAML at line 2" in params_file_error(str(tab))
    assert params_file_error(str(CONFIG)) is None


def test_what_only_rcl_refuses_is_shortened_to_the_file_and_the_reason():
    text = ("failed to initialize rcl: Couldn't parse params file: '--params-file /x/p.yaml'. "
            "Error: Sequence should be of same type. Value type 'string' do not belong at "
            "line_num 3, at /project/src/parse.c:435, at /project/src/rcl/arguments.c:415")
    assert rcl_init_error(text) == ("parameter file /x/p.yaml: Sequence should be of same "
                                    "type. Value type 'string' do not belong at line_num 3")
    assert rcl_init_error("failed to initialize rcl: bad remap, at /a/b.c:1") == "bad remap"


def test_the_logger_name_follows_the_node_remaps():
    assert logger_name(["n"], "imu_node") == "imu_node"
    assert logger_name(["n", "--ros-args", "-r", "__node:=imu2", "-r", "__ns:=/gear/front"],
                       "imu_node") == "gear.front.imu2"
    assert logger_name(["n", "--ros-args", "-r", "other:__node:=x"], "imu_node") == "imu_node"


def _run(env: dict, executable: str, *ros_args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / executable), "--ros-args", *ros_args], env=env,
                          capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)


def _one_line(proc: subprocess.CompletedProcess, node: str) -> str:
    """The one line on stderr (nothing else there, no traceback), logged under `node`."""
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert len(lines) == 1 and "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert "[FATAL]" in lines[0] and f"[{node}]: cannot start: " in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("node", NODES)
def test_a_missing_parameter_file_stops_every_node_in_one_line(ros_env, tmp_path, node):
    missing = tmp_path / "no such dir" / "gear.yaml"
    line = _one_line(_run(ros_env, node, "--params-file", str(CONFIG), "--params-file",
                          str(missing)), node)
    assert line.endswith(f"parameter file {missing}: missing (no such file)")


def test_a_parameter_file_that_is_not_yaml_is_named_with_its_line(ros_env, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(BAD_YAML)
    line = _one_line(_run(ros_env, "level_controller", "--params-file", str(bad)),
                     "level_controller")
    assert f"parameter file {bad}: not valid YAML at line 4:" in line


def test_a_directory_for_a_parameter_file_is_unreadable(ros_env, tmp_path):
    line = _one_line(_run(ros_env, "touchdown_detector", "--params-file", str(tmp_path)),
                     "touchdown_detector")
    assert line.endswith(f"parameter file {tmp_path}: unreadable (it is a directory)")


def test_a_file_only_rcl_refuses_is_one_line_too(ros_env, tmp_path):
    """Valid YAML, but rcl takes no list of mixed types: its RCLError, in one line."""
    mixed = tmp_path / "mixed.yaml"
    mixed.write_text("touchdown_detector:\n  ros__parameters:\n    x: [1, \"a\"]\n")
    line = _one_line(_run(ros_env, "touchdown_detector", "--params-file", str(mixed),
                          "-r", "__ns:=/gear"), "gear.touchdown_detector")
    assert f"parameter file {mixed}: Sequence should be of same type" in line
    assert "parse.c" not in line


def test_a_bad_start_value_is_logged_under_the_nodes_name(ros_env):
    line = _one_line(_run(ros_env, "touchdown_detector", "-p", "touchdown.debounce_s:=-1.0"),
                     "touchdown_detector")
    assert "touchdown.debounce_s" in line


def _named_lines(proc: subprocess.CompletedProcess, node: str) -> list[str]:
    """Every line the node wrote (stderr: rcutils' console), each carrying `[node]`; the
    node stopped with status 2 and no traceback."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert lines and "Traceback" not in proc.stdout + proc.stderr, proc.stderr
    assert all(f"[{node}]: " in line for line in lines), proc.stderr
    return lines


def test_a_hardware_start_up_failure_is_logged_under_the_nodes_name(ros_env, tmp_path):
    """servo_bridge's configure (autostart) cannot open the port the node-named override
    gives it: the port it used, the failure and the FATAL line all name servo_bridge, or the
    name a remap gives it."""
    port = tmp_path / "ttyACM9"
    lines = _named_lines(_run(ros_env, "servo_bridge", "--params-file", str(CONFIG), "-p",
                              f"servo_bridge:port:={port}"), "servo_bridge")
    assert any(f"servo bus: port {port} at 1000000 bit/s, ids [1, 2, 3, 4]" in line
               for line in lines), lines
    assert f"[servo_bridge]: cannot start: configure failed: cannot open servo port {port}" \
        in lines[-1] and "[FATAL]" in lines[-1]
    remapped = _named_lines(_run(ros_env, "servo_bridge", "-r", "__node:=front_servos", "-p",
                                 f"port:={port}"), "front_servos")
    assert "[front_servos]: cannot start: configure failed" in remapped[-1]
    missing = "/dev/i2c-rlg-no-such-bus"  # (a /dev/ path, as the node checks)
    imu = _named_lines(_run(ros_env, "imu_node", "--params-file", str(CONFIG), "-p",
                            f"imu_node:i2c_device_path:={missing}"), "imu_node")
    assert f"cannot start: configure failed: cannot open I2C bus {missing}" in imu[-1]


def test_a_global_override_loses_to_the_nodes_own_file_section(ros_env, tmp_path):
    """Why the README names the node in `-p servo_bridge:port:=...`: a plain `-p port:=...`
    is overridden by the file's servo_bridge section, and the node says which port it used."""
    lines = _named_lines(_run(ros_env, "servo_bridge", "--params-file", str(CONFIG), "-p",
                              f"port:={tmp_path / 'ttyACM9'}"), "servo_bridge")
    assert any("servo bus: port /dev/ttyUSB0 " in line for line in lines), lines
