"""The launch profiles are defined once: `rlg launch` and launch/*.launch.py agree."""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from rlg_nodes.ros import launch_profiles as lp
from rlg_sim.params.config import default_config_path

REPO = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize("name", ["sim", "hardware"])
def test_launch_file_builds_its_description_from_the_profile(name):
    source = (REPO / "launch" / f"{name}.launch.py").read_text()
    tree = ast.parse(source)
    calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, "id", None) == "launch_description"]
    assert len(calls) == 1 and calls[0].args[0].value == name
    entry = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    assert [f.name for f in entry] == ["generate_launch_description"]


@pytest.mark.parametrize("name", ["sim", "hardware"])
def test_ros2_launch_nodes_and_rlg_launch_commands_are_the_same_nodes(name, tmp_path):
    params = tmp_path / "p.yaml"
    nodes = lp.ros2_launch_nodes(name, str(params))
    commands = [lp.command(spec, params) for spec in lp.profile(name)]
    assert [n["executable"] for n in nodes] == [s.executable for s in lp.profile(name)]
    for node, cmd, spec in zip(nodes, commands, lp.profile(name), strict=True):
        assert node["package"] == "rlg" and node["name"] == spec.executable
        assert node["parameters"] == [str(params), spec.launch_parameters(str(params))]
        assert cmd[:3] == [sys.executable, "-m", spec.module]
        assert cmd[cmd.index("--params-file") + 1] == str(params)
        # Overrides are named for the node and follow the file: a node's own section of a
        # --params-file beats a global `-p key:=value`, not `-p node:key:=value`.
        after = cmd[cmd.index("--params-file") + 2:]
        own = f"{spec.executable}:"
        assert (f"{own}use_sim_time:=true" in after) == spec.use_sim_time
        for key, value in spec.parameters.items():  # the same parameters, both ways
            assert f"{own}{key}:={value}" in after
        if spec.params_file_parameter:  # given the file's path, both ways
            assert node["parameters"][1][spec.params_file_parameter] == str(params)
            assert f"{own}{spec.params_file_parameter}:={params}" in after
        assert all(a.startswith(own) for a, b in zip(after[1:], after[:-1], strict=True)
                   if b == "-p")
    if name == "sim":  # sim_plant shapes its IMU and servos from imu_node's, servo_bridge's
        assert lp.SIM[0].params_file_parameter == "config_file"
    # Every executable is installed by setup.py under that name.
    setup = (REPO / "setup.py").read_text()
    for spec in lp.profile(name):
        assert f'"{spec.executable} = {spec.module}:main"' in setup


def test_profiles_content_and_environment():
    assert [s.executable for s in lp.SIM] == ["sim_plant", "touchdown_detector",
                                              "level_controller", "gear_visualizer"]
    assert [s.executable for s in lp.HARDWARE] == ["imu_node", "servo_bridge",
                                                   "touchdown_detector", "level_controller",
                                                   "gear_visualizer"]
    # --no-visualizer: the same profile without it, in rlg launch and in ros2 launch
    for name in ("sim", "hardware"):
        without = lp.profile(name, visualizer=False)
        assert [s.executable for s in without] == [
            s.executable for s in lp.profile(name) if s.executable != "gear_visualizer"]
        assert [n["executable"] for n in lp.ros2_launch_nodes(name, "p.yaml", False)] == [
            s.executable for s in without]
    # the visualizer builds its URDF and terrain from the file the profile runs
    assert all(s.params_file_parameter == "config_file" for s in lp.PROFILES["sim"][3:])
    assert lp.HARDWARE[-1].params_file_parameter == "config_file"
    # ros2 launch has no step that calls sim/start: the plant waits for its observers.
    assert lp.SIM[0].parameters["autostart_wait_s"] > 0
    assert lp.environment("sim", {})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert lp.environment("sim", {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})[
        "ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in lp.environment("hardware", {})
    with pytest.raises(ValueError, match="expected one of sim, hardware"):
        lp.profile("moon")


@pytest.mark.parametrize(("profile", "user", "expected"), [
    ("sim", None, "LOCALHOST"), ("sim", "SUBNET", "SUBNET"), ("hardware", None, None)])
def test_launcher_process_takes_the_profiles_discovery_range(monkeypatch, profile, user,
                                                             expected):
    if user is None:
        monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    else:
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", user)
    lp.apply_discovery_range(profile)
    assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == expected


def test_hardware_launch_without_the_servos_says_which_node_failed_and_why(ros_env, tmp_path):
    """The managed bring-up stops at servo_bridge's configure, says why in the node's words,
    and takes the IMU, already active, down again (deactivate, cleanup)."""
    config = yaml.safe_load(Path(default_config_path()).read_text())
    config["servo_bridge"]["ros__parameters"]["port"] = str(tmp_path / "no-such-port")
    # the IMU is there (emulated): only the servos are missing, so servo_bridge is the node
    # that fails (with no /dev/i2c-1 here, imu_node would fail first)
    config["imu_node"]["ros__parameters"]["device"] = "emulated"
    path = tmp_path / "gear.yaml"
    path.write_text(yaml.safe_dump(config))
    res = subprocess.run([sys.executable, "-m", "rlg_nodes.cli", "launch", "hardware",
                          "--config", str(path), "--log-dir", str(tmp_path / "logs")],
                         env=ros_env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 1, res.stderr
    assert "bring-up stopped: servo_bridge configure failed" in res.stderr
    assert "[servo_bridge]" in res.stderr and "no-such-port" in res.stderr
    steps = [line.split("] ", 1)[1].split(" in ")[0] for line in res.stdout.splitlines()
             if line.startswith("[")]
    assert steps == ["imu_node configure: ok", "imu_node activate: ok",
                     "servo_bridge configure: FAILED", "imu_node deactivate: ok",
                     "imu_node cleanup: ok"], res.stdout
    assert "Traceback" not in res.stdout + res.stderr


def test_robot_state_publisher_is_added_only_where_it_is_installed(monkeypatch):
    """launch_description adds robot_state_publisher when the ROS install has it: this venv
    has the message packages, not robot_state_publisher."""
    monkeypatch.setenv("AMENT_PREFIX_PATH", sys.prefix)
    assert lp.has_ros_package("sensor_msgs")
    assert not lp.has_ros_package("robot_state_publisher")
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert not lp.has_ros_package("sensor_msgs")


def _children(pid: int) -> list[int]:
    """Process ids whose parent is pid (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry.name))
    return out


def _running(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


def test_the_nodes_stop_when_their_launcher_is_killed(ros_env, tmp_path):
    import time

    logs = tmp_path / "logs"
    launch = subprocess.Popen(
        [sys.executable, "-m", "rlg_nodes.cli", "launch", "sim", "--duration", "600",
         "--real-time-factor", "0.01", "--no-visualizer", "--log-dir", str(logs)],
        env=ros_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    nodes: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            ready = [f for f in logs.glob("*.log") if "ready" in f.read_text(errors="replace")]
            if len(ready) >= 3:
                break
            time.sleep(0.2)
        assert len(ready) >= 3, [f.name for f in logs.glob("*.log")]
        nodes = _children(launch.pid)
        assert len(nodes) >= 3
        launch.kill()  # SIGKILL: the launcher cannot stop them itself
        launch.wait(timeout=30)
        deadline = time.monotonic() + 60
        while any(map(_running, nodes)) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not any(map(_running, nodes)), [p for p in nodes if _running(p)]
    finally:
        launch.kill()
        for pid in nodes:
            if _running(pid):
                os.kill(pid, 9)
