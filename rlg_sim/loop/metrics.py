"""A landing's metrics: measured on the fly (LandingMetrics) or from recorded series (summarize).

Both ways end in the same formulas, defined here once: the settle time (`settle_from_last`,
`settle_time`), the legs' vertical length (`leg_vertical_length`), the outcome
(`classify_outcome`) and the JSON summary (`summary_dict`). The streaming side runs inside the
closed loop (rlg_sim.loop.stepper), for every entry of a batch, without keeping the series; the
series side measures a landing recorded elsewhere (the node graph's topics, a bag).
Arrays have a leading batch axis B; times are in seconds, angles in radians.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.params.config import LEVEL_LAWS
from rlg_sim.params.params import EnvelopeParams, LegParams, Params

#: |roll| at or below this counts as level [rad] (1 degree).
LEVEL_TOLERANCE_RAD = math.radians(1.0)

#: Window after first contact [s] over which the touchdown estimate error is taken.
TOUCHDOWN_WINDOW_S = 1.0

#: Outcomes of a landing, in the order they are checked (classify_outcome).
OUTCOMES = ("no_touchdown", "tipped_over", "slid", "out_of_reach", "torque_saturated",
            "not_levelled", "levelled")

#: Left and right leg, in the order of every (.., 2) leg axis (as rlg_sim.model.plant_arrays.LEGS).
_LEGS = ("left", "right")
#: Joints in the order of every (.., 4) joint axis (as rlg_sim.model.plant_arrays.JOINT_NAMES).
_JOINTS = ("left_hip", "left_knee", "right_hip", "right_knee")


# -- the shared formulas ---------------------------------------------------------------------

def leg_vertical_length(q: NDArray, leg: LegParams) -> NDArray:
    """Vertical hip-to-foot length [m] of each leg in its hip frame, -y of eq. 8.

    q: joint angles [rad], (..., 2, 2) (leg, hip/knee); returns (..., 2).
    """
    return vertical_length(np.asarray(q, dtype=float), leg.L1, leg.L2)


@njit(cache=True)
def vertical_length(q, L1, L2):  # pragma: no cover - compiled
    """leg_vertical_length on links L1, L2 [m] (the compiled loop calls it too)."""
    return L1 * np.sin(q[..., 0]) + L2 * np.sin(q[..., 0] + q[..., 1])


def settle_from_last(last_outside_t: NDArray | float, end_t: NDArray | float,
                     since_t: NDArray | float) -> NDArray:
    """Settle time [s] from `since_t` given the last time the signal was outside its band.

    The settle time is the last outside sample's time minus since_t, at least 0 (a signal
    that was never outside, last_outside_t = -inf, settles at once); inf when the signal is
    still outside at the last sample (last_outside_t >= end_t) or since_t is not finite (no
    touchdown). Elementwise over arrays.
    """
    last = np.asarray(last_outside_t, dtype=float)
    since = np.asarray(since_t, dtype=float)
    settled = np.isfinite(since) & (last < end_t)
    return np.where(settled, np.maximum(last - since, 0.0), np.inf)


def settle_time(t: NDArray, x: NDArray, band: float, target: float | None = 0.0,
                since: float = 0.0) -> float:
    """Settle time [s] of a recorded signal: from `since` until |x - target| stays <= band.

    t (n,) increasing sample times [s], x (n,) the signal; target None: the final value
    (mean of the last 5 % of the samples). The same definition as the landing's streaming
    `level_settle_s` (settle_from_last): inf when outside the band at the end or no samples.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if len(t) == 0:
        return math.inf
    if target is None:
        target = float(np.mean(x[-max(1, len(x) // 20):]))
    outside = t[np.abs(x - target) > band]
    last = float(outside[-1]) if len(outside) else -math.inf
    return float(settle_from_last(last, t[-1], since))


def classify_outcome(metrics: dict[str, NDArray], limits: EnvelopeParams) -> NDArray:
    """Outcome index into OUTCOMES per entry, (B,), from a landing's metrics.

    no_touchdown: no foot landed; tipped_over: |roll| beyond the tip-over angle; slid: a
    foot slid farther than slide_limit in total; out_of_reach: not level at the end and the
    level controller pinned at its travel or a foot target outside the reach for longer than
    reach_saturation_limit; torque_saturated: some joint at the motor limit for longer than
    torque_saturation_limit; not_levelled: never stayed within 1 degree; else levelled.
    """
    m = metrics
    unlevel = ~np.isfinite(m["level_settle_s"])
    checks = [
        ~np.isfinite(m["touchdown_s"]),
        m["tipped_over"],
        m["slide_path_m"].max(axis=1) > limits.slide_limit,
        unlevel & (m["reach_saturated_s"] > limits.reach_saturation_limit),
        m["torque_saturated_s"] > limits.torque_saturation_limit,
        unlevel,
    ]
    out = np.full(len(m["touchdown_s"]), len(OUTCOMES) - 1)
    for code in range(len(checks) - 1, -1, -1):  # the first true check wins
        out = np.where(checks[code], code, out)
    return out


def json_number(x: Any, nd: int = 6) -> float | None:
    """A finite number rounded to nd places, else None (JSON null)."""
    return None if x is None or not np.isfinite(x) else round(float(x), nd)


def summary_dict(m: dict[str, Any], params: Params, run: dict[str, Any] | None = None) -> dict:
    """The JSON summary (the `rlg sim --json` object) of one entry's metrics.

    m: the metrics of one batch entry (each value indexed by the entry: scalars, (2,) per
    leg, (4,) per joint), as LandingMetrics.finish or metrics_from_series give them. run:
    the run's own keys (duration, wall time, physics steps, roll source ...), placed after
    the landing's and before the roll estimate's.
    """
    first = int(m["first_contact_leg"])
    out = {
        "touchdown_s": json_number(m["touchdown_s"]),
        "first_contact": _LEGS[first] if first >= 0 else None,
        "lc_trigger_s": json_number(m["lc_trigger_s"]),
        "level_settle_s": json_number(m["level_settle_s"]),
        "final_roll_deg": json_number(math.degrees(m["final_roll_rad"])),
        "max_abs_roll_deg": json_number(math.degrees(m["max_abs_roll_rad"])),
        "tipped_over": bool(m["tipped_over"]),
        "peak_joint_torque_nm": json_number(m["peak_joint_torque_nm"]),
        "peak_joint_torque_by_joint_nm": {
            name: json_number(m["peak_torque_by_joint_nm"][j]) for j, name in enumerate(_JOINTS)},
        "torque_limit_nm": params.joint_pid.max_torque,
        "leg_height_change_m": {
            leg: json_number(m["leg_height_change_m"][k]) for k, leg in enumerate(_LEGS)},
        "slip_m": {leg: json_number(m["slip_m"][k]) for k, leg in enumerate(_LEGS)},
        "slide_path_m": {leg: json_number(m["slide_path_m"][k]) for k, leg in enumerate(_LEGS)},
        "final_height_change_m": json_number(m["final_height_change_m"]),
        "torque_saturated_s": json_number(m["torque_saturated_s"]),
        "reach_saturated_s": json_number(m["reach_saturated_s"]),
        "outcome": OUTCOMES[int(m["outcome"])],
        "level_law": LEVEL_LAWS[int(m["level_law"])],
        **(run or {}),
    }
    for name in ("rms_error", "max_error", "touchdown_max_error"):
        if f"roll_estimate_{name}_rad" in m:
            out[f"roll_estimate_{name}_deg"] = json_number(
                math.degrees(m[f"roll_estimate_{name}_rad"]))
    return out


# -- from recorded series: a landing measured elsewhere ---------------------------------------

def time_where(t: NDArray, flag: NDArray) -> float:
    """Seconds during which `flag` held: each sample stands for the interval that ends at it
    (as each control period's end state does in the streaming metrics), the first one for
    the typical spacing. t (n,) increasing sample times [s], flag (n,) bool."""
    t = np.asarray(t, dtype=float)
    flag = np.asarray(flag, dtype=bool)
    if len(t) < 2:
        return 0.0
    steps = np.diff(t, prepend=t[0] - float(np.median(np.diff(t))))
    return float(np.sum(steps[flag]))


def _extreme(x: NDArray, fn: Any = np.max) -> NDArray | float:
    """fn over axis 0 of x, NaN for no samples."""
    x = np.asarray(x, dtype=float)
    return fn(x, axis=0) if len(x) else np.full(x.shape[1:], np.nan)


def metrics_from_series(
    params: Params,
    *,
    roll_t: NDArray,
    roll: NDArray,
    contact_t: tuple[NDArray, NDArray],
    normal: tuple[NDArray, NDArray],
    joint_t: NDArray,
    q: NDArray,
    effort: NDArray,
    lc_trigger_s: float,
    slip: NDArray,
    slide_path: NDArray,
    final_height_change: float,
    lc_t: NDArray | None = None,
    lc_pinned: NDArray | None = None,
    torque_tolerance: float = 1e-9,
    estimate_t: NDArray | None = None,
    estimate: NDArray | None = None,
) -> dict[str, NDArray]:
    """The streaming metrics (LandingMetrics.finish, batch 1) of one recorded landing.

    Each signal has its own sample times [s] (topics arrive at their own rates): roll_t,
    roll (n,) the true base roll [rad]; contact_t, normal per leg (left, right) each (m,)
    the normal force [N] under the foot; joint_t (k,), q and effort (k, 4) in joint order
    [rad, N m]; lc_trigger_s when touchdown was detected (inf: never); slip and slide_path
    (2,) [m] the plant's net slip and slid distance at the end; final_height_change [m]
    the level controller's last output; lc_t, lc_pinned (j,): when the level controller,
    switched on, had its output pinned or a foot target outside the reach; a joint counts
    as at the motor limit within torque_tolerance (relative: efforts that came through the
    servos' load register are a register step coarse); estimate_t, estimate: the roll
    estimate [rad] the controller saw, against the true roll interpolated at its times.
    Touchdown is the first sample with a normal force (on a tie, the foot pressed harder
    first), the leg travel is taken from the first joint sample at or after it.
    """
    roll_t, roll = np.asarray(roll_t, dtype=float), np.asarray(roll, dtype=float)
    joint_t = np.asarray(joint_t, dtype=float)
    q = np.asarray(q, dtype=float).reshape(-1, 2, 2)
    effort = np.asarray(effort, dtype=float).reshape(-1, 4)
    touchdown, first, first_normal = math.inf, -1, 0.0
    for k in range(2):
        t_c, f_n = np.asarray(contact_t[k], dtype=float), np.asarray(normal[k], dtype=float)
        hit = np.flatnonzero(f_n > 0)
        if len(hit) and (t_c[hit[0]] < touchdown
                         or (t_c[hit[0]] == touchdown and f_n[hit[0]] > first_normal)):
            touchdown, first, first_normal = float(t_c[hit[0]]), k, float(f_n[hit[0]])
    length = leg_vertical_length(q, params.leg)
    change = np.full(2, np.nan)
    if math.isfinite(touchdown) and len(joint_t):
        k0 = min(int(np.searchsorted(joint_t, touchdown)), len(joint_t) - 1)
        change = length[-1] - length[k0]
    abs_roll = np.abs(roll)
    peak = _extreme(np.abs(effort))
    tmax = params.joint_pid.max_torque
    at_limit = (np.abs(effort) >= tmax * (1.0 - torque_tolerance)).any(axis=1)
    pinned = 0.0 if lc_t is None else time_where(lc_t, lc_pinned)
    m = {
        "touchdown_s": touchdown,
        "first_contact_leg": first,
        "lc_trigger_s": lc_trigger_s,
        "level_settle_s": settle_time(roll_t, roll, LEVEL_TOLERANCE_RAD, 0.0, since=touchdown),
        "final_roll_rad": roll[-1] if len(roll) else np.nan,
        "max_abs_roll_rad": _extreme(abs_roll),
        "tipped_over": bool(len(roll) and abs_roll.max() > params.scenario.tip_over_roll),
        "peak_joint_torque_nm": _extreme(peak),
        "peak_torque_by_joint_nm": peak,
        "leg_height_change_m": change,
        "slip_m": np.asarray(slip, dtype=float),
        "slide_path_m": np.asarray(slide_path, dtype=float),
        "final_height_change_m": final_height_change,
        "torque_saturated_s": time_where(joint_t, at_limit),
        "reach_saturated_s": pinned,
        "level_law": LEVEL_LAWS.index(params.level.law),
    }
    if estimate_t is not None and len(estimate_t) and len(roll_t) > 1:
        t_e = np.asarray(estimate_t, dtype=float)
        err = np.abs(np.asarray(estimate, dtype=float) - np.interp(t_e, roll_t, roll))
        near = (t_e >= touchdown) & (t_e <= touchdown + TOUCHDOWN_WINDOW_S)
        m["roll_estimate_rms_error_rad"] = np.sqrt(np.mean(err ** 2))
        m["roll_estimate_max_error_rad"] = err.max()
        m["roll_estimate_touchdown_max_error_rad"] = err[near].max() if near.any() else 0.0
    out = {k: np.asarray(v)[None] for k, v in m.items()}
    out["outcome"] = classify_outcome(out, params.envelope)
    return out


def summarize(params: Params, run: dict[str, Any] | None = None, **series: Any) -> dict:
    """The JSON summary (summary_dict) of one recorded landing: metrics_from_series(params,
    **series), with the run's own keys `run`."""
    m = metrics_from_series(params, **series)
    return summary_dict({k: v[0] for k, v in m.items()}, params, run=run)


# -- streaming: inside the closed loop -------------------------------------------------------

class EstimateLoop(NamedTuple):
    """The roll estimate's input, held over the call, and its error metrics: measured roll
    [rad] and gyro rate [rad/s] (B,), whether they are given (else the true ones), the
    running squared-error sum, maximum and maximum near touchdown [rad] (B,), the window
    after touchdown [s]."""

    measured: bool
    roll: NDArray
    has_rate: bool
    rate: NDArray
    err_sq_sum: NDArray
    err_max: NDArray
    err_touchdown: NDArray
    window_s: float


class MetricsLoop(NamedTuple):
    """LandingMetrics' running values (B, ...) and the tip-over limit [rad]."""

    touchdown_t: NDArray
    first_leg: NDArray
    lc_trigger_t: NDArray
    last_unlevel_t: NDArray
    max_abs_roll: NDArray
    peak_torque: NDArray
    length_at_touchdown: NDArray
    tipped: NDArray
    torque_sat_s: NDArray
    reach_sat_s: NDArray
    tip_limit: float


class LandingMetrics:
    """The landing's metrics, updated once per control period for every entry of a batch.

    `estimate` is fed the measured roll at the start of a period (when the loop runs on an
    estimate), `update` the state at its end; `finish` turns the running values into the
    metrics dict (arrays with the batch axis first) that summary_dict formats.
    """

    def __init__(self, params: Params, batch: int) -> None:
        self.params = params
        self.batch = batch
        self.touchdown_t = np.full(batch, np.inf)
        self.first_leg = np.full(batch, -1)
        self.lc_trigger_t = np.full(batch, np.inf)
        self.last_unlevel_t = np.full(batch, -np.inf)
        self.max_abs_roll = np.zeros(batch)
        self.peak_torque = np.zeros((batch, 2, 2))
        self.length_at_touchdown = np.full((batch, 2), np.nan)
        self.tipped = np.zeros(batch, dtype=bool)
        self.torque_sat_s = np.zeros(batch)
        self.reach_sat_s = np.zeros(batch)
        self.estimates = 0  # periods with a measured roll
        self.err_sq_sum = np.zeros(batch)
        self.err_max = np.zeros(batch)
        self.err_touchdown = np.zeros(batch)

    def estimate(self, t: float, roll_measured: NDArray, roll_true: NDArray) -> None:
        """The roll estimate [rad], (B,), against the true roll at time t [s]."""
        self.estimates += 1
        estimate_error(t, np.ascontiguousarray(roll_measured, dtype=float),
                       roll_true, self.err_sq_sum, self.err_max, self.err_touchdown,
                       self.touchdown_t, TOUCHDOWN_WINDOW_S)

    def update(self, t_end: float, state: Any, dt: float, level_clamped: NDArray,
               reach_clamped: NDArray, active: NDArray,
               drive: tuple[NDArray, float] | None = None) -> None:
        """The state at the end of a period of dt [s] that ends at t_end [s].

        state: the plant's (roll, tau, contact.ever, normal, q); level_clamped and active
        (B,), reach_clamped (B, 2): the level controller's output pinned, its foot targets
        pulled into the reach, and whether it is on, during the period. drive: what the
        servos saturate on and its limit, (B, 2, 2) and a scalar: default the joint torques
        and the motor limit (the PID); the AX-18A's duties and its duty limit.
        """
        sat, limit = drive if drive is not None else (state.tau,
                                                      self.params.joint_pid.max_torque)
        leg = self.params.leg
        track_period(t_end, dt, state, self.loop_state(), leg.L1, leg.L2, sat, float(limit),
                     level_clamped, reach_clamped, active)

    def loop_state(self) -> MetricsLoop:
        """The running values the compiled loop updates in place."""
        return MetricsLoop(self.touchdown_t, self.first_leg, self.lc_trigger_t,
                           self.last_unlevel_t, self.max_abs_roll, self.peak_torque,
                           self.length_at_touchdown, self.tipped, self.torque_sat_s,
                           self.reach_sat_s, self.params.scenario.tip_over_roll)

    def estimate_loop(self, roll: NDArray | None, roll_rate: NDArray | None) -> EstimateLoop:
        """The controller's roll input held over a compiled call (None: the true roll and
        rate) and the estimate's error sums it updates in place."""
        empty = np.zeros(0)
        return EstimateLoop(
            roll is not None,
            np.ascontiguousarray(roll, dtype=float) if roll is not None else empty,
            roll_rate is not None,
            np.ascontiguousarray(roll_rate, dtype=float) if roll_rate is not None else empty,
            self.err_sq_sum, self.err_max, self.err_touchdown, TOUCHDOWN_WINDOW_S)

    def finish(self, end_t: float, state: Any, y_inc: NDArray, law: NDArray) -> dict[str, NDArray]:
        """The metrics at end_t [s]: state the plant's final state, y_inc [m] (B,) the level
        controller's last height change, law (B,) the index into LEVEL_LAWS of each entry."""
        b = self.batch
        metrics = {
            "touchdown_s": self.touchdown_t.copy(),
            "first_contact_leg": self.first_leg.copy(),
            "lc_trigger_s": self.lc_trigger_t.copy(),
            "level_settle_s": settle_from_last(self.last_unlevel_t, end_t, self.touchdown_t),
            "final_roll_rad": state.roll.copy(),
            "max_abs_roll_rad": self.max_abs_roll.copy(),
            "tipped_over": self.tipped.copy(),
            "peak_joint_torque_nm": self.peak_torque.reshape(b, 4).max(axis=1),
            "peak_torque_by_joint_nm": self.peak_torque.reshape(b, 4).copy(),
            "leg_height_change_m": (leg_vertical_length(state.q, self.params.leg)
                                    - self.length_at_touchdown),
            "slip_m": state.contact.net_slip(),
            "slide_path_m": state.contact.slip_path.copy(),
            "final_height_change_m": np.array(y_inc, dtype=float),
            "torque_saturated_s": self.torque_sat_s.copy(),
            "reach_saturated_s": self.reach_sat_s.copy(),
        }
        metrics["outcome"] = classify_outcome(metrics, self.params.envelope)
        metrics["level_law"] = np.array(law).copy()
        if self.estimates:
            metrics["roll_estimate_rms_error_rad"] = np.sqrt(self.err_sq_sum / self.estimates)
            metrics["roll_estimate_max_error_rad"] = self.err_max.copy()
            metrics["roll_estimate_touchdown_max_error_rad"] = self.err_touchdown.copy()
        return metrics


@njit(cache=True)
def _track(t_end, roll, tau, ever, normal, touchdown_t, first_leg, last_unlevel_t,
           max_abs_roll, peak_torque, tipped, tol, tip_limit):  # pragma: no cover
    """Update the streaming metrics in place; True when some entry first touched now."""
    touched_now = False
    for i in range(roll.shape[0]):
        abs_roll = abs(roll[i])
        max_abs_roll[i] = max(max_abs_roll[i], abs_roll)
        for leg in range(2):
            for j in range(2):
                peak_torque[i, leg, j] = max(peak_torque[i, leg, j], abs(tau[i, leg, j]))
        if abs_roll > tol:
            last_unlevel_t[i] = t_end
        if abs_roll > tip_limit:
            tipped[i] = True
        if math.isinf(touchdown_t[i]) and (ever[i, 0] or ever[i, 1]):
            touched_now = True
            touchdown_t[i] = t_end
            # Both feet may touch in the same period: the one pressing harder is first.
            if ever[i, 0] and ever[i, 1]:
                first_leg[i] = 1 if normal[i, 1] > normal[i, 0] else 0
            else:
                first_leg[i] = 0 if ever[i, 0] else 1
    return touched_now


@njit(cache=True)
def _track_limits(tau, tmax, level_clamped, reach_clamped, active, torque_sat_s, reach_sat_s,
                  dt):  # pragma: no cover
    """Accumulate the time [s] some joint sits at the motor limit and, while the level
    controller is on, the time its output is pinned or a foot target is outside the reach."""
    limit = tmax * (1.0 - 1e-9)
    for i in range(tau.shape[0]):
        if (abs(tau[i, 0, 0]) >= limit or abs(tau[i, 0, 1]) >= limit
                or abs(tau[i, 1, 0]) >= limit or abs(tau[i, 1, 1]) >= limit):
            torque_sat_s[i] += dt
        if active[i] and (level_clamped[i] or reach_clamped[i, 0] or reach_clamped[i, 1]):
            reach_sat_s[i] += dt


def print_summary(s: dict) -> None:
    """Print a landing summary (summary(), or the graph's from its topics) as `rlg sim` and
    `rlg launch sim` show it: one line per group of metrics, SI units."""
    def fmt(x, unit="", nd=3):
        return "n/a" if x is None else f"{x:.{nd}f}{unit}"

    lines = [
        f"touchdown          {fmt(s['touchdown_s'], ' s')} ({s['first_contact']} leg first), "
        f"level controller on at {fmt(s['lc_trigger_s'], ' s')}",
        f"levelled (<= 1 deg) {fmt(s['level_settle_s'], ' s')} after touchdown; "
        f"final roll {fmt(s['final_roll_deg'], ' deg', 2)}, "
        f"max |roll| {fmt(s['max_abs_roll_deg'], ' deg', 2)}, "
        f"{'TIPPED OVER' if s['tipped_over'] else 'no tip-over'}; outcome {s['outcome']} "
        f"({s['level_law']} level law)",
        f"leg height change  left {fmt(s['leg_height_change_m']['left'], ' m', 4)}, "
        f"right {fmt(s['leg_height_change_m']['right'], ' m', 4)}",
        f"foot slip          left {fmt(s['slip_m']['left'], ' m', 4)}, "
        f"right {fmt(s['slip_m']['right'], ' m', 4)}",
        f"peak joint torque  {fmt(s['peak_joint_torque_nm'], ' N m')} "
        f"(limit {s['torque_limit_nm']:.2f} N m)",
        *([f"roll estimate      rms error {fmt(s['roll_estimate_rms_error_deg'], ' deg')}, "
           f"max {fmt(s['roll_estimate_max_error_deg'], ' deg')} (emulated MPU-6050 + Kalman)"]
          if "roll_estimate_rms_error_deg" in s else
          ["roll source        true base roll (--true-roll)"]),
        f"simulated {fmt(s['sim_duration_s'], ' s', 2)} in {s['wall_s']:.3f} s wall "
        f"({s['physics_steps']} physics steps of {1000 * s['physics_dt_s']:.3f} ms)",
    ]
    print("\n".join(lines))


@njit(cache=True)
def estimate_error(t, roll, true_roll, err_sq_sum, err_max, err_touchdown, touchdown_t,
                   window_s):  # pragma: no cover - compiled
    """The controller's measured roll [rad] (B,) against the true roll at the start of the
    period at t [s]: the squared-error sum, the maximum, and the maximum within window_s [s]
    after touchdown (touchdown_t [s], inf before it), in place."""
    for i in range(roll.shape[0]):
        err = abs(roll[i] - true_roll[i])
        err_sq_sum[i] += err * err
        err_max[i] = max(err_max[i], err)
        if touchdown_t[i] <= t <= touchdown_t[i] + window_s:
            err_touchdown[i] = max(err_touchdown[i], err)


@njit(cache=True)
def track_period(t_end, dt, state, m, L1, L2, sat, limit, level_clamped, reach_clamped,
                 active):  # pragma: no cover - compiled
    """The metrics of the state at the end of the period (t_end [s], dt [s] long): state the
    PlantState, m the MetricsLoop, L1, L2 [m] the links (the leg length at touchdown), sat
    and limit what the servos saturate on (B, 2, 2) and its limit (the joint torques and the
    motor limit, or the AX-18A's duties and its duty limit), level_clamped and active (B,),
    reach_clamped (B, 2): the law's output pinned, its targets pulled into the reach, and
    whether it is on."""
    if _track(t_end, state.roll, state.tau, state.contact.ever, state.normal, m.touchdown_t,
              m.first_leg, m.last_unlevel_t, m.max_abs_roll, m.peak_torque, m.tipped,
              LEVEL_TOLERANCE_RAD, m.tip_limit):
        length = vertical_length(state.q, L1, L2)
        for i in range(state.q.shape[0]):
            if m.touchdown_t[i] == t_end:
                m.length_at_touchdown[i] = length[i]
    _track_limits(sat, limit, level_clamped, reach_clamped, active, m.torque_sat_s,
                  m.reach_sat_s, dt)
