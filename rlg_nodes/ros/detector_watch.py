"""How level_controller follows touchdown_detector over the topics (ROS-free).

The detector's verdicts (touchdown/state) are its heartbeat: their newest stamp against the
newest joint_states' says how far behind it is. With wait_for_detector (lockstep) an IMU
sample is answered only once the detector (and, for pi_rate_load, joint_states) have covered
its time, or after detector_timeout_s of wall time, after which the detector counts as lost
until it answers again. While it is lost, the controller's own copy of the detector's load
rule (the fallback, rlg_sim.model.touchdown on the same joint_states) may switch the law on.
Stamps in s of the messages' clock; the wait in monotonic wall seconds (in lockstep the sim
clock stands still while the controller waits).
"""

from __future__ import annotations

import time

import numpy as np

from rlg_sim.model.touchdown import TouchdownDetector
from rlg_sim.params.params import TouchdownParams


class DetectorWatch:
    """The detector's heartbeat, the lockstep wait on it, and the fallback detector.

    silence_s: the detector counts as lost when its verdicts fall this far behind
    joint_states (stamps); timeout_s: the longest wall-time wait for it; max_gap_s: the
    fallback's longest time step (the detector node's own max_sample_gap_s). The three are
    attributes: the node sets them anew when its parameters change, and the fallback's
    parameters through `fallback.params`.
    """

    def __init__(self, touchdown: TouchdownParams, silence_s: float, timeout_s: float,
                 max_gap_s: float) -> None:
        self.silence_s, self.timeout_s, self.max_gap_s = silence_s, timeout_s, max_gap_s
        self.detector_stamp: float | None = None  # the newest verdict's stamp [s]
        self.js_stamp: float | None = None  # the newest joint_states' stamp [s]
        self.first_js_stamp: float | None = None
        self.lost = False  # a wait for it timed out (until it answers again)
        self.pending_since: float | None = None  # the waiting sample's wall time [s]
        self.waits = 0
        self.timeouts = 0
        self.fallback = TouchdownDetector(touchdown, batch=1)
        self.fallback.update(np.zeros((1, 2, 2)), 0.0)  # loads the kernel now
        self.fallback.rearm()

    def lag(self) -> float:
        """How far [s] the detector's newest verdict is behind the newest joint_states (the
        first joint_states when it has given none); 0 before any joint_states."""
        if self.js_stamp is None:
            return 0.0
        since = self.detector_stamp if self.detector_stamp is not None else self.first_js_stamp
        return max(self.js_stamp - since, 0.0)

    def alive(self) -> bool:
        """Whether the detector is answering (not lost, and within silence_s)."""
        return not self.lost and self.lag() <= self.silence_s

    def caught_up(self, sample_stamp: float, needs_joint_states: bool) -> bool:
        """The detector (and, when needs_joint_states, joint_states) have reached the IMU
        sample's time; while the detector is lost, joint_states alone (the fallback's
        verdict is built on them)."""
        t = sample_stamp - 1e-9
        js_done = self.js_stamp is not None and self.js_stamp >= t
        if not self.alive():
            return js_done
        done = self.detector_stamp is not None and self.detector_stamp >= t
        return done and js_done if needs_joint_states else done

    def on_verdict(self, stamp: float) -> None:
        """A touchdown/state accepted, stamped `stamp` [s]: the detector answers again."""
        self.detector_stamp = stamp
        self.lost = False

    def on_joint_states(self, stamp: float, effort: list[float] | None) -> bool:
        """A joint_states accepted, stamped `stamp` [s], with the four joints' efforts [N m]
        in JOINT_NAMES order (None: not all given, or not finite: the fallback skips it).
        Returns whether the fallback has declared touchdown while the detector is not
        alive (judged before this message moves the heartbeat), when the law may switch on
        by it."""
        by_fallback = False
        if effort is not None:
            # the detector node's time step: between stamps, at most its max_sample_gap_s
            dt = 0.0 if self.js_stamp is None else min(max(stamp - self.js_stamp, 0.0),
                                                       self.max_gap_s)
            self.fallback.update(np.asarray(effort, dtype=float).reshape(1, 2, 2), dt)
            by_fallback = bool(self.fallback.touchdown[0]) and not self.alive()
        self.js_stamp = max(stamp, self.js_stamp if self.js_stamp is not None else stamp)
        if self.first_js_stamp is None:
            self.first_js_stamp = stamp
        return by_fallback

    def hold(self) -> None:
        """An IMU sample waits for the detector (answered by release or timed_out)."""
        self.pending_since = time.monotonic()
        self.waits += 1

    def release(self, sample_stamp: float, needs_joint_states: bool) -> bool:
        """Whether a waiting sample may be answered now (and stops waiting)."""
        if self.pending_since is not None and self.caught_up(sample_stamp, needs_joint_states):
            self.pending_since = None
            return True
        return False

    def timed_out(self) -> bool:
        """Whether a waiting sample has waited longer than timeout_s (wall): it is then to be
        answered without the detector, which counts as lost until it answers again."""
        if self.pending_since is not None and time.monotonic() - self.pending_since > \
                self.timeout_s:
            self.pending_since = None
            self.timeouts += 1
            self.lost = True
            return True
        return False
