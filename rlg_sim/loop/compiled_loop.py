"""The closed loop on the true roll as one compiled function: no Python per control period.

`run_periods` is LandingStepper.control followed by LandingStepper.advance, n times, on the
same arrays and through the same compiled functions (the control period of
rlg_sim.loop.control, the joint servos, thrust, physics step, and the metrics' estimate_error
and track_period), so a landing or a whole batch runs without returning to the interpreter.
It covers what the sweep, `rlg sim --true-roll` and the stretches between IMU samples run:
metrics only (no series). Each part
hands the loop its state as a named structure of its own (JointPid.loop_state() ...), whose
arrays are the Python object's, updated in place.
"""

from __future__ import annotations

from numba import njit, types
from numba.experimental import structref

from rlg_sim.loop.control import control_period
from rlg_sim.loop.metrics import estimate_error, track_period
from rlg_sim.model.ax18a import ax_goal, ax_registers
from rlg_sim.model.controllers import _pid_update, _thrust
from rlg_sim.model.plant import physics_step


@njit(cache=True)
def run_periods(k0, n, dt, h, n_sub, t_plant, state, model, ground, terrain, wind,
                servo, det, level, thrust_loop, m, est, ax,
                law_dt=-1.0):  # pragma: no cover - compiled
    """Control periods k0 .. k0 + n - 1; returns the plant's time [s].

    The same steps, in the same order, as LandingStepper.control() then .advance(): see
    there. state: PlantState; model, ground, terrain, wind: the Plant's structures; est:
    the controller's roll input when measured (an estimate held over these periods, as an
    IMU between samples) and the estimate's error metrics; ax: the AX-18A servos (AxLoop,
    they drive the joints instead of the PID, and report the effort; None: the PID does,
    and numba compiles this loop without the AX-18A's branches). law_dt [s]: < 0, the
    level law steps every period by dt; > 0, once, in period k0, by law_dt (the periods
    follow one sample of the controller's input), and holds in the others; 0: holds.
    """
    s, lv, c = state, level, state.contact
    for k in range(k0, k0 + n):
        t = k * dt
        roll = est.roll if est.measured else s.roll
        rate = est.rate if est.has_rate else s.roll_rate
        if est.measured:
            estimate_error(t, roll, s.roll, est.err_sq_sum, est.err_max, est.err_touchdown,
                           m.touchdown_t, est.window_s)
        # What the servos report. (`ax is None` is known when numba compiles: an if
        # statement on it is pruned, where a conditional expression would not be.)
        if ax is None:
            effort = s.tau
        else:
            effort = ax.effort
        # -- control (LandingStepper.control): the law answers period k0's sample, or every
        # period, and holds in the others
        step = dt if law_dt < 0.0 else (law_dt if k == k0 and law_dt > 0.0 else 0.0)
        control_period(t, dt, step, effort, roll, rate, det, lv, m.lc_trigger_t)
        # -- advance (LandingStepper.advance): servos, thrust, physics substeps, metrics
        if ax is not None:
            ax_goal(ax.goal, lv.q_ref, ax.settings.moving_speed, dt)
        else:
            _pid_update(servo.tau_i, servo.qd_ref, servo.q_ref_prev, lv.q_ref, s.q, s.tau,
                        servo.ki, servo.tmax, dt, servo.on_error, servo.filter_s)
        thrust = thrust_loop.thrust
        _thrust(t, s.vel.imag, c.ever, thrust_loop.contact_time, thrust_loop.gain,
                thrust_loop.descent_rate, thrust_loop.mg, thrust_loop.release_s, thrust)
        physics_step(h, lv.q_ref, servo.qd_ref, servo.tau_i, thrust, s, model, ground,
                     terrain, wind, t_plant, ax, n_sub)
        for _ in range(n_sub):  # (as the steps add it: the same sum, to the last bit)
            t_plant += h
        if ax is not None:
            ax_registers(ax.duty, ax.at_limit_s, ax.shutdown, ax.effort, s.qd, ax.settings,
                         dt)
            track_period(t + dt, dt, s, m, model.L1, model.L2, ax.duty, ax.settings.max_duty,
                         lv.clamped, lv.reach_clamped, lv.active)
        else:
            track_period(t + dt, dt, s, m, model.L1, model.L2, s.tau, servo.tmax,
                         lv.clamped, lv.reach_clamped, lv.active)
    return t_plant


# -- the loop's state as one object: entering the compiled loop without unboxing it ---------
#: The fields of LoopState, in run_periods' order: the plant's state and structures, the
#: parts' loop structures, and the periods' fixed numbers.
LOOP_FIELDS = ("dt", "h", "n_sub", "state", "model", "ground", "terrain", "wind", "servo",
               "det", "level", "thrust", "metrics", "est", "ax")


@structref.register
class LoopStateType(types.StructRef):
    """numba's type of LoopState (its fields' types, literal values taken as their type)."""

    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class LoopState(structref.StructRefProxy):
    """Everything run_periods works on, held by one object that numba passes by reference.

    Handed to the compiled loop as some fifteen named structures (about a hundred arrays),
    each call cost numba its type checks and unboxing, 60-120 us, against 3 us per control
    period of work: a landing on an IMU enters once per sample. Built once (LOOP_FIELDS, the
    same structures, whose arrays stay the Python objects' own), it is entered by `enter`
    at the cost of one reference. Build a new one when a part's structure changes (its
    arrays rebound, its constants set anew): LandingStepper.run keeps it keyed on them.
    """

    def __new__(cls, *fields):
        return structref.StructRefProxy.__new__(cls, *fields)


structref.define_proxy(LoopState, LoopStateType, list(LOOP_FIELDS))


@njit(cache=True)
def new_loop_state(dt, h, n_sub, state, model, ground, terrain, wind, servo, det, level,
                   thrust, metrics, est, ax):  # pragma: no cover - compiled
    """A LoopState of these structures (LOOP_FIELDS' order). Compiled and cached: calling
    LoopState(...) from Python compiles its constructor anew in every process (seconds)."""
    return LoopState(dt, h, n_sub, state, model, ground, terrain, wind, servo, det, level,
                     thrust, metrics, est, ax)


@njit(cache=True)
def enter(loop, k0, n, t_plant, law_dt):  # pragma: no cover - compiled
    """run_periods(k0, n, ..., law_dt) on a LoopState's structures; returns the plant's
    time [s]. (run_periods takes `ax` as an argument: its `ax is None` branches are still
    pruned when numba compiles it for the PID.)"""
    return run_periods(k0, n, loop.dt, loop.h, loop.n_sub, t_plant, loop.state, loop.model,
                       loop.ground, loop.terrain, loop.wind, loop.servo, loop.det,
                       loop.level, loop.thrust, loop.metrics, loop.est, loop.ax, law_dt)
