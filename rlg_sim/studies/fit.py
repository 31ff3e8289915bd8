"""Calibrating the model against recorded landings (`rlg fit`), ROS-free.

A recorded landing (a prototype's bag, a graph's bag, an `rlg sim --out` run) is what the
prototype itself measures, aligned at the detected touchdown (t = 0): the IMU's roll, the
joint positions and the efforts the servos report (:class:`RecordedLanding`). The fit looks
for the values of some parameter-file keys (:data:`FITTABLE`) that make the simulated
landings match them.

The simulated side runs every candidate parameter set as one entry of a batch through the
same stepper, plant, controllers and detector as `rlg sim` (rlg_sim.loop.stepper, compiled:
`LandingStepper.run`), on the true roll (the `--true-roll` path: the IMU chain in the loop
costs about 0.3 ms of Python per sample and per entry, too much for a search; the fit
finishes on it, see fit()). The fitted keys must
therefore be ones a batch can vary entry by entry (rlg_sim.model.conditions and the per-entry
terrain). Each entry is sampled every `sample_periods` control periods and aligned at its
touchdown as the recording's detector would find it (model_touchdown: the instant of its
first contact plus the mean delay of a detector sampling as the recording does), then
interpolated onto the recorded samples. Where in its sample interval the recording's
detector decided is not known, so each landing's alignment is fitted along with the keys
(within half that interval either side, with the prior of a phase uniform over it,
FitProblem.fit_alignment): the keys' uncertainty then holds what trades off against it
(the descent rate, mostly).

Cost: per signal, the residual (simulated minus recorded) divided by that signal's noise
scale (:func:`noise_scales`: the recorded signal's own sample-to-sample noise in flight,
before touchdown, but at least its resolution, :data:`RESOLUTION`, and for the efforts at
least their accuracy as a torque, the gear friction they leave out), over the window
[start, end] s after touchdown; the cost is the sum of the squares over every landing,
signal and sample. The search: scipy's differential_evolution, vectorised (each generation's
whole population is one batch), then least_squares from its best point with the Jacobian
by central differences (again one batch), then a few Gauss-Newton steps on IMU chains in
the loop (_imu_chain_refine); the uncertainty of each key from that Jacobian, cov = c s^2
(J^T J)^-1 with s^2 the residual variance and c the inflation for residuals correlated in
time (correlation_inflation), with the chains' spread and the finish's correction.

Units: SI (s, rad, m, N, N m) throughout; arrays say their shapes where they are built.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rlg_sim.loop.stepper import LandingStepper
from rlg_sim.model.ax18a_registers import effective_slope
from rlg_sim.model.plant import Plant
from rlg_sim.model.touchdown import detector_signals, expected_decision_delay
from rlg_sim.params.config import ConfigError
from rlg_sim.params.param_table import MODEL
from rlg_sim.params.params import Params
from rlg_sim.studies.batch_inputs import batch_inputs, entry_values

#: The signals the cost compares, with their units: the IMU's roll, the four joint
#: positions and the four reported efforts (joint_states), in
#: rlg_sim.model.plant_arrays.JOINT_NAMES order.
SIGNALS = ("roll_rad", "joint_position_rad", "effort_nm")

#: Each signal's resolution floor of its noise scale (one standard deviation of a uniform
#: quantisation step, step / sqrt(12)): the roll 0.01 degree (the Kalman estimate's noise is
#: about that, and a simulated run's roll has none), a joint position one AX-18A position
#: tick (300 degrees / 1024), an effort one step of the load register (1.76 N m / 1023).
RESOLUTION = {
    "roll_rad": math.radians(0.01),
    "joint_position_rad": math.radians(300.0 / 1024.0) / math.sqrt(12.0),
    "effort_nm": 1.76 / 1023.0 / math.sqrt(12.0),
}

#: Keys a fit can vary, with what they set per batch entry (see _apply) and the default
#: search box around the initial value x0: ("factor", f) is [x0 / f, x0 f], ("span", d)
#: is [x0 - d, x0 + d], both inside the parameter table's range. Every other key is
#: refused: it cannot vary across one batch (one plant, one servo model), or it does not
#: change a landing that the prototype records.
FITTABLE: dict[str, tuple[str, float]] = {
    "ground.stiffness_n_m": ("factor", 3.0),
    "ground.damping_n_s_m": ("factor", 3.0),
    "ground.mu_static": ("factor", 2.0),
    "ground.mu_dynamic": ("factor", 2.0),
    "terrain.slope_rad": ("span", 0.1),
    "scenario.descent_rate_m_s": ("factor", 2.0),
    "level_controller.kp_m_per_rad": ("factor", 3.0),
    "level_controller.ki_m_per_rad_s": ("factor", 3.0),
    "wind.force_n": ("span", 5.0),
    "wind.moment_nm": ("span", 0.5),
    "servo.cw_compliance_slope": ("factor", 4.0),
    "servo.ccw_compliance_slope": ("factor", 4.0),
}

#: The AX-18A's compliance slopes, fitted as the slope they act as [ticks] (the register's
#: effective step, rlg_sim.model.ax18a.effective_slope), continuous between the steps so that
#: the search can move through them, within the steps' range; written back to a parameter
#: file as the register of the nearest step (file_value). Only with servo.model ax18a.
#: Key -> Conditions field.
SERVO_SLOPES = {"servo.cw_compliance_slope": "slope_cw",
                "servo.ccw_compliance_slope": "slope_ccw"}
SLOPE_RANGE_TICKS = (2.0, 128.0)

#: Keys a recorded landing brings of its own when its run directory has its parameter file
#: (the test's conditions: the slope and the descent rate it landed at), unless fitted.
SCENARIO_KEYS = ("terrain.slope_rad", "scenario.descent_rate_m_s")

#: The residual [noise scales] of every sample of a candidate that never touches down
#: within the simulated time (or that breaks an ORDERED pair): worse than any landing that
#: does.
NO_TOUCHDOWN_RESIDUAL = 1e3

#: Pairs of keys (low, high) whose values the parameter file holds in order (low <= high),
#: which no single key's range can express: sliding friction is at most sticking friction.
#: A batch lowers the low one to the high one (rlg_sim.studies.batch_inputs.entry_values), so the
#: cost is flat past the diagonal and the search would stray there: the low key fitted
#: alone is bounded by the high one's file value (the high one alone brings the low one at
#: the file's ratio); both fitted, a candidate out of order is as bad as one that never
#: lands.
ORDERED = (("ground.mu_dynamic", "ground.mu_static"),)


class FitError(ValueError):
    """Bad fit input (a key, a bound, a window, a landing); the message is one line."""


@dataclass
class RecordedLanding:
    """One recorded landing, aligned at its detected touchdown (t = 0).

    t [s] (n,); roll [rad] (n,) the IMU's (measured, never the simulator's truth); q [rad]
    and effort [N m] (n, 4) in rlg_sim.model.plant_arrays.JOINT_NAMES order; scenario: its own
    values of
    SCENARIO_KEYS (from its run's parameter file), empty when it has none; note: what was
    said while reading it (e.g. a truncated bag read as far as it is readable).
    """

    label: str
    t: NDArray
    roll: NDArray
    q: NDArray
    effort: NDArray
    scenario: dict[str, float] = field(default_factory=dict)
    note: str = ""

    @property
    def sample_interval_s(self) -> float:
        """The median time [s] between its samples (its detector's sample interval)."""
        return float(np.median(np.diff(self.t))) if len(self.t) > 1 else 0.0

    def signals(self) -> dict[str, NDArray]:
        """Each SIGNALS entry as (n, channels)."""
        return {"roll_rad": self.roll[:, None], "joint_position_rad": self.q,
                "effort_nm": self.effort}


@dataclass(frozen=True)
class FitKey:
    """A key to fit: its dotted name, initial value and search bounds [lo, hi] (its unit)."""

    key: str
    initial: float
    lo: float
    hi: float


def fittable_list() -> str:
    return ", ".join(FITTABLE)


def parse_keys(specs: Sequence[str], params: Params) -> list[FitKey]:
    """FitKeys from `KEY` or `KEY=LO:HI` specs; the initial values are `params`' values.

    Raises FitError naming a key the table does not have or that cannot be fitted (with the
    list of fittable keys), a key given twice, or bounds that are not LO < HI inside the
    table's range. The initial value is clipped into the bounds.
    """
    out: list[FitKey] = []
    by_key = {key: d for (_, key), d in MODEL.items()}
    for spec in specs:
        key, _, bounds = spec.strip().partition("=")
        key = key.strip()
        if key not in by_key:
            raise FitError(f"{key!r}: not a key of the parameter table; fittable keys: "
                           f"{fittable_list()}")
        if key not in FITTABLE:
            raise FitError(f"{key!r}: cannot be fitted (it cannot vary across one batch of "
                           f"landings, or does not change a recorded landing); fittable keys: "
                           f"{fittable_list()}")
        if any(k.key == key for k in out):
            raise FitError(f"{key!r} given twice")
        d = by_key[key]
        x0 = float(value_of(params, key))
        kind, amount = FITTABLE[key]
        t_lo, t_hi = d.lo, d.hi
        if key in SERVO_SLOPES:
            if params.servo.model != "ax18a":
                raise FitError(f"{key!r}: the compliance slope changes a landing with "
                               f"servo.model ax18a only (the file has "
                               f"{params.servo.model!r})")
            x0 = float(effective_slope(int(x0)))
            t_lo, t_hi = SLOPE_RANGE_TICKS
        if bounds:
            try:
                lo_s, hi_s = bounds.split(":")
                lo, hi = float(lo_s), float(hi_s)
            except ValueError:
                raise FitError(f"{spec!r}: expected KEY=LO:HI with two numbers") from None
        elif kind == "factor":
            if x0 <= 0:
                raise FitError(f"{key}: its initial value is {x0:g}; give the bounds as "
                               f"{key}=LO:HI")
            lo, hi = x0 / amount, x0 * amount
        else:
            lo, hi = x0 - amount, x0 + amount
        t_lo = t_lo if not d.lo_open else math.nextafter(t_lo, math.inf)
        t_hi = t_hi if not d.hi_open else math.nextafter(t_hi, -math.inf)
        if bounds and not (t_lo <= lo and hi <= t_hi):
            shown = (f"the slopes' range [{t_lo:g}, {t_hi:g}] ticks" if key in SERVO_SLOPES
                     else f"the table's range [{d.lo:g}, {d.hi:g}]")
            raise FitError(f"{spec!r}: bounds outside {shown} of {key}")
        lo, hi = max(lo, t_lo), min(hi, t_hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise FitError(f"{spec!r}: expected finite bounds LO < HI")
        out.append(FitKey(key, min(max(x0, lo), hi), lo, hi))
    if not out:
        raise FitError(f"no keys to fit; fittable keys: {fittable_list()}")
    return _ordered_bounds(out, params)


def _ordered_bounds(keys: list[FitKey], params: Params) -> list[FitKey]:
    """keys with each ORDERED pair's low key, fitted without its high one, bounded by the
    high one's file value (FitError when that leaves no room, naming both)."""
    fitted = {k.key for k in keys}
    out = []
    for k in keys:
        hi = k.hi
        for low, high in ORDERED:
            if k.key == low and high not in fitted:
                hi = min(hi, float(value_of(params, high)))
                if not k.lo < hi:
                    raise FitError(
                        f"{k.key}: its bounds [{k.lo:g}, {k.hi:g}] lie above {high} = "
                        f"{value_of(params, high):g} of the file (expected {low} <= {high});"
                        f" fit both keys, or give bounds below it")
        out.append(k if hi == k.hi else FitKey(k.key, min(k.initial, hi), k.lo, hi))
    return out


def file_value(key: str, value: float) -> float | int:
    """A fitted value as the parameter file holds it: a compliance slope [ticks] as the
    register of the nearest step (in log2: 2, 4, ... 128); any other key unchanged."""
    if key not in SERVO_SLOPES:
        return value
    lo, hi = SLOPE_RANGE_TICKS
    return int(2 ** round(math.log2(min(max(value, lo), hi))))


def model_inputs(params: Params, values: Mapping[str, float]) -> tuple[Params, Any]:
    """The parameters and conditions (rlg_sim.model.conditions.Conditions, batch 1) one landing
    of `values` (key -> value, fitted keys) runs with: the compliance slopes continuous in
    the conditions, every other key in the parameters, with what they imply as a batch
    takes them (entry_values: a static friction alone brings the dynamic one at the file's
    ratio)."""
    from rlg_sim.model.conditions import Conditions

    implied = entry_values(params, {k: np.array([float(v)]) for k, v in values.items()
                                    if k not in SERVO_SLOPES})
    prm = params.with_overrides({k: float(v[0]) for k, v in implied.items()})
    cond = Conditions.from_params(prm, 1)
    set_slopes(cond, values)
    return prm, cond


def set_slopes(cond: Any, values: Mapping[str, Any]) -> None:
    """The compliance slopes of `values` [ticks] (per entry, (B,), or one for all) into
    Conditions `cond`, continuous, in place; the other keys are not looked at."""
    for key, name in SERVO_SLOPES.items():
        if key in values:
            getattr(cond, name)[:] = np.asarray(values[key], dtype=float)


def value_of(params: Params, key: str) -> float:
    """The value of dotted model key `key` in params (its flat file values)."""
    for (_, k), v in params.flat.items():
        if k == key:
            return v
    raise FitError(f"{key!r}: not in the parameter file")


def parse_window(text: str) -> tuple[float, float]:
    """`START:END` [s relative to touchdown] -> (start, end); FitError unless start < end."""
    try:
        a, b = (float(x) for x in text.split(":"))
    except ValueError:
        raise FitError(f"window {text!r}: expected START:END in seconds from touchdown, "
                       "e.g. -0.05:1.0") from None
    if not (math.isfinite(a) and math.isfinite(b) and a < b):
        raise FitError(f"window {text!r}: expected finite START < END")
    return a, b


def noise_scales(landings: Sequence[RecordedLanding],
                 effort_accuracy_nm: float = 0.0) -> dict[str, float]:
    """Each signal's noise scale [its unit]: the largest over the landings of the recorded
    signal's own noise in flight, before touchdown, where the hanging gear's signals barely
    move (robust: 1.4826 times the median absolute deviation of the first differences, over
    sqrt(2); the median over channels), at least RESOLUTION; the effort's at least
    effort_accuracy_nm too.

    effort_accuracy_nm: how well a reported effort stands for the joint torque. The effort
    is the load register's duty less the back-EMF, the gear's friction not in it
    (servo.friction_nm, Coulomb: uniform in +-f, standard deviation f / sqrt(3)); without
    it the efforts, hundreds of register steps off wherever the servo's timing differs
    from the model's (200 Hz commands in the graph against the model's 1 kHz), outweigh
    the roll and the joints and pull the fit away from them.
    """
    out = dict(RESOLUTION)
    out["effort_nm"] = max(out["effort_nm"], effort_accuracy_nm)
    for lnd in landings:
        for name, x in lnd.signals().items():
            x = x[lnd.t < 0]
            if len(x) < 10:
                continue
            d = np.diff(x, axis=0)
            mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
            noise = float(np.median(1.4826 * mad / math.sqrt(2.0)))
            if math.isfinite(noise):
                out[name] = max(out[name], noise)
    return out


def _windowed(lnd: RecordedLanding, window: tuple[float, float]) -> NDArray:
    """Indices of lnd's samples inside the window whose signals are all finite."""
    ok = (lnd.t >= window[0]) & (lnd.t <= window[1]) & np.isfinite(lnd.roll)
    ok &= np.all(np.isfinite(lnd.q), axis=1) & np.all(np.isfinite(lnd.effort), axis=1)
    return np.flatnonzero(ok)


@dataclass
class SimulatedBatch:
    """Sampled series of a batch: t [s] (n,) the sample times (uniform: one every `every`
    control periods), roll [rad] (n, B), q and effort (n, B, 4), touchdown [s] (B,) each
    entry's detected touchdown (inf: none)."""

    t: NDArray
    roll: NDArray
    q: NDArray
    effort: NDArray
    touchdown: NDArray

    def at(self, i: NDArray, t_rel: NDArray) -> dict[str, NDArray]:
        """Entries i (E,) at times t_rel [s after each one's touchdown] (n,): SIGNALS as
        (E, n, channels), linear between samples (held at the ends); NaN where an entry
        never touched down."""
        dt = self.t[1] - self.t[0] if len(self.t) > 1 else 1.0
        tt = self.touchdown[i][:, None] + t_rel[None, :] - self.t[0]  # (E, n)
        pos = np.clip(tt / dt, 0.0, len(self.t) - 1.0)
        pos = np.where(np.isfinite(pos), pos, 0.0)
        k0 = np.minimum(np.floor(pos).astype(int), len(self.t) - 2) if len(self.t) > 1 else (
            np.zeros(pos.shape, dtype=int))
        w = (pos - k0)[..., None]
        cols = i[:, None]
        out = {}
        for name, x in (("roll_rad", self.roll[:, :, None]), ("joint_position_rad", self.q),
                        ("effort_nm", self.effort)):
            v = x[k0, cols] * (1.0 - w) + x[np.minimum(k0 + 1, len(self.t) - 1), cols] * w
            v[~np.isfinite(self.touchdown[i])] = np.nan
            out[name] = v
        return out


def simulate_batch(params: Params, values: Mapping[str, NDArray], *, until_s: float,
                   sample_periods: int = 1, interval_s: NDArray | float = 0.0
                   ) -> SimulatedBatch:
    """Run B landings of `params`, entry b with values[key][b] for each key (B,), on the
    true roll, sampled every `sample_periods` control periods, until every entry is
    `until_s` s past its detected touchdown (or the scenario's duration ends); each
    entry's touchdown as a recording sampled every interval_s [s] ((B,) or one for all)
    finds it (model_touchdown)."""
    b = len(next(iter(values.values())))
    bad = [k for k in values if k not in FITTABLE]
    if bad:  # parse_keys admits only FITTABLE
        raise FitError(f"{bad[0]!r}: cannot be fitted; fittable keys: {fittable_list()}")
    try:
        terrain, cond = batch_inputs(
            params, {k: v for k, v in values.items() if k not in SERVO_SLOPES}, batch=b)
    except ValueError as exc:
        raise FitError(str(exc)) from None
    set_slopes(cond, values)
    stepper = LandingStepper(params, batch=b, terrain=terrain, conditions=cond)
    s, dt = stepper.plant.state, params.control_dt
    n_max = int(round(params.scenario.duration / dt))
    every = max(int(sample_periods), 1)
    names = ("roll", "q", "effort", "base", "normal")

    def row() -> tuple[NDArray, ...]:
        return (s.roll.copy(), s.q.reshape(b, 4).copy(), stepper.effort.reshape(b, 4).copy(),
                s.pos.copy(), s.normal.copy())

    t, rows = [0.0], [row()]
    trigger = stepper.metrics.lc_trigger_t
    while stepper.k < n_max:
        stepper.run(min(every, n_max - stepper.k))
        t.append(stepper.t)
        rows.append(row())
        if np.all(np.isfinite(trigger)) and stepper.t > trigger.max() + dt + until_s:
            break
    columns = zip(*rows, strict=True)
    series = {"t": np.asarray(t), **{n: np.asarray(a)
                                     for n, a in zip(names, columns, strict=True)}}
    return SimulatedBatch(series["t"], series["roll"], series["q"], series["effort"],
                          model_touchdown(stepper.plant, series, interval_s))


def first_contact(plant: Any, series: Mapping[str, NDArray], first: NDArray) -> NDArray:
    """The instant [s] each entry's first foot reached the ground (B,): the lowest foot's
    clearance above the terrain, linear between the last row in the air and the next,
    found within 3 rows before `first` (B,) int, the first row with a normal force.
    series: "t" (n,), "q" (n, B, 4), "base" (n, B) complex, "roll" (n, B) the true roll,
    as run_landing's or simulate_batch's; plant: the batch's Plant (geometry, terrain)."""
    t = series["t"]
    b = len(first)
    idx = np.arange(b)

    def clearance(k: NDArray) -> NDArray:
        zero = np.zeros(b)
        state = plant.state._replace(
            q=np.ascontiguousarray(series["q"][k, idx].reshape(b, 2, 2)),
            qd=np.zeros((b, 2, 2)), pos=series["base"][k, idx].astype(complex),
            vel=zero.astype(complex), roll=series["roll"][k, idx].astype(float),
            roll_rate=zero)
        feet = plant.kinematics(state)[0]
        return (feet.imag - plant.terrain.height(feet.real, float(np.median(t[k])))).min(axis=1)

    # The normal force of a row is its last physics step's, computed before that step
    # moved the foot: the foot is below the ground a row or two before it; look back.
    back = 3
    rows = np.maximum(first[None, :] + np.arange(-back, 1)[:, None], 0)  # (back + 1, B)
    cl = np.array([clearance(k) for k in rows])
    above = cl > 0
    # the last row in the air before the first one on the ground
    j = np.where(above[:-1] & ~above[1:], np.arange(back)[:, None], -1).max(axis=0)
    j = np.maximum(j, 0)
    c0, c1 = cl[j, idx], cl[j + 1, idx]
    t0, t1 = t[rows[j, idx]], t[rows[j + 1, idx]]
    frac = np.clip(c0 / np.where(c0 - c1 > 0, c0 - c1, np.inf), 0.0, 1.0)
    return t0 + frac * (t1 - t0)


def model_touchdown(plant: Any, series: Mapping[str, NDArray],
                    interval_s: NDArray | float) -> NDArray:
    """Each entry's touchdown [s] (B,) as the touchdown detector finds it on a recording
    sampled every interval_s [s] ((B,) or one for all; 0: every row), on average over that
    recording's sampling phase; inf where no foot touches.

    The model's efforts change once per control period, so its own detector decides on
    the period grid, 1 ms steps that a landing's impact moves through while the fitted
    values move smoothly (a saw-tooth in the cost). Here the time is the instant of the
    first contact (first_contact) plus the mean lag of the first row with a normal force
    behind it (one physics step and half a row) plus the mean delay from that row to the
    recorded detector's decision
    (rlg_sim.model.touchdown.expected_decision_delay, on the model's own detector signal and
    debounce): continuous in the fitted values. series: as first_contact's, plus "normal"
    (n, B, 2) and "effort" (n, B, 4).
    """
    t = series["t"]
    touching = (series["normal"] > 0).any(axis=2)  # (n, B)
    has = touching.any(axis=0)
    first = np.argmax(touching, axis=0)
    b = len(first)
    row_s = float(t[1] - t[0]) if len(t) > 1 else plant.params.control_dt
    det = plant.params.touchdown
    _, signal = detector_signals(t, series["effort"], det, rows=int(first.max()) + 200)
    every = np.maximum(np.rint(np.broadcast_to(interval_s, (b,)) / row_s), 1).astype(int)
    delay = np.zeros(b)
    for e in np.unique(every):
        sel = every == e
        samples = math.ceil(det.debounce_s / (e * row_s) - 1e-9)
        delay[sel] = expected_decision_delay(signal[:, sel], first[sel], int(e), samples,
                                             det.threshold)
    # The first row with a normal force is the first to end after the contact plus one
    # physics step (a row's force is its last step's, computed where that step began): on
    # average half a row after that.
    lag = plant.params.physics_dt + 0.5 * row_s
    out = first_contact(plant, series, first) + lag + delay * row_s
    return np.where(has, out, np.inf)


@dataclass
class FitProblem:
    """The recorded landings, the keys and the cost's window and noise scales.

    params: each landing's parameters (the calibrated file's, with the landing's scenario
    keys), (L,); keys: what is fitted; window [s after touchdown]; scales: noise_scales.
    A candidate is a point x [key units] (K,), or a population X (P, K). fit_alignment:
    each landing's alignment is fitted too, as L more columns after the keys' (the shift
    [s] of the model's touchdown against the recording's, within half the recording's
    sample interval either side: the recording's detector decided at an unknown phase of
    its samples against the contact), each with a prior residual (the shift over the
    uniform phase's standard deviation, T / sqrt(12)) after the signals' residuals.
    """

    landings: list[RecordedLanding]
    params: list[Params]
    keys: list[FitKey]
    window: tuple[float, float]
    scales: dict[str, float]
    sample_periods: int = 1
    evaluations: int = 0
    fit_alignment: bool = False

    def _half_intervals(self) -> list[float]:
        return [0.5 * lnd.sample_interval_s for lnd in self.landings] if (
            self.fit_alignment) else []

    def _alignment_prior(self, X: NDArray) -> NDArray:
        """The alignment shifts' prior residuals (P, L): each shift over its spread, the
        standard deviation of a phase uniform over the sample interval (T / sqrt(12)); (P, 0)
        without fitted alignments."""
        sd = np.array([2.0 * h / math.sqrt(12.0) for h in self._half_intervals()])
        return X[:, len(self.keys):] / sd if len(sd) else np.zeros((X.shape[0], 0))

    @property
    def lo(self) -> NDArray:
        return np.array([k.lo for k in self.keys] + [-h for h in self._half_intervals()])

    @property
    def hi(self) -> NDArray:
        return np.array([k.hi for k in self.keys] + self._half_intervals())

    @property
    def x0(self) -> NDArray:
        """The starting point: the keys' initial values (and no alignment shift)."""
        return np.array([k.initial for k in self.keys] + [0.0] * len(self._half_intervals()))

    def _aligned(self, batch: SimulatedBatch, X: NDArray) -> SimulatedBatch:
        """batch (entry l P + c is candidate c on landing l) with each candidate's
        alignment shifts (X's columns after the keys') added to its touchdowns."""
        k = len(self.keys)
        if X.shape[1] == k:
            return batch
        return replace(batch, touchdown=batch.touchdown + X[:, k:].T.reshape(-1))

    def to_x(self, z: NDArray) -> NDArray:
        """Key values from normalised coordinates z in [0, 1] (the optimisers' unit box)."""
        return self.lo + np.asarray(z) * (self.hi - self.lo)

    def to_z(self, x: NDArray) -> NDArray:
        return (np.asarray(x) - self.lo) / (self.hi - self.lo)

    def simulate(self, X: NDArray) -> SimulatedBatch:
        """Every candidate of X (P, K) on every landing as one batch, entry l P + p: the
        landings' parameters differ only in their scenario keys (landing_params), which
        are per-entry values like the fitted ones."""
        X = np.atleast_2d(X)[:, :len(self.keys)]
        p = X.shape[0]
        self.evaluations += p
        values: dict[str, list[NDArray]] = {}
        for prm in self.params:
            fitted = {k.key: X[:, j] for j, k in enumerate(self.keys)}
            for key in SCENARIO_KEYS:
                if key not in fitted:
                    fitted[key] = np.full(p, float(value_of(prm, key)))
            for key, v in fitted.items():
                values.setdefault(key, []).append(v)
        interval = np.repeat([lnd.sample_interval_s for lnd in self.landings], p)
        return simulate_batch(self.params[0], {k: np.concatenate(v) for k, v in values.items()},
                              until_s=self.window[1], sample_periods=self.sample_periods,
                              interval_s=interval)

    def _pairs(self) -> list[tuple[int, int]]:
        """Columns (low, high) of the ORDERED pairs whose keys are both fitted."""
        col = {k.key: j for j, k in enumerate(self.keys)}
        return [(col[lo], col[hi]) for lo, hi in ORDERED if lo in col and hi in col]

    def in_order(self, X: NDArray) -> NDArray:
        """Which candidates of X (P, K) keep every ORDERED pair in order, (P,) bool."""
        X = np.atleast_2d(X)
        ok = np.ones(X.shape[0], dtype=bool)
        for lo, hi in self._pairs():
            ok &= X[:, lo] <= X[:, hi]
        return ok

    def into_order(self, x: NDArray) -> NDArray:
        """x (K,) with each ORDERED pair put in order: the low key down to the high one
        (the nearest point of the pair's side of the diagonal along the low key)."""
        x = np.array(x, dtype=float)
        for lo, hi in self._pairs():
            x[lo] = min(x[lo], x[hi])
        return x

    def residuals(self, X: NDArray) -> NDArray:
        """Scaled residuals of every candidate of X (P, K): (P, M), M over landings,
        signals and channels, each channel's samples in time order (block_sizes); those of
        a candidate out of ORDERED's order are all NO_TOUCHDOWN_RESIDUAL."""
        X = np.atleast_2d(X)
        r = self._residuals(X)
        r[~self.in_order(X)] = NO_TOUCHDOWN_RESIDUAL
        return r

    def _residuals(self, X: NDArray) -> NDArray:
        return np.concatenate([self.residuals_of(self._aligned(self.simulate(X), X), X.shape[0]),
                               self._alignment_prior(X)], axis=1)

    def residuals_imu(self, x: NDArray, sensor: Callable[[int], Any]) -> NDArray:
        """Scaled residuals (M,) of candidate x with the IMU chain in the loop: each landing
        as `rlg sim` runs it (recorded, the roll_sensor sensor(landing index) feeding the
        level controller). Slow (Python per period): for the fit's finish only."""
        from rlg_sim.loop.landing import run_landing

        x = np.asarray(x, dtype=float)
        fitted = {k.key: float(v) for k, v in zip(self.keys, x[:len(self.keys)], strict=True)}
        shift = x[len(self.keys):] if len(x) > len(self.keys) else np.zeros(len(self.params))
        # As long as the window needs (the true-roll landing's touchdown tells when).
        touchdown = self.simulate(np.atleast_2d(x)).touchdown
        self.evaluations -= 1  # (a length, not a candidate)
        series = []
        for l_i, prm in enumerate(self.params):
            until = touchdown[l_i] + self.window[1] + 0.05
            own, cond = model_inputs(prm, fitted)
            run = run_landing(own, record=True, roll_sensor=sensor(len(series)),
                              duration_s=min(until, prm.scenario.duration), conditions=cond)
            ser = run.series
            td = model_touchdown(Plant(own, conditions=cond), ser,
                                 self.landings[l_i].sample_interval_s) + shift[l_i]
            # the model's roll as its IMU measured it, like the recording's
            series.append(SimulatedBatch(ser["t"], ser["roll_measured"], ser["q"], ser["effort"],
                                         td))
        return np.concatenate([self.residuals_of(b, 1, only=l_i)[0]
                               for l_i, b in enumerate(series)]
                              + [self._alignment_prior(x[None])[0]])

    def residuals_of(self, batch: SimulatedBatch, p: int, only: int | None = None
                     ) -> NDArray:
        """residuals() of a simulated batch of p candidates per landing (entry l p + c);
        only: the batch holds landing `only` alone (its residual blocks)."""
        parts = []
        for l_i, lnd in enumerate(self.landings):
            if only is not None and l_i != only:
                continue
            idx = _windowed(lnd, self.window)
            first = 0 if only is not None else l_i * p
            sim = batch.at(np.arange(first, first + p), lnd.t[idx])
            rec = lnd.signals()
            for name in SIGNALS:
                r = (sim[name] - rec[name][idx][None]) / self.scales[name]  # (P, n, ch)
                r = np.nan_to_num(r, nan=NO_TOUCHDOWN_RESIDUAL)
                parts.append(r.transpose(0, 2, 1).reshape(p, -1))
        return np.concatenate(parts, axis=1)

    def block_sizes(self) -> list[int]:
        """Lengths of the residual vector's blocks, one per landing, signal and channel (a
        time series each), in residuals()' order."""
        out = []
        for lnd in self.landings:
            n = len(_windowed(lnd, self.window))
            out += [n] * sum(lnd.signals()[name].shape[1] for name in SIGNALS)
        return out + [1] * len(self._half_intervals())  # (the alignments' prior)

    def rms_of(self, R: NDArray) -> dict[str, float]:
        """Per signal, the RMS [its unit] of scaled residual rows R (N, M) (residuals()' or
        residuals_imu()'s layout: block_sizes), over the rows and every landing's window."""
        R = np.atleast_2d(R)
        sq: dict[str, list[NDArray]] = {name: [] for name in SIGNALS}
        at = 0
        for lnd in self.landings:
            n = len(_windowed(lnd, self.window))
            for name in SIGNALS:
                width = n * lnd.signals()[name].shape[1]
                sq[name].append((R[:, at:at + width] * self.scales[name]).ravel() ** 2)
                at += width
        return {name: float(np.sqrt(np.mean(np.concatenate(v)))) for name, v in sq.items()}

    def rms(self, x: NDArray) -> dict[str, float]:
        """Per signal, the RMS of the residual [its unit] over every landing's window, the
        model on the true roll."""
        batch = self._aligned(self.simulate(np.atleast_2d(x)), np.atleast_2d(x))
        sq = {name: [] for name in SIGNALS}
        for l_i, lnd in enumerate(self.landings):
            idx = _windowed(lnd, self.window)
            sim = batch.at(np.array([l_i]), lnd.t[idx])
            rec = lnd.signals()
            for name in SIGNALS:
                sq[name].append(((sim[name][0] - rec[name][idx]) ** 2).ravel())
        return {name: float(np.sqrt(np.mean(np.concatenate(v)))) for name, v in sq.items()}


@dataclass
class FitResult:
    """What `rlg fit --json` prints (as_json), plus the problem for the figures."""

    keys: list[FitKey]
    fitted: NDArray
    uncertainty: NDArray
    identifiable: NDArray
    rms_before: dict[str, float]
    rms_after: dict[str, float]
    landings: int
    evaluations: int
    wall_s: float
    cost_before: float
    cost_after: float
    problem: FitProblem
    #: each landing's fitted alignment [s] (L,): the model's touchdown moved by this much
    #: against the recording's
    alignment_s: NDArray = field(default_factory=lambda: np.zeros(0))

    def as_json(self) -> dict:
        """The issue's object: fitted, initial, uncertainty (None where not identifiable),
        identifiable, rms_before, rms_after, landings, evaluations, wall_s."""
        names = [k.key for k in self.keys]
        unc = [None if not ok or not math.isfinite(u) else float(u)
               for u, ok in zip(self.uncertainty, self.identifiable, strict=True)]
        return {
            "fitted": {n: float(v) for n, v in zip(names, self.fitted, strict=True)},
            "initial": {k.key: k.initial for k in self.keys},
            "uncertainty": dict(zip(names, unc, strict=True)),
            "identifiable": {n: bool(v) for n, v in zip(names, self.identifiable,
                                                        strict=True)},
            "rms_before": dict(self.rms_before),
            "rms_after": dict(self.rms_after),
            "landings": self.landings,
            "evaluations": self.evaluations,
            "wall_s": round(self.wall_s, 3),
        }


def landing_params(params: Params, landing: RecordedLanding, keys: Sequence[FitKey]) -> Params:
    """The parameters a landing is simulated with: `params` with the landing's own scenario
    values (its run's file) for the SCENARIO_KEYS that are not fitted."""
    fitted = {k.key for k in keys}
    own = {k: v for k, v in landing.scenario.items() if k not in fitted}
    try:
        return params.with_overrides(own) if own else params
    except ConfigError as exc:
        raise FitError(f"{landing.label}: {exc}") from None


def correlation_inflation(r: NDArray, blocks: Sequence[int]) -> float:
    """How much the residuals' correlation in time inflates the parameter variance: each
    block's (one channel's time series) AR(1) factor (1 + rho) / (1 - rho) from its lag-1
    autocorrelation rho (clipped to [0, 0.999]), averaged with the blocks' shares of |r|^2.

    A model error that is smooth in time leaves residuals that are far from independent
    sample to sample; counting each sample as independent would make the uncertainty
    smaller by the square root of this factor than the data support.
    """
    total, weight = 0.0, 0.0
    start = 0
    for n in blocks:
        x = r[start:start + n]
        start += n
        ss = float(x @ x)
        if n < 3 or ss == 0.0:
            continue
        rho = float(np.clip((x[1:] @ x[:-1]) / ss, 0.0, 0.999))
        total += ss * (1.0 + rho) / (1.0 - rho)
        weight += ss
    return total / weight if weight > 0 else 1.0


def uncertainty_from_jacobian(J: NDArray, r: NDArray, span: NDArray,
                              blocks: Sequence[int] | None = None
                              ) -> tuple[NDArray, NDArray]:
    """1-sigma uncertainties [key units] (K,) and identifiability (K,) bool from the Jacobian
    J (M, K) of the residuals r (M,) in the normalised coordinates (span: hi - lo per key).

    cov = c s^2 (J^T J)^-1 with s^2 = |r|^2 / (M - K) (the residual variance, so the
    uncertainty grows with what the model does not explain) and c the correlation
    inflation of the residual's blocks (correlation_inflation; 1 without blocks). A key is
    not identifiable when its column of J is about zero (below 1e-6 of the largest) or its
    uncertainty is above half its search range; its uncertainty is then inf.
    """
    m, k = J.shape
    s2 = float(r @ r) / max(m - k, 1)
    if blocks is not None:
        s2 *= correlation_inflation(r, blocks)
    col = np.linalg.norm(J, axis=0)
    flat = col <= 1e-6 * max(col.max(), 1e-300)
    cov = s2 * np.linalg.pinv(J.T @ J)
    sigma = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * span
    ok = ~flat & np.isfinite(sigma) & (sigma <= 0.5 * span)
    return np.where(ok, sigma, np.inf), ok


def fit(landings: Sequence[RecordedLanding], params: Params, keys: Sequence[FitKey], *,
        window: tuple[float, float] = (-0.05, 1.0), seed: int = 0, maxiter: int = 16,
        popsize: int = 8, sample_periods: int = 1,
        imu_sensor: Callable[[int, float], Any] | None = None, imu_runs: int = 3,
        imu_steps: int = 5, progress: Callable[[float, str], None] | None = None) -> FitResult:
    """Fit `keys` so that `params` (with each landing's scenario) explains every landing.

    differential_evolution (vectorised: a generation is one batch; popsize x K candidates,
    seeded, at most maxiter generations, no polish) in the unit box of the keys' bounds,
    then least_squares (trust region reflective, inside the box) from its best candidate
    with a central-difference Jacobian evaluated as one batch of 2 K candidates.
    imu_sensor(i, phase): a fresh roll sensor with the IMU chain (e.g.
    rlg_nodes.simulated_gear.imu.ImuRollSensor), its own noise for each i, its first sample at
    `phase` [0, 1) of its period, to finish on the model the
    recording comes from: the search runs on the true roll, but the level controller of a
    recorded landing acts on the IMU's estimate, which runs ahead of the true roll through
    an impact. From the search's optimum, `imu_steps` Gauss-Newton steps on the residuals
    of the IMU chain in the loop (each landing run `imu_runs` times, i = run L + landing,
    their mean; from the search's Jacobian, smooth where the chain's sampled residuals are
    not), see _imu_chain_refine; the RMS residuals before and after are then the chains'
    (at the initial values and at the kept step). None: the true-roll optimum, its
    statistical uncertainty and its RMS residuals on the true roll.
    progress(fraction, stage) reports as it goes.
    """
    from scipy.optimize import differential_evolution, least_squares

    if not landings:
        raise FitError("no landing to fit")
    keys = list(keys)
    started = time.perf_counter()
    problem = FitProblem(list(landings), [landing_params(params, lnd, keys) for lnd in landings],
                         keys, window,
                         noise_scales(landings, params.servo.friction_nm / math.sqrt(3.0)),
                         sample_periods, fit_alignment=True)
    for lnd in landings:
        if len(_windowed(lnd, window)) == 0:
            raise FitError(f"{lnd.label}: no samples in the window {window[0]:g}:{window[1]:g}"
                           " s after touchdown")
    x0 = problem.x0
    z0 = problem.to_z(x0)
    n_k = len(x0)  # the keys and each landing's alignment
    r0 = problem.residuals(x0[None])[0]
    # before and after on the model the fit ends on: the IMU chain when it finishes there
    rms_before = (problem.rms(x0) if imu_sensor is None else
                  problem.rms_of(_chain_residuals(problem, x0, imu_sensor, imu_runs)))

    def cost(zt: NDArray) -> NDArray:  # (K, S) -> (S,): scipy's vectorised layout
        r = problem.residuals(problem.to_x(zt.T))
        return np.einsum("pm,pm->p", r, r)

    gen = [0]

    def after_generation(*_args, **_kw) -> None:
        gen[0] += 1
        if progress is not None:
            progress(min(gen[0] / (maxiter + 1), 1.0) * 0.8, "search")

    de = differential_evolution(cost, [(0.0, 1.0)] * n_k, seed=seed, maxiter=maxiter,
                                popsize=popsize, polish=False, vectorized=True,
                                updating="deferred", x0=z0, tol=1e-3,
                                callback=after_generation)
    step = 1e-3  # central differences [unit box]: above the landing's step-size jitter

    def jac_and_res(z: NDArray) -> tuple[NDArray, NDArray]:
        zs = np.vstack([z, z + step * np.eye(n_k), z - step * np.eye(n_k)])
        r = problem.residuals(problem.to_x(zs))
        return (r[1:n_k + 1] - r[n_k + 1:]).T / (2 * step), r[0]

    cache: dict[bytes, NDArray] = {}

    def res(z: NDArray) -> NDArray:
        got = cache.get(z.tobytes())
        return got if got is not None else problem.residuals(problem.to_x(z)[None])[0]

    def jac(z: NDArray) -> NDArray:
        J, r = jac_and_res(z)
        cache[z.tobytes()] = r
        if progress is not None:
            progress(0.9, "refine")
        return J

    z_best = np.clip(de.x, 0.0, 1.0)
    ls = least_squares(res, z_best, jac=jac, bounds=(0.0, 1.0), x_scale=1.0, max_nfev=20,
                       diff_step=None, xtol=1e-6, ftol=1e-8)
    z_fit = ls.x if 2 * ls.cost <= float(de.fun) else z_best
    J, r = jac_and_res(z_fit)
    span = problem.hi - problem.lo
    sigma, ok = uncertainty_from_jacobian(J, r, span, problem.block_sizes())
    x_fit = problem.to_x(z_fit)
    if imu_sensor is not None:
        x_fit, sigma, ok, R = _imu_chain_refine(problem, x_fit, J, span, imu_sensor, imu_runs,
                                                imu_steps, progress)
        rms_after = problem.rms_of(R)
    else:
        rms_after = problem.rms(x_fit)
    if progress is not None:
        progress(1.0, "done")
    k = len(keys)
    return FitResult(keys, x_fit[:k], sigma[:k], ok[:k], rms_before, rms_after, len(landings),
                     problem.evaluations, time.perf_counter() - started, float(r0 @ r0),
                     float(r @ r), problem, x_fit[k:])


def _imu_chain_refine(problem: FitProblem, x: NDArray, J: NDArray, span: NDArray,
                      imu_sensor: Callable[[int, float], Any], runs: int, steps: int,
                      progress: Callable[[float, str], None] | None
                      ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Gauss-Newton steps z <- z - J^+ mean_k r_k(z) (inside the unit box) on the residuals
    r_k of the IMU chain in the loop, J starting as the true-roll Jacobian of the search's
    optimum x (the unit box's coordinates, span = hi - lo) and updated along each step
    (Broyden); the step with the smallest mean residual is kept. k runs over `runs` IMU
    chains, imu_sensor(i, phase): each its own noise and its own sampling phase (k / runs
    of the IMU's period), the same ones at every step, so that the steps see the
    parameters, not a new noise. The phases because a recording's IMU samples fall at an
    unknown phase of the impact, and one phase alone makes the residuals jump as the
    fitted values move the impact across a sample. Returns x, the 1-sigma uncertainty and
    identifiability: the statistical one of the mean residual (on the search's Jacobian),
    the spread of what each chain alone would move x by (-J^+ (r_k - mean r)), standing
    for the recording's own noise and phase, and the correction itself (x's move); and the
    kept step's chains' residuals (runs, M).
    """
    runs = max(int(runs), 1)
    z = problem.to_z(x)

    def residuals(z: NDArray) -> NDArray:
        return _chain_residuals(problem, problem.to_x(z), imu_sensor, runs)

    R = residuals(z)
    mean = R.mean(axis=0)
    J0, best = J, (float(mean @ mean), z, R, mean)
    for step in range(max(int(steps), 0)):
        if progress is not None:
            progress(0.9 + 0.1 * step / max(steps, 1), "IMU chain")
        z_new = problem.to_z(problem.into_order(problem.to_x(
            np.clip(z - np.linalg.pinv(J) @ mean, 0.0, 1.0))))
        dz = z_new - z
        if not np.any(dz):
            break
        R = residuals(z_new)
        new_mean = R.mean(axis=0)
        # Broyden's update: J learns how the chain's residuals answer along the step
        J = J + np.outer(new_mean - mean - J @ dz, dz) / float(dz @ dz)
        z, mean = z_new, new_mean
        if float(mean @ mean) < best[0]:
            best = (float(mean @ mean), z, R, mean)
    _, z, R, mean = best  # (near the fixed point the chains' sampling jitters the steps)
    # the uncertainty on the search's Jacobian: Broyden's is fit for steps, not for this
    sigma, ok = uncertainty_from_jacobian(J0, mean, span, problem.block_sizes())
    if runs > 1:
        moved = (np.linalg.pinv(J0) @ (R - mean).T).T * span  # (runs, K + L)
        sigma = np.sqrt(sigma ** 2 + np.var(moved, axis=0, ddof=1))
    # A few steps on residuals this rough: the correction they made is only known to
    # about its own size, so it counts in full.
    x_end = problem.to_x(z)
    sigma = np.sqrt(np.where(np.isfinite(sigma), sigma, 0.0) ** 2 + (x_end - x) ** 2)
    ok &= sigma <= 0.5 * span
    return x_end, np.where(ok, sigma, np.inf), ok, R


def _chain_residuals(problem: FitProblem, x: NDArray, imu_sensor: Callable[[int, float], Any],
                     runs: int) -> NDArray:
    """The scaled residuals (runs, M) of x on `runs` IMU chains: chain k with sensors
    imu_sensor(k L + landing, k / runs), its own noise and sampling phase."""
    n_l = len(problem.landings)
    runs = max(int(runs), 1)
    return np.array([problem.residuals_imu(
        x, lambda l_i, k=k: imu_sensor(k * n_l + l_i, k / runs)) for k in range(runs)])
