"""What the demos share (``python -m swimmer_sim.demo`` and its ``--fleet`` form,
:mod:`swimmer_sim.fleet_demo`): the bag directory, the live session, the stop, the report's
start.

- :func:`output_dir`: ``--out`` or ``bags/<prefix>-<UTC time>``; never an existing directory.
- :class:`DemoSession`: the nodes under a :class:`~swimmer_sim.supervisor.Supervisor` (Ctrl-C
  and SIGTERM request an orderly stop), one in-process rclpy node with its executor, bounded
  waits and the run loop that ends on done / ``--duration`` / a stop request (status 0 / 1 /
  130); leaving it stops every node, the recorder last, whatever happened (a node that died or
  did not start: status 1, or 130 if a stop had been requested).
- :func:`run_and_report`: the live part with its node logs in a temporary directory, moved to
  ``<bag>/logs/`` afterwards, then the report (also after Ctrl-C; a Ctrl-C during the report
  ends it with 130).
- :func:`print_bag_summary`: the report's first part, as ``swimmer-sim bag-info``.
"""

from __future__ import annotations

import datetime as _dt
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["output_dir", "echo_warnings", "DemoSession", "run_and_report",
           "print_bag_summary"]


def output_dir(out: Path | None, prefix: str) -> Path:
    """``out``, or ``bags/<prefix>-<UTC time>``; ValueError if it exists (a bag is never
    overwritten)."""
    if out is None:
        stamp = _dt.datetime.now(_dt.UTC).strftime("%Y%m%d-%H%M%SZ")
        out = Path("bags") / f"{prefix}-{stamp}"
    if out.exists():
        raise ValueError(f"{out} exists already (a bag is never overwritten)")
    return out


def echo_warnings(name: str, line: str) -> None:
    """Show the nodes' warnings and errors (their full logs are kept with the bag)."""
    if "[WARN]" in line or "[ERROR]" in line or "[FATAL]" in line or "Traceback" in line:
        print(f"  [{name}] {line}", flush=True)


class DemoSession:
    """The live part of a demo; use as a context manager.

    ``session.start(spec)`` starts a node (bounded wait until it is ready),
    :meth:`ros_node` creates this process's rclpy node, :meth:`run_until` runs the loop.
    Leaving the block (normally or by :class:`~swimmer_sim.supervisor.NodeExitedError` /
    :class:`~swimmer_sim.supervisor.NodeNotReadyError`, which are reported, not raised) stops
    everything: :attr:`status` is then the demo's exit status so far, :attr:`exit_codes` the
    nodes'.
    """

    def __init__(self, log_dir: Path, name: str = "demo"):
        from .supervisor import Supervisor

        self.name = name
        self.sup = Supervisor(log_dir=log_dir, on_output=echo_warnings)
        self.status = 0
        self.exit_codes: dict[str, int | None] = {}
        self.context = self.node = self.executor = None

    def __enter__(self) -> DemoSession:
        self.sup.install_signal_handlers()
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        from .supervisor import NodeExitedError, NodeNotReadyError

        handled = kind is not None and issubclass(kind, NodeExitedError | NodeNotReadyError)
        if handled:
            if self.stopping:
                print("\ninterrupted while starting: stopping the nodes", flush=True)
                self.status = 130
            else:
                print(f"{self.name}: {exc}", file=sys.stderr)
                self.status = 1
        self.close()
        return handled

    # ------------------------------------------------------------------ nodes
    @property
    def stopping(self) -> bool:
        """A stop was requested (Ctrl-C or SIGTERM)."""
        return self.sup.stop_requested is not None

    def start(self, spec):
        return self.sup.start(spec)

    def describe_started(self) -> str:
        return "started " + ", ".join(f"{p.name} (pid {p.pid})" for p in self.sup.processes)

    def ros_node(self, name: str | None = None):
        """This process's rclpy node (its own context, no rclpy signal handlers: the
        supervisor's handle Ctrl-C), spun by :meth:`spin`."""
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name or self.name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        return self.node

    def spin(self, timeout: float = 0.05) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def wait_until(self, ready: Callable[[], bool], timeout: float, what: str) -> bool:
        """Spin until ``ready()`` (True), a stop request or ``timeout`` s (False, printed)."""
        deadline = time.monotonic() + timeout
        while not ready():
            if self.stopping:
                return False
            if time.monotonic() > deadline:
                print(f"{self.name}: {what} did not happen within {timeout:g} s (logs: "
                      f"{self.sup.log_dir})", file=sys.stderr)
                return False
            self.sup.check()
            self.spin()
        return not self.stopping

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        """Call the service ``name`` from this process's node (bounded wait for the service and
        the response); the response, or None on a time-out or a stop request."""
        client = self.node.create_client(srv_type, name)
        try:
            if not self.wait_until(client.service_is_ready, timeout, f"service {name}"):
                return None
            future = client.call_async(request)
            if not self.wait_until(future.done, timeout, f"the response of {name}"):
                return None
            return future.result()
        finally:
            self.node.destroy_client(client)

    def run_until(self, done: Callable[[], bool], duration: float,
                  update: Callable[[], None] = lambda: None,
                  describe: Callable[[], str] = lambda: "") -> int:
        """Spin and ``update()`` until ``done()`` (0), ``duration`` wall seconds (1) or a stop
        request (130); sets and returns :attr:`status`."""
        deadline = time.monotonic() + duration
        while not done():
            if self.stopping:
                print("\ninterrupted: stopping the nodes (the recorder last)", flush=True)
                self.status = 130
                return self.status
            if time.monotonic() > deadline:
                print(f"  --duration {duration:g} s over: {describe()}", flush=True)
                self.status = 1
                return self.status
            self.sup.check()
            self.spin()
            update()
        return self.status

    # ------------------------------------------------------------------ stopping
    def close(self) -> None:
        """Stop every node (the recorder last) and this process's node; safe to call twice."""
        try:
            if self.executor is not None:
                self.executor.shutdown(timeout_sec=0.5)
            if self.node is not None:
                self.node.destroy_node()
        finally:
            self.executor = self.node = None
            self.exit_codes = self.sup.stop()
            if self.context is not None:
                self.context.try_shutdown()
                self.context = None
        bad = {n: c for n, c in self.exit_codes.items() if c not in (0, None, -2, 130)}
        if bad:
            print(f"{self.name}: node exit codes {bad} (logs in {self.sup.log_dir})",
                  file=sys.stderr)


def run_and_report(out: Path, live: Callable[[Path, Path], int],
                   report: Callable[[Path], object], log_prefix: str = "swimmer-sim-demo-logs-"
                   ) -> int:
    """``live(out, log_dir)`` (returns the exit status), the logs to ``<out>/logs``, then
    ``report(out)``; returns the status (130 if the report is interrupted)."""
    log_dir = Path(tempfile.mkdtemp(prefix=log_prefix))
    status = live(out, log_dir)
    if out.is_dir():
        shutil.move(str(log_dir), str(out / "logs"))
        if status not in (0, 130):
            print(f"node logs: {out / 'logs'}", file=sys.stderr)
    else:
        print(f"node logs: {log_dir}", file=sys.stderr)
    try:
        report(out)
    except KeyboardInterrupt:
        return 130
    return status


def print_bag_summary(out: Path) -> bool:
    """Print ``swimmer-sim bag-info`` of the bag ``out``; False (printed) if it has none."""
    from .commands.bag_info import info_text

    if not (out / "metadata.yaml").exists():
        print(f"no complete bag at {out}", file=sys.stderr)
        return False
    print("\n== Bag (swimmer-sim bag-info " + str(out) + ")")
    print(info_text(out))
    return True
