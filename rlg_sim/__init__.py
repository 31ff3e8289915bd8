"""rlg_sim: the landing model of the robotic landing gear, plain numpy, no ROS.

Kinematics and Lagrange dynamics of a leg (:mod:`rlg_sim.model.leg`), terrain and ground contact,
the base's Newton-Euler equations with thrust, the joint PIDs, the touchdown detector and the
PI level controller, and the fixed-step closed-loop landing run by `rlg sim` and the nodes.
"""

from rlg_sim.params.config import ConfigError
from rlg_sim.params.params import Params, load_params

__all__ = ["ConfigError", "Params", "load_params"]
