"""Shared by the bag tests and the benchmark: start the recorder and the test publishers.

Every wait here is for a condition, with a generous deadline (start-up and DDS discovery take
seconds on a loaded machine), and fails saying what it waited for and what it saw.
"""

from __future__ import annotations

import json
import re
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PUBLISHER = REPO / "test" / "bag_publishers.py"
BIN = Path(sys.executable).parent
DEADLINE_S = 60.0


class Recorder(subprocess.Popen):
    """bag_recorder's process; a thread collects its output (stdout and stderr) line by line,
    so a test can wait for what it logs while it runs."""

    def __init__(self, args: list[str], env: dict,
                 preexec_fn: Callable[[], None] | None = None) -> None:
        super().__init__(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, preexec_fn=preexec_fn)
        self.lines: list[str] = []
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.stdout:
            with self._changed:
                self.lines.append(line)
                self._changed.notify_all()
        with self._changed:
            self._changed.notify_all()

    def output(self) -> str:
        """Everything logged so far; all of it once the process has exited."""
        if self.poll() is not None:
            self._reader.join(DEADLINE_S)
        with self._changed:
            return "".join(self.lines)

    def wait_for_line(self, pattern: str, timeout_s: float = DEADLINE_S) -> int:
        """Index of the first line matching the regular expression `pattern`, once logged."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self._changed:
            while True:
                for i in range(seen, len(self.lines)):
                    if rx.search(self.lines[i]):
                        return i
                seen = len(self.lines)
                if not self._reader.is_alive():
                    raise AssertionError(f"recorder exited ({self.poll()}) without logging "
                                         f"{pattern!r}:\n{''.join(self.lines)}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"recorder logged no {pattern!r} within {timeout_s} "
                                         f"s:\n{''.join(self.lines)}")
                self._changed.wait(left)


def start_recorder(env: dict, out_dir: Path, name: str, *params: str,
                   preexec_fn: Callable[[], None] | None = None) -> Recorder:
    """bag_recorder as its own process, recording into out_dir/name."""
    args = [str(BIN / "bag_recorder"), "--ros-args", "-p", f"output_dir:={out_dir}",
            "-p", f"bag_name:={name}"]
    for p in params:
        args += ["-p", p]
    return Recorder(args, env, preexec_fn)


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> tuple[int, str]:
    """SIGINT, then escalate (SIGINT, SIGTERM, SIGKILL); returns (exit status, output)."""
    for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if proc.poll() is not None:
            break
        proc.send_signal(sig)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            continue
    if isinstance(proc, Recorder):
        return proc.returncode, proc.output()
    _, err = proc.communicate()
    return proc.returncode, err


def exit_status(proc: subprocess.Popen, timeout_s: float = DEADLINE_S) -> int:
    """The status of a process expected to exit by itself (fails if it is still running)."""
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{proc.args[0]} still running after {timeout_s} s") from None


def start_publisher(env: dict, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(PUBLISHER), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def publisher_result(proc: subprocess.Popen, timeout_s: float = 120.0) -> dict:
    """The JSON line a test publisher prints when it is done (and its exit)."""
    out, err = proc.communicate(timeout=timeout_s)
    assert proc.returncode == 0, f"publisher failed ({proc.returncode}): {err[-2000:]}"
    return json.loads(out.strip().splitlines()[-1])


def published(proc: subprocess.Popen, timeout_s: float = DEADLINE_S) -> dict:
    """The JSON line of a publisher that stays alive after it (--linger-s), once printed."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    line = proc.stdout.readline() if ready else ""
    if not line:
        stop(proc)
        raise AssertionError(f"publisher printed nothing within {timeout_s} s "
                             f"(exit {proc.returncode}): {proc.stderr.read()[-2000:]}")
    return json.loads(line)


def wait_for_file(path: Path, proc: subprocess.Popen, timeout_s: float = DEADLINE_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not path.exists():
        if proc.poll() is not None:
            out = proc.output() if isinstance(proc, Recorder) else proc.stderr.read()
            raise AssertionError(f"recorder exited ({proc.returncode}): {out}")
        if time.monotonic() > deadline:
            raise AssertionError(f"{path} not created within {timeout_s} s")
        time.sleep(0.05)


def wait_for_counts(mcap_file: Path, want: dict[str, int], timeout_s: float = DEADLINE_S,
                    proc: subprocess.Popen | None = None) -> dict[str, int]:
    """Poll the flushed part of a bag being recorded until it holds `want` messages per topic;
    the counts then (fails after timeout_s, or when `proc`, the recorder, has exited)."""
    from rlg_nodes.bags import scan_counts

    deadline = time.monotonic() + timeout_s
    while True:
        counts = scan_counts(mcap_file)
        if all(counts.get(t, 0) >= n for t, n in want.items()):
            return counts
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"recorder exited ({proc.returncode}) with {counts} of "
                                 f"{want} flushed")
        if time.monotonic() > deadline:
            raise AssertionError(f"{mcap_file}: {counts} flushed after {timeout_s} s, "
                                 f"expected {want}")
        time.sleep(0.1)


def wait_until_quiet(mcap_file: Path, topic: str, total: int, quiet_s: float = 3.0,
                     timeout_s: float = DEADLINE_S) -> int:
    """Poll the flushed count of a best-effort `topic` until it reaches `total` or has not
    grown for `quiet_s` (longer than the recorder's flush period); that count. For a stream
    whose publisher has finished: what has not arrived by then was dropped by the transport."""
    from rlg_nodes.bags import scan_counts

    deadline = time.monotonic() + timeout_s
    last, since = -1, time.monotonic()
    while True:
        n = scan_counts(mcap_file).get(topic, 0)
        now = time.monotonic()
        if n >= total or (n == last and now - since >= quiet_s) or now > deadline:
            return n
        if n != last:
            last, since = n, now
        time.sleep(0.1)


def record_landing(env: dict, out_dir: Path, name: str, slope_deg: float,
                   duration_s: float = 3.0, rate_hz: float = 200.0
                   ) -> tuple[Path, dict]:
    """Record one simulated landing published as the topic contract; (bag, publisher JSON)."""
    from rlg_nodes.bags import mcap_path

    rec = start_recorder(env, out_dir, name, "flush_period_s:=0.1")
    bag = out_dir / name
    try:
        wait_for_file(mcap_path(bag), rec)
        pub = start_publisher(env, "landing", "--slope-deg", str(slope_deg),
                              "--duration-s", str(duration_s), "--rate-hz", str(rate_hz))
        result = publisher_result(pub)
        reliable = {"/" + t.lstrip("/"): n for t, n in result["published"].items()
                    if not t.startswith("imu/") and t != "joint_commands"}
        wait_for_counts(mcap_path(bag), reliable, proc=rec)
    finally:
        rc, err = stop(rec)
    assert rc == 0, f"recorder exit {rc}: {err[-2000:]}"
    return bag, result
