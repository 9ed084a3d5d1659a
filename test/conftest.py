"""Shared test set-up.

ROS isolation: every test run gets its own ROS_DOMAIN_ID (from the process id) and
LOCALHOST-only discovery, set before anything imports rclpy, so node subprocesses inherit it and
concurrent runs on one machine do not see each other.
"""

from __future__ import annotations

import os
import sys
import time

import pytest

os.environ["ROS_DOMAIN_ID"] = str(1 + os.getpid() % 100)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
os.environ.setdefault("MPLBACKEND", "Agg")


def wait_for(predicate, timeout, *, spin=None, interval=0.01, message="condition"):
    """Poll ``predicate`` until true or ``timeout`` s pass; ``spin(t)`` runs between polls.

    Raises AssertionError naming ``message`` on timeout. ``spin`` is typically
    ``lambda t: executor.spin_once(timeout_sec=t)`` so callbacks run while waiting.
    """
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"timed out after {timeout} s waiting for {message}")
        if spin is not None:
            spin(min(interval, remaining))
        else:
            time.sleep(min(interval, remaining))


@pytest.fixture
def ros_env():
    """Environment for node subprocesses: this run's isolated domain, unbuffered output."""
    env = dict(os.environ)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def rclpy_context():
    """An initialised rclpy Context for in-process tests, shut down afterwards."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        context.try_shutdown()
