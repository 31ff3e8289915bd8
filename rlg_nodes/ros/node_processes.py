"""The nodes of a launch profile as processes: start them with their logs, wait until they
are up, stop them (SIGINT, SIGTERM, SIGKILL with a stack dump before it) and say why one
exited (its log's first error line). `rlg launch` and the managed bring-up use these."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import yaml


def start_nodes(profile_name: str, params_file: Path, log_dir: Path,
                extra: dict[str, list[str]] | None = None,
                env: dict[str, str] | None = None,
                only: tuple[str, ...] | None = None,
                record: Path | None = None,
                visualizer: bool = True) -> dict[str, subprocess.Popen]:
    """Start each node of the profile (or those named in `only`); {executable: process}.

    record: also start bag_recorder writing that bag directory. visualizer: False leaves the
    gear_visualizer out.
    """
    from rlg_nodes.ros import launch_profiles as lp

    log_dir.mkdir(parents=True, exist_ok=True)
    procs = {}
    specs = list(lp.profile(profile_name, visualizer))
    if record is not None:
        record = Path(record).absolute()
        bag_params = log_dir / "bag_recorder.yaml"
        bag_params.write_text(yaml.safe_dump({"bag_recorder": {"ros__parameters": {
            "output_dir": str(record.parent), "bag_name": record.name}}}))
        extra = {**(extra or {}), "bag_recorder": ["--params-file", str(bag_params)]}
        specs.append(lp.RECORDER[profile_name])
    for spec in specs:
        if only is not None and spec.executable not in only:
            continue
        log = (log_dir / f"{spec.executable}.log").open("w")
        procs[spec.executable] = subprocess.Popen(
            lp.command(spec, params_file, (extra or {}).get(spec.executable)),
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=lp.environment(profile_name, env), start_new_session=True)
    return procs


#: Exit codes of a node stopped by stop_nodes' signals (run_node returns 0 on SIGINT/SIGTERM).
STOPPED_CODES = (0, -signal.SIGINT, -signal.SIGTERM, -signal.SIGKILL)


def first_error_line(log_text: str) -> str:
    """The line of a node's log that says why it stopped: its first [FATAL] or [ERROR] line,
    else its last line (a traceback's is the exception)."""
    lines = [line.strip() for line in log_text.splitlines() if line.strip()]
    for line in lines:
        if line.startswith(("[FATAL]", "[ERROR]")):
            return line
    return lines[-1] if lines else "(no output)"


def exit_report(codes: dict[str, int], log_dir: Path) -> list[str]:
    """'NAME exited with CODE: first error line' for each node in `codes` (its log file is
    log_dir/NAME.log, as start_nodes writes it)."""
    return [f"{name} exited with {code}: {first_error_line(_read_log(log_dir, name))}"
            for name, code in codes.items()]


#: What run_node logs once a node has started (rlg_nodes.ros.ros_util.run_node).
READY_MARK = "]: ready ("


def wait_started_or_exited(procs: dict[str, subprocess.Popen], log_dir: Path,
                           timeout_s: float = 60.0) -> None:
    """Wait until each node has exited or logged that it started (READY_MARK in its log), at
    most timeout_s: when one node fails at start-up, the others that fail too are then
    reported as well, not stopped while they start."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        starting = [n for n, p in procs.items() if p.poll() is None
                    and READY_MARK not in _read_log(log_dir, n)]
        if not starting:
            return
        time.sleep(0.1)


def _read_log(log_dir: Path, name: str) -> str:
    """The node's log so far (start_nodes writes log_dir/NAME.log), "" if there is none."""
    try:
        return (log_dir / f"{name}.log").read_text(errors="replace")
    except OSError:
        return ""


def stop_nodes(procs: dict[str, subprocess.Popen], grace_s: float = 5.0) -> dict[str, int]:
    """SIGINT every node, then SIGINT again, SIGTERM and SIGKILL for the ones still running,
    grace_s apart. Before the SIGKILL a node is asked for its threads' stacks (SIGUSR1,
    ros_util.DUMP_STACKS_SIGNAL), which it writes to its log: where its stop hung."""
    from rlg_nodes.ros.ros_util import DUMP_STACKS_SIGNAL

    for sig in (signal.SIGINT, signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            break
        if sig == signal.SIGKILL:
            for proc in alive:
                proc.send_signal(DUMP_STACKS_SIGNAL)
            time.sleep(0.5)  # (the dump is written by a C handler: at once)
        for proc in alive:
            proc.send_signal(sig)
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline and any(p.poll() is None for p in alive):
            time.sleep(0.05)
    return {name: p.wait() for name, p in procs.items()}
