"""A small process supervisor for the swimmer's nodes (no ROS launch system needed).

The demo (``make run``), the control examples and the integration tests start ``sim_node``,
``steer_node`` and the ``recorder`` through this module::

    from swimmer_sim.supervisor import Supervisor, sim_node, steer_node, recorder

    with Supervisor(log_dir="logs") as sup:
        sup.install_signal_handlers()          # Ctrl-C / SIGTERM: orderly stop (see below)
        rec = sup.start(recorder("bags/run1")) # waits until the bag is open
        sup.start(sim_node("config/synovial.yaml", real_time_factor=10.0, paced_by=rec.spec))
        sup.start(steer_node("config/synovial.yaml", goal=0.5))
        while not sup.stop_requested and ...:
            sup.check()                        # raises NodeExitedError if a node died
            time.sleep(0.1)
    # leaving the block stops everything, the recorder last: bags/run1 is complete

Each node is a subprocess of this venv's console script (``.venv/bin/sim_node``), or
``python -m <module>`` when the script is missing, with ``--ros-args`` (params files,
``-p name:=value``, a namespace). It runs in its own session (process group), so a Ctrl-C in
the terminal reaches only the supervisor, which then stops the nodes in order; and it gets
SIGTERM from the kernel if the supervisor dies without stopping it (``PR_SET_PDEATHSIG``, Linux),
so even a SIGKILL of the supervisor leaves no stray node (and the recorder, on SIGTERM, still
finishes its bag). A node's stdout and stderr go to ``<log_dir>/<name>.log``.

Pacing: ``sim_node(..., paced_by=<the recorder's spec>)`` (and ``fleet_sim_node``) sets the
simulation's ``pace_on`` to the recorder's ``recorder_progress``, so that it never publishes
faster than the recorder records (lossless bags at any real-time factor); the demos and
``python -m swimmer_sim.supervisor`` do so whenever they record.

Stopping (:meth:`Supervisor.stop`): the nodes are stopped in groups of increasing
``stop_order`` (recorders last): SIGINT (the Ctrl-C a user would give), a bounded wait, then
SIGTERM, then SIGKILL of the process group. Before a recorder gets its SIGINT the supervisor
waits (bounded) until its bag file has stopped growing, so the messages the other nodes
published before they stopped are in the bag. Every wait here is bounded.

Signals (:meth:`Supervisor.install_signal_handlers`): the first SIGINT or SIGTERM sets
:attr:`Supervisor.stop_requested` (the caller's loop ends and the stop sequence runs); a second
one while stopping shortens the remaining waits (3 s per node, 10 s for a recorder); the
recorder still gets SIGINT last. A stop requested while a recorder is still starting first
lets it open its bag (bounded), so an interrupted start still leaves a complete, empty bag.

``python -m swimmer_sim.supervisor [--fluid NAME] [--out BAG] [--no-steer] ...`` runs one
swimmer (recorder, sim_node, steer_node) until Ctrl-C, like a launch file would.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

__all__ = [
    "NodeSpec", "ManagedProcess", "Supervisor", "NodeExitedError", "NodeNotReadyError",
    "node_command", "ros_args", "sim_node", "steer_node", "recorder", "config_file",
    "CONFIG_DIR", "fleet_file", "fleet_sim_node", "fleet_steer_node", "fleet_topics",
    "fleet_recorder", "FIELD_TOPIC",
]

#: The package's parameter files (source checkout or installed share directory).
CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"

_PR_SET_PDEATHSIG = 1
#: The recorder's progress topic, relative (swimmer_sim.nodes.recorder.PROGRESS_TOPIC; not
#: imported from there, which would load rclpy into the supervisor).
RECORDER_PROGRESS_TOPIC = "recorder_progress"


class NodeExitedError(RuntimeError):
    """A supervised node ended while it should be running; the message has its log tail."""


class NodeNotReadyError(RuntimeError):
    """A node did not become ready in time; the message has its log tail."""


def config_file(name: str) -> Path:
    """``config/<name>.yaml`` of the package (source tree, else ``<prefix>/share``)."""
    for base in (CONFIG_DIR, Path(sys.prefix) / "share" / "swimmer_sim" / "config"):
        path = base / f"{name}.yaml"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no parameter file for {name!r} in {CONFIG_DIR}")


def _param_text(value) -> str:
    """A ``-p name:=value`` value as rcl's YAML parser reads it (doubles keep their type)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        if text in ("nan", "inf", "-inf"):
            return {"nan": ".nan", "inf": ".inf", "-inf": "-.inf"}[text]
        return text
    if isinstance(value, int):
        return str(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_param_text(v) if not isinstance(v, str) else repr(v)
                               for v in value) + "]"
    return str(value)


def ros_args(params_files: Iterable = (), params: Mapping | None = None,
             namespace: str | None = None, name: str | None = None,
             remaps: Mapping | None = None, log_level: str | None = None) -> list[str]:
    """The ``--ros-args ...`` part of a node's command line."""
    args = ["--ros-args"]
    if namespace:
        args += ["-r", f"__ns:={namespace if namespace.startswith('/') else '/' + namespace}"]
    if name:
        args += ["-r", f"__node:={name}"]
    for src, dst in (remaps or {}).items():
        args += ["-r", f"{src}:={dst}"]
    for path in params_files:
        args += ["--params-file", str(path)]
    for key, value in (params or {}).items():
        args += ["-p", f"{key}:={_param_text(value)}"]
    if log_level:
        args += ["--log-level", log_level]
    return args


def node_command(script: str, module: str) -> list[str]:
    """The venv's console script ``script`` if installed, else ``python -m module``."""
    path = Path(sys.executable).parent / script
    if path.is_file() and os.access(path, os.X_OK):
        return [str(path)]
    return [sys.executable, "-m", module]


@dataclass
class NodeSpec:
    """How to start and stop one node.

    ``ready`` is a regular expression searched in the node's log: :meth:`Supervisor.start`
    waits (up to ``start_timeout`` s) until it appears (None: ready at once). ``stop_order``:
    lower groups are stopped first. ``bag``: the bag directory a recorder writes, watched
    before it is stopped (see the module notes). ``progress_topic``: the absolute name of a
    recorder's ``recorder_progress`` (what a simulation ``paced_by`` it paces on).
    """

    name: str
    command: list[str]
    ready: str | None = None
    start_timeout: float = 60.0
    stop_order: int = 0
    stop_timeout: float = 10.0
    bag: Path | None = None
    progress_topic: str | None = None
    env: dict[str, str] = field(default_factory=dict)


def _params_files(params_file) -> list:
    if params_file is None:
        return []
    if isinstance(params_file, str | Path):
        return [params_file]
    return list(params_file)


def _paced(params: dict, paced_by: NodeSpec | None) -> dict:
    """``params`` with ``pace_on`` set to the progress topic of the recorder ``paced_by``."""
    if paced_by is None:
        return params
    if paced_by.progress_topic is None:
        raise ValueError(f"{paced_by.name} is not a recorder: no progress topic to pace on")
    return {"pace_on": paced_by.progress_topic, **params}


def sim_node(params_file=None, *, namespace=None, name="sim_node",
             paced_by: NodeSpec | None = None, **params) -> NodeSpec:
    """``sim_node`` with a params file (e.g. :func:`config_file`) and ``-p`` overrides;
    ``paced_by`` (a :func:`recorder` spec): never faster than that recorder records."""
    params = _paced(params, paced_by)
    return NodeSpec(
        name=name,
        command=node_command("sim_node", "swimmer_sim.nodes.sim_node") + ros_args(
            _params_files(params_file), params, namespace,
            name=None if name == "sim_node" else name),
        ready=r"simulating ", stop_order=1)


def steer_node(params_file=None, *, namespace=None, name="steer_node", **params) -> NodeSpec:
    """``steer_node`` (it reads the sim_node params file too, plus ``goal``, ``tolerance``)."""
    return NodeSpec(
        name=name,
        command=node_command("steer_node", "swimmer_sim.nodes.steer_node") + ros_args(
            _params_files(params_file), params, namespace,
            name=None if name == "steer_node" else name),
        ready=r"direction map of", stop_order=0)


#: The shared drive-frequency topic of a fleet (the field every swimmer obeys).
FIELD_TOPIC = "/field/drive_frequency"


def fleet_file(name: str) -> Path:
    """``config/fleets/<name>.yaml`` of the package (source tree, else ``<prefix>/share``)."""
    for base in (CONFIG_DIR / "fleets", Path(sys.prefix) / "share" / "swimmer_sim" / "config"
                 / "fleets"):
        path = base / f"{name}.yaml"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no fleet file {name!r} in {CONFIG_DIR / 'fleets'}")


def fleet_sim_node(fleet, *, namespace=None, name="fleet_sim_node",
                   paced_by: NodeSpec | None = None, **params) -> NodeSpec:
    """``fleet_sim_node`` simulating the fleet file ``fleet`` (a path), ``-p`` overrides
    (real_time_factor, publish_rate, frequency_topic, ...); ``paced_by`` as for
    :func:`sim_node`."""
    params = _paced({"fleet_file": str(Path(fleet).resolve()), **params}, paced_by)
    return NodeSpec(
        name=name,
        command=node_command("fleet_sim_node", "swimmer_sim.nodes.fleet_sim_node") + ros_args(
            (), params, namespace, name=None if name == "fleet_sim_node" else name),
        ready=r"simulating a fleet", stop_order=1)


def fleet_steer_node(fleet, *, goals: Mapping | None = None, namespace=None,
                     name="fleet_steer_node", **params) -> NodeSpec:
    """``fleet_steer_node`` for the fleet file ``fleet``; ``goals`` {swimmer name: m} override
    the file's (NaN: none); ``-p`` overrides (tolerance, max_frequency, ...)."""
    params = {"fleet_file": str(Path(fleet).resolve()), **params}
    for swimmer, goal in (goals or {}).items():
        params[f"{swimmer}.goal"] = float(goal)
    return NodeSpec(
        name=name,
        command=node_command("fleet_steer_node", "swimmer_sim.nodes.fleet_steer_node")
        + ros_args((), params, namespace, name=None if name == "fleet_steer_node" else name),
        ready=r"fleet maps of", stop_order=0)


def fleet_topics(names, frequency_topic: str = FIELD_TOPIC) -> list[str]:
    """The topics of a fleet (swimmer ``names``): the shared frequency, ``fleet_status``,
    ``fleet_markers``, ``/clock`` and every swimmer's ``odom``, ``joint_states``, ``cycle`` and
    ``goal`` (relative to the recorder's namespace, like the nodes')."""
    topics = [frequency_topic, "fleet_status", "fleet_markers", "/clock"]
    for swimmer in names:
        topics += [f"{swimmer}/{t}" for t in ("odom", "joint_states", "cycle", "goal")]
    return topics


def fleet_recorder(output, fleet, *, frequency_topic: str = FIELD_TOPIC, **params) -> NodeSpec:
    """The ``recorder`` of a fleet: :func:`recorder` with the :func:`fleet_topics` of the
    fleet file ``fleet`` (or a Fleet) and the fleet nodes' parameters in the bag's custom
    data."""
    from .fleet import Fleet, load_fleet

    fleet = fleet if isinstance(fleet, Fleet) else load_fleet(fleet)
    params.setdefault("topics", fleet_topics(fleet.names, frequency_topic))
    params.setdefault("parameter_nodes", ["fleet_sim_node", "fleet_steer_node"])
    return recorder(output, **params)


def recorder(output, *, namespace=None, name="recorder", flush_period=0.25,
             discovery_period=0.1, **params) -> NodeSpec:
    """The ``recorder`` writing the bag directory ``output`` (which must not exist yet); its
    ``progress_topic`` is ``<namespace>/recorder_progress``."""
    output = Path(output)
    base = "/" + (namespace or "").strip("/")
    params = {"output": str(output.resolve()), "flush_period": float(flush_period),
              "discovery_period": float(discovery_period), **params}
    return NodeSpec(
        name=name,
        command=node_command("recorder", "swimmer_sim.nodes.recorder") + ros_args(
            (), params, namespace, name=None if name == "recorder" else name),
        ready=r"recording .* to ", stop_order=100, stop_timeout=30.0, bag=output,
        progress_topic=f"{base.rstrip('/')}/{RECORDER_PROGRESS_TOPIC}")


try:                         # resolved here: the child must not load libraries after fork
    _prctl = ctypes.CDLL(None, use_errno=True).prctl
except (OSError, AttributeError):
    _prctl = None


def _child_setup(parent_pid):
    """Runs in the child between fork and exec: own session, SIGTERM when the parent dies."""

    def setup():
        os.setsid()
        if _prctl is not None:
            _prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
            if os.getppid() != parent_pid:      # the parent died before prctl took effect
                os.kill(os.getpid(), signal.SIGTERM)
    return setup


class ManagedProcess:
    """One running node: its Popen, log file and spec."""

    def __init__(self, spec: NodeSpec, log_path: Path, env: Mapping[str, str]):
        self.spec = spec
        self.name = spec.name
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115 - closed by close()
        child_env = dict(env)
        child_env.update(spec.env)
        child_env.setdefault("PYTHONUNBUFFERED", "1")
        self.started_at = time.monotonic()
        self.popen = subprocess.Popen(
            spec.command, stdin=subprocess.DEVNULL, stdout=self._log, stderr=subprocess.STDOUT,
            env=child_env, preexec_fn=_child_setup(os.getpid()))
        self.pid = self.popen.pid
        self.stopped_by_us = False
        self.ready = spec.ready is None

    def poll(self):
        return self.popen.poll()

    @property
    def running(self) -> bool:
        return self.popen.poll() is None

    @property
    def returncode(self):
        return self.popen.returncode

    def log_text(self) -> str:
        with contextlib.suppress(ValueError):
            self._log.flush()
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def log_tail(self, lines=30) -> str:
        return "\n".join(self.log_text().splitlines()[-lines:])

    def signal(self, sig) -> bool:
        """Send ``sig`` to the node (SIGKILL: to its whole process group)."""
        if not self.running:
            return False
        try:
            if sig == signal.SIGKILL:
                os.killpg(self.pid, sig)
            else:
                os.kill(self.pid, sig)
        except ProcessLookupError:
            return False
        return True

    def wait(self, timeout) -> int | None:
        try:
            return self.popen.wait(timeout=max(0.0, timeout))
        except subprocess.TimeoutExpired:
            return None

    def kill_group(self):
        """SIGKILL whatever is left of the node's process group (grandchildren included)."""
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)

    def close(self):
        with contextlib.suppress(OSError, ValueError):
            self._log.close()

    def __repr__(self):
        state = "running" if self.running else f"exited {self.returncode}"
        return f"<ManagedProcess {self.name} pid {self.pid} {state}>"


class Supervisor:
    """Starts nodes as subprocesses and stops them in order; see the module notes.

    Parameters
    ----------
    log_dir : directory for ``<name>.log`` (created); None = a fresh temporary directory.
    env : environment of the nodes (default: this process's).
    on_output : called with ``(node name, line)`` for every line a node writes (from a
        background thread), e.g. to echo warnings; None = quiet.
    """

    def __init__(self, log_dir=None, env: Mapping[str, str] | None = None,
                 on_output: Callable[[str, str], None] | None = None):
        if log_dir is None:
            log_dir = tempfile.mkdtemp(prefix="swimmer-sim-logs-")
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
        self.processes: list[ManagedProcess] = []
        self.stop_requested: int | None = None   # the signal number that asked for a stop
        self._hurry = False
        self._stopping = False
        self._stopped = False
        self._old_handlers: dict[int, object] = {}
        self._on_output = on_output
        self._tails: list[threading.Thread] = []
        self._tail_stop = threading.Event()

    # ------------------------------------------------------------------ starting
    def start(self, spec: NodeSpec, *, wait_ready: bool = True) -> ManagedProcess:
        """Start a node; with ``wait_ready`` wait (bounded) until its ``ready`` pattern shows.

        Raises :class:`NodeExitedError` / :class:`NodeNotReadyError` (with the log tail) on failure.
        """
        if self._stopping:
            raise RuntimeError("supervisor is stopping; not starting " + spec.name)
        names = {p.name for p in self.processes}
        log_name = spec.name.strip("/").replace("/", "_")
        if spec.name in names:
            log_name += f"-{sum(p.name == spec.name for p in self.processes)}"
        proc = ManagedProcess(spec, self.log_dir / f"{log_name}.log", self.env)
        self.processes.append(proc)
        if self._on_output is not None:
            thread = threading.Thread(target=self._tail, args=(proc,), daemon=True,
                                      name=f"tail-{spec.name}")
            thread.start()
            self._tails.append(thread)
        if wait_ready:
            self.wait_ready(proc)
        return proc

    def wait_ready(self, proc: ManagedProcess, timeout: float | None = None, *,
                   interruptible: bool = True):
        """Wait until the node's ``ready`` pattern is in its log (bounded)."""
        spec = proc.spec
        if spec.ready is None:
            if not proc.running:
                raise NodeExitedError(self._exit_text(proc))
            return
        pattern = re.compile(spec.ready)
        deadline = time.monotonic() + (spec.start_timeout if timeout is None else timeout)
        while True:
            if pattern.search(proc.log_text()):
                proc.ready = True
                return
            if not proc.running:
                raise NodeExitedError(self._exit_text(proc))
            if interruptible and self.stop_requested is not None:
                raise NodeNotReadyError(f"{proc.name}: stop requested while starting")
            if time.monotonic() > deadline:
                raise NodeNotReadyError(f"{proc.name} not ready after {spec.start_timeout:g} s "
                                   f"(waiting for /{spec.ready}/ in its log); log tail:\n"
                                   f"{proc.log_tail()}")
            time.sleep(0.05)

    def _tail(self, proc: ManagedProcess):
        """Feed the node's log lines to ``on_output`` until it exits."""
        try:
            with open(proc.log_path, "rb") as stream:
                pending = b""
                while True:
                    chunk = stream.read(65536)
                    if chunk:
                        pending += chunk
                        *lines, pending = pending.split(b"\n")
                        for line in lines:
                            with contextlib.suppress(Exception):
                                self._on_output(proc.name, line.decode(errors="replace"))
                        continue
                    if not proc.running or self._tail_stop.is_set():
                        if pending:
                            with contextlib.suppress(Exception):
                                self._on_output(proc.name, pending.decode(errors="replace"))
                        return
                    time.sleep(0.05)
        except OSError:
            return

    def _exit_text(self, proc: ManagedProcess) -> str:
        return (f"{proc.name} exited with status {proc.returncode}; log tail "
                f"({proc.log_path}):\n{proc.log_tail()}")

    # ------------------------------------------------------------------ running
    def get(self, name: str) -> ManagedProcess:
        for proc in self.processes:
            if proc.name == name:
                return proc
        raise KeyError(name)

    def recorder_subscribed(self, topics, recorder: str = "recorder") -> bool:
        """The recorder node ``recorder`` has subscribed to every one of ``topics`` (absolute
        names): what it records from the start of a run that starts after this."""
        log = self.get(recorder).log_text()
        return all(f"subscribed to {t} " in log for t in topics)

    def check(self):
        """Raise :class:`NodeExitedError` if a node ended that we did not stop."""
        for proc in self.processes:
            if not proc.running and not proc.stopped_by_us:
                raise NodeExitedError(self._exit_text(proc))

    def sleep(self, seconds: float, *, check: bool = True) -> bool:
        """Sleep up to ``seconds``; False as soon as a stop is requested (or a node died)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.stop_requested is not None:
                return False
            if check:
                self.check()
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
        return self.stop_requested is None

    # ------------------------------------------------------------------ signals
    def install_signal_handlers(self):
        """SIGINT/SIGTERM request a stop (see the module notes); restored by :meth:`stop`."""
        if threading.current_thread() is not threading.main_thread():
            return
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._old_handlers[sig] = signal.signal(sig, self._on_signal)

    def _on_signal(self, signum, frame):
        if self.stop_requested is None:
            self.stop_requested = signum
        else:
            self._hurry = True

    def restore_signal_handlers(self):
        for sig, handler in self._old_handlers.items():
            with contextlib.suppress(ValueError, TypeError):
                signal.signal(sig, handler)
        self._old_handlers.clear()

    # ------------------------------------------------------------------ stopping
    def stop_node(self, proc: ManagedProcess, sig=signal.SIGINT, timeout: float | None = None,
                  ) -> int | None:
        """Stop one node: ``sig``, wait up to ``timeout``, SIGTERM, wait, SIGKILL (bounded)."""
        proc.stopped_by_us = True
        timeout = proc.spec.stop_timeout if timeout is None else timeout
        if self._hurry:
            timeout = min(timeout, self._hurry_limit(proc))
        if proc.running:
            proc.signal(sig)
            code = self._wait(proc, timeout)
            if code is None and sig != signal.SIGTERM:
                proc.signal(signal.SIGTERM)
                code = self._wait(proc, min(5.0, timeout))
            if code is None:
                proc.signal(signal.SIGKILL)
                proc.wait(5.0)
        proc.kill_group()            # grandchildren, if any
        return proc.returncode

    @staticmethod
    def _hurry_limit(proc) -> float:
        """Wait limit after a second Ctrl-C: short, but a recorder may finish its bag."""
        return 10.0 if proc.spec.bag is not None else 3.0

    def _wait(self, proc, timeout) -> int | None:
        started = time.monotonic()
        deadline = started + timeout
        while True:
            code = proc.wait(min(0.1, max(0.0, deadline - time.monotonic())))
            if code is not None:
                return code
            now = time.monotonic()
            if now >= deadline:
                return None
            if self._hurry and now - started > self._hurry_limit(proc):
                return None

    def wait_bag_settled(self, bag: Path, timeout: float = 10.0, quiet: float = 0.6):
        """Wait until the ``.mcap`` file(s) under ``bag`` have not grown for ``quiet`` s."""
        deadline = time.monotonic() + (min(timeout, 2.0) if self._hurry else timeout)

        def size():
            try:
                return sum(p.stat().st_size for p in Path(bag).glob("*.mcap"))
            except OSError:
                return -1

        last, since = size(), time.monotonic()
        while time.monotonic() < deadline:
            time.sleep(0.05)
            now = size()
            if now != last:
                last, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet:
                return True
        return False

    def stop(self, timeout: float | None = None) -> dict[str, int | None]:
        """Stop every node, by ``stop_order`` groups, recorders last; returns exit codes.

        Safe to call more than once. ``timeout`` caps each node's SIGINT wait.
        """
        if self._stopped:
            return {p.name: p.returncode for p in self.processes}
        self._stopping = True
        try:
            for proc in self.processes:
                # A recorder interrupted while starting has not opened its bag yet (a signal
                # then could leave none, or a broken one): let it get there first.
                if proc.spec.bag is not None and proc.running and not proc.ready:
                    with contextlib.suppress(NodeExitedError, NodeNotReadyError):
                        self.wait_ready(proc, timeout=10.0 if self._hurry else 30.0,
                                        interruptible=False)
            for order in sorted({p.spec.stop_order for p in self.processes}):
                group = [p for p in self.processes if p.spec.stop_order == order]
                for proc in group:
                    if proc.spec.bag is not None and proc.running:
                        others = [p for p in self.processes if p.spec.stop_order < order]
                        if others:
                            self.wait_bag_settled(proc.spec.bag)
                for proc in group:            # signal the whole group, then wait for each
                    proc.stopped_by_us = True
                    if proc.running:
                        proc.signal(signal.SIGINT)
                for proc in group:
                    limit = proc.spec.stop_timeout if timeout is None else min(
                        timeout, proc.spec.stop_timeout)
                    if proc.running and self._wait(proc, limit) is None:
                        self.stop_node(proc, signal.SIGTERM, timeout=min(5.0, limit))
                    proc.kill_group()
        finally:
            self._tail_stop.set()
            for thread in self._tails:
                thread.join(timeout=2.0)
            for proc in self.processes:
                if proc.running:          # cannot happen after SIGKILL, but never leave one
                    proc.kill_group()
                    proc.wait(5.0)
                proc.close()
            self._stopped = True
            self.restore_signal_handlers()
        return {p.name: p.returncode for p in self.processes}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False


# ------------------------------------------------------------------------------------------
# python -m swimmer_sim.supervisor: the nodes of one swimmer until Ctrl-C (a launch file's job)

def _main_parser():
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m swimmer_sim.supervisor",
        description="Run recorder, sim_node and steer_node for one swimmer until Ctrl-C "
                    "(or --duration); the recorder is stopped last, so the bag is complete.")
    parser.add_argument("--fluid", default="synovial",
                        help="params file config/<fluid>.yaml (default synovial)")
    parser.add_argument("--m1", type=float, default=None, help="mass of body 1, kg")
    parser.add_argument("--drive-frequency", type=float, default=None,
                        help="initial drive frequency, Hz (default: the params file's)")
    parser.add_argument("--real-time-factor", type=float, default=None,
                        help="simulated seconds per wall second (0 = as fast as possible)")
    parser.add_argument("--publish-rate", type=float, default=None,
                        help="state samples per simulated second")
    parser.add_argument("--out", type=Path, default=None,
                        help="bag directory (default bags/run-<time>)")
    parser.add_argument("--no-record", action="store_true", help="do not start the recorder")
    parser.add_argument("--no-steer", action="store_true", help="do not start steer_node")
    parser.add_argument("--duration", type=float, default=None,
                        help="stop by itself after this many wall seconds")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="node logs (default: a temporary directory, printed)")
    parser.add_argument("--namespace", default=None, help="namespace of the swimmer's nodes")
    return parser


def main(argv=None) -> int:
    import datetime as _dt

    args = _main_parser().parse_args(argv)
    try:
        config = config_file(args.fluid)
    except FileNotFoundError as exc:
        print(f"supervisor: {exc}", file=sys.stderr)
        return 2
    params = {}
    for name in ("m1", "drive_frequency", "real_time_factor", "publish_rate"):
        value = getattr(args, name)
        if value is not None:
            params[name] = float(value)
    out = args.out or Path("bags") / _dt.datetime.now().strftime("run-%Y%m%d-%H%M%S")
    sup = Supervisor(log_dir=args.log_dir,
                     on_output=lambda name, line: (
                         print(f"[{name}] {line}", flush=True)
                         if "[WARN]" in line or "[ERROR]" in line or "Traceback" in line
                         else None))
    sup.install_signal_handlers()
    status = 0
    try:
        rec = None
        if not args.no_record:
            rec = sup.start(recorder(out, namespace=args.namespace)).spec
        sup.start(sim_node(config, namespace=args.namespace, paced_by=rec, **params))
        if not args.no_steer:
            steer = {k: v for k, v in params.items() if k != "drive_frequency"}
            sup.start(steer_node(config, namespace=args.namespace, **steer))
        print("running " + ", ".join(f"{p.name} (pid {p.pid})" for p in sup.processes)
              + f"; logs in {sup.log_dir}; Ctrl-C to stop", flush=True)
        deadline = None if args.duration is None else time.monotonic() + args.duration
        while sup.stop_requested is None:
            if deadline is not None and time.monotonic() >= deadline:
                break
            sup.check()
            time.sleep(0.05)
        if sup.stop_requested is not None:
            status = 130
    except (NodeExitedError, NodeNotReadyError) as exc:
        if sup.stop_requested is None:
            print(f"supervisor: {exc}", file=sys.stderr)
            status = 1
        else:
            status = 130
    finally:
        codes = sup.stop()
        print(f"stopped: {codes}", flush=True)
        if not args.no_record and (out / "metadata.yaml").exists():
            print(f"bag: {out}", flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
