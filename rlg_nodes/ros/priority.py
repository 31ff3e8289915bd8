"""Lowering a process's CPU priority so that it gives way to the control loop (Linux).

Two things decide what a thread gets on a busy Linux machine, and a niceness must reach both:
- the nice value, which is per thread: os.nice() moves only the caller's, and the threads
  rclpy and the DDS started before (discovery, receive, events) keep the default;
- the autogroup (sched(7), on where /proc/sys/kernel/sched_autogroup_enabled is 1, as on
  Debian and Ubuntu): the scheduler first shares the CPU between sessions, fairly, and a
  thread's nice counts only against threads of its own session. `rlg launch` starts each
  node in a session of its own, so a niced node still got a full session's share.
Raising either needs no privilege. ROS-free. (It matters when both cores are busy; with a
core to spare, what the visualizer cost the loop was rclpy's conversion of its messages, see
rlg_nodes/ros/cdr_template.py.)
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

#: Where the kernel shows and takes the nice value of a process's autogroup.
AUTOGROUP = Path("/proc/self/autogroup")


def lower_priority(increment: int) -> int:
    """Raise the nice value of every thread of this process by `increment` (to at most 19),
    and, when the process leads its own session (so its autogroup holds only it and what it
    starts), the autogroup's nice value to the same. Returns the calling thread's nice value
    after. A process sharing its session's autogroup (`ros2 launch` starts its nodes so)
    leaves the group alone: that would lower the loop's nodes with it; its niced threads
    then give way to them inside the group."""
    target = min(os.getpriority(os.PRIO_PROCESS, 0) + int(increment), 19)
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # no procfs: the calling thread only
        threads = [0]
    for tid in threads:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < target:
                os.setpriority(os.PRIO_PROCESS, tid, target)
        except OSError:  # (the thread ended meanwhile)
            pass
    if os.getsid(0) == os.getpid() and autogroup_nice() is not None:
        # (a kernel that refuses it: the threads' nice values still hold)
        with contextlib.suppress(OSError):
            AUTOGROUP.write_text(f"{target}\n")
    return os.getpriority(os.PRIO_PROCESS, 0)


def autogroup_nice(path: Path = AUTOGROUP) -> int | None:
    """The nice value of this process's autogroup; None without autogroups."""
    try:
        return int(path.read_text().split("nice")[1])
    except (OSError, IndexError, ValueError):
        return None
