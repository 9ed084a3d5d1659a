"""Shared plumbing of the control scripts: one rclpy node, bounded waits, the swimmer's model.

Not an API; the scripts are meant to be read and copied, and this keeps each of them short.
"""

from __future__ import annotations

import argparse
import sys
import time

from ..commands._common import comma_list, finite_float, positive_float

__all__ = ["ScriptNode", "add_common_arguments", "all_matched", "command_qos",
           "state_qos", "topic",
           "swimmer_params_from_node", "run_main", "comma_list", "positive_float",
           "finite_float"]


def run_main(body) -> int:
    """``body()`` with Ctrl-C turned into exit status 130 (no traceback)."""
    try:
        return int(body() or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def add_common_arguments(parser: argparse.ArgumentParser, timeout: float = 10.0) -> None:
    parser.add_argument("--namespace", "-n", default="",
                        help="the swimmer's namespace, e.g. /swimmer1 (default: none)")
    parser.add_argument("--timeout", type=positive_float, default=timeout,
                        help=f"give up after this many wall seconds (default {timeout:g})")


def topic(namespace: str, name: str) -> str:
    """``name`` in ``namespace`` (absolute)."""
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


def command_qos():
    """Reliable, keep-last 10: what sim_node and steer_node subscribe with."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def state_qos():
    """Reliable, keep-last 100: matches sim_node's state publishers."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE)


def all_matched(node, publisher) -> bool:
    """True when ``publisher``'s DDS writer is matched with every subscription of its topic
    that the ROS graph lists and that can match it (compatible QoS).

    ``publisher.get_subscription_count()`` counts the DDS readers matched with the writer
    (rmw_fastrtps tracks them from the writer's matched events); the graph lists a subscription
    from its discovery announcement, which can come first, and a volatile message published
    before the match is lost for that subscription. A caller that knows how many subscribers
    to expect should also require that many (the graph may not list them all yet).
    """
    from rclpy.qos import QoSCompatibility, qos_check_compatible

    listed = [info for info in node.get_subscriptions_info_by_topic(publisher.topic_name)
              if qos_check_compatible(publisher.qos_profile, info.qos_profile)[0]
              != QoSCompatibility.ERROR]
    return publisher.get_subscription_count() >= len(listed)


class ScriptNode:
    """An rclpy context + node + executor for a script; ``with ScriptNode(name) as s: ...``.

    ``context`` may be given (tests); otherwise one is created and shut down on exit. rclpy's
    signal handlers are not installed: Ctrl-C raises KeyboardInterrupt as in any script.
    """

    def __init__(self, name: str, context=None, args=None):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self._own_context = context is None
        if context is None:
            context = rclpy.Context()
            rclpy.init(args=args, context=context,
                       signal_handler_options=SignalHandlerOptions.NO)
        self.context = context
        self.node = rclpy.create_node(name, context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def spin(self, seconds: float = 0.05) -> None:
        """Handle callbacks for about ``seconds``."""
        deadline = time.monotonic() + seconds
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self.context.ok():
                return
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))

    def spin_until(self, predicate, timeout: float) -> bool:
        """Spin until ``predicate()`` is true (True) or ``timeout`` s pass (False)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not self.context.ok():
                return False
            self.executor.spin_once(timeout_sec=min(remaining, 0.05))
        return True

    def create_publisher(self, msg_type, name: str, qos):
        """A publisher of the script's node."""
        return self.node.create_publisher(msg_type, name, qos)

    def wait_for_subscribers(self, publisher, timeout: float) -> bool:
        """Spin until ``publisher`` has a matched subscriber and every subscriber the graph
        lists is matched (:func:`all_matched`)."""
        return self.spin_until(
            lambda: (publisher.get_subscription_count() > 0
                     and all_matched(self.node, publisher)), timeout)

    def publish_reliably(self, publisher, msg, timeout: float = 2.0) -> bool:
        """Publish and wait (bounded) until every matched subscriber acknowledged it.

        For the last message before the process exits: the acknowledgement can take up to a
        DDS heartbeat period (about a second), so do not use it inside a control loop.
        """
        from rclpy.duration import Duration

        publisher.publish(msg)
        return publisher.wait_for_all_acked(Duration(seconds=timeout))

    def parameters(self, node_name: str, names, timeout: float = 5.0) -> dict | None:
        """Values of ``names`` on the node ``node_name`` (absolute), or None if unavailable."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        client = self.node.create_client(GetParameters, f"{node_name}/get_parameters")
        try:
            if not self.spin_until(client.service_is_ready, timeout):
                return None
            future = client.call_async(GetParameters.Request(names=list(names)))
            if not self.spin_until(future.done, timeout) or future.result() is None:
                return None
            values = future.result().values
            if len(values) != len(names):
                return None
            return {n: parameter_value_to_python(v) for n, v in zip(names, values, strict=True)}
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=0.5)
        self.node.destroy_node()
        if self._own_context:
            self.context.try_shutdown()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


_SWIMMER_FIELDS = ("fluid", "beta", "m1", "mass_ratio", "drag_ratio", "mu1", "amplitude",
                   "contraction_ratio", "eta0", "eta_inf", "lam", "a", "n")


def swimmer_params_from_node(script: ScriptNode, namespace: str, timeout: float = 5.0):
    """The :class:`~swimmer_sim.analysis.bag_analysis.SwimmerParams` sim_node simulates, read
    from its parameters, plus its ``real_time_factor`` (None if unknown); ``(None, None)`` if
    sim_node does not answer."""
    from ..analysis.bag_analysis import SwimmerParams

    values = script.parameters(topic(namespace, "sim_node"),
                               [*_SWIMMER_FIELDS, "real_time_factor"], timeout)
    if values is None or values.get("fluid") is None:
        return None, None
    rtf = values.pop("real_time_factor", None)
    custom = {f"sim_node.{k}": ("nan" if v is None else str(v)) for k, v in values.items()}
    try:
        return SwimmerParams.from_custom_data(custom), rtf
    except ValueError as exc:
        print(f"warning: sim_node's parameters: {exc}", file=sys.stderr)
        return None, rtf
