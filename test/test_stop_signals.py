"""StopRequest: SIGINT / SIGTERM as a flag, a second one as an interrupt only when asked."""

import os
import signal
import threading

import pytest

from rlg_nodes.ros.stop_signals import StopRequest


def test_a_signal_sets_the_flag_and_a_second_interrupts():
    before = signal.getsignal(signal.SIGINT)
    with StopRequest() as stop:
        assert not stop.requested
        os.kill(os.getpid(), signal.SIGTERM)
        assert stop.requested and stop.signum == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGINT) is before  # given back


def test_without_second_interrupts_every_signal_is_only_noted():
    with StopRequest(second_interrupts=False) as stop:
        for _ in range(3):
            os.kill(os.getpid(), signal.SIGINT)
        assert stop.requested and stop.signum == signal.SIGINT


def test_wait_returns_when_a_signal_comes_from_another_thread():
    """The handler runs in the main thread whichever thread sends or receives the signal
    (what sigwait() in emulate-servos could not promise)."""
    with StopRequest(second_interrupts=False) as stop:
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
        assert stop.wait(poll_s=0.05) == signal.SIGTERM
