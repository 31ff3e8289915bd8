"""Ctrl-C and SIGTERM as a request to stop, honoured where it is safe: ROS-free.

Python runs a signal handler in the main thread between bytecodes, whichever thread the
kernel gave the signal to. A KeyboardInterrupt raised there lands in whatever the main
thread was doing (an rclpy executor's wait, a process pool's bookkeeping, a close()
halfway), and some of those never return from it; rclpy's own handlers shut its context down
under a callback that is still running, whose next publish then fails; a sigwait() in the
main thread waits forever when the signal went to another thread (numpy's BLAS workers do
not block it). A flag does none of that: the loops that can stop poll `requested` at their
safe points.
"""

from __future__ import annotations

import signal
import time
from typing import Any


class StopRequest:
    """SIGINT / SIGTERM set `requested` (and `signum`, the first one's number).

    second_interrupts: a second signal raises KeyboardInterrupt, as Ctrl-C does by default
    (for a start-up that hangs on a device); False: it is only noted, so a clean-up in hand
    is never cut short. install() takes the signals over, restore() gives them back.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self, second_interrupts: bool = True) -> None:
        self.requested = False
        self.signum: int | None = None
        self.second_interrupts = second_interrupts
        self._previous: dict[int, Any] = {}

    def install(self) -> StopRequest:
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested and self.second_interrupts:
            raise KeyboardInterrupt
        if not self.requested:
            self.signum = signum
        self.requested = True

    def wait(self, poll_s: float = 0.1) -> int | None:
        """Sleep until a stop is requested; the signal's number."""
        while not self.requested:
            time.sleep(poll_s)
        return self.signum

    def restore(self) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous = {}

    def __enter__(self) -> StopRequest:
        return self.install()

    def __exit__(self, *exc: object) -> None:
        self.restore()
