"""Publishers of the wrong message type on a node's topics, found in the ROS graph.

A publisher of another type on a topic a node subscribes (say std_msgs/String on ``goal``)
delivers nothing on Fast DDS (the types do not match, so the endpoints never match), and no
incompatible-type event fires for it: the node would simply never hear from it. The ROS graph
does list it, with its type, so :class:`WrongTypeWatch` looks there periodically and warns once
per offending publisher, naming its node and type (again if it goes and comes back).

One call per node: ``WrongTypeWatch(node, "goal", Float64)``, more topics with :meth:`add`.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["WrongTypeWatch", "WrongTypePublisher", "type_name"]

#: The graph's node name of an endpoint whose participant's node list has not arrived yet.
_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"


def type_name(msg_type) -> str:
    """The ROS name of a message class (``std_msgs/msg/Float64``), or the string given."""
    if isinstance(msg_type, str):
        return msg_type
    package = msg_type.__module__.split(".")[0]
    return f"{package}/msg/{msg_type.__name__}"


@dataclass(frozen=True)
class WrongTypePublisher:
    """A publisher whose type is not the topic's expected one."""

    topic: str          # resolved topic name
    node: str           # fully qualified node name of the publisher
    type: str           # its message type, e.g. std_msgs/msg/String
    expected: str       # the type the watching node subscribes with

    def describe(self) -> str:
        return f"{self.node} publishes {self.type} on {self.topic} (expected {self.expected})"


class WrongTypeWatch:
    """Checks the publishers of topics against their expected types every ``period_s``.

    Parameters
    ----------
    node : rclpy.node.Node
    topic : str
        A topic name as the node uses it (relative names resolve in its namespace).
    expected_type : message class or str
        The type the node subscribes with (a class, or ``pkg/msg/Name``).
    period_s : float
        s (wall clock, steady) between looks at the graph.

    Attributes
    ----------
    offenders : list of WrongTypePublisher
        The wrong-type publishers seen at the last look (also :meth:`check`'s result).
    """

    def __init__(self, node, topic: str, expected_type, period_s: float = 1.0):
        from rclpy.clock import Clock, ClockType

        self.node = node
        self._expected: dict[str, str] = {}
        self._warned: set[tuple] = set()
        self.offenders: list[WrongTypePublisher] = []
        self.add(topic, expected_type)
        self._timer = node.create_timer(float(period_s), self.check,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def add(self, topic: str, expected_type) -> None:
        """Watch one more topic."""
        self._expected[self.node.resolve_topic_name(topic)] = type_name(expected_type)

    def check(self) -> list[WrongTypePublisher]:
        """Look at the graph now; warns about new offenders, returns all of them."""
        found, keys = [], set()
        for topic, expected in self._expected.items():
            for info in self.node.get_publishers_info_by_topic(topic):
                if info.topic_type == expected or info.node_name == _UNKNOWN_NODE:
                    continue        # (a node not yet discovered in full: at the next look)
                ns = info.node_namespace.rstrip("/")
                offender = WrongTypePublisher(topic, f"{ns}/{info.node_name}", info.topic_type,
                                              expected)
                key = (offender, bytes(info.endpoint_gid))
                keys.add(key)
                found.append(offender)
                if key not in self._warned:
                    self.node.get_logger().warning(
                        f"{offender.describe()}: its messages cannot reach this node")
        self._warned = keys          # a publisher that went away is warned about again
        self.offenders = found
        return found

    def describe(self) -> str:
        """The offenders in one line ('' when none), for a status value."""
        return "; ".join(o.describe() for o in self.offenders)

    def destroy(self) -> None:
        self.node.destroy_timer(self._timer)
