"""When a simulated landing may start: at once, once its observers are there, or on request.

A landing that starts before DDS has matched the nodes that watch it can touch down unseen,
so sim_plant starts only when the graph's endpoints on its topics are matched, or after a
wait it is given. ROS-free: the node asks the graph what is missing and passes it in, with
the wall clock ``now`` [s].
"""

from __future__ import annotations

from typing import NamedTuple


class Decision(NamedTuple):
    """What the gate decided: started (or not), the reply, and a warning to log (or None)."""

    started: bool
    message: str
    warning: str | None = None


class StartGate:
    """autostart without a wait: running from the start. autostart with `wait_s` > 0: starts
    once nothing is missing, or `wait_s` after `now0` (saying what was). Without autostart:
    waits for :meth:`ask` (sim/start), which refuses while endpoints are unmatched, for at
    most `match_timeout_s` after the first ask.
    """

    #: Looks at the graph at most this often [s]: graph queries are not free.
    LOOK_PERIOD_S = 0.05

    def __init__(self, autostart: bool, wait_s: float, match_timeout_s: float,
                 now0: float) -> None:
        self.running = bool(autostart) and wait_s == 0.0
        self.wait_s = wait_s
        self.match_timeout_s = match_timeout_s
        self._by = now0 + wait_s if autostart and not self.running else None
        self._next_look = now0
        self._first_ask: float | None = None

    def wants_look(self, now: float) -> bool:
        """Whether to look at the graph now (autostart pending, and not looked just now)."""
        if self.running or self._by is None or now < self._next_look:
            return False
        self._next_look = now + self.LOOK_PERIOD_S
        return True

    def look(self, now: float, missing: list[str]) -> Decision:
        """Autostart: start when nothing is `missing` (or the wait is over)."""
        if self.running:
            return Decision(True, "already running")
        if missing and self._by is not None and now < self._by:
            return Decision(False, "waiting for: " + "; ".join(missing))
        self._by = None
        self.running = True
        if missing:
            return Decision(True, "started", f"starting after autostart_wait_s = "
                            f"{self.wait_s:g} s without: " + "; ".join(missing))
        return Decision(True, "detector and controller connected: starting")

    def ask(self, now: float, unmatched: list[str]) -> Decision:
        """sim/start: start unless endpoints are `unmatched` and the match timeout has not run
        out since the first ask."""
        if self.running:
            return Decision(True, "already running")
        if self._first_ask is None:
            self._first_ask = now
        if unmatched and now - self._first_ask < self.match_timeout_s:
            return Decision(False, "discovery still running, ask again: " + "; ".join(unmatched))
        self.running = True
        if unmatched:
            return Decision(True, "started", "starting with endpoints still unmatched after "
                            f"{self.match_timeout_s:g} s: " + "; ".join(unmatched))
        return Decision(True, "started")
