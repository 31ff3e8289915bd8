"""lower_priority: every thread niced, and the session's autogroup when the process leads it."""

import json
import os
import subprocess
import sys

from rlg_nodes.ros.priority import autogroup_nice

PROBE = """
import json, os, threading
early = threading.Thread(target=threading.Event().wait, daemon=True)  # started before
early.start()
from rlg_nodes.ros.priority import autogroup_nice, lower_priority
main_nice = lower_priority(10)
later = threading.Thread(target=threading.Event().wait, daemon=True)  # inherits
later.start()
nices = [os.getpriority(os.PRIO_PROCESS, int(t)) for t in os.listdir("/proc/self/task")]
print(json.dumps({"main": main_nice, "threads": nices, "group": autogroup_nice()}))
"""


def _probe(new_session: bool) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                         check=True, start_new_session=new_session).stdout
    return json.loads(out)


def test_every_thread_and_its_own_sessions_autogroup_are_niced():
    want = min(os.nice(0) + 10, 19)
    r = _probe(new_session=True)
    assert r["main"] == want and len(r["threads"]) == 3 and set(r["threads"]) == {want}
    if autogroup_nice() is not None:  # (a kernel with autogroups, as this CI's)
        assert r["group"] == want


def test_a_process_sharing_its_sessions_autogroup_leaves_the_group_alone():
    """Under `ros2 launch` the nodes share the launcher's session: lowering the group would
    lower the loop's nodes with the visualizer."""
    before = autogroup_nice()
    r = _probe(new_session=False)
    assert set(r["threads"]) == {min(os.nice(0) + 10, 19)}
    assert r["group"] == before and autogroup_nice() == before
