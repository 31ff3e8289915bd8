"""Shared test set-up: a private ROS environment for every test that starts nodes."""

from __future__ import annotations

import itertools
import os
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_domain_counter = itertools.count()


def _domain_range() -> tuple[int, int]:
    """The ROS_DOMAIN_IDs this run may use, lo..hi inclusive: RLG_TEST_DOMAINS ("41-70"),
    default 1-100 (Fast DDS's ports stay below Linux's ephemeral range up to 101)."""
    text = os.environ.get("RLG_TEST_DOMAINS", "1-100")
    try:
        lo, hi = (int(x) for x in text.split("-"))
    except ValueError:
        raise pytest.UsageError(f"RLG_TEST_DOMAINS={text!r}: expected LO-HI, e.g. 41-70") from None
    if not 0 <= lo <= hi <= 232:
        raise pytest.UsageError(f"RLG_TEST_DOMAINS={text!r}: expected 0 <= LO <= HI <= 232")
    return lo, hi


def _next_domain_id() -> int:
    """A ROS_DOMAIN_ID for one test, from this run's range (RLG_TEST_DOMAINS).

    Two runs on one machine at the same time (a developer's and CI's, or two helpers') must
    be given ranges that do not overlap. Under pytest-xdist each worker takes its own share
    of the range, so two workers never meet on one domain; within a share the ids go round,
    starting from the pid (a test rarely meets a domain the previous run left busy).
    """
    lo, hi = _domain_range()
    workers = max(int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")), 1)
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0)
    share = max((hi - lo + 1) // workers, 1)
    start = lo + (worker % workers) * share
    return start + (os.getpid() + next(_domain_counter)) % share


@pytest.fixture
def ros_env(tmp_path: Path) -> dict[str, str]:
    """Environment for child processes that start rclpy: loopback DDS, own domain and log dir."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(_next_domain_id())
    env["ROS_LOG_DIR"] = str(tmp_path / "ros_log")
    env["AMENT_PREFIX_PATH"] = env.get("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["PYTHONUNBUFFERED"] = "1"
    return env


def pytest_configure(config: pytest.Config) -> None:
    # In-process rclpy (tests that create nodes in the test process) gets the same isolation.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="rlg-ros-log-"))
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    os.environ.setdefault("ROS_DOMAIN_ID", str(_next_domain_id()))
