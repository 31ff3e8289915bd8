"""The controller's half of a control period, written once: touchdown detection and its latch,
the level law's switch-on at detected touchdown, the law (either law), the joint references.

control_period is the only implementation: LandingStepper.control() calls it one period at a
time from Python (series recorded, an IMU sample answered) and the compiled loop
(rlg_sim.loop.compiled_loop.run_periods) n periods at a time; the metrics each period feeds
are rlg_sim.loop.metrics' (estimate_error, track_period), called the same two ways. It takes
the parts' named loop structures (TouchdownDetector.loop_state(), LevelController.loop_state()),
whose arrays are the Python objects' own, updated in place. Shapes carry the batch axis B
first.
"""

from __future__ import annotations

from numba import njit

from rlg_sim.model.controllers import _joint_targets, _level_update_law, _low_pass
from rlg_sim.model.touchdown import detect_and_latch


@njit(cache=True)
def control_period(t, dt, step, effort, roll, rate, det, lv,
                   lc_trigger_t):  # pragma: no cover - compiled
    """The controller's half of the period that starts at t [s] (dt [s] long).

    effort [N m] (B, 2, 2): what the servos report; roll [rad], rate [rad/s] (B,): the level
    law's input (measured or true). det: DetectorLoop, lv: LevelLoop (its q_ref (B, 2, 2)
    [rad] and reach_clamped (B, 2) are written), lc_trigger_t [s] (B,): when each entry's law
    switched on (a metric). step [s]: the law's time step; <= 0, the law and its references
    hold (a period between two sensor samples: a touchdown detected then is answered at the
    next sample).
    """
    detect_and_latch(effort, dt, det)
    for i in range(effort.shape[0]):
        if det.touchdown[i] and not lv.active[i]:
            lc_trigger_t[i] = t
            lv.integral[i] = 0.0
            lv.active[i] = True
    if step <= 0.0:
        return
    if lv.uses_load:
        # A hip that carries its leg's load has a negative effort in eq. 7-8's convention
        # (about -0.45 N m each at rest): right - left is how much more the left carries.
        _low_pass(lv.load, effort[:, 1, 0] - effort[:, 0, 0], lv.load_filter_s, step)
    _level_update_law(roll, rate, lv.load, lv.active, lv.integral, lv.y_inc, lv.error,
                      lv.clamped, lv.kp, lv.ki, lv.rate_gain, lv.load_gain, lv.limit, step)
    if lv.active.any():
        _joint_targets(lv.y_inc, lv.foot_x, lv.foot_y, lv.L1, lv.L2, lv.reach_lo,
                       lv.reach_hi, lv.q_ref, lv.reach_clamped)
