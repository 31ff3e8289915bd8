"""Controllers of the landing: joint PIDs, the PI level controller (eq. 25-27), thrust (eq. 14).

Plain numpy with a leading batch axis B; each `update` takes SI values and dt [s].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.model.leg import clamp_point, ik_point
from rlg_sim.params.params import JointPidParams, LegParams, LevelParams, ScenarioParams


class ServoLoop(NamedTuple):
    """JointPid's state and gains: integral torque [N m], reference rate [rad/s] and the
    previous reference [rad], (B, 2, 2); Ki, torque limit, D on the error, its filter [s]."""

    tau_i: NDArray
    qd_ref: NDArray
    q_ref_prev: NDArray
    ki: float
    tmax: float
    on_error: bool
    filter_s: float


class LevelLoop(NamedTuple):
    """LevelController's state (B,) and gains (B,), the clamp [m], the descent posture [m],
    the links [m] and reach bounds [m] of the inverse kinematics; q_ref (B, 2, 2) [rad] and
    reach_clamped (B, 2) its output."""

    integral: NDArray
    active: NDArray
    y_inc: NDArray
    error: NDArray
    clamped: NDArray
    load: NDArray
    kp: NDArray
    ki: NDArray
    rate_gain: NDArray
    load_gain: NDArray
    load_filter_s: NDArray
    uses_load: bool
    limit: float
    foot_x: float
    foot_y: float
    L1: float
    L2: float
    reach_lo: float
    reach_hi: float
    q_ref: NDArray
    reach_clamped: NDArray


class ThrustLoop(NamedTuple):
    """ThrustController's first-contact times [s] (B,), gain [N s/m], descent rates [m/s]
    (B,), weight [N], release time [s], and the thrust [N] (B,) the loop writes."""

    contact_time: NDArray
    gain: float
    descent_rate: NDArray
    mg: float
    release_s: float
    thrust: NDArray


class JointPid:
    """Integral part and reference of the joint PIDs (Table 2: Kp 75, Ki 40, Kd 4.5).

    The P and D parts act inside the plant's physics step (rlg_sim.model.plant: the servo's
    internal loop, integrated implicitly); this class keeps, at the control rate, the
    integral torque tau_i = Ki * integral(q_ref - q) dt and the reference rate qd_ref that
    the D term uses when it acts on the error (`derivative_on: error`): the difference
    quotient of q_ref, low-pass filtered with `reference_rate_filter_s`. Anti-windup: a
    joint whose torque is at the limit does not integrate further toward the limit.
    """

    def __init__(self, gains: JointPidParams, batch: int, q_ref0: NDArray | None = None) -> None:
        self.gains = gains
        self.tau_i = np.zeros((batch, 2, 2))
        self.qd_ref = np.zeros((batch, 2, 2))
        self._q_ref_prev = None if q_ref0 is None else np.array(q_ref0, dtype=float)

    def reset(self, tau_i: NDArray | float = 0.0) -> None:
        """Set the integral torque [N m], e.g. to the holding torque of a hovering gear."""
        self.tau_i[...] = tau_i

    def update(self, q_ref: NDArray, q: NDArray, tau_applied: NDArray, dt: float) -> NDArray:
        """Integrate the joint error over dt; return tau_i [N m], (B, 2, 2).

        Also updates qd_ref [rad/s] from the change of q_ref since the last call.
        """
        g = self.gains
        if self._q_ref_prev is None:
            self._q_ref_prev = np.array(q_ref, dtype=float)
        _pid_update(self.tau_i, self.qd_ref, self._q_ref_prev, q_ref, q, tau_applied, g.ki,
                    g.max_torque, dt, g.derivative_on == "error", g.reference_rate_filter_s)
        return self.tau_i

    def loop_state(self, q_ref0: NDArray) -> ServoLoop:
        """The state the compiled loop updates in place (q_ref0: the first reference [rad],
        where no update has run yet)."""
        if self._q_ref_prev is None:
            self._q_ref_prev = np.array(q_ref0, dtype=float)
        g = self.gains
        return ServoLoop(self.tau_i, self.qd_ref, self._q_ref_prev, g.ki, g.max_torque,
                         g.derivative_on == "error", g.reference_rate_filter_s)


class LevelController:
    """PI level controller (eq. 25-27): leg height change from the base inclination.

    y_inc = Kp e + Ki integral(e) dt with e = roll - 0 [rad] (positive: right side down).
    The left leg's vertical length becomes L0 - y_inc and the right leg's L0 + y_inc
    (eq. 26-27 with y the positive length), so a positive roll shortens the left leg and
    lengthens the right one. |y_inc| is clamped to max_height_change; the integral stops
    growing while the output is clamped (anti-windup). Off until `engage` (touchdown).

    Law `pi_rate_load` (gains.law, or per entry) adds Kr * roll rate [rad/s, the gyro] and
    Kl * (left - right hip load) [N m, low-passed with load_filter_s; the load is minus the
    hip effort]: the rate term damps
    the tilt, the load term shortens the leg that carries more of the gear (the one that
    landed first, or the uphill one) before the roll has built up, so both feet take the
    load. The integral of the roll still levels the base at rest. With the plain PI both
    gains are zero and the output is eq. 25 exactly.

    kp, ki, rate_gain, load_gain, load_filter_s: optional per-entry gains (B,) overriding
    `gains` (a sweep compares laws and gains in one batch).
    """

    def __init__(self, gains: LevelParams, batch: int, *, kp: NDArray | None = None,
                 ki: NDArray | None = None, rate_gain: NDArray | None = None,
                 load_gain: NDArray | None = None,
                 load_filter_s: NDArray | None = None) -> None:
        self.gains = gains
        self.batch = batch
        self._override = dict(kp=kp, ki=ki, rate_gain=rate_gain, load_gain=load_gain,
                              load_filter_s=load_filter_s)
        self._set_arrays(gains)
        self.integral = np.zeros(batch)
        self.active = np.zeros(batch, dtype=bool)
        self.y_inc = np.zeros(batch)
        self.error = np.zeros(batch)
        self.clamped = np.zeros(batch, dtype=bool)
        self.load = np.zeros(batch)  # filtered left - right hip load [N m]
        self._zeros = np.zeros(batch)

    def _set_arrays(self, gains: LevelParams) -> None:
        base = dict(kp=gains.kp, ki=gains.ki, rate_gain=gains.effective_rate_gain,
                    load_gain=gains.effective_load_gain, load_filter_s=gains.load_filter_s)
        for name, value in base.items():
            given = self._override[name]
            arr = np.full(self.batch, float(value)) if given is None else np.array(
                given, dtype=float)
            if arr.shape != (self.batch,):
                raise ValueError(f"level {name} has shape {arr.shape}, expected ({self.batch},)")
            setattr(self, "_" + name, arr)
        self._uses_load = bool(np.any(self._load_gain != 0.0))

    def engage(self, mask: NDArray | bool) -> None:
        """Switch on where `mask` is true (the integral starts from zero)."""
        newly = np.asarray(mask, dtype=bool) & ~self.active
        self.integral[newly] = 0.0
        self.active |= newly

    def set_gains(self, gains: LevelParams) -> None:
        """New gains for every entry (the per-entry overrides are dropped)."""
        self.gains = gains
        self._override = dict.fromkeys(self._override)
        self._set_arrays(gains)

    def update(self, roll: NDArray, dt: float, *, roll_rate: NDArray | None = None,
               hip_effort: NDArray | None = None) -> NDArray:
        """One control period: returns y_inc [m], (B,); zero where not active.

        roll [rad], (B,); roll_rate [rad/s], (B,) and hip_effort [N m], (B, 2) (left,
        right hip) feed the pi_rate_load law; without them those terms are zero.
        """
        g = self.gains
        rate = self._zeros if roll_rate is None else np.asarray(roll_rate, dtype=float)
        if hip_effort is not None and self._uses_load:
            effort = np.asarray(hip_effort, dtype=float)
            # A hip that carries its leg's load has a negative effort in eq. 7-8's convention
            # (about -0.45 N m each at rest): right - left is how much more the left carries.
            _low_pass(self.load, effort[:, 1] - effort[:, 0], self._load_filter_s, dt)
        _level_update_law(np.asarray(roll, dtype=float), rate, self.load, self.active,
                          self.integral, self.y_inc, self.error, self.clamped, self._kp,
                          self._ki, self._rate_gain, self._load_gain, g.max_height_change, dt)
        return self.y_inc

    def loop_state(self, foot_x: float, foot_y: float, leg: LegParams, q_ref: NDArray,
                   reach_clamped: NDArray) -> LevelLoop:
        """The state the compiled loop updates in place, with the inverse kinematics of the
        descent posture's feet (foot_x, foot_y [m]) into q_ref (B, 2, 2) [rad] and
        reach_clamped (B, 2)."""
        return LevelLoop(self.integral, self.active, self.y_inc, self.error, self.clamped,
                         self.load, self._kp, self._ki, self._rate_gain, self._load_gain,
                         self._load_filter_s, self._uses_load, self.gains.max_height_change,
                         foot_x, foot_y, leg.L1, leg.L2, leg.reach_min + self.gains.reach_margin_m,
                         leg.reach_max - self.gains.reach_margin_m, q_ref, reach_clamped)

    @staticmethod
    def foot_targets(y_inc: NDArray, foot_x: float, foot_y: float) -> tuple[NDArray, NDArray]:
        """Foot targets (x, y) [m] in each hip frame, (B, 2): left shortens by y_inc."""
        y = np.stack((foot_y + y_inc, foot_y - y_inc), axis=-1)
        return np.full_like(y, foot_x), y

    @staticmethod
    def joint_targets(y_inc: NDArray, foot_x: float, foot_y: float, leg: LegParams,
                      margin: float) -> tuple[NDArray, NDArray]:
        """Joint references [rad], (B, 2, 2), for the foot targets of y_inc [m], (B,).

        Targets outside the leg's reach (less `margin` [m]: level_controller.reach_margin_m,
        LevelParams.reach_margin_m) are pulled inside first;
        the second value marks, per leg (B, 2), where that happened.
        """
        q_ref = np.empty((len(y_inc), 2, 2))
        clamped = np.empty((len(y_inc), 2), dtype=np.bool_)
        _joint_targets(np.asarray(y_inc, dtype=float), foot_x, foot_y, leg.L1, leg.L2,
                       leg.reach_min + margin, leg.reach_max - margin, q_ref, clamped)
        return q_ref, clamped


class ThrustController:
    """Rotor thrust of eq. 14, F = C (v_ref - v_y) + m g, and its release after touchdown.

    v_ref = -descent_rate (downward). After first contact the thrust ramps linearly to zero
    over `thrust_release_s` (scenario choice: the rotor unloads onto the gear). Never < 0.
    """

    def __init__(self, scenario: ScenarioParams, mass: float, g: float, batch: int, *,
                 descent_rate: NDArray | None = None) -> None:
        """descent_rate: optional per-entry descent rate [m/s], (B,), for scenario's."""
        self.sc = scenario
        self.mg = mass * g
        self.contact_time = np.full(batch, np.inf)
        rate = np.full(batch, scenario.descent_rate) if descent_rate is None else np.array(
            descent_rate, dtype=float)
        if rate.shape != (batch,):
            raise ValueError(f"descent_rate has shape {rate.shape}, expected ({batch},)")
        self.descent_rate = rate
        self._loop_thrust = np.zeros(batch)

    def update(self, t: float, vy: NDArray, touched: NDArray) -> NDArray:
        """Thrust [N], (B,), at time t [s] for base vertical velocity vy [m/s]; touched
        (B,) or (B, n): whether the gear (any of its n feet) has touched."""
        sc = self.sc
        vy = np.asarray(vy, dtype=float)
        touched = np.asarray(touched, dtype=bool).reshape(len(vy), -1)
        out = np.empty(len(vy))
        _thrust(t, vy, touched, self.contact_time, sc.thrust_gain, self.descent_rate,
                self.mg, sc.thrust_release_s, out)
        return out

    def loop_state(self) -> ThrustLoop:
        """The state the compiled loop updates in place."""
        sc = self.sc
        return ThrustLoop(self.contact_time, sc.thrust_gain, self.descent_rate, self.mg,
                          sc.thrust_release_s, self._loop_thrust)


# -- compiled kernels (numba) of the updates above ------------------------------------------
@njit(cache=True)
def _pid_update(tau_i, qd_ref, q_ref_prev, q_ref, q, tau_applied, ki, tmax, dt,
                on_error, filter_s):  # pragma: no cover - compiled
    alpha = dt / (filter_s + dt)
    for i in range(tau_i.shape[0]):
        for leg in range(2):
            for j in range(2):
                step = ki * (q_ref[i, leg, j] - q[i, leg, j]) * dt
                tau = tau_applied[i, leg, j]
                # Anti-windup: no further integration toward a limit the torque is at.
                if not (abs(tau) >= tmax and np.sign(step) == np.sign(tau)):
                    tau_i[i, leg, j] += step
                if on_error:
                    raw = (q_ref[i, leg, j] - q_ref_prev[i, leg, j]) / dt
                    qd_ref[i, leg, j] += (raw - qd_ref[i, leg, j]) * alpha
                q_ref_prev[i, leg, j] = q_ref[i, leg, j]


@njit(cache=True)
def _level_update_law(roll, rate, load, active, integral, y_inc, error, clamped,
                      kp, ki, kr, kl, limit, dt):  # pragma: no cover
    """The level law in place, per entry: PI on the roll plus the rate and load terms (zero
    gains for the plain PI); the integral holds while the output is clamped (anti-windup)."""
    for i in range(roll.shape[0]):
        on = active[i]
        e = roll[i] if on else 0.0
        trial = integral[i] + e * dt
        raw = (kp[i] * e + ki[i] * trial + kr[i] * (rate[i] if on else 0.0)
               + kl[i] * (load[i] if on else 0.0))
        clamped[i] = abs(raw) > limit
        # Anti-windup: keep the integral where it was while the output is saturated.
        if not clamped[i]:
            integral[i] = trial
        y_inc[i] = min(max(raw, -limit), limit) * (1.0 if on else 0.0)
        error[i] = e


@njit(cache=True)
def _low_pass(state, value, tau, dt):  # pragma: no cover
    """First-order low-pass in place, per entry: state += (value - state) dt / (tau + dt)."""
    for i in range(state.shape[0]):
        state[i] += (value[i] - state[i]) * (dt / (tau[i] + dt))


@njit(cache=True)
def _joint_targets(y_inc, foot_x, foot_y, L1, L2, lo, hi, q_ref, clamped):  # pragma: no cover
    for i in range(y_inc.shape[0]):
        for leg, sign in ((0, 1.0), (1, -1.0)):
            tx, ty, clamped[i, leg] = clamp_point(foot_x, foot_y + sign * y_inc[i], lo, hi)
            q_ref[i, leg, 0], q_ref[i, leg, 1] = ik_point(tx, ty, L1, L2)


@njit(cache=True)
def _thrust(t, vy, touched, contact_time, gain, descent_rate, mg, ramp,
            out):  # pragma: no cover
    """Thrust [N] into out (B,); touched (B, n): any True marks the entry touched."""
    for i in range(vy.shape[0]):
        if math.isinf(contact_time[i]) and touched[i].any():
            contact_time[i] = t
        command = max(gain * (-descent_rate[i] - vy[i]) + mg, 0.0)
        since = t - contact_time[i]
        if ramp > 0:
            factor = min(max(1.0 - since / ramp, 0.0), 1.0)
        else:
            factor = 1.0 if since < 0 else 0.0
        out[i] = command * factor
