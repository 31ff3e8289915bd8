"""The leg's closed-form inverse kinematics (eq. 9-10) in plain Python and math only: what
the parameter checks need of the geometry (the knee at the descent posture, for the multibody
base's mass split), one floor below the model, whose compiled kernels compile this function."""

from __future__ import annotations

import math


def leg_angles(x: float, y: float, L1: float, L2: float) -> tuple[float, float]:
    """(theta1, theta2) [rad] of one foot target (x, y) [m] in the hip frame, inside the
    reach of links L1, L2 [m] (eq. 9-10, as rlg_sim.model.leg.inverse_kinematics writes them
    out); a target at the hip gives theta1 = atan2(-y, x). Plain Python: the compiled
    kernels run this very function (rlg_sim.model.leg.ik_point = njit(leg_angles))."""
    r2 = x * x + y * y
    r = math.sqrt(r2)
    cos_knee = min(max((L1 * L1 + L2 * L2 - r2) / (2 * L1 * L2), -1.0), 1.0)
    theta2 = math.acos(cos_knee) - math.pi
    cos_hip = (L1 * L1 + r2 - L2 * L2) / (2 * L1 * r) if r > 0 else 1.0
    theta1 = math.atan2(-y, x) + math.acos(min(max(cos_hip, -1.0), 1.0))
    return theta1, theta2
