"""`ros2 launch rlg hardware.launch.py [params_file:=...]`: the hardware profile.

The nodes and parameters come from rlg_nodes.ros.launch_profiles, as for `rlg launch hardware`,
gear_visualizer included (`visualizer:=false` leaves it out). Where the ROS install has
robot_state_publisher, it is started too, with the URDF of the same parameter file
(`rlg urdf`), so /tf carries the joints for RViz's RobotModel; it is not required.
"""

from rlg_nodes.ros.launch_profiles import launch_description


def generate_launch_description():
    return launch_description("hardware")
