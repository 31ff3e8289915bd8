"""The closed loop on the true roll as one compiled function: no Python per control period.

`run_periods` is LandingStepper.control followed by LandingStepper.advance, n times, on the
same arrays and through the same compiled kernels (detector, level law, inverse kinematics,
joint servos, thrust, physics step, streaming metrics), so a landing or a whole batch runs
without returning to the interpreter. It covers what the sweep and `rlg sim --true-roll` run:
the plant's own roll and rate as the controller's input, metrics only (no series). Each part
hands the loop its state as a named structure of its own (JointPid.loop_state() ...), whose
arrays are the Python object's, updated in place.
"""

from __future__ import annotations

from numba import njit

from rlg_sim.loop.metrics import LEVEL_TOLERANCE_RAD, _track, _track_limits, vertical_length
from rlg_sim.model.ax18a import ax_goal, ax_registers
from rlg_sim.model.controllers import (
    _joint_targets,
    _level_update_law,
    _low_pass,
    _pid_update,
    _thrust,
)
from rlg_sim.model.plant import physics_step
from rlg_sim.model.touchdown import _detect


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
    b = state.q.shape[0]
    s, lv, c = state, level, state.contact
    for k in range(k0, k0 + n):
        t = k * dt
        roll = est.roll if est.measured else s.roll
        rate = est.rate if est.has_rate else s.roll_rate
        if est.measured:  # the estimate against the true roll (LandingMetrics.estimate)
            for i in range(b):
                err = abs(roll[i] - s.roll[i])
                est.err_sq_sum[i] += err * err
                est.err_max[i] = max(est.err_max[i], err)
                if m.touchdown_t[i] <= t <= m.touchdown_t[i] + est.window_s:
                    est.err_touchdown[i] = max(est.err_touchdown[i], err)
        # What the servos report. (`ax is None` is known when numba compiles: an if
        # statement on it is pruned, where a conditional expression would not be.)
        if ax is None:
            effort = s.tau
        else:
            effort = ax.effort
        # -- control: detector, switch-on at detected touchdown, level law, joint targets
        if _detect(effort, dt, det.baseline, det.signal, det.above_s, det.below_s,
                   det.contact, det.threshold, det.release, det.debounce_s, det.alpha,
                   det.watched):
            for i in range(b):
                if (det.contact[i, 0] or det.contact[i, 1]) and not det.touchdown[i]:
                    a0 = det.signal[i, 0] * det.contact[i, 0]
                    a1 = det.signal[i, 1] * det.contact[i, 1]
                    det.first_leg[i] = 1 if a1 > a0 else 0  # argmax: the first on a tie
                    det.touchdown[i] = True
        for i in range(b):
            if det.touchdown[i] and not lv.active[i]:
                m.lc_trigger_t[i] = t
                lv.integral[i] = 0.0
                lv.active[i] = True
        if law_dt < 0.0 or (k == k0 and law_dt > 0.0):  # sampled: answers period k0's
            step = dt if law_dt < 0.0 else law_dt
            if lv.uses_load:
                _low_pass(lv.load, effort[:, 1, 0] - effort[:, 0, 0], lv.load_filter_s, step)
            _level_update_law(roll, rate, lv.load, lv.active, lv.integral, lv.y_inc,
                              lv.error, lv.clamped, lv.kp, lv.ki, lv.rate_gain, lv.load_gain,
                              lv.limit, step)
            if lv.active.any():
                _joint_targets(lv.y_inc, lv.foot_x, lv.foot_y, lv.L1, lv.L2, lv.reach_lo,
                               lv.reach_hi, lv.q_ref, lv.reach_clamped)
        # -- advance: servos, thrust, physics substeps, metrics at the period's end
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
        t_end = t + dt
        if _track(t_end, s.roll, s.tau, c.ever, s.normal, m.touchdown_t, m.first_leg,
                  m.last_unlevel_t, m.max_abs_roll, m.peak_torque, m.tipped,
                  LEVEL_TOLERANCE_RAD, m.tip_limit):
            length = vertical_length(s.q, model.L1, model.L2)
            for i in range(b):
                if m.touchdown_t[i] == t_end:
                    m.length_at_touchdown[i] = length[i]
        if ax is not None:
            ax_registers(ax.duty, ax.at_limit_s, ax.shutdown, ax.effort, s.qd, ax.settings,
                         dt)
            _track_limits(ax.duty, ax.settings.max_duty, lv.clamped, lv.reach_clamped,
                          lv.active, m.torque_sat_s, m.reach_sat_s, dt)
        else:
            _track_limits(s.tau, servo.tmax, lv.clamped, lv.reach_clamped, lv.active,
                          m.torque_sat_s, m.reach_sat_s, dt)
    return t_plant
