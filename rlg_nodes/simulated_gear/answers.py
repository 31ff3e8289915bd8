"""The IMU samples a simulated gear publishes, and the joint commands that answer them.

A command stamped with an IMU sample's stamp answers that sample. From the pairs come the
loop latency (sample published -> answer received, wall clock), the samples left unanswered,
and lockstep: after each sample, hold the simulated clock until its answer arrives (or a
timeout passes), so that a landing through the node graph does not depend on load. ROS-free:
stamps are (sec, nanosec) pairs and ``now`` is the wall clock [s].
"""

from __future__ import annotations

import enum

from rlg_nodes.ros.latency import LatencyHistogram

Stamp = tuple[int, int]


class Hold(enum.Enum):
    """Lockstep's verdict before a control period."""

    GO = "go"  # nothing awaited: simulate
    WAIT = "wait"  # the answer to the last sample has not come: hold the clock
    TIMED_OUT = "timed_out"  # waited too long: simulate on, until answers come again


class SampleAnswers:
    """Which published samples were answered, how fast, and whether lockstep holds.

    lockstep: hold after each sample once the controller has begun answering (before its
    first answer there is nothing to wait for). remember: how many samples' publish times
    are kept to match answers against (older answers count as unmatched).
    """

    def __init__(self, lockstep: bool, remember: int = 2000) -> None:
        self.lockstep = lockstep
        self.remember = remember
        self.latency = LatencyHistogram()  # wall seconds
        self.published = 0
        self.received = 0
        self.matched = 0  # commands carrying the stamp of one of our samples
        self.timeouts = 0
        self._sent: dict[Stamp, float] = {}
        self._awaiting: Stamp | None = None
        self._await_since = 0.0
        self._answering = False
        self._before_answers = 0

    def sample_published(self, stamp: Stamp, now: float) -> None:
        """A sample went out at wall time `now`: remember it, and await it in lockstep."""
        self._sent[stamp] = now
        self.published += 1
        if self.lockstep and self._answering:
            self._awaiting, self._await_since = stamp, now
        if len(self._sent) > self.remember:
            self._sent.pop(next(iter(self._sent)))

    def command_received(self, stamp: Stamp, now: float) -> None:
        """A command stamped `stamp` arrived at wall time `now`."""
        self.received += 1
        if stamp == self._awaiting:
            self._awaiting = None
        sent = self._sent.get(stamp)
        if sent is None:
            return
        self.latency.add(now - sent)
        if self.matched == 0:  # the controller answers samples from here on
            self._before_answers = self.published - 1
        self.matched += 1
        self._answering = True

    def hold(self, now: float, timeout_s: float) -> Hold:
        """Whether the next control period may run: lockstep waits up to `timeout_s` [s]."""
        if self._awaiting is None:
            return Hold.GO
        if now - self._await_since < timeout_s:
            return Hold.WAIT
        self._awaiting = None
        self._answering = False
        self.timeouts += 1
        return Hold.TIMED_OUT

    def unanswered(self) -> int:
        """Samples since answers began that no command came back for (the newest may still
        be in flight): missed control periods."""
        if self.matched == 0:
            return 0
        return max(self.published - self._before_answers - self.matched, 0)

    def latency_stats(self) -> list[tuple[str, str]]:
        """Loop latency (sample published -> its answer received) as diagnostics pairs."""
        lat = self.latency
        if not lat.count:
            return []
        return [("loop_latency_samples", str(lat.count)),
                ("loop_latency_median_s", f"{lat.quantile(0.5):.6f}"),
                ("loop_latency_p99_s", f"{lat.quantile(0.99):.6f}"),
                ("loop_latency_max_s", f"{lat.max_s:.6f}")]
