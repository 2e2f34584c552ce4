"""Test-wide guards. DDS must never leave this machine: before anything can import rclpy, force
localhost-only discovery, a ROS domain of this run's own (``$SPINRIG_DOMAIN_ID``, else one from
the process id) and a log directory inside the run's
temporary directory. Every subprocess a test starts inherits this environment (use ``ros_env``)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

_RUN_DIR = Path(tempfile.mkdtemp(prefix="spinrig-tests-"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ["ROS_DOMAIN_ID"] = os.environ.get("SPINRIG_DOMAIN_ID") or str(os.getpid() % 100 + 1)
os.environ["ROS_LOG_DIR"] = str(_RUN_DIR / "ros-log")


@pytest.fixture(scope="session")
def run_dir() -> Path:
    """Temporary directory of this test run (ROS logs live here too)."""
    return _RUN_DIR


@pytest.fixture(scope="session")
def ros_env() -> dict[str, str]:
    """Environment for subprocesses: the full current one (the rclpy wheels need LD_LIBRARY_PATH)
    with the DDS guard re-asserted."""
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    return env
