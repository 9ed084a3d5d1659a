"""Send goal positions to steer_node one after another; report when each is reached.

    python -m swimmer_sim.scripts.send_goals 0.5 -0.5          # +0.5 m, then back to -0.5 m
    python -m swimmer_sim.scripts.send_goals 0.2,0.4 --tolerance 0.02 --timeout 300
    python -m swimmer_sim.scripts.send_goals 1.0 --namespace /swimmer1

steer_node steers the swimmer along x by choosing the drive frequency: in a Carreau-Yasuda
fluid (synovial fluid, blood, mucus) low frequencies move it forward and high ones backward,
so a goal behind the swimmer needs a different frequency band than one ahead. This script
publishes each goal (std_msgs/Float64, metres, on ``goal``) and waits until steer_node reports,
on ``steer_status`` (diagnostic_msgs/DiagnosticStatus), that it is ``holding`` at the goal
(the swimmer at rest within steer_node's ``tolerance``); then it sends the next goal. A goal
steer_node reports ``unreachable`` ends the script with status 1. With another controller
(no ``steer_status``) a goal counts as reached when the COM is within ``--tolerance`` of it at a
cycle boundary or while the gait is stopped. ``--tolerance`` defaults to steer_node's
``tolerance`` parameter. Each goal gets ``--timeout`` wall seconds.

The same with the ROS 2 command line::

    ros2 topic pub --once /goal std_msgs/msg/Float64 "{data: 0.5}"
    ros2 topic echo /steer_status          # what steer_node is doing
    ros2 topic echo /odom --field pose.pose.position.x
    ros2 topic echo /drive_frequency       # the frequencies steer_node commands
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections import deque

from ._common import (
    ScriptNode,
    add_common_arguments,
    all_matched,
    comma_list,
    command_qos,
    finite_float,
    run_main,
    state_qos,
    topic,
)

__all__ = ["GoalSequencer", "main"]

DEFAULT_TOLERANCE = 0.05


def _stamp(s) -> float:
    return s.sec + 1e-9 * s.nanosec


class GoalSequencer:
    """Publishes ``goals`` on ``goal`` in turn and decides when each is reached.

    Call :meth:`update` regularly while the node's executor spins. ``reached_at[k]`` is the
    simulation time at which goal k counted as reached, ``reached_x[k]`` the COM position
    then. ``on_event(text)`` is called with a line for each goal sent and reached,
    ``on_cycle(t_end, x_end, frequency, net)`` for each completed cycle.

    The first goal is sent when the swimmer is connected (:meth:`ready`): odom arrives, every
    subscriber of ``goal`` in the graph (at least ``min_subscribers``) is matched, and the
    ``controller`` node (default steer_node; None: any) subscribes and has reported a
    ``steer_status`` other than ``waiting`` (it has the swimmer's state). steer_node publishes a
    frequency only when it changes, so a goal it got before it was connected to sim_node
    would leave the swimmer still.

    When steer_node reports (``steer_status``), its word counts: the goal is reached when its
    status says ``holding`` at this goal and the COM is within ``tolerance`` of it; a status
    ``unreachable`` at this goal ends the sequence (:attr:`failed`). Without any
    ``steer_status`` (another controller), a goal is reached when the COM is within
    ``tolerance`` of it (a) at a cycle boundary or (b) while no gait cycle is running (the
    last ``drive_frequency`` command is 0 and no cycle ended for ``hold_time`` s of
    simulation time) - whichever comes first.

    Positions at cycle boundaries (:attr:`boundaries`, ``(t, x)``) are exact: a cycle that
    follows another starts where that one ended (its end plus the ``cycle`` message's net
    displacement); any other cycle starts on sim_node's sample grid (from rest, a hold or a
    reset), where an odom sample gives its start position. Interpolating odom samples instead
    would blur them by the stroke, which moves the COM by up to the amplitude within a cycle.
    :attr:`cycle_log` has ``(end time, end position, frequency, net displacement)`` per cycle.
    """

    def __init__(self, node, goals, *, tolerance=DEFAULT_TOLERANCE, namespace="",
                 hold_time=1.0, on_event=None, on_cycle=None, min_subscribers=1,
                 controller="steer_node", settle=0.3):
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64

        self.node = node
        self.goals = [float(g) for g in goals]
        self.tolerance = float(tolerance)
        self.hold_time = float(hold_time)
        self.min_subscribers = int(min_subscribers)
        self.controller = controller or None
        self.settle = float(settle)
        self._ready_since = None
        self.on_event = on_event or (lambda text: None)
        self.on_cycle = on_cycle or (lambda t, x, f, net: None)
        self.index = 0
        self.sent = False
        self.reached_at: list[float] = []
        self.reached_x: list[float] = []
        self._odom: deque = deque(maxlen=4000)    # (t, x, v)
        self._pending: deque = deque()            # cycle messages whose start x is unknown
        self._boundaries: deque = deque(maxlen=100)   # (t, x) to check against the goal
        self.boundaries: deque = deque(maxlen=100)    # (t, x) of recent cycle ends
        self.cycle_log: list = []
        self.last_cycle = None
        self.last_command = None
        self.status = None
        self.failed: str | None = None
        self._status_since_goal = None
        self._float = Float64
        self.pub = node.create_publisher(Float64, topic(namespace, "goal"), command_qos())
        self._subs = [
            node.create_subscription(Odometry, topic(namespace, "odom"), self._on_odom,
                                     state_qos()),
            node.create_subscription(Vector3Stamped, topic(namespace, "cycle"),
                                     self._on_cycle, state_qos()),
            node.create_subscription(Float64, topic(namespace, "drive_frequency"),
                                     self._on_command, command_qos()),
        ]
        try:
            from diagnostic_msgs.msg import DiagnosticStatus

            self._subs.append(node.create_subscription(
                DiagnosticStatus, topic(namespace, "steer_status"), self._on_status, 10))
        except ImportError:  # pragma: no cover - diagnostic_msgs is a dependency
            pass

    # -- callbacks ----------------------------------------------------------------------------
    def _on_odom(self, msg):
        self._odom.append((_stamp(msg.header.stamp), msg.pose.pose.position.x,
                           msg.twist.twist.linear.x))

    def _on_cycle(self, msg):
        start = _stamp(msg.header.stamp)
        self.last_cycle = (start, msg.vector.y, msg.vector.x)
        self._pending.append(self.last_cycle)

    def _on_command(self, msg):
        self.last_command = msg.data

    def _on_status(self, msg):
        self.status = msg
        if self.sent:
            self._status_since_goal = msg

    @staticmethod
    def status_value(msg, key: str) -> str | None:
        """The value of ``key`` among a DiagnosticStatus's ``values``."""
        for item in msg.values:
            if item.key == key:
                return item.value
        return None

    # -- state --------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.index >= len(self.goals) or self.failed is not None

    @property
    def goal(self) -> float | None:
        return None if self.done else self.goals[self.index]

    @property
    def time(self) -> float | None:
        """Simulation time of the latest odom sample."""
        return self._odom[-1][0] if self._odom else None

    @property
    def x(self) -> float | None:
        return self._odom[-1][1] if self._odom else None

    def sample_at(self, t: float, tol: float = 1e-6) -> float | None:
        """The odom position stamped ``t`` (within ``tol`` s), if it is among the recent ones."""
        for ts, x, _ in reversed(self._odom):
            if abs(ts - t) <= tol:
                return x
            if ts < t - tol:
                return None
        return None

    def _start_position(self, start: float) -> float | None:
        for t_b, x_b in reversed(self.boundaries):
            if abs(t_b - start) <= 1e-6:
                return x_b
            if t_b < start - 1e-6:
                break
        return self.sample_at(start)

    def _resolve_cycles(self) -> None:
        while self._pending:
            start, period, net = self._pending[0]
            x0 = self._start_position(start)
            if x0 is None:
                if self.time is not None and self.time < start + period + 1.0:
                    return                  # the odom sample at the start may still come
                self._pending.popleft()     # unknown start (samples lost): skip the cycle
                continue
            self._pending.popleft()
            end = (start + period, x0 + net)
            self.boundaries.append(end)
            self._boundaries.append(end)
            self.cycle_log.append((end[0], end[1], 1.0 / period, net))
            self.on_cycle(*self.cycle_log[-1])

    def describe(self) -> str:
        x = "?" if self.x is None else f"{self.x:+.4f} m"
        goal = ("done" if self.done
                else f"goal {self.index + 1}/{len(self.goals)} = {self.goal:+g} m")
        status = "" if self.status is None else f"; steer_status: {self.status.message}"
        return f"{goal}, x = {x}{status}"

    # -- stepping -----------------------------------------------------------------------------
    def update(self) -> None:
        """Send the current goal if not yet sent; advance when it is reached."""
        if self.done:
            return
        goal = self.goals[self.index]
        if not self.sent:
            if self.index == 0 and not self.ready():
                return
            self.pub.publish(self._float(data=goal))
            self.sent = True
            self._status_since_goal = None
            self._boundaries.clear()
            self.on_event(f"goal {self.index + 1}/{len(self.goals)}: {goal:+g} m "
                          f"(from x = {self.x:+.4f} m)" if self.x is not None else
                          f"goal {self.index + 1}/{len(self.goals)}: {goal:+g} m")
            return
        reached = None
        self._resolve_cycles()
        if self.status is not None:          # steer_node decides
            self._boundaries.clear()
            st = self._status_since_goal
            if st is not None and self._about(st, goal):
                if st.message == "holding" and self.x is not None and \
                        abs(self.x - goal) <= self.tolerance:
                    reached = (self.time, self.x)
                elif st.message == "unreachable":
                    reason = self.status_value(st, "reason") or "unreachable"
                    self.failed = f"goal {goal:+g} m: {reason}"
                    self.on_event(f"steer_node: {self.failed}")
                    return
        else:
            while self._boundaries:
                t_b, x_b = self._boundaries.popleft()
                if abs(x_b - goal) <= self.tolerance:
                    reached = (t_b, x_b)
                    break
            if reached is None and self._holding() and abs(self.x - goal) <= self.tolerance:
                reached = (self.time, self.x)
        if reached is not None:
            self.reached_at.append(reached[0])
            self.reached_x.append(reached[1])
            self.on_event(f"reached goal {self.index + 1}/{len(self.goals)} ({goal:+g} m): "
                          f"x = {reached[1]:+.4f} m at t = {reached[0]:.2f} s")
            self.index += 1
            self.sent = False

    def ready(self) -> bool:
        """Whether the first goal can go out (see the class notes): the conditions have held
        for ``settle`` wall seconds (discovery of a new participant comes in steps)."""
        now = time.monotonic()
        if not self._connected():
            self._ready_since = None
            return False
        if self._ready_since is None:
            self._ready_since = now
        return now - self._ready_since >= self.settle

    def _connected(self) -> bool:
        if self.time is None:
            return False
        graph = self.node.get_subscriptions_info_by_topic(self.pub.topic_name)
        if self.pub.get_subscription_count() < max(self.min_subscribers, len(graph), 1):
            return False
        if not all_matched(self.node, self.pub):   # listed, not yet matched: would miss it
            return False
        if self.controller is None:
            return True
        if not any(info.node_name == self.controller for info in graph):
            return False
        return self.status is not None and self.status.message != "waiting"

    def _about(self, status, goal: float) -> bool:
        """Whether a steer_status is about ``goal`` (its ``goal`` value)."""
        text = self.status_value(status, "goal")
        try:
            return text is not None and abs(float(text) - goal) <= 1e-6 * max(1.0, abs(goal))
        except ValueError:
            return False

    def _holding(self) -> bool:
        if self.x is None or self.last_command is None or self.last_command != 0.0:
            return False
        last_end = (self.last_cycle[0] + self.last_cycle[1]) if self.last_cycle else -math.inf
        return self.time - last_end >= self.hold_time


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m swimmer_sim.scripts.send_goals",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("goals", nargs="+", metavar="X",
                        help="goal positions in m, separate or comma lists")
    parser.add_argument("--tolerance", type=float, default=None,
                        help="reached within this distance, m (default: steer_node's "
                             f"tolerance parameter, else {DEFAULT_TOLERANCE:g})")
    parser.add_argument("--controller", default="steer_node",
                        help="the node that steers (default steer_node); '' for any")
    parser.add_argument("--subscribers", type=int, default=1, metavar="N",
                        help="wait for N subscribers of goal before the first one, e.g. 2 "
                             "with steer_node and a recorder (default 1)")
    add_common_arguments(parser, timeout=120.0)
    args = parser.parse_args(argv)
    try:
        args.goals = comma_list(args.goals, finite_float, required="goal")
    except argparse.ArgumentTypeError as exc:
        parser.error(f"argument X: {exc}")
    if args.tolerance is not None and not args.tolerance > 0:
        parser.error("argument --tolerance: must be > 0")
    return run_main(lambda: _run(args))


def _run(args) -> int:
    with ScriptNode("send_goals") as script:
        tolerance = args.tolerance
        if tolerance is None:
            values = script.parameters(topic(args.namespace, "steer_node"), ["tolerance"], 3.0)
            value = (values or {}).get("tolerance")
            tolerance = (float(value) if isinstance(value, int | float) and value > 0
                         else DEFAULT_TOLERANCE)
        print(f"tolerance {tolerance:g} m", flush=True)
        seq = GoalSequencer(script.node, args.goals, tolerance=tolerance,
                            namespace=args.namespace, on_event=lambda text: print(text, flush=True),
                            controller=args.controller, min_subscribers=args.subscribers)
        if not script.spin_until(seq.ready, args.timeout):
            print(f"send_goals: no {args.controller or 'controller'} connected to the swimmer "
                  f"on {topic(args.namespace, 'goal')} within {args.timeout:g} s (are sim_node "
                  "and steer_node running, in this ROS_DOMAIN_ID?)", file=sys.stderr)
            return 1
        while not seq.done:
            index = seq.index
            deadline = time.monotonic() + args.timeout
            last_print = time.monotonic()
            while seq.index == index:
                seq.update()
                if seq.failed:
                    return 1
                script.spin(0.05)
                now = time.monotonic()
                if now > deadline:
                    print(f"send_goals: goal {seq.goal:+g} m not reached within "
                          f"{args.timeout:g} s ({seq.describe()})", file=sys.stderr)
                    return 1
                if now - last_print > 5.0:
                    last_print = now
                    print(f"  ... {seq.describe()}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
