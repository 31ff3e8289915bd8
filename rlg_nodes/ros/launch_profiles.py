"""The launch profiles, defined once: which nodes make up the simulated and the real gear.

`rlg launch sim|hardware` starts them as processes from the venv; `launch/sim.launch.py` and
`launch/hardware.launch.py` turn the same definitions into `ros2 launch` descriptions for a
full ROS 2 install. Both use one parameter file (default: config/prototype.yaml).
Both profiles end with the gear_visualizer (robot_description, gear/markers,
gear/transforms for RViz and Foxglove); ``visualizer=False`` (`rlg launch ...
--no-visualizer`, `ros2 launch ... visualizer:=false`) leaves it out. On a full ROS install
that has robot_state_publisher, the `ros2 launch` descriptions also start it with the same
URDF, so /tf carries the joints' transforms for RViz's RobotModel (not required: without it
the visualizer's own topics show the gear).
No import of `launch` here: only :func:`launch_description` needs it.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class NodeSpec:
    """One node of a profile: its executable (= node name), whether it runs on sim time, and
    parameters the profile sets on top of the parameter file."""

    executable: str
    module: str
    use_sim_time: bool = False
    parameters: dict[str, Any] = field(default_factory=dict)
    #: a parameter that is given the parameter file's own path (sim_plant reads the imu_node
    #: and servo_bridge sections from it, as rlg sim and servo_bridge do)
    params_file_parameter: str | None = None

    def launch_parameters(self, params_file: Any = None) -> dict[str, Any]:
        out = {"use_sim_time": self.use_sim_time, **self.parameters}
        if self.params_file_parameter is not None and params_file is not None:
            out[self.params_file_parameter] = params_file
        return out


#: The visualizer's executable (= node name): the last node of both profiles.
VISUALIZER = "gear_visualizer"

#: The simulated gear: sim_plant stands in for imu_node + servo_bridge and owns /clock.
SIM = (
    # The clock starts once the detector and the controller are connected (`ros2 launch`
    # has no step to call sim/start; `rlg launch` calls it itself, with autostart off).
    NodeSpec("sim_plant", "rlg_nodes.sim_plant", parameters={"autostart_wait_s": 30.0},
             params_file_parameter="config_file"),
    NodeSpec("touchdown_detector", "rlg_nodes.touchdown_detector", use_sim_time=True),
    NodeSpec("level_controller", "rlg_nodes.level_controller", use_sim_time=True),
    # Draws what the others publish, with the URDF and terrain of the same file. On wall
    # time: it stamps its output with its inputs' stamps, and on sim time it would wake for
    # every /clock message (1 kHz) for nothing.
    NodeSpec(VISUALIZER, "rlg_nodes.gear_visualizer", params_file_parameter="config_file"),
)

#: The prototype: the drivers and the same two controller nodes, on wall time.
HARDWARE = (
    NodeSpec("imu_node", "rlg_nodes.imu_node"),
    NodeSpec("servo_bridge", "rlg_nodes.servo_bridge"),
    NodeSpec("touchdown_detector", "rlg_nodes.touchdown_detector"),
    NodeSpec("level_controller", "rlg_nodes.level_controller"),
    NodeSpec(VISUALIZER, "rlg_nodes.gear_visualizer", params_file_parameter="config_file"),
)

#: The hardware profile's lifecycle nodes, in bring-up order (rlg launch hardware starts
#: them unconfigured, configures and activates each in turn, takes them down in reverse).
MANAGED = ("imu_node", "servo_bridge")

PROFILES: dict[str, tuple[NodeSpec, ...]] = {"sim": SIM, "hardware": HARDWARE}

#: Added to a profile by `rlg launch ... --record DIR` (on the profile's clock).
RECORDER = {
    "sim": NodeSpec("bag_recorder", "rlg_nodes.bag_recorder", use_sim_time=True),
    "hardware": NodeSpec("bag_recorder", "rlg_nodes.bag_recorder"),
}


def profile(name: str, visualizer: bool = True) -> tuple[NodeSpec, ...]:
    """The nodes of profile `name`; without the gear_visualizer unless `visualizer`."""
    try:
        specs = PROFILES[name]
    except KeyError:
        raise ValueError(f"launch profile {name!r}: expected one of {', '.join(PROFILES)}") \
            from None
    return specs if visualizer else tuple(s for s in specs if s.executable != VISUALIZER)


def apply_discovery_range(name: str) -> None:
    """Give this process the profile's discovery rule (see environment) before rclpy.init:
    a launcher's own monitor node joins the graph too and must not reach past the nodes."""
    value = environment(name).get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    if value is not None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = value


def environment(name: str, base: dict[str, str] | None = None) -> dict[str, str]:
    """Process environment of a profile. The sim keeps DDS on this machine unless the user
    chose a discovery range; the hardware profile leaves the user's setting alone (the gear's
    nodes may run across the robot's computer and a ground station)."""
    env = dict(os.environ if base is None else base)
    if name == "sim":
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    # The nodes stop when the launcher dies, even by SIGKILL (ros_util.exit_with_launcher):
    # they run in sessions of their own, so nothing else would tell them.
    from rlg_nodes.ros.ros_util import LAUNCHER_PID_ENV

    env[LAUNCHER_PID_ENV] = str(os.getpid())
    return env


def override(node: str, key: str, value: Any) -> list[str]:
    """`-p` arguments that set `key` on `node` over a parameter file.

    Named for the node: ROS 2 applies a node's own section of a --params-file after global
    `-p key:=value` overrides, so only `-p node:key:=value` (after the file) wins."""
    text = str(value).lower() if isinstance(value, bool) else value
    return ["-p", f"{node}:{key}:={text}"]


def command(spec: NodeSpec, params_file: Path, extra: list[str] | None = None) -> list[str]:
    """argv that runs the node from this Python environment with the parameter file, the
    profile's parameters over it, then `extra`."""
    args = [sys.executable, "-m", spec.module, "--ros-args", "--params-file", str(params_file)]
    values = dict(spec.parameters)
    if spec.use_sim_time:
        values["use_sim_time"] = True
    if spec.params_file_parameter is not None:
        values[spec.params_file_parameter] = Path(params_file).absolute()
    for key, value in values.items():
        args += override(spec.executable, key, value)
    return args + (extra or [])


def ros2_launch_nodes(name: str, params_file: str,
                      visualizer: bool = True) -> list[dict[str, Any]]:
    """The launch_ros.actions.Node keyword arguments of a profile (no launch import)."""
    return [
        {
            "package": "rlg",
            "executable": spec.executable,
            "name": spec.executable,
            "parameters": [params_file, spec.launch_parameters(params_file)],
            "output": "screen",
        }
        for spec in profile(name, visualizer)
    ]


def has_ros_package(package: str) -> bool:
    """Whether the ROS install (AMENT_PREFIX_PATH) has `package`."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        get_package_share_directory(package)
    except (PackageNotFoundError, ValueError, LookupError, OSError):  # no such package or index
        return False
    return True


def launch_description(name: str) -> Any:
    """A `ros2 launch` description of a profile, with the launch arguments `params_file` and
    `visualizer` (true: also the gear_visualizer and, where installed, robot_state_publisher
    with the URDF of the same file)."""
    from ament_index_python.packages import get_package_share_directory
    from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
    from launch.conditions import IfCondition
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from launch import LaunchDescription

    default = str(Path(get_package_share_directory("rlg")) / "config" / "prototype.yaml")
    actions: list[Any] = [DeclareLaunchArgument("params_file", default_value=default),
                          DeclareLaunchArgument("visualizer", default_value="true")]
    if name == "sim" and "ROS_AUTOMATIC_DISCOVERY_RANGE" not in os.environ:
        actions.append(SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"))
    for kwargs in ros2_launch_nodes(name, "__params_file__"):
        extra = {k: LaunchConfiguration("params_file") if v == "__params_file__" else v
                 for k, v in kwargs["parameters"][1].items()}
        kwargs["parameters"] = [LaunchConfiguration("params_file"), extra]
        if kwargs["executable"] == VISUALIZER:
            kwargs["condition"] = IfCondition(LaunchConfiguration("visualizer"))
        actions.append(Node(**kwargs))
    if has_ros_package("robot_state_publisher"):
        def state_publisher(context: Any) -> list[Any]:
            from rlg_nodes.ros.robot_description import urdf_for_file

            urdf = urdf_for_file(LaunchConfiguration("params_file").perform(context))
            return [Node(package="robot_state_publisher", executable="robot_state_publisher",
                         name="robot_state_publisher", output="screen",
                         parameters=[{"robot_description": urdf,
                                      "use_sim_time": name == "sim"}])]

        actions.append(OpaqueFunction(function=state_publisher,
                                      condition=IfCondition(LaunchConfiguration("visualizer"))))
    return LaunchDescription(actions)
