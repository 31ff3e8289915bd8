"""Roll and pitch from an accelerometer and a gyroscope: the classic 2-state Kalman filter.

Per tilt axis, state [angle (rad), gyro bias (rad/s)]:

    angle_k = angle_{k-1} + dt (rate_k - bias_{k-1}),   bias_k = bias_{k-1}
    F = [[1, -dt], [0, 1]],  B = [[dt], [0]],  u = rate (rad/s),  H = [[1, 0]]
    Q = diag(q_angle dt, q_bias dt),  z = accelerometer angle,  R = r_measure / trust
    (R = r_measure (r_rate_hz dt)^-1 / trust with r_rate_hz set)

Both axes run in one filterpy KalmanFilter of 4 states, x = [roll, roll bias, pitch, pitch
bias], whose F, B, Q, H and R are block diagonal: the two blocks never couple (P stays block
diagonal), so it computes exactly what two 2-state filters would, in half the calls (a
filterpy call costs more than its arithmetic at this size).

Axes are REP 103 body axes (x forward, y left, z up). The accelerometer angles are
roll = atan2(ay, az) and pitch = atan2(-ax, sqrt(ay^2 + az^2)) (ZYX Euler angles, yaw = 0).
The gyro rates enter as Euler-angle rates (roll rate = wx + sin(roll) tan(pitch) wy +
cos(roll) tan(pitch) wz, pitch rate = cos(roll) wy - sin(roll) wz) from the current estimate,
so tilting about one axis does not leak into the other. Yaw has no measurement here: it is
not estimated and its variance is reported as :data:`YAW_VARIANCE_UNOBSERVABLE_RAD2`.

The accelerometer measures specific force; an impact or a fast manoeuvre makes its angle
wrong. The trust in it falls with e = | |a| - g | / g: full below ``trust_full_below``
(0.1), none above ``trust_none_above`` (0.2, the update is skipped and the gyro carries the
estimate alone), linear in between (R divided by the trust).

Noise parameters are SI: q_angle in rad^2/s, q_bias in rad^2/s^3 (variances per second of
the angle and bias random walks), r_measure in rad^2 (variance of the accelerometer angle).
Q grows with dt but a per-sample R does not, so sampling faster would weight the
accelerometer more (at 1 kHz the landing's roll estimate errs 4x as much as at 200 Hz). With
``r_rate_hz`` set, r_measure is the variance at that sample rate and the per-sample R scales
as 1/dt (a noise density): the filter's time constants then do not depend on the rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from rlg_sim.model.units import STANDARD_GRAVITY_M_S2

if TYPE_CHECKING:
    from filterpy.kalman import KalmanFilter

#: Variance reported for yaw, which this filter cannot observe (rad^2; "do not use").
YAW_VARIANCE_UNOBSERVABLE_RAD2 = 1.0e6

# The widely used defaults of this filter, given in degrees (Q_angle 0.001, Q_bias 0.003,
# R_measure 0.03), converted to radians.
_DEG2 = (math.pi / 180.0) ** 2
CLASSIC_Q_ANGLE_RAD2_PER_S = 0.001 * _DEG2
CLASSIC_Q_BIAS_RAD2_PER_S3 = 0.003 * _DEG2
CLASSIC_R_MEASURE_RAD2 = 0.03 * _DEG2
#: CHOICE (landing tuning, test_sim_imu.py): the classic R of 0.03 deg^2 trusts the
#: accelerometer so much that the base's lateral accelerations after touchdown (1-2 m/s^2 =
#: 6-12 deg of accelerometer-angle error) pull the estimate by 2-5 deg. With 1 deg^2 the
#: calibrated gyro (0.005 deg/s/sqrt(Hz)) carries the estimate over the landing's seconds and
#: the accelerometer still removes the drift within about a second.
#: Closed loop (test_landing_with_imu.py) even 1 deg^2 is too much: the gear rocks on the
#: soft ground at about 0.8 Hz after levelling, the CoM's lateral acceleration then tilts the
#: accelerometer angle by a third of the roll, |a| stays near g so the gate cannot see it,
#: and the level loop keeps a +-1.2 deg limit cycle. 10 deg^2 leaves the drift correction a
#: time constant of about 7 s at 200 Hz, and the landing levels as with the true roll.
LANDING_R_MEASURE_RAD2 = 10.0 * _DEG2
#: CHOICE: a calibrated MPU-6050's bias wanders by hundredths of a deg/s over minutes; the
#: classic 0.003 deg^2/s^3 lets lateral accelerations move the bias estimate by ~0.5 deg/s.
LANDING_Q_BIAS_RAD2_PER_S3 = 1.0e-4 * _DEG2


def accel_roll_pitch(ax: float, ay: float, az: float) -> tuple[float, float]:
    """Roll and pitch (rad) of a resting body from its specific force (any unit, body axes)."""
    return math.atan2(ay, az), math.atan2(-ax, math.sqrt(ay * ay + az * az))


def specific_force_at_rest(roll: float, pitch: float, gravity: float) -> tuple[float, float, float]:
    """The specific force [m/s^2] (3,) in body axes of a body resting at roll and pitch [rad]
    (accel_roll_pitch's inverse): +gravity along z when level."""
    return (-gravity * math.sin(pitch), gravity * math.sin(roll) * math.cos(pitch),
            gravity * math.cos(roll) * math.cos(pitch))


def accel_trust(accel_norm: float, gravity: float, full_below: float, none_above: float) -> float:
    """Trust in the accelerometer angle, 0..1, from e = | |a| - g | / g (linear between)."""
    e = abs(accel_norm - gravity) / gravity
    if e <= full_below:
        return 1.0
    if e >= none_above:
        return 0.0
    return (none_above - e) / (none_above - full_below)


def _inverse_diagonal(s: np.ndarray) -> np.ndarray:
    """Inverse of the innovation covariance S (2x2), which is diagonal here: the roll and
    pitch blocks of P, H and R never couple."""
    inverse = np.zeros((2, 2))
    inverse[0, 0] = 1.0 / s[0, 0]
    inverse[1, 1] = 1.0 / s[1, 1]
    return inverse


def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def quaternion_from_roll_pitch(roll: float, pitch: float) -> tuple[float, float, float, float]:
    """Orientation of ZYX Euler angles (roll, pitch, yaw = 0) as a quaternion (x, y, z, w),
    the field order of geometry_msgs/Quaternion."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    return (sr * cp, cr * sp, -sr * sp, cr * cp)


class TiltEstimator:
    """Roll and pitch Kalman filters on filterpy (see the module docstring for the model).

    q_angle (rad^2/s), q_bias (rad^2/s^3), r_measure (rad^2): the filter's noise parameters;
    r_rate_hz: the sample rate r_measure applies at (None: every sample, the classic filter).
    gravity_mps2: the g of the trust test [m/s^2], by default standard gravity: the nominal
    specific force at rest, as the prototype knows no better (its 0.03 % from the model's 9.81
    is far inside the trust limits). trust_full_below / trust_none_above: the limits of
    e = | |a| - g | / g. initial_bias_std_rad_s: the prior uncertainty of the residual gyro bias
    (small after a stationary calibration, large without one).
    """

    def __init__(
        self,
        q_angle: float = CLASSIC_Q_ANGLE_RAD2_PER_S,
        q_bias: float = CLASSIC_Q_BIAS_RAD2_PER_S3,
        r_measure: float = CLASSIC_R_MEASURE_RAD2,
        *,
        gravity_mps2: float = STANDARD_GRAVITY_M_S2,
        trust_full_below: float = 0.1,
        trust_none_above: float = 0.2,
        initial_bias_std_rad_s: float = 0.02,
        r_rate_hz: float | None = None,
    ) -> None:
        if not 0.0 <= trust_full_below < trust_none_above:
            raise ValueError(
                f"trust_full_below = {trust_full_below!r}, trust_none_above = "
                f"{trust_none_above!r}: expected 0 <= full_below < none_above")
        if not (math.isfinite(gravity_mps2) and gravity_mps2 > 0):
            raise ValueError(f"gravity_mps2 = {gravity_mps2!r}: expected a positive value")
        if not (math.isfinite(initial_bias_std_rad_s) and initial_bias_std_rad_s >= 0):
            raise ValueError(f"initial_bias_std_rad_s = {initial_bias_std_rad_s!r}: expected >= 0")
        if r_rate_hz is not None and not (math.isfinite(r_rate_hz) and r_rate_hz > 0):
            raise ValueError(f"r_rate_hz = {r_rate_hz!r}: expected a rate > 0 Hz or None")
        self.r_rate_hz = None if r_rate_hz is None else float(r_rate_hz)
        self.set_noise(q_angle, q_bias, r_measure)
        self.gravity_mps2 = float(gravity_mps2)
        self.trust_full_below = float(trust_full_below)
        self.trust_none_above = float(trust_none_above)
        self.initial_bias_std_rad_s = float(initial_bias_std_rad_s)
        self.kf = self._make_filter()
        self._u = np.zeros((2, 1))  # the Euler-angle rates, (roll, pitch)
        self._z = np.zeros((2, 1))  # the accelerometer angles, relative to the prediction
        self.reset()

    @staticmethod
    def _make_filter() -> KalmanFilter:
        # (imported here, for start-up time: filterpy brings scipy, a second of import that
        # the node parameters and the true-roll landing, which read this module's constants,
        # never need)
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
        kf.H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
        # S is diagonal: its inverse is two divisions (numpy.linalg.inv costs more than the
        # rest of the update); filterpy exposes `inv` to be replaced for exactly this.
        kf.inv = _inverse_diagonal
        return kf

    def set_noise(self, q_angle: float, q_bias: float, r_measure: float) -> None:
        """Change the noise parameters (SI, see the class docstring); validated."""
        for name, v in (("q_angle", q_angle), ("q_bias", q_bias), ("r_measure", r_measure)):
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} = {v!r}: expected a finite value > 0")
        self.q_angle, self.q_bias, self.r_measure = float(q_angle), float(q_bias), float(r_measure)
        self._dt = -1.0  # F, B, Q (block diagonal, 4x4, 4x2, 4x4) set on the next step
        self._F, self._B, self._Q = np.eye(4), np.zeros((4, 2)), np.zeros((4, 4))
        self._R = np.zeros((2, 2))

    def reset(self) -> None:
        """Forget the state; the next update starts from the accelerometer angle."""
        self.initialized = False
        self.trust = 0.0
        self.updates = 0
        self.rejected_measurements = 0
        self.kf.x = np.zeros((4, 1))
        self.kf.P = self._prior(1.0)

    def _prior(self, angle_variance_rad2: float) -> np.ndarray:
        bias_variance = self.initial_bias_std_rad_s ** 2 + 1e-12
        return np.diag([angle_variance_rad2, bias_variance, angle_variance_rad2, bias_variance])

    def start(self, accel: Sequence[float], angle_variance_rad2: float | None = None) -> None:
        """Start (or restart) at the angles of a specific force (3,) m/s^2 in body axes, e.g.
        the mean over a stationary calibration window, with that angle variance (rad^2;
        default r_measure). The bias starts at 0 with variance initial_bias_std_rad_s^2."""
        roll_z, pitch_z = accel_roll_pitch(float(accel[0]), float(accel[1]), float(accel[2]))
        p0 = self.r_measure if angle_variance_rad2 is None else float(angle_variance_rad2)
        self.kf.x = np.array([[roll_z], [0.0], [pitch_z], [0.0]])
        self.kf.P = self._prior(p0)
        self.initialized = True

    def _matrices(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        # Written in place: a sample's dt differs from the last in its last bits, and new
        # arrays every sample would cost more than the filter's arithmetic.
        if dt != self._dt:
            F, B, Q = self._F, self._B, self._Q
            F[0, 1] = F[2, 3] = -dt
            B[0, 0] = B[2, 1] = dt
            Q[0, 0] = Q[2, 2] = self.q_angle * dt
            Q[1, 1] = Q[3, 3] = self.q_bias * dt
            self._dt = dt
        return self._F, self._B, self._Q

    def update(
        self, accel: Sequence[float], gyro: Sequence[float], dt: float
    ) -> tuple[float, float]:
        """One step: accel specific force (3,) m/s^2 and gyro rate (3,) rad/s in body axes,
        dt > 0 s since the previous sample. Returns (roll, pitch) in rad."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f"dt = {dt!r}: expected a finite time step > 0 s")
        ax, ay, az = accel
        wx, wy, wz = gyro
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        roll_z, pitch_z = accel_roll_pitch(ax, ay, az)
        trust = accel_trust(norm, self.gravity_mps2, self.trust_full_below, self.trust_none_above)
        self.trust = trust
        kf = self.kf
        if not self.initialized:
            # start at the accelerometer angle; an untrusted first sample gets a wide prior
            self.start(accel, self.r_measure if trust > 0.0 else 0.1)
            return self.roll, self.pitch
        roll, pitch = float(kf.x[0, 0]), float(kf.x[2, 0])
        sr, cr = math.sin(roll), math.cos(roll)
        tp = math.tan(pitch)
        u = self._u
        u[0, 0] = wx + (sr * wy + cr * wz) * tp  # roll rate
        u[1, 0] = cr * wy - sr * wz  # pitch rate
        F, B, Q = self._matrices(dt)
        kf.predict(u=u, B=B, F=F, Q=Q)
        if trust > 0.0:
            R = self._R
            r = self.r_measure / trust
            if self.r_rate_hz is not None:
                r /= self.r_rate_hz * dt
            R[0, 0] = R[1, 1] = r
            # measure relative to the prediction so a +-pi crossing does not jump
            x, z = kf.x, self._z
            z[0, 0] = x[0, 0] + wrap_angle(roll_z - x[0, 0])
            z[1, 0] = x[2, 0] + wrap_angle(pitch_z - x[2, 0])
            kf.update(z, R=R, H=kf.H)  # H given: z is already the (2, 1) column
        else:
            self.rejected_measurements += 1
        kf.x[0, 0] = wrap_angle(kf.x[0, 0])
        self.updates += 1
        return self.roll, self.pitch

    # -- results ------------------------------------------------------------------------

    @property
    def roll(self) -> float:
        """Roll estimate, rad (rotation about body x)."""
        return float(self.kf.x[0, 0])

    @property
    def pitch(self) -> float:
        """Pitch estimate, rad (rotation about body y)."""
        return float(self.kf.x[2, 0])

    @property
    def roll_rate_bias(self) -> float:
        """Estimated residual gyro bias on the roll rate, rad/s."""
        return float(self.kf.x[1, 0])

    @property
    def pitch_rate_bias(self) -> float:
        """Estimated residual gyro bias on the pitch rate, rad/s."""
        return float(self.kf.x[3, 0])

    @property
    def roll_covariance(self) -> np.ndarray:
        """2x2 covariance of [roll (rad), roll-rate bias (rad/s)]."""
        return self.kf.P[0:2, 0:2].copy()

    @property
    def roll_variance(self) -> float:
        return float(self.kf.P[0, 0])

    @property
    def pitch_variance(self) -> float:
        return float(self.kf.P[2, 2])

    yaw_observable = False

    def orientation_covariance(self) -> tuple[float, ...]:
        """Row-major 3x3 covariance of (roll, pitch, yaw), rad^2; yaw is unobservable and gets
        YAW_VARIANCE_UNOBSERVABLE_RAD2 (the layout of sensor_msgs/Imu orientation_covariance)."""
        return (self.roll_variance, 0.0, 0.0,
                0.0, self.pitch_variance, 0.0,
                0.0, 0.0, YAW_VARIANCE_UNOBSERVABLE_RAD2)
