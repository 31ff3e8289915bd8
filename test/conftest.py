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


def _next_domain_id() -> int:
    """A ROS_DOMAIN_ID for one test: RLG_TEST_DOMAIN_BASE (default from the pid) + a counter.

    Ids stay in 1..100 (Fast-DDS port range on Linux); parallel runs on the same machine
    should set RLG_TEST_DOMAIN_BASE to different values. Under pytest-xdist each worker
    counts within its own share of the range, so two workers never meet on one domain.
    """
    base = int(os.environ.get("RLG_TEST_DOMAIN_BASE", 1 + os.getpid() % 60))
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0)
    share = 100 // max(workers, 1)
    return 1 + worker * share + (base - 1 + next(_domain_counter)) % share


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
