"""Touchdown detection from joint effort (the paper's load feedback of the hip servos).

Per leg the signal is the largest departure of the watched joints' efforts from their
in-flight baseline. Contact is declared when the signal stays above `threshold` for
`debounce_s` and released when it stays below `release` for `debounce_s` (hysteresis), so
servo noise and the swing of the legs during the descent do not trigger it. The baseline
follows the efforts slowly (time constant `baseline_tau_s`) while the leg is not in contact,
which removes the servos' load offset and the legs' own weight. `touchdown` latches at the
first contact of any leg until `rearm()`. Arrays have a leading batch axis B.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import NDArray

from rlg_sim.params.params import TouchdownParams


class DetectorLoop(NamedTuple):
    """TouchdownDetector's state (B, 2) per leg and its thresholds [N m], debounce [s] and
    baseline step alpha; touchdown (B,), first_leg (B,); watched: how many joints of each leg
    (1: the hip, 2: hip and knee) make the signal."""

    baseline: NDArray
    signal: NDArray
    above_s: NDArray
    below_s: NDArray
    contact: NDArray
    touchdown: NDArray
    first_leg: NDArray
    threshold: float
    release: float
    debounce_s: float
    alpha: float
    watched: int


class TouchdownDetector:
    def __init__(
        self,
        params: TouchdownParams,
        batch: int = 1,
        joints: tuple[int, ...] | None = None,
        baseline_tau_s: float | None = None,
    ) -> None:
        """joints: which joints of each leg to watch, (0,) the hips or (0, 1) hips and knees;
        None: as params.watch_knees says. baseline_tau_s [s]: None, params.baseline_tau_s
        (the file's touchdown_detector keys, which the node and rlg sim both read)."""
        if joints is None:
            joints = (0, 1) if params.watch_knees else (0,)
        if tuple(joints) not in ((0,), (0, 1)):
            raise ValueError(f"joints {joints!r}: expected (0,) (the hips) or (0, 1)")
        self.params = params
        self.joints = list(joints)
        self.baseline_tau_s = (params.baseline_tau_s if baseline_tau_s is None
                               else baseline_tau_s)
        self.batch = batch
        self.rearm()

    def rearm(self) -> None:
        """Forget contacts and the baseline: ready for the next landing."""
        b = self.batch
        self.baseline: NDArray | None = None
        self.contact = np.zeros((b, 2), dtype=bool)
        self.touchdown = np.zeros(b, dtype=bool)
        self.first_leg = np.full(b, -1)
        self._above_s = np.zeros((b, 2))
        self._below_s = np.zeros((b, 2))
        self.signal = np.zeros((b, 2))

    def loop_state(self, effort: NDArray, dt: float) -> DetectorLoop:
        """The state the compiled loop updates in place, for control periods of dt [s];
        effort [N m] (B, 2, 2) starts the baseline where no update has run yet."""
        if self.baseline is None:
            self.baseline = np.asarray(effort, dtype=float).copy()
        p = self.params
        return DetectorLoop(self.baseline, self.signal, self._above_s, self._below_s,
                            self.contact, self.touchdown, self.first_leg, p.threshold,
                            p.release, p.debounce_s, min(dt / self.baseline_tau_s, 1.0),
                            len(self.joints))

    def update(self, effort: NDArray, dt: float) -> NDArray:
        """Feed efforts [N m] of shape (B, 2, 2) (batch, leg, joint); returns contact (B, 2)."""
        effort = np.ascontiguousarray(effort, dtype=float)
        detect_and_latch(effort, dt, self.loop_state(effort, dt))
        return self.contact


@njit(cache=True)
def detect_and_latch(effort, dt, det):  # pragma: no cover - compiled
    """One detector update on efforts [N m] (B, 2, 2) over dt [s], in place on det
    (DetectorLoop): each leg's contact, and the touchdown latched at the first contact of
    either leg, with the leg whose signal is larger reported first when both trip together
    (the left on a tie). The only implementation: TouchdownDetector.update, the closed
    loop's control period and the nodes all run it."""
    if _detect(effort, dt, det.baseline, det.signal, det.above_s, det.below_s, det.contact,
               det.threshold, det.release, det.debounce_s, det.alpha, det.watched):
        for i in range(effort.shape[0]):
            if (det.contact[i, 0] or det.contact[i, 1]) and not det.touchdown[i]:
                a0 = det.signal[i, 0] * det.contact[i, 0]
                a1 = det.signal[i, 1] * det.contact[i, 1]
                det.first_leg[i] = 1 if a1 > a0 else 0
                det.touchdown[i] = True


@njit(cache=True)
def _detect(effort, dt, baseline, signal, above_s, below_s, contact,
            threshold, release, debounce_s, alpha, watched):  # pragma: no cover - compiled
    """One detector update in place; returns whether any leg is in contact. watched: the
    first `watched` joints of each leg make the signal (1: the hip, 2: hip and knee)."""
    any_contact = False
    for i in range(effort.shape[0]):
        for leg in range(2):
            sig = 0.0
            for j in range(watched):
                sig = max(sig, abs(effort[i, leg, j] - baseline[i, leg, j]))
            signal[i, leg] = sig
            above_s[i, leg] = above_s[i, leg] + dt if sig > threshold else 0.0
            below_s[i, leg] = below_s[i, leg] + dt if sig < release else 0.0
            # A tiny epsilon so that debounce_s = n * dt triggers after n samples, not n + 1.
            on = above_s[i, leg] >= debounce_s - 1e-9
            off = below_s[i, leg] >= debounce_s - 1e-9
            contact[i, leg] = (contact[i, leg] or on) and not off
            if not contact[i, leg]:  # the baseline follows a leg in the air
                for j in range(effort.shape[2]):
                    baseline[i, leg, j] += alpha * (effort[i, leg, j] - baseline[i, leg, j])
            any_contact = any_contact or contact[i, leg]
    return any_contact


def first_touchdown(t: NDArray, effort: NDArray, params: TouchdownParams,
                    joints: tuple[int, ...] | None = None,
                    baseline_tau_s: float | None = None) -> float | None:
    """The time [s] at which the detector declares touchdown on recorded efforts: t (n,)
    the samples' times, effort [N m] (n, 4) in JOINT_NAMES order (or (n, 2, 2)), each
    sample fed with the time since the previous one, as the detector node feeds
    joint_states. None if it never does. A recording's own `touchdown` message is timed by
    when it arrived; this is the sample the decision was made on, whatever the delay.
    joints, baseline_tau_s: as TouchdownDetector's (None: params')."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return None
    decided, _ = detector_signals(t, np.asarray(effort, dtype=float).reshape(len(t), 1, 2, 2),
                                  params, joints, baseline_tau_s)
    return float(decided[0]) if np.isfinite(decided[0]) else None


def detector_signals(t: NDArray, effort: NDArray, params: TouchdownParams,
                     joints: tuple[int, ...] | None = None,
                     baseline_tau_s: float | None = None,
                     rows: int | None = None) -> tuple[NDArray, NDArray]:
    """The detector run over the sampled efforts of a batch: each entry's touchdown [s]
    (B,) as decided (the time of the sample it was declared on; inf: never), and the
    signal [N m] (n, B, 2) it compared with its threshold at every sample (each leg's
    largest departure from its in-flight baseline).

    t (n,) the samples' times [s], each sample fed with the time since the previous one;
    effort [N m] (n, B, 4) in JOINT_NAMES order or (n, B, 2, 2); rows: only the first that
    many samples (the rest of the signal is 0); joints, baseline_tau_s: as
    TouchdownDetector's (None: params').
    """
    t = np.asarray(t, dtype=float)
    n = len(t)
    e = np.asarray(effort, dtype=float).reshape(n, -1, 2, 2)
    b = e.shape[1]
    decided = np.full(b, np.inf)
    signal = np.zeros((n, b, 2))
    detector = TouchdownDetector(params, b, joints, baseline_tau_s)
    for k in range(min(n, n if rows is None else rows)):
        dt = t[k] - t[k - 1] if k else (t[1] - t[0] if n > 1 else 0.0)
        detector.update(e[k], max(float(dt), 0.0))
        signal[k] = detector.signal
        decided[detector.touchdown & ~np.isfinite(decided)] = t[k]
    return decided, signal


def expected_decision_delay(signal: NDArray, first: NDArray, every: int, samples: int,
                            threshold: float) -> NDArray:
    """How many rows after row `first` a detector that sees only every `every`-th row
    declares touchdown, on average over which rows it sees (its sampling phase): (B,).

    signal (n, B, 2): the detector's signal per row (detector_signals); first (B,) int: the
    row from which on it is looked at (the first after the contact); the detector declares
    where a leg's signal has been above `threshold` for `samples` of its samples in a row
    (its debounce). Entries that never declare within the rows get inf. This is how a
    model sampled at 1 kHz tells when a recording sampled every `every` periods (200 Hz:
    5) would have found the same touchdown: its sampling phase against the contact is
    unknown, so the mean over every phase.
    """
    n, b, _ = signal.shape
    every, samples = max(int(every), 1), max(int(samples), 1)
    total = np.zeros(b)
    for phase in range(every):
        rows = first[:, None] + phase + every * np.arange(max((n - first.min()) // every, 1))
        inside = rows < n
        above = signal[np.minimum(rows, n - 1), np.arange(b)[:, None]] > threshold  # (B,m,2)
        above &= inside[..., None]
        run = np.zeros((b, 2), dtype=int)
        found = np.full(b, np.inf)
        for m in range(rows.shape[1]):
            run = np.where(above[:, m], run + 1, 0)
            hit = (run >= samples).any(axis=1) & ~np.isfinite(found)
            found[hit] = phase + every * m
            if np.isfinite(found).all():
                break
        total += found
    return total / every
