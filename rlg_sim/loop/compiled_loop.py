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

from numba import njit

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
