"""The two sensor_msgs/Imu messages of an IMU (REP 145), filled the same way by imu_node
and sim_plant: ``imu/data_raw`` without orientation, ``imu/data`` with the filter's."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from sensor_msgs.msg import Imu

from rlg_nodes.drivers import mpu6050_registers as regs
from rlg_sim.model.tilt_filter import quaternion_from_roll_pitch

#: orientation_covariance of a message that carries no orientation (REP 145).
NO_ORIENTATION = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def noise_variances(dlpf_cfg: int, accel_density: float, gyro_density: float
                    ) -> tuple[float, float]:
    """Per-axis variances of accel [(m/s^2)^2] and gyro [(rad/s)^2]: density^2 x bandwidth."""
    dlpf = regs.DLPF_SETTINGS[dlpf_cfg]
    return accel_density**2 * dlpf.accel_bandwidth_hz, gyro_density**2 * dlpf.gyro_bandwidth_hz


class ImuMessages:
    """Reusable raw / filtered Imu messages (allocated once, refilled per sample)."""

    def __init__(self) -> None:
        self.raw = Imu()
        self.data = Imu()
        self.raw.orientation_covariance = NO_ORIENTATION

    def set_covariances(self, accel_var: float, gyro_var: float) -> None:
        for msg in (self.raw, self.data):
            msg.linear_acceleration_covariance = (accel_var, 0.0, 0.0, 0.0, accel_var, 0.0,
                                                  0.0, 0.0, accel_var)
            msg.angular_velocity_covariance = (gyro_var, 0.0, 0.0, 0.0, gyro_var, 0.0,
                                               0.0, 0.0, gyro_var)

    def fill(self, stamp: Any, frame_id: str, accel: Sequence[float], gyro: Sequence[float],
             roll: float, pitch: float, orientation_cov: Sequence[float]) -> None:
        """accel: specific force [m/s^2], gyro [rad/s], both in the base's REP 103 axes."""
        for msg in (self.raw, self.data):
            msg.header.stamp = stamp
            msg.header.frame_id = frame_id
            a, w = msg.linear_acceleration, msg.angular_velocity
            a.x, a.y, a.z = (float(v) for v in accel)
            w.x, w.y, w.z = (float(v) for v in gyro)
        q = self.data.orientation
        q.x, q.y, q.z, q.w = quaternion_from_roll_pitch(roll, pitch)
        self.data.orientation_covariance = tuple(orientation_cov)


def roll_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """REP 103 roll [rad] (about x) of an orientation quaternion."""
    return math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
