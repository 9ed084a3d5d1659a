"""The drive-frequency publisher of the steering nodes: the command in force reaches late joiners.

The ROS graph lists a subscription before its DDS reader is matched with this writer, and a
volatile message published in between is lost for it: a simulation started after the steering
node has commanded (or whose reader matched a moment after the command) would never get it.
:class:`CommandPublisher` counts the DDS matches of its writer (the publisher's *matched*
event) and, whenever a new subscription matches, publishes the command in force again - so it
reaches the new subscriber (the others get the same value again, which changes nothing: a
repeated frequency request is a no-op). Nothing is re-sent before the first command.
"""

from __future__ import annotations

__all__ = ["CommandPublisher"]


class CommandPublisher:
    """A std_msgs/Float64 command publisher that re-sends the command in force on new matches.

    Parameters
    ----------
    node : rclpy.node.Node
    topic : str
    qos : rclpy.qos.QoSProfile
    on_resend : callable(float), optional
        Called after a re-send (e.g. to log it).

    Attributes
    ----------
    matched : int
        Subscriptions currently matched at the DDS level.
    last : float or None
        The command in force (the last one published), None before the first.
    sent, resent : int
        Commands published, and re-sends among them.
    """

    def __init__(self, node, topic: str, qos, on_resend=None):
        from rclpy.event_handler import PublisherEventCallbacks
        from std_msgs.msg import Float64

        self._Float64 = Float64
        self.matched = 0
        self.last: float | None = None
        self.sent = 0
        self.resent = 0
        self._on_resend = on_resend
        self.publisher = node.create_publisher(
            Float64, topic, qos, event_callbacks=PublisherEventCallbacks(matched=self._matched))

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def publish(self, value: float) -> None:
        """Publish a command; it becomes the command in force."""
        self.last = float(value)
        self.publisher.publish(self._Float64(data=self.last))
        self.sent += 1

    def _matched(self, status):
        grew = status.current_count > self.matched
        self.matched = status.current_count
        if grew and self.last is not None:
            self.publisher.publish(self._Float64(data=self.last))
            self.sent += 1
            self.resent += 1
            if self._on_resend is not None:
                self._on_resend(self.last)

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()

    def destroy(self, node) -> None:
        node.destroy_publisher(self.publisher)
