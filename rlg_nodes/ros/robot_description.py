"""The gear's robot description for a parameter file: its URDF (rlg_sim.views.urdf) with
servo_bridge's own joint limits, as `rlg urdf` prints it, gear_visualizer publishes it and the
launch profiles hand it to robot_state_publisher."""

from __future__ import annotations

from pathlib import Path

from rlg_nodes.ros.node_params import section_values
from rlg_sim.model.plant_arrays import JOINT_NAMES
from rlg_sim.params.config import default_config_path
from rlg_sim.params.params import load_params
from rlg_sim.views.urdf import gear_urdf


def urdf_for_file(path: Path | str | None = None) -> str:
    """The gear's URDF for the parameter file at `path` (None: the package's prototype file):
    its model, with servo_bridge's own joint limits. Raises ConfigError or ValueError naming
    the file and the key."""
    path = Path(path) if path is not None else default_config_path()
    params = load_params(path)
    # servo_bridge's own limits, validated as that node validates them (its defaults for
    # keys the file leaves out), so the URDF's ranges are where the bridge clamps.
    bridge = section_values(path, "servo_bridge")
    limits = dict(zip(JOINT_NAMES, zip(bridge["lower_limits_rad"],
                                       bridge["upper_limits_rad"], strict=True),
                      strict=True))
    return gear_urdf(params, limits, source=Path(path).name)
