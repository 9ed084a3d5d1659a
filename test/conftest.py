"""Shared test set-up.

ROS isolation: every test run leases its own ROS_DOMAIN_ID (:mod:`swimmer_sim.ros_domain`: a
lock file per id in 1..101, held until the run ends) and discovers on LOCALHOST only, set before
anything imports rclpy, so node subprocesses inherit it and concurrent runs on one machine never
share a domain. An exported ROS_DOMAIN_ID is overridden: it may be the user's own robot's.

Node subprocesses (the console scripts of the venv): :func:`start_node` starts one,
:func:`wait_for_nodes` waits while they run, :meth:`NodeProcess.stop` stops one and returns its
exit status and output; :func:`warm_kernels` compiles the physics kernels first;
:class:`RecorderStatus` follows a recorder's ``recorder_status``.

Bags: :func:`validate_bag` runs the project's MCAP checker (``test/mcap_check``, Foxglove's
readers under Node.js, installed by ``make test``) on a bag a test wrote.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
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

    Raises AssertionError naming ``message`` on timeout (a callable ``message`` is called
    then, so that it can describe the state at the end). ``spin`` is typically
    ``lambda t: executor.spin_once(timeout_sec=t)`` so callbacks run while waiting.
    """
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise AssertionError(f"timed out after {timeout} s waiting for {_text(message)}")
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
#: The environment of a node a test SIGKILLs: it receives topic data over UDP, so that a kill
#: inside a shared-memory receive cannot stall its publishers for seconds (docs/FAULTS.md).
KILLABLE_ENV = {"FASTRTPS_DEFAULT_PROFILES_FILE": str(
    Path(__file__).resolve().parents[1] / "config" / "fastdds" / "udp_user_data.xml")}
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
    """``start_node(name, *ros_args, env=None)``: start a node console script, a
    :class:`NodeProcess`, with the test's ROS environment and ``env`` added to it.

    A node still running at the end of the test is stopped with SIGINT then.
    """
    started = []

    def start(name, *args, env=None):
        proc = NodeProcess(name, {**ros_env, **(env or {})}, *args)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        proc.stop()


def wait_for_nodes(procs, predicate, timeout, *, spin=None, interval=0.01, message="condition"):
    """:func:`wait_for` ``predicate`` while the node processes ``procs`` run.

    A node that exits fails the wait at once, with its exit status and output (a
    :class:`NodeProcess`), or with its exit status (any other Popen).
    """
    def check():
        for proc in procs:
            if proc.poll() is not None:
                if isinstance(proc, NodeProcess):
                    code, output = proc.stop()
                    raise AssertionError(f"{proc.name} exited with status {code} while waiting "
                                         f"for {_text(message)}:\n{output}")
                raise AssertionError(f"{proc.args!r} exited with status {proc.returncode} "
                                     f"while waiting for {_text(message)}")
        return predicate()

    wait_for(check, timeout, spin=spin, interval=interval, message=message)


class RecorderStatus:
    """The latest ``recorder_status`` of one recorder, as received by ``node``.

    The status is the recorder's own account of its subscriptions (see
    :mod:`swimmer_sim.nodes.recorder`): waiting on it replaces waiting on log lines or sleeping
    until "the recorder has probably subscribed".

    Parameters
    ----------
    node : rclpy Node
        Subscribes with it (reliable, transient local: the latest status arrives at once).
    namespace : str
        The recorder's namespace.
    """

    def __init__(self, node, namespace: str = "/"):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from swimmer_sim.nodes.recorder import STATUS_TOPIC

        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.topic = f"{namespace.rstrip('/')}/{STATUS_TOPIC}"
        self.latest = None
        self._subscription = node.create_subscription(DiagnosticStatus, self.topic,
                                                      self._on_status, qos)

    def _on_status(self, msg):
        self.latest = msg

    @property
    def values(self) -> dict[str, str]:
        """The latest status's key/values ({} before the first)."""
        return {} if self.latest is None else {kv.key: kv.value for kv in self.latest.values}

    def count(self, topic: str, field: str) -> int:
        return int(self.values.get(f"{topic}.{field}") or 0)

    def matched(self, publishers: dict[str, int]) -> bool:
        """Whether each topic's subscription is matched with at least that many publishers."""
        return all(self.count(t, "matched_publishers") >= n for t, n in publishers.items())

    def recorded(self, messages: dict[str, int]) -> bool:
        """Whether the recorder has recorded at least that many messages of each topic."""
        return all(self.count(t, "messages") >= n for t, n in messages.items())

    def describe(self, topics) -> str:
        """What the latest status says about ``topics`` (for timeout messages)."""
        if self.latest is None:
            return f"no {self.topic} received"
        fields = ("publishers", "matched_publishers", "messages")
        return f"{self.latest.message}: " + "; ".join(
            f"{t} " + ", ".join(f"{f} {self.count(t, f)}" for f in fields) for t in topics)


@pytest.fixture
def recorder_status(rclpy_context):
    """``recorder_status(namespace="/")``: a :class:`RecorderStatus` with its own node and
    ``wait(predicate, timeout, procs=(), message=...)``, ``wait_matched(publishers, timeout,
    procs=())`` and ``wait_recorded(messages, timeout, procs=())`` (bounded; a node of
    ``procs`` that exits fails the wait at once)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    made = []

    def make(namespace="/"):
        node = rclpy.create_node(f"recorder_status_probe_{len(made)}", context=rclpy_context)
        executor = SingleThreadedExecutor(context=rclpy_context)
        executor.add_node(node)
        status = RecorderStatus(node, namespace)
        spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731

        def wait(predicate, timeout, procs=(), message="a recorder status"):
            wait_for_nodes(procs, predicate, timeout, spin=spin,
                           message=lambda: f"{_text(message)} (last status: "
                                           f"{status.values or None})")

        def wait_matched(publishers, timeout, procs=()):
            wait_for_nodes(procs, lambda: status.matched(publishers), timeout, spin=spin,
                           message=lambda: f"the recorder to match {publishers} "
                                           f"({status.describe(publishers)})")

        def wait_recorded(messages, timeout, procs=()):
            wait_for_nodes(procs, lambda: status.recorded(messages), timeout, spin=spin,
                           message=lambda: f"the recorder to record {messages} "
                                           f"({status.describe(messages)})")

        status.wait, status.wait_matched, status.wait_recorded = wait, wait_matched, wait_recorded
        made.append((node, executor))
        return status

    yield make
    for node, executor in made:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


def _text(message) -> str:
    return message() if callable(message) else message


def read_live_bag(bag_dir, read, default):
    """``read(bag)`` of the flushed chunks of a bag being written (the project's reader scans
    an unfinished file); ``default`` before its first chunk or while one is being written."""
    from swimmer_sim.recording.reader import open_bag

    bag_dir = Path(bag_dir)
    if not any(bag_dir.glob("*.mcap")):
        return default
    try:
        with open_bag(bag_dir) as bag:
            return read(bag)
    except (OSError, ValueError, KeyError):        # a chunk being written
        return default


def recorded_counts(bag_dir) -> dict[str, int]:
    """Messages per topic in the flushed chunks of a bag being written ({} before the first
    chunk)."""
    return read_live_bag(bag_dir, lambda bag: {name: topic.message_count
                                               for name, topic in bag.topics.items()}, {})


def wait_bag_recorded(bag_dir, messages: dict[str, int], timeout, procs=()):
    """Until the recorder's flushed chunks in ``bag_dir`` hold at least ``messages`` (per
    topic): what a recorded message shows is both ends of its match (bounded; a process of
    ``procs`` that exits fails the wait at once)."""
    wait_for_nodes(procs, lambda: all(recorded_counts(bag_dir).get(topic, 0) >= n
                                      for topic, n in messages.items()),
                   timeout, interval=0.1,
                   message=lambda: f"{messages} in {bag_dir} (has {recorded_counts(bag_dir)})")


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


# ------------------------------------------------------------------- parallel runs (xdist)
#: The environment variable that hands the run's lock directory to the xdist workers.
LOCKS_ENV = "SWIMMER_SIM_TEST_LOCKS"


def pytest_configure(config):
    if not hasattr(config, "workerinput"):     # the run's own process, before any worker
        os.environ[LOCKS_ENV] = tempfile.mkdtemp(prefix="swimmer_sim-tests-")


def pytest_unconfigure(config):
    if not hasattr(config, "workerinput"):     # every worker has ended
        shutil.rmtree(os.environ.pop(LOCKS_ENV), ignore_errors=True)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """A test marked ``realtime`` runs alone when the tests run in parallel (``make test``:
    pytest-xdist): it holds the run's lock exclusively and every other test holds it shared,
    from setup to teardown, so that its wall-clock rates and latencies measure the code, not a
    neighbour. The gate lets a waiting realtime test go before tests not yet started."""
    solo = item.get_closest_marker("realtime") is not None
    mode = fcntl.LOCK_EX if solo else fcntl.LOCK_SH
    locks = Path(os.environ[LOCKS_ENV])
    with open(locks / "gate", "a") as gate, open(locks / "lock", "a") as lock:
        fcntl.flock(gate, mode)
        fcntl.flock(lock, mode)
        if not solo:
            fcntl.flock(gate, fcntl.LOCK_UN)
        return (yield)         # closing the files releases the locks


def pytest_report_header(config):
    return (f"ROS_DOMAIN_ID={DOMAIN_LEASE.domain_id} (leased: {DOMAIN_LEASE.path}), "
            f"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST")


# ------------------------------------------------------------------------------ MCAP checker
MCAP_CHECK_DIR = Path(__file__).resolve().parent / "mcap_check"
#: Written by ``make test`` after ``npm ci`` in MCAP_CHECK_DIR (Makefile: MCAP_CHECK_STAMP).
MCAP_CHECK_STAMP = MCAP_CHECK_DIR / "node_modules" / ".swimmer_sim-installed"
NODE_MIN_MAJOR = 20       # @foxglove/rosmsg2-serialization 3 needs Node.js 20
NODE_MISSING = ("the bag validator needs Node.js >= 20 and npm: apt-get install nodejs npm "
                "(or nodejs from nodejs.org on an older distribution), then make test")


def in_ci() -> bool:
    """Whether this run is CI (``CI=true``, as CI services set it)."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


class McapChecker:
    """``test/mcap_check/check_mcap.mjs`` under ``node``, or why it cannot run.

    ``missing_node`` (Node.js or npm missing or too old) makes :meth:`check` skip, or fail
    under CI; ``not_installed`` (node is there but ``make test`` did not install the checker's
    npm packages) makes it fail. Both are None when it can run.
    """

    def __init__(self):
        self.node = shutil.which("node")
        self.script = MCAP_CHECK_DIR / "check_mcap.mjs"
        self.missing_node = None
        self.not_installed = None
        if self.node is None or shutil.which("npm") is None:
            self.missing_node = f"node or npm not found: {NODE_MISSING}"
            return
        version = subprocess.run([self.node, "--version"], capture_output=True, text=True,
                                 timeout=60).stdout.strip()
        found = re.match(r"v(\d+)\.", version)
        if not found or int(found.group(1)) < NODE_MIN_MAJOR:
            self.missing_node = f"node {version or '(unknown version)'} is too old: {NODE_MISSING}"
            return
        if not MCAP_CHECK_STAMP.is_file():
            self.not_installed = (f"the bag validator's npm packages are not installed in "
                                  f"{MCAP_CHECK_DIR}: run make test (it runs npm ci there)")

    def check(self, files) -> list[dict]:
        """Run the checker on ``files`` (one node process); its JSON report per file."""
        if self.missing_node is not None:
            if in_ci():
                pytest.fail(f"CI=true: {self.missing_node}", pytrace=False)
            pytest.skip(self.missing_node)
        if self.not_installed is not None:
            pytest.fail(self.not_installed, pytrace=False)
        done = subprocess.run([self.node, str(self.script), *map(str, files)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, f"MCAP checker: {done.stderr.strip() or done.stdout}"
        return [json.loads(line) for line in done.stdout.splitlines() if line.strip()]


@pytest.fixture(scope="session")
def mcap_checker():
    """The session's :class:`McapChecker`."""
    return McapChecker()


@pytest.fixture
def validate_bag(mcap_checker):
    """``validate_bag(bag_dir)``: the bag's .mcap files pass the project's MCAP checker (what
    Foxglove needs: CRCs, summary and statistics true to the data, ros2 profile, ros2msg
    schemas that parse, cdr messages that decode), and its metadata.yaml counts the same
    messages per topic. Returns {topic: message count}.

    Call it after the test's own assertions: without Node.js it skips (fails under CI).
    """
    def validate(bag_dir) -> dict[str, int]:
        bag_dir = Path(bag_dir)
        files = sorted(bag_dir.glob("*.mcap"))
        assert files, f"no .mcap file in {bag_dir}"
        counts: dict[str, int] = {}
        for report in mcap_checker.check(files):
            for topic, channel in report["channels"].items():
                counts[topic] = counts.get(topic, 0) + channel["messages"]
        metadata = bag_dir / "metadata.yaml"
        if metadata.is_file():
            import yaml

            info = yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]
            listed = {t["topic_metadata"]["name"]: t["message_count"]
                      for t in info["topics_with_message_count"]}
            assert listed == counts, f"metadata.yaml counts {listed}, the .mcap files {counts}"
            assert info["message_count"] == sum(counts.values())
        return counts

    return validate

