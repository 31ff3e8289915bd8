"""Comparing landings: a bag's signals as a Trace, and two landings aligned at touchdown.

- :func:`to_trace`: the :class:`rlg_sim.views.figures.Trace` of Figures 5-7 from a landing read
  back from a bag; :func:`aligned`, a trace with touchdown at 0 s (bags and runs alike).
- :func:`compare`: two landings aligned at touchdown, per signal RMS and peak difference, lag
  by cross-correlation (:func:`lag_by_xcorr`) and the settle time (:func:`settle_time`) of
  each, and verdicts in words.

Times are seconds (0 at touchdown); angles radians, lengths metres, efforts N m.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from rlg_sim.model.plant_arrays import JOINT_NAMES, LEGS
from rlg_sim.views.figures import Trace

from .format import BagError
from .reading import LandingSignals


def _step_at(t: NDArray, event_t: NDArray, event_v: NDArray) -> NDArray:
    """Value of a step signal (last event at or before each t; False before the first)."""
    if len(event_t) == 0:
        return np.zeros(len(t), dtype=bool)
    k = np.searchsorted(event_t, t, side="right") - 1
    return np.where(k >= 0, event_v[np.clip(k, 0, None)], False)


def aligned(trace: Trace, no_touchdown: str) -> Trace:
    """The trace on a clock shifted so that its touchdown_s is at 0 s.

    Every input of `rlg plot` and `rlg compare` (a bag, a run's landing.csv) is aligned by
    this one function, so two of them line up at the same event. A trace without a
    touchdown cannot be aligned: BagError with the message `no_touchdown`.
    """
    if trace.touchdown_s is None:
        raise BagError(f"{no_touchdown}, cannot align it at touchdown")
    return replace(trace, t=trace.t - trace.touchdown_s, touchdown_s=0.0)


def to_trace(sig: LandingSignals, label: str, align: bool = True) -> Trace:
    """The Trace of Figures 5-7 on the joint_states times, roll interpolated onto them
    (and, where the bag has them, the base position and the contact forces).

    touchdown_s is the bag's (the first true `touchdown`, the detector's decision);
    align=True shifts time so that it is at 0 s (a bag without a touchdown cannot be
    aligned: BagError).
    """
    t = sig.joint_t
    roll = np.interp(t, sig.roll_t, sig.roll) if len(sig.roll_t) else np.full(len(t), np.nan)
    lc = _step_at(t, sig.lc_t, sig.lc_active)
    # The simulator's truth, where recorded, onto the same times (np.interp holds the ends).
    base_xy = None
    if len(sig.base_t):
        base_xy = np.stack([np.interp(t, sig.base_t, sig.base_xy[:, k]) for k in (0, 1)], -1)
    normal = friction = None
    if sig.contact:
        normal = np.stack([np.interp(t, ct, n) for ct, n, _ in sig.contact], -1)
        friction = np.stack([np.interp(t, ct, f) for ct, _, f in sig.contact], -1)
    trace = Trace(
        label=label,
        t=t,
        roll=roll,
        leg_length=sig.leg_length,
        q=sig.q,
        tau=sig.effort,
        lc_active=lc,
        touchdown_s=sig.touchdown_s,
        base_xy=base_xy,
        normal=normal,
        friction=friction,
    )
    if not align:
        return trace
    return aligned(trace, f"{sig.path}: touchdown never became true in the bag")


#: Signals compared: name, unit, how to take it from a Trace.
SIGNALS: tuple[tuple[str, str], ...] = (
    ("roll", "rad"),
    ("left_leg_length", "m"),
    ("right_leg_length", "m"),
    *((f"{name}_position", "rad") for name in JOINT_NAMES),
    *((f"{name}_effort", "N m") for name in JOINT_NAMES),
)


def _signal(tr: Trace, name: str) -> NDArray:
    if name == "roll":
        return tr.roll
    for j, leg in enumerate(LEGS):
        if name == f"{leg}_leg_length":
            return tr.leg_length[:, j]
    for j, joint in enumerate(JOINT_NAMES):
        if name == f"{joint}_position":
            return tr.q[:, j]
        if name == f"{joint}_effort":
            return tr.tau[:, j]
    raise KeyError(name)


def settle_time(t: NDArray, x: NDArray, band: float, target: float | None = None) -> float | None:
    """Time [s] from t = 0 after which |x - target| stays within band to the end; None when
    the signal is outside the band at the end. target None: the final value. t is
    touchdown-aligned (settle before 0 counts 0). The landing's own rule
    (rlg_sim.loop.metrics.settle_time), so `rlg compare` and `rlg sim` report the same settle."""
    from rlg_sim.loop import metrics  # start-up time: it loads numba, which `rlg plot` needs not

    settle = metrics.settle_time(t, x, band, target=target)
    return settle if math.isfinite(settle) else None


def lag_by_xcorr(a: NDArray, b: NDArray, dt: float, max_lag_s: float) -> float:
    """Delay [s] of b behind a that maximises their correlation (positive: b later).

    a and b are sampled at the same dt [s]. For each lag the correlation coefficient of the
    overlapping parts is taken (normalised, so a step-like signal is not pulled toward lag 0
    by the longer overlap there, and a constant offset does not count). 0 when either signal
    is constant.
    """
    n = len(a)
    max_k = min(int(round(max_lag_s / dt)), n // 2)
    if n < 4 or np.ptp(a) == 0.0 or np.ptp(b) == 0.0:
        return 0.0
    best_k, best = 0, -np.inf
    for k in range(-max_k, max_k + 1):
        x, y = (a[: n - k], b[k:]) if k >= 0 else (a[-k:], b[: n + k])
        x = x - x.mean()
        y = y - y.mean()
        den = math.sqrt(float(x @ x) * float(y @ y))
        r = float(x @ y) / den if den > 0.0 else -np.inf
        if r > best + 1e-12 or (abs(r - best) <= 1e-12 and abs(k) < abs(best_k)):
            best_k, best = k, r
    return float(best_k * dt)


def compare(a: Trace, b: Trace, *, dt: float = 0.001, pre_s: float = 0.2,
            max_lag_s: float = 0.3) -> dict:
    """Compare landing b against landing a, both aligned at touchdown (t = 0).

    On a common grid of step dt [s] from -pre_s to the shorter landing's end, per signal in
    SI units (rad, m, N m): rms_diff and peak_diff (of b - a, after touchdown), lag_s (b
    behind a, by correlation over the whole window within +-max_lag_s; positive: b reacts
    later), and for each landing its
    excursion (largest |x - x(0)| after touchdown), change (final minus touchdown value) and
    settle_s (roll: until |roll| <= 1 degree to the end; others: until within 5 % of the
    excursion of the final value). "verdicts" says the differences in words.
    """
    from rlg_sim.loop.metrics import LEVEL_TOLERANCE_RAD  # start-up time, as settle_time

    start = max(a.t[0], b.t[0], -pre_s)
    end = min(a.t[-1], b.t[-1])
    if end <= max(start, 0.0) + 10 * dt:
        raise BagError(f"the landings overlap only from {start:.3f} s to {end:.3f} s around "
                       "touchdown: too short to compare")
    grid = np.arange(start, end, dt)
    after = grid >= 0.0
    out: dict = {"labels": [a.label, b.label], "window_s": [float(start), float(end)],
                 "dt_s": dt, "signals": {}}
    for name, unit in SIGNALS:
        xa = np.interp(grid, a.t, _signal(a, name))
        xb = np.interp(grid, b.t, _signal(b, name))
        if not (np.all(np.isfinite(xa)) and np.all(np.isfinite(xb))):
            continue
        d = xb - xa
        entry = {"unit": unit,
                 "rms_diff": float(np.sqrt(np.mean(d[after] ** 2))),
                 "peak_diff": float(d[after][np.argmax(np.abs(d[after]))]),
                 "lag_s": lag_by_xcorr(xa, xb, dt, max_lag_s)}
        for key, x in (("a", xa), ("b", xb)):
            x0 = float(np.interp(0.0, grid, x))
            exc = float(np.max(np.abs(x[after] - x0)))
            if name == "roll":
                settle = settle_time(grid[after], x[after], LEVEL_TOLERANCE_RAD, target=0.0)
            else:
                settle = settle_time(grid[after], x[after], max(0.05 * exc, 1e-9))
            entry[key] = {"at_touchdown": x0, "final": float(x[-1]),
                          "change": float(x[-1] - x0), "excursion": exc, "settle_s": settle}
        out["signals"][name] = entry
    out["verdicts"] = _verdicts(out)
    return out


def _verdicts(c: dict) -> list[str]:
    """The paper's questions answered from a comparison: who reacts slower, which leg moves."""
    la, lb = c["labels"]
    s = c["signals"]
    lines = []
    if "roll" in s:
        r = s["roll"]
        lag = r["lag_s"]
        if abs(lag) >= c["dt_s"]:
            slow, fast = (lb, la) if lag > 0 else (la, lb)
            lines.append(f"{slow} reacts slower than {fast}: its roll lags by "
                         f"{1000 * abs(lag):.0f} ms (cross-correlation)")
        else:
            lines.append(f"{la} and {lb} react at the same time (roll lag under "
                         f"{1000 * c['dt_s']:.0f} ms)")
        sa, sb = r["a"]["settle_s"], r["b"]["settle_s"]
        fmt = lambda x: "never" if x is None else f"{x:.3f} s"  # noqa: E731
        lines.append(f"levelled within 1 deg after touchdown: {la} {fmt(sa)}, {lb} {fmt(sb)}; "
                     f"peak roll {math.degrees(r['a']['excursion']):.2f} vs "
                     f"{math.degrees(r['b']['excursion']):.2f} deg")
    for leg in LEGS:
        key = f"{leg}_leg_length"
        if key in s:
            ea, eb = s[key]["a"]["excursion"], s[key]["b"]["excursion"]
            more = lb if eb > ea else la
            lines.append(f"the {leg} leg moves more in {more}: {1000 * ea:.1f} mm ({la}) vs "
                         f"{1000 * eb:.1f} mm ({lb}), height change "
                         f"{1000 * s[key]['a']['change']:+.1f} vs "
                         f"{1000 * s[key]['b']['change']:+.1f} mm")
    return lines
