"""ROS glue of pacing a simulation node on a recorder's ``recorder_progress``.

The credit logic is :class:`~swimmer_sim.recording.pacing.RecorderPacer` (ROS-free); this module
declares nothing itself but gives the parameter specs (:data:`PACE_PARAMETERS`), subscribes to
the progress topic, checks both ends of the matches while syncing, runs a watchdog timer so
that a dead recorder is noticed while the node's own timer is stopped, and logs the changes of
state. Used by sim_node and fleet_sim_node.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping

from ..config import ParamSpec
from ..recording.pacing import FREE, PACED, SYNCING, RecorderPacer

__all__ = ["PACE_PARAMETERS", "RecorderPacing"]

#: The writers' keep-last depth of the state topics: the window must stay below it.
STATE_DEPTH = 100

PACE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("pace_on", "", "Progress topic of the recorder to pace on (recorder_progress); "
              "empty = no pacing. Start-up only", kind=str),
    ParamSpec("pace_window", 50.0, "Messages per topic the node may publish ahead of what the "
              "recorder has recorded (below the writers' depth 100)", unit="messages",
              range=(1.0, STATE_DEPTH - 1.0)),
    ParamSpec("pace_timeout", 2.0, "Wall seconds without recorder progress while waiting "
              "before a warning and free running", unit="s", range=(0.01, 3600.0)),
)


def _key_count(values: Mapping[str, str], key: str) -> int:
    try:
        return int(values.get(key) or 0)
    except ValueError:
        return 0


class RecorderPacing:
    """Pacing of ``node`` on the progress topic ``topic``.

    Parameters
    ----------
    node : the rclpy Node.
    topic : the progress topic (``pace_on``; relative names resolve in the node's namespace).
    publishers : callable returning {absolute topic name: publisher} of what the node
        publishes now (a topic without its publisher, e.g. /clock switched off, is not
        checked while syncing).
    window, timeout : :class:`RecorderPacer`'s.
    resume : called when publishing may go on after a wait (credit came back or the pacer
        went free): the node restarts its timer.
    """

    def __init__(self, node, topic: str, publishers: Callable[[], Mapping[str, object]],
                 window: float, timeout: float, resume: Callable[[], None]):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        self.node = node
        self._publishers = publishers
        self._resume = resume
        self.pacer = RecorderPacer(publishers().keys(), int(window), float(timeout),
                                   time.monotonic())
        self._per_sample: dict[str, int] = {}
        self.waiting = False            # the node stopped its timer for want of credit
        self.waits = 0                  # times it did
        self.topic = node.resolve_topic_name(topic)
        self._sub = node.create_subscription(
            DiagnosticStatus, self.topic, self._on_progress,
            QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE))
        self._watchdog = node.create_timer(min(0.1, float(timeout) / 4), self._on_watchdog,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.on_state: Callable[[str], None] = lambda state: None
        node.get_logger().info(f"pacing on {self.topic}: at most {int(window)} messages per "
                               f"topic ahead of the recorder, timeout {timeout:g} s")

    @property
    def state(self) -> str:
        return self.pacer.state

    def set_window(self, window: float) -> None:
        self.pacer.window = int(window)
        self._check_resume()

    def set_timeout(self, timeout: float) -> None:
        self.pacer.timeout = float(timeout)

    # ------------------------------------------------------------------ the node's side
    def credit(self, per_sample: Mapping[str, int]) -> int | None:
        """Samples the node may publish now (None: no limit); 0 means it must stop its timer
        (:attr:`waiting` is then set, and ``resume`` is called when it may go on)."""
        self._per_sample = dict(per_sample)
        credit = self._credit()
        if credit == 0 and not self.waiting:
            self.waiting = True
            self.waits += 1
        return credit

    def _credit(self) -> int | None:
        state = self.pacer.state
        credit = self.pacer.credit(time.monotonic(), self._per_sample)
        if self.pacer.state != state:
            self._changed()
        return credit

    def note_published(self, counts: Mapping[str, int]) -> None:
        self.pacer.note_published(counts)

    # ------------------------------------------------------------------ the recorder's side
    def _on_progress(self, msg):
        values = {kv.key: kv.value for kv in msg.values}
        recorded = {key[:-len(".messages")]: _key_count(values, key) for key in values
                    if key.endswith(".messages")}
        ready = False
        if self.pacer.state != PACED:
            ready = self._matched(msg.name, values, recorded)
        if self.pacer.on_progress(msg.name, recorded, ready, time.monotonic()) is not None:
            self._changed()
        self._check_resume()

    def _matched(self, recorder: str, values, recorded) -> bool:
        """Both ends of every match of the node's topics that the recorder records: its reader
        matched with a writer (its count), and our writer matched with every subscription the
        graph lists, the recorder's among them (get_subscription_count is the DDS count)."""
        namespace, _, name = recorder.rpartition("/")
        namespace = namespace or "/"
        for topic, publisher in self._publishers().items():
            if topic not in recorded:
                continue
            if _key_count(values, f"{topic}.matched_publishers") < 1:
                return False
            subscriptions = self.node.get_subscriptions_info_by_topic(topic)
            if not any(s.node_name == name and s.node_namespace == namespace
                       for s in subscriptions):
                return False
            if publisher.get_subscription_count() < len(subscriptions):
                return False
        return True

    def _on_watchdog(self):
        self._check_resume()      # a dead recorder sends nothing: the timeout is noticed here

    def _check_resume(self):
        if self.waiting and self._credit() != 0:
            self.waiting = False
            self._resume()

    def _changed(self):
        pacer, logger = self.pacer, self.node.get_logger()
        if pacer.state == FREE:
            logger.warning(f"pacing on {self.topic}: {pacer.reason}; running freely (messages "
                           f"may be lost for the bag) until progress comes again")
        elif pacer.state == PACED:
            logger.info(f"pacing on {self.topic}: {pacer.reason}")
        elif pacer.state == SYNCING:
            logger.info(f"pacing on {self.topic}: waiting for {pacer.reason} to record")
        self.on_state(pacer.state)
