"""Shared test set-up.

ROS isolation: every test run leases its own ROS_DOMAIN_ID (:mod:`swimmer_sim.ros_domain`: a
lock file per id in 1..101, held until the run ends) and discovers on LOCALHOST only, set before
anything imports rclpy, so node subprocesses inherit it and concurrent runs on one machine never
share a domain. An exported ROS_DOMAIN_ID is overridden: it may be the user's own robot's.

Node subprocesses (the console scripts of the venv): :func:`start_node` starts one,
:func:`wait_for_nodes` waits while they run, :meth:`NodeProcess.stop` stops one and returns its
exit status and output; :func:`warm_kernels` compiles the physics kernels first.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swimmer_sim.ros_domain import allocate_domain_id

#: This run's ROS domain, held for the whole session (the kernel frees it when pytest exits).
DOMAIN_LEASE = allocate_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_LEASE.domain_id)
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


BIN = Path(sys.executable).parent        # the venv's console scripts
START_TIMEOUT = 60.0     # s; a fresh checkout compiles the numba kernels on first import


class NodeProcess(subprocess.Popen):
    """A node console script running with ``--ros-args``; stdout and stderr in one pipe."""

    def __init__(self, name, env, *args):
        super().__init__([str(BIN / name), "--ros-args", *args], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.name = name
        self._output = None

    def stop(self, sig=signal.SIGINT, timeout=15.0):
        """Send ``sig`` if still running (SIGKILL after ``timeout`` s); (exit status, output).

        The output is read once, when the node has exited; later calls return the same.
        """
        if self._output is None:
            if self.poll() is None:
                self.send_signal(sig)
                try:
                    self.wait(timeout=timeout)
                except subprocess.TimeoutExpired:
                    self.kill()
                    self.wait(timeout=5)
            self._output, _ = self.communicate(timeout=5)
        return self.returncode, self._output


@pytest.fixture
def start_node(ros_env):
    """``start_node(name, *ros_args)``: start a node console script, a :class:`NodeProcess`.

    A node still running at the end of the test is stopped with SIGINT then.
    """
    started = []

    def start(name, *args):
        proc = NodeProcess(name, ros_env, *args)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop()


def wait_for_nodes(procs, predicate, timeout, *, spin=None, interval=0.01, message="condition"):
    """:func:`wait_for` ``predicate`` while the node processes ``procs`` run.

    A node that exits fails the wait at once, with its exit status and output.
    """
    def check():
        for proc in procs:
            if proc.poll() is not None:
                code, output = proc.stop()
                raise AssertionError(f"{proc.name} exited with status {code} while waiting for "
                                     f"{message}:\n{output}")
        return predicate()

    wait_for(check, timeout, spin=spin, interval=interval, message=message)


@pytest.fixture(scope="session")
def warm_kernels():
    """Compile (or load from cache) the stepper's kernels before any node subprocess starts,
    so that a node's start-up is not a compilation (use with ``usefixtures``)."""
    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper

    stepper = SwimmerStepper(Inchworm(make_drag("synovial")), frequency=1.0)
    stepper.advance_to(1.5)
    stepper.request_frequency(0.0)
    stepper.advance_to(3.5)
    stepper.request_frequency(2.0)
    stepper.advance_to(4.0)


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={DOMAIN_LEASE.domain_id} (leased: {DOMAIN_LEASE.path}), "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")
