"""The Dynamixel AX-18A as the prototype runs it: compliance control, PWM duty, a DC motor.

The prototype's servos do not run a PID. Each holds its goal with the AX series' compliance
law (ROBOTIS AX-12/RX-64 manuals, compliance section; ../shared/reference/hardware-facts.md),
per direction of the position error e = goal - present [ticks] (CCW positive):

    |e| <= margin                 duty 0 (no output: the dead band)
    margin < |e| < margin + slope duty = punch + (limit - punch) (|e| - margin) / slope
    |e| >= margin + slope         duty = limit

toward the goal, where margin and slope are the CW or CCW registers of the error's side (CW
when the goal is clockwise of the present position, e < 0), slope the register's effective
step (2, 4, ... 128 ticks), punch and limit fractions of full duty (punch / 1023 and
min(torque_limit, max_torque) / 1023). The duty drives a DC motor through the 254:1 gear:

    tau = stall (duty V / V_rated - omega / omega_0) - friction(omega)

(the linear torque-speed line: 1.8 N m at stall and 10.2 rad/s with no load at 12 V,
Rhoban/bam's form with the back-EMF acting at any duty), with omega the output speed
[rad/s]. The present load register reports the duty (with the direction bit), not the torque:
at speed it carries the back-EMF part a torque would not. A servo that sits at its limit for
overload_s raises the overload error and, when alarm_shutdown has the overload bit, switches
its output off until the torque limit is written again.

Everything is in the servo frame (ticks 0..1023 over 300 degrees, 512 = 0 rad, CCW positive);
`joint = direction (servo - offset)` maps it to a joint. Scalar kernels (numba, callable from
Python): the plant runs them inside its physics step, the Protocol 1.0 emulator on one servo
at a time, so that registers and physics agree. The register encodings and the motor's
figures are rlg_sim.model.ax18a_registers' plain code, which the servo bridge's control table
runs without numba and this module compiles.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.model import ax18a_registers as _registers
from rlg_sim.model.ax18a_registers import (
    LOAD_MAGNITUDE_MAX,
    NO_LOAD_SPEED_RAD_S,
    OVERLOAD_BIT,
    RAD_S_PER_SPEED_UNIT,
    RATED_VOLTAGE_V,
    STALL_TORQUE_NM,
    effective_slope,
)
from rlg_sim.params.param_table import SERVO_MODELS  # noqa: F401 - the servo models, named with the keys

#: Friction below this speed [rad/s] is a smooth ramp (tanh) rather than a jump at zero, so
#: that an explicit step does not chatter across zero speed.
_FRICTION_SPEED_RAD_S = 0.02


class AxSettings(NamedTuple):
    """One servo model's registers and motor, as compiled code takes them.

    margin_cw, margin_ccw [ticks]; slope_cw, slope_ccw: effective slopes [ticks]; punch and
    max_duty: fractions of full duty; stall_nm: stall torque at the supply voltage [N m];
    emf_nm_s: back-EMF torque per output speed [N m s/rad]; friction_nm: Coulomb friction
    [N m]; viscous_nm_s: viscous friction [N m s/rad]; overload_s: time at the limit before
    the overload error [s]; shutdown_on_overload: alarm_shutdown has the overload bit;
    moving_speed: the goal's speed limit [rad/s] (inf: none); offset [rad], direction (4,):
    each joint's calibration (joint = direction (servo - offset)).
    """

    margin_cw: float
    margin_ccw: float
    slope_cw: float
    slope_ccw: float
    punch: float
    max_duty: float
    stall_nm: float
    emf_nm_s: float
    friction_nm: float
    viscous_nm_s: float
    overload_s: float
    shutdown_on_overload: bool
    moving_speed: float
    offset: NDArray
    direction: NDArray


def settings_from_registers(*, cw_margin: int = 1, ccw_margin: int = 1, cw_slope: int = 32,
                            ccw_slope: int = 32, punch: int = 32, max_torque: int = 983,
                            torque_limit: int = 1023, supply_v: float = RATED_VOLTAGE_V,
                            stall_torque_nm: float = STALL_TORQUE_NM,
                            no_load_speed_rad_s: float = NO_LOAD_SPEED_RAD_S,
                            friction_nm: float = 0.0, viscous_nm_s: float = 0.0,
                            overload_s: float = 0.2, alarm_shutdown: int = 36,
                            moving_speed_rad_s: float = math.inf,
                            offset: NDArray | None = None,
                            direction: NDArray | None = None) -> AxSettings:
    """AxSettings from register values (factory defaults unless given) and the motor.

    stall_torque_nm and no_load_speed_rad_s are at RATED_VOLTAGE_V; supply_v scales the
    stall torque (the no-load speed too, so the back-EMF constant stays the motor's).
    offset [rad] / direction: per joint (4,), default 0 and +1.
    """
    return AxSettings(
        float(cw_margin), float(ccw_margin), float(effective_slope(cw_slope)),
        float(effective_slope(ccw_slope)), punch / LOAD_MAGNITUDE_MAX,
        min(max_torque, torque_limit) / LOAD_MAGNITUDE_MAX,
        stall_torque_nm * supply_v / RATED_VOLTAGE_V, stall_torque_nm / no_load_speed_rad_s,
        float(friction_nm), float(viscous_nm_s), float(overload_s),
        bool(alarm_shutdown & OVERLOAD_BIT), float(moving_speed_rad_s),
        np.zeros(4) if offset is None else np.asarray(offset, dtype=float).reshape(4),
        np.ones(4) if direction is None else np.asarray(direction, dtype=float).reshape(4))


def with_registers(ax: AxSettings, registers: dict[str, int],
                   moving_speed_rad_s: float = math.inf) -> AxSettings:
    """`ax` with the position-control registers a bus has set (raw values by control-table
    name: margins, slopes, punch, max_torque, torque_limit, alarm_shutdown; those missing
    keep ax's) and a moving speed [rad/s]; the motor and calibration unchanged."""
    r = registers
    changes = {"moving_speed": float(moving_speed_rad_s)}
    for name, field_ in (("cw_compliance_margin", "margin_cw"),
                         ("ccw_compliance_margin", "margin_ccw")):
        if name in r:
            changes[field_] = float(r[name])
    for name, field_ in (("cw_compliance_slope", "slope_cw"),
                         ("ccw_compliance_slope", "slope_ccw")):
        if name in r:
            changes[field_] = float(effective_slope(r[name]))
    if "punch" in r:
        changes["punch"] = r["punch"] / LOAD_MAGNITUDE_MAX
    if "max_torque" in r or "torque_limit" in r:
        changes["max_duty"] = min(r.get("max_torque", LOAD_MAGNITUDE_MAX),
                                  r.get("torque_limit", LOAD_MAGNITUDE_MAX)) / LOAD_MAGNITUDE_MAX
    if "alarm_shutdown" in r:
        changes["shutdown_on_overload"] = bool(r["alarm_shutdown"] & OVERLOAD_BIT)
    out = ax._replace(**changes)
    return ax if out == ax else out


# -- registers --------------------------------------------------------------------------------
# The encodings' one definition is ax18a_registers' plain code (the driver runs it without
# numba); compiled here for the physics step.
position_ticks = njit(cache=True)(_registers.position_ticks)
signed_register = njit(cache=True)(_registers.signed_register)
register_value = njit(cache=True)(_registers.register_value)


@njit(cache=True)
def speed_register(omega: float) -> int:  # pragma: no cover - compiled
    """The present speed register of a servo speed [rad/s]."""
    return signed_register(omega / RAD_S_PER_SPEED_UNIT)


@njit(cache=True)
def load_register(duty: float) -> int:  # pragma: no cover - compiled
    """The present load register of a duty (-1..1): the duty, not a torque."""
    return signed_register(duty * LOAD_MAGNITUDE_MAX)


@njit(cache=True)
def torque_from_registers(load_raw: int, speed_raw: int, stall_nm: float,
                          emf_nm_s: float) -> float:  # pragma: no cover - compiled
    """The motor torque [N m] (servo frame) that a load and a speed register stand for: the
    duty through the torque-speed line, stall (duty) - emf (omega), friction left out (the
    bridge does not know it). stall_nm at the present supply voltage."""
    duty = register_value(load_raw) / LOAD_MAGNITUDE_MAX
    omega = register_value(speed_raw) * RAD_S_PER_SPEED_UNIT
    return stall_nm * duty - emf_nm_s * omega


# -- the law and the motor --------------------------------------------------------------------
@njit(cache=True)
def compliance_duty(error_ticks: float, margin_cw: float, margin_ccw: float, slope_cw: float,
                    slope_ccw: float, punch: float,
                    max_duty: float) -> float:  # pragma: no cover - compiled
    """Signed duty (-max_duty..max_duty, servo frame) for a position error goal - present
    [ticks]: the compliance law of the module docstring."""
    if error_ticks < 0.0:
        margin, slope, sign = margin_cw, slope_cw, -1.0
    else:
        margin, slope, sign = margin_ccw, slope_ccw, 1.0
    beyond = abs(error_ticks) - margin
    if beyond <= 0.0:
        return 0.0
    if punch >= max_duty:
        return sign * max_duty
    return sign * (punch + (max_duty - punch) * min(beyond / slope, 1.0))


@njit(cache=True)
def motor_torque(duty: float, omega: float, stall_nm: float, emf_nm_s: float,
                 friction_nm: float, viscous_nm_s: float) -> float:  # pragma: no cover
    """Output torque [N m] of the geared motor at a duty (-1..1) and output speed omega
    [rad/s] (servo frame): the torque-speed line less friction."""
    return (stall_nm * duty - emf_nm_s * omega
            - friction_nm * math.tanh(omega / _FRICTION_SPEED_RAD_S) - viscous_nm_s * omega)


@njit(cache=True)
def servo_angle(q: float, offset: float, direction: float) -> float:  # pragma: no cover
    """The servo angle [rad] of a joint angle q [rad]: offset + direction q."""
    return offset + direction * q


@njit(cache=True)
def joint_drive(q: float, qd: float, goal: float, powered: bool, k: int, ax: AxSettings,
                h: float, slope_cw: float,
                slope_ccw: float) -> tuple[float, float, float]:  # pragma: no cover
    """One joint's drive for a physics step of h [s], in the joint frame.

    q [rad], qd [rad/s]: the joint; goal [rad]: its goal (joint frame); powered: torque on
    and not shut down; k: the joint's index (calibration); slope_cw, slope_ccw [ticks]:
    the compliance slopes it acts with (ax's, or a batch entry's own: AxServos.slope).
    Returns (u, D, duty): the torque
    tau = u - D qdd that the step integrates (the back-EMF and viscous damping implicit in
    qd, as the plant's servo solve takes them) and the signed duty (servo frame). The law
    reads the quantised present position, as the servo's own potentiometer.
    """
    d = ax.direction[k]
    present = position_ticks(servo_angle(q, ax.offset[k], d))
    target = position_ticks(servo_angle(goal, ax.offset[k], d))
    duty = 0.0
    if powered:
        duty = compliance_duty(float(target - present), ax.margin_cw, ax.margin_ccw,
                               slope_cw, slope_ccw, ax.punch, ax.max_duty)
    omega = d * qd
    damping = ax.emf_nm_s + ax.viscous_nm_s
    if not powered:
        damping = ax.viscous_nm_s  # CHOICE: torque off leaves the motor open, not braked
    tau_servo = ax.stall_nm * duty - ax.friction_nm * math.tanh(
        omega / _FRICTION_SPEED_RAD_S) - damping * omega
    # joint frame: tau_joint = d tau_servo; the damping term is -damping qd in either frame
    return d * tau_servo, damping * h, duty


# -- the servos of a batch, between physics steps ---------------------------------------------
class AxLoop(NamedTuple):
    """AxServos' state for the compiled loop: the goals the servos move toward [rad] (joint
    frame), the duties (servo frame), the time at the limit [s], shut down, the torque the
    servos report through their registers [N m] (joint frame), (B, 2, 2) each; the settings;
    each entry's compliance slopes [ticks] (B, 2): cw, ccw.
    Only when the AX-18A model is on: with the PID the loop gets None (AxServos.loop_state)."""

    goal: NDArray
    duty: NDArray
    at_limit_s: NDArray
    shutdown: NDArray
    effort: NDArray
    settings: AxSettings
    slope: NDArray


@njit(cache=True)
def ax_goal(goal, q_ref, moving_speed, dt):  # pragma: no cover - compiled
    """The servos' goals [rad] (B, 2, 2) in place, toward the commanded q_ref at up to the
    moving speed [rad/s] (inf: at once) over a control period of dt [s]."""
    step = moving_speed * dt
    for i in range(goal.shape[0]):
        for leg in range(2):
            for j in range(2):
                if math.isinf(step):
                    goal[i, leg, j] = q_ref[i, leg, j]
                else:
                    goal[i, leg, j] += min(max(q_ref[i, leg, j] - goal[i, leg, j], -step),
                                           step)


@njit(cache=True)
def ax_registers(duty, at_limit_s, shutdown, effort, qd, ax, dt):  # pragma: no cover
    """After a control period's physics, in place: the overload timer runs on the duty at
    the limit (and shuts a servo down when alarm_shutdown says so), and effort [N m] (joint
    frame) takes the torque the present load and speed registers stand for, what
    servo_bridge publishes (torque_from_registers)."""
    for i in range(duty.shape[0]):
        for leg in range(2):
            for j in range(2):
                d = ax.direction[2 * leg + j]
                at_limit = ax.max_duty > 0.0 and abs(duty[i, leg, j]) >= ax.max_duty * (
                    1.0 - 1e-9)
                at_limit_s[i, leg, j] = at_limit_s[i, leg, j] + dt if at_limit else 0.0
                if at_limit_s[i, leg, j] >= ax.overload_s and ax.shutdown_on_overload:
                    shutdown[i, leg, j] = True
                load = load_register(duty[i, leg, j])
                speed = speed_register(d * qd[i, leg, j])
                effort[i, leg, j] = d * torque_from_registers(load, speed, ax.stall_nm,
                                                              ax.emf_nm_s)


class AxServos:
    """The four AX-18As of a batch of landings: goals, duties, overload, reported effort.

    The compliance law itself acts inside the plant's physics step (joint_drive, every
    step, on the quantised position); this class keeps, at the control rate, what lives
    between steps. settings: AxSettings (per-joint calibration included); q0: the joints at
    the start [rad], (B, 2, 2), where the goals start (enabling torque does not move them).
    on=False: an idle instance for the PID model, which hands the compiled loop None.
    """

    def __init__(self, settings: AxSettings, q0: NDArray, on: bool = True,
                 slope: NDArray | None = None) -> None:
        shape = np.shape(q0)
        #: each entry's compliance slopes [ticks] (B, 2), cw and ccw (default: settings')
        self.slope = np.empty((shape[0], 2))
        self.settings = settings
        if slope is not None:
            self.slope[...] = slope
        self.on = on
        self.goal = np.array(q0, dtype=float)
        self.duty = np.zeros(shape)
        self.at_limit_s = np.zeros(shape)
        self.shutdown = np.zeros(shape, dtype=bool)
        self.effort = np.zeros(shape)

    @property
    def settings(self) -> AxSettings:
        """The servos' registers and motor; setting them (as a bus writes registers) gives
        every entry their compliance slopes."""
        return self._settings

    @settings.setter
    def settings(self, settings: AxSettings) -> None:
        self._settings = settings
        self.slope[:, 0], self.slope[:, 1] = settings.slope_cw, settings.slope_ccw

    def command(self, q_ref: NDArray, dt: float) -> None:
        """Before a control period's physics: the goals move toward q_ref [rad] (ax_goal)."""
        ax_goal(self.goal, np.asarray(q_ref, dtype=float), self.settings.moving_speed, dt)

    def report(self, qd: NDArray, dt: float) -> NDArray:
        """After its physics: overload and the registers' effort [N m] (ax_registers)."""
        ax_registers(self.duty, self.at_limit_s, self.shutdown, self.effort, qd,
                     self.settings, dt)
        return self.effort

    @property
    def saturated(self) -> NDArray:
        """Where a servo's duty sits at its limit, (B, 2, 2)."""
        return np.abs(self.duty) >= self.settings.max_duty * (1.0 - 1e-9)

    def loop_state(self) -> AxLoop | None:
        """The state the compiled loop and the physics step update in place; None when off
        (the PID drives the joints). None rather than a flag: numba compiles the loop for
        each, and the PID's has no AX-18A code in it at all. With a runtime flag the unused
        branch cost the PID path a quarter of its batch throughput (bench_vs_mujoco)."""
        if not self.on:
            return None
        return AxLoop(self.goal, self.duty, self.at_limit_s, self.shutdown, self.effort,
                      self.settings, self.slope)
