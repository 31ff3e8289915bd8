"""`rlg launch hardware` against `rlg emulate-servos` and the emulated IMU: the managed
bring-up takes imu_node, then servo_bridge, through configure and activate, and at Ctrl-C
through deactivate and cleanup in reverse order, one reported line per transition."""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from nodeproc import Client, stop
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, JointState

from rlg_sim.params.config import default_config_path

pytestmark = pytest.mark.ros

BIN = Path(sys.executable).parent
WAIT_S = 120.0
#: One report line: [HH:MM:SS.mmm] node transition: ok|FAILED in N ms, now STATE[: why]
LINE = re.compile(r"^\[(\d\d:\d\d:\d\d\.\d{3})\] (\w+) (\w+): (ok|FAILED) in (\d+) ms, "
                  r"now (\w+)")


def gear_file(tmp_path: Path, port: str) -> Path:
    config = yaml.safe_load(Path(default_config_path()).read_text())
    # a 202 ms reply timeout and 5 s before a comm fault: an emulator process on a loaded
    # machine is not a missing servo (as test_servo_bridge_node.py)
    config["servo_bridge"]["ros__parameters"].update(
        port=port, latency_timer_ms=100, comm_fault_timeout_s=5.0)
    config["imu_node"]["ros__parameters"].update(device="emulated", calibration_samples=20)
    path = tmp_path / "gear.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def report(stdout: str) -> list[tuple[str, str, str, str]]:
    """(node, transition, result, state) of each report line, in order."""
    return [(m[2], m[3], m[4], m[6]) for m in map(LINE.match, stdout.splitlines()) if m]


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM],
                         ids=["ctrl-c", "sigterm"])
def test_hardware_launch_steps_both_nodes_through_their_lifecycle(ros_env, tmp_path,
                                                                  stop_signal):
    link = tmp_path / "ttyDXL"
    emulator = subprocess.Popen([str(BIN / "rlg"), "emulate-servos", "--link", str(link)],
                                env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                text=True)
    client = Client(ros_env, "launch_watch")
    launch = None
    try:
        assert emulator.stdout.readline().strip(), "the emulator printed no port"
        states, imu, diags = [], [], []
        node = client.node
        node.create_subscription(JointState, "joint_states", states.append, 10)
        node.create_subscription(Imu, "imu/data", imu.append, qos_profile_sensor_data)
        node.create_subscription(DiagnosticArray, "diagnostics", diags.append, 10)

        def torque_on() -> bool:
            return any(kv.key == "torque_enabled" and kv.value == "True"
                       for d in diags for s in d.status if s.name == "servo_bridge: bus"
                       for kv in s.values)

        gear = gear_file(tmp_path, str(link))
        launch = subprocess.Popen(
            [str(BIN / "rlg"), "launch", "hardware", "--config", str(gear),
             "--log-dir", str(tmp_path / "logs")],
            env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            stdin=subprocess.DEVNULL)
        lines = {"out": [], "err": []}
        readers = [threading.Thread(target=lambda k=k, f=f: lines[k].extend(f), daemon=True)
                   for k, f in (("out", launch.stdout), ("err", launch.stderr))]
        for reader in readers:
            reader.start()
        # up (the launcher says so, after its activate line): both publish, torque is on
        up = client.spin_until(lambda: (any("hardware up" in x for x in lines["err"])
                                        and states and imu and torque_on())
                               or launch.poll() is not None, WAIT_S)
        assert up and launch.poll() is None, (lines, len(states), len(imu), diags[-1:])
        # Ctrl-C (or a service manager's SIGTERM): the nodes are taken down in order
        launch.send_signal(stop_signal)
        launch.wait(timeout=WAIT_S)
        for reader in readers:
            reader.join(timeout=WAIT_S)
        out, err = "".join(lines["out"]), "".join(lines["err"])
    finally:
        client.close()
        if launch is not None and launch.poll() is None:
            stop(launch)
        stop(emulator)
    assert launch.returncode == 0, err
    assert report(out) == [
        ("imu_node", "configure", "ok", "inactive"),
        ("imu_node", "activate", "ok", "active"),
        ("servo_bridge", "configure", "ok", "inactive"),
        ("servo_bridge", "activate", "ok", "active"),
        ("servo_bridge", "deactivate", "ok", "inactive"),
        ("servo_bridge", "cleanup", "ok", "unconfigured"),
        ("imu_node", "deactivate", "ok", "inactive"),
        ("imu_node", "cleanup", "ok", "unconfigured"),
    ], out
    times = [m[1] for m in map(LINE.match, out.splitlines()) if m]
    assert times == sorted(times), "reported in the order they ran"
    assert "rlg launch: hardware up" in err and "Traceback" not in out + err
