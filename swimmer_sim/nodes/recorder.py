"""The ``recorder`` node: records topics, as they appear, into a rosbag2-layout MCAP bag.

Run it as ``ros2 run swimmer_sim recorder --ros-args -p output:=bags/run1`` (or
``.venv/bin/recorder``); Ctrl-C or SIGTERM finishes the bag (exit status 0). Its topics,
``recorder_status`` keys and parameters are in docs/ROS_INTERFACE.md; the bag format, the loss
counts it stores and what survives a SIGKILL or a full disk in docs/RECORDING.md.

Subscriptions are ``raw=True``: the CDR bytes are written unchanged by
:class:`~swimmer_sim.recording.writer.BagWriter`, which holds the ROS-free part.
"""

from __future__ import annotations

import errno
import importlib
import json
import sys
import time
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..config import ParameterError
from ..recording.metadata import QosProfile, lost_key
from ..recording.writer import DEFAULT_CHUNK_SIZE, BagWriter, default_bag_path
from .running import run_node

__all__ = ["Recorder", "DEFAULT_TOPICS", "STATUS_TOPIC", "PROGRESS_TOPIC", "main"]

DEFAULT_TOPICS = ["drive_frequency", "odom", "joint_states", "cycle", "goal", "steer_status",
                  "/clock"]

#: The recorder's status topic (relative: in the recorder's namespace).
STATUS_TOPIC = "recorder_status"
#: The recorder's progress topic (relative), what a simulation paces on (sim_node pace_on).
PROGRESS_TOPIC = "recorder_progress"

#: Exit status after a write error (the bag's disk is full, an I/O error).
WRITE_ERROR_STATUS = 1

#: Shortest interval between two warnings about lost messages, s.
LOSS_WARNING_PERIOD = 5.0

#: At a stop, queued messages are still taken until a wait of DRAIN_QUIET s finds nothing, for at
#: most DRAIN_SECONDS s (a publisher may keep publishing).
DRAIN_QUIET, DRAIN_SECONDS = 0.1, 3.0


def _duration_pair(duration) -> tuple[int, int]:
    ns = int(duration.nanoseconds)
    return ns // 1_000_000_000, ns % 1_000_000_000


def qos_record(profile) -> QosProfile:
    """The rosbag2 record of an rclpy QoSProfile (as returned in TopicEndpointInfo)."""
    return QosProfile(
        history=int(profile.history),
        depth=int(profile.depth),
        reliability=int(profile.reliability),
        durability=int(profile.durability),
        deadline=_duration_pair(profile.deadline),
        lifespan=_duration_pair(profile.lifespan),
        liveliness=int(profile.liveliness),
        liveliness_lease_duration=_duration_pair(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def _parameter_text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return json.dumps([v if not isinstance(v, bytes) else v.hex() for v in value])
    if isinstance(value, bytes):
        return value.hex()
    return "" if value is None else str(value)


@dataclass
class _TopicState:
    """What ``recorder_status`` says about one wanted topic."""

    type_name: str = ""
    reliability: str = ""
    publishers: int = 0            # in the ROS graph
    matched_publishers: int = 0    # DDS writers matched with our reader (its matched event)
    lost: int = 0                  # messages the reader was told it lost (message_lost event)
    error: str = ""


@dataclass
class _ParameterSnapshot:
    prefix: str
    list_client: object = None
    get_client: object = None
    pending_since: float | None = None
    done: bool = False


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type``."""
    pkg, namespace, name = type_name.split("/")
    module = importlib.import_module(f"{pkg}.{namespace}")
    return getattr(module, name)


class Recorder(Node):
    """Subscribes raw to the configured topics and writes what arrives to a :class:`BagWriter`."""

    def __init__(self, **kwargs):
        super().__init__("recorder", **kwargs)
        self.declare_parameter(
            "topics", DEFAULT_TOPICS,
            ParameterDescriptor(description="topics to record (relative names resolve in the "
                                            "node namespace)"))
        self.declare_parameter(
            "output", "", ParameterDescriptor(description="bag directory to create; default "
                                                          "bags/rosbag2_<UTC timestamp>"))
        self.declare_parameter(
            "chunk_size", DEFAULT_CHUNK_SIZE,
            ParameterDescriptor(description="MCAP chunk size limit in bytes (> 0)"))
        self.declare_parameter(
            "flush_period", 0.5,
            ParameterDescriptor(description="finish the open chunk at least this often, s (> 0)"))
        self.declare_parameter(
            "compression", "none",
            ParameterDescriptor(description="chunk compression: none, zstd or lz4"))
        self.declare_parameter(
            "discovery_period", 0.2,
            ParameterDescriptor(description="period of the ROS graph check for topics, s (> 0)"))
        self.declare_parameter(
            "custom_data", Parameter.Type.STRING_ARRAY,
            ParameterDescriptor(description="key=value pairs for metadata.yaml custom_data"))
        self.declare_parameter(
            "parameter_nodes", ["sim_node"],
            ParameterDescriptor(description="nodes whose parameters go into custom_data as "
                                            "<node>.<parameter>"))
        self.declare_parameter(
            "status_period", 1.0,
            ParameterDescriptor(description="publish recorder_status at least this often, s "
                                            "(> 0), besides on every change"))
        self.declare_parameter(
            "progress_period", 0.05,
            ParameterDescriptor(description="publish recorder_progress at least this often, s "
                                            "(> 0)"))
        self.declare_parameter(
            "progress_messages", 16,
            ParameterDescriptor(description="publish recorder_progress after this many "
                                            "recorded messages (> 0)"))

        topics = list(self.get_parameter("topics").value or [])
        if not topics:
            raise ParameterError("topics", "no topic to record")
        self.topics = sorted({self.resolve_topic_name(t) for t in topics})
        output = self.get_parameter("output").value or str(default_bag_path())
        chunk_size = int(self.get_parameter("chunk_size").value)
        flush_period = float(self.get_parameter("flush_period").value)
        discovery_period = float(self.get_parameter("discovery_period").value)
        status_period = float(self.get_parameter("status_period").value)
        for name, value in (("chunk_size", chunk_size), ("flush_period", flush_period),
                            ("discovery_period", discovery_period),
                            ("status_period", status_period)):
            if not value > 0:
                raise ParameterError(name, f"must be > 0, got {value}")
        custom = {}
        try:
            items = self.get_parameter("custom_data").value or []
        except ParameterUninitializedException:
            items = []
        for item in items:
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise ParameterError("custom_data", f"expected key=value, got {item!r}")
            custom[key.strip()] = value.strip()

        try:
            self.writer = BagWriter(output, chunk_size=chunk_size,
                                    compression=self.get_parameter("compression").value,
                                    custom_data=custom).open()
        except ValueError as exc:          # the compression name
            raise ParameterError("compression", str(exc)) from None
        except OSError as exc:             # exists already, not writable, disk full
            raise ParameterError("output", str(exc) if exc.strerror is None else
                                 f"cannot create the bag {output}: {exc.strerror}") from None
        #: None while recording; the process exit status once recording cannot go on
        #: (read by :func:`.running.run_node`).
        self.exit_status: int | None = None
        self.write_error = ""
        self._lost_stored: dict[str, int] = {}     # the counts in the bag's custom_data
        # topic: (subscription, reliability, type name, generation of the subscription)
        self._recorded: dict[str, tuple[object, ReliabilityPolicy, str, object]] = {}
        self._parameter_nodes = {self._node_fqn(n): _ParameterSnapshot(n.rsplit("/", 1)[-1])
                                 for n in (self.get_parameter("parameter_nodes").value or [])
                                 if n.strip("/")}
        self._dropped: dict[str, int] = {}
        self._state = {topic: _TopicState() for topic in self.topics}
        self._status_key = None
        self._status_pub = self.create_publisher(
            DiagnosticStatus, STATUS_TOPIC,
            QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._start_progress()
        self.get_logger().info(
            f"recording {', '.join(self.topics)} to {self.writer.path.resolve()}")
        # Steady-clock timers: with use_sim_time the node clock stands still without /clock.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery = self.create_timer(discovery_period, self.discover, clock=steady)
        self._flusher = self.create_timer(flush_period, self.flush, clock=steady)
        self._status_timer = self.create_timer(status_period, self.publish_status, clock=steady)
        self.discover()
        self.publish_status()

    # -- discovery ------------------------------------------------------------------------------

    def _node_fqn(self, name: str) -> str:
        if name.startswith("/"):
            return name
        return f"{self.get_namespace().rstrip('/')}/{name}"

    def discover(self) -> None:
        """Subscribe to wanted topics that appeared; re-adapt reliability to new publishers."""
        if self.writer.closed:
            return
        if any(not snap.done for snap in self._parameter_nodes.values()):
            self._snapshot_parameters()
        graph = dict(self.get_topic_names_and_types())
        for topic in self.topics:
            types = graph.get(topic)
            self._state[topic].publishers = self.count_publishers(topic) if types else 0
            if not types:
                continue
            current = self._recorded.get(topic)
            if current is None:
                if len(types) > 1:
                    self.get_logger().warning(
                        f"topic {topic} has several types {types}; recording {types[0]}")
                self._subscribe(topic, types[0])
            elif current[1] == ReliabilityPolicy.RELIABLE:
                publishers = self.get_publishers_info_by_topic(topic)
                if any(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
                       for p in publishers):
                    self.get_logger().warning(
                        f"a publisher of {topic} offers best effort only: recording it best "
                        "effort (messages of reliable publishers may be dropped)")
                    self.destroy_subscription(current[0])
                    del self._recorded[topic]
                    self._state[topic].matched_publishers = 0
                    self._subscribe(topic, current[2])
        self._status_changed()

    def _subscribe(self, topic: str, type_name: str) -> None:
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            if topic not in self._dropped:
                self.get_logger().error(f"cannot record {topic}: type {type_name}: {exc}")
                self._dropped[topic] = 0
                self._state[topic].error = f"type {type_name}: {exc}"
            return
        publishers = self.get_publishers_info_by_topic(topic)
        offered = [p.qos_profile for p in publishers]
        reliable = all(q.reliability != ReliabilityPolicy.BEST_EFFORT for q in offered)
        latched = bool(offered) and all(
            q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_ALL,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                        else DurabilityPolicy.VOLATILE),
        )

        def callback(data, info, topic=topic, type_name=type_name):
            self._record(topic, type_name, data, info)

        generation = object()     # a matched event of a replaced subscription is stale

        def on_matched(status, topic=topic, generation=generation):
            if self._recorded.get(topic, (None, None, None, None))[3] is generation:
                self._state[topic].matched_publishers = int(status.current_count)
                self._status_changed()

        def on_lost(status, topic=topic):
            # Counted for every subscription of the topic, also a replaced one: each loss is
            # one message the bag will not have.
            self._count_lost(topic, int(status.total_count_change))

        subscription = self.create_subscription(
            cls, topic, callback, qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(matched=on_matched,
                                                       message_lost=on_lost))
        self._recorded[topic] = (subscription, qos.reliability, type_name, generation)
        state = self._state[topic]
        state.type_name = type_name
        state.reliability = ("reliable" if qos.reliability == ReliabilityPolicy.RELIABLE
                             else "best_effort")
        self.get_logger().info(f"subscribed to {topic} [{type_name}]")

    # -- parameters of other nodes --------------------------------------------------------------

    def _snapshot_parameters(self) -> None:
        services = None
        for fqn, snap in self._parameter_nodes.items():
            if snap.done:
                continue
            if snap.list_client is None:
                if services is None:
                    services = {name for name, _ in self.get_service_names_and_types()}
                if f"{fqn}/list_parameters" not in services:
                    continue
                snap.list_client = self.create_client(ListParameters, f"{fqn}/list_parameters")
                snap.get_client = self.create_client(GetParameters, f"{fqn}/get_parameters")
            now = time.monotonic()
            if snap.pending_since is not None and now - snap.pending_since < 5.0:
                continue
            if not (snap.list_client.service_is_ready() and snap.get_client.service_is_ready()):
                continue
            snap.pending_since = now
            future = snap.list_client.call_async(ListParameters.Request())
            future.add_done_callback(lambda f, fqn=fqn: self._on_parameter_names(fqn, f))

    def _on_parameter_names(self, fqn: str, future) -> None:
        result = future.result()
        if result is None or self.writer.closed:
            return
        names = sorted(result.result.names)
        future = self._parameter_nodes[fqn].get_client.call_async(
            GetParameters.Request(names=names))
        future.add_done_callback(
            lambda f, fqn=fqn, names=names: self._on_parameter_values(fqn, names, f))

    def _on_parameter_values(self, fqn: str, names: list[str], future) -> None:
        result = future.result()
        snap = self._parameter_nodes[fqn]
        if result is None or self.writer.closed or snap.done:
            return
        snap.done = True
        try:
            self.writer.update_custom_data({
                f"{snap.prefix}.{name}": _parameter_text(parameter_value_to_python(value))
                for name, value in zip(names, result.values, strict=False)})
        except OSError as exc:
            self._write_failed(exc)
            return
        self.get_logger().info(f"stored {len(names)} parameters of {fqn} in custom_data")

    # -- recording ------------------------------------------------------------------------------

    def _declare(self, topic: str, type_name: str) -> None:
        publishers = [p for p in self.get_publishers_info_by_topic(topic)
                      if p.topic_type == type_name]
        hashes = {str(p.topic_type_hash) for p in publishers}
        hashes.discard("")
        self.writer.add_topic(
            topic, type_name,
            offered_qos_profiles=[qos_record(p.qos_profile) for p in publishers],
            type_description_hash=sorted(hashes)[0] if len(hashes) == 1 else None)

    def _record(self, topic: str, type_name: str, data: bytes, info) -> None:
        if self.writer.closed:
            return
        if topic not in self.writer.topics:
            self._declare(topic, type_name)
        now = self.get_clock().now().nanoseconds
        source = info.get("source_timestamp") if isinstance(info, dict) else None
        sequence = info.get("publication_sequence_number") if isinstance(info, dict) else None
        try:
            self.writer.write(topic, data, now, source, sequence)
        except OSError as exc:
            self._write_failed(exc)
            return
        if self.writer.topics[topic].message_count == 1:
            self._status_changed()
        self._progress_due -= 1
        if self._progress_due <= 0:
            self.publish_progress()

    def flush(self) -> None:
        """Finish the open chunk and store the loss counts if they changed (every
        ``flush_period``): after a SIGKILL both are in the file as of the last flush."""
        if self.writer.closed:
            return
        try:
            self._store_lost()
            self.writer.flush()
        except OSError as exc:
            self._write_failed(exc)

    # -- faults ---------------------------------------------------------------------------------

    def _count_lost(self, topic: str, lost: int) -> None:
        if lost <= 0:
            return
        state = self._state[topic]
        state.lost += lost
        self.get_logger().warning(
            f"lost {lost} message(s) of {topic} ({state.lost} in all): the publisher's "
            "history or the network dropped them before the recorder read them",
            throttle_duration_sec=LOSS_WARNING_PERIOD)
        self._status_changed()

    def _lost_now(self) -> dict[str, str]:
        """custom_data entries of the loss counts of every subscribed topic (0 included: the
        topic was counted)."""
        return {lost_key(topic): str(self._state[topic].lost) for topic in self._recorded
                if self._lost_stored.get(topic) != self._state[topic].lost}

    def _store_lost(self) -> None:
        changed = self._lost_now()
        if changed:
            self.writer.update_custom_data(changed)
            self._lost_stored.update({topic: self._state[topic].lost
                                      for topic in self._recorded})

    def _write_failed(self, exc: OSError) -> None:
        """A write to the bag failed: log it once, say ERROR in the status, stop recording
        and end the process with :data:`WRITE_ERROR_STATUS` (see :func:`.running.run_node`).
        What is in the file already can be recovered with ``swimmer-sim bag-repair``."""
        if self.exit_status is not None:
            return
        code = errno.errorcode.get(exc.errno, str(exc.errno)) if exc.errno else "?"
        self.write_error = (f"cannot write the bag {self.writer.path.resolve()}: "
                            f"{exc.strerror or exc} ({code})")
        self.get_logger().error(f"{self.write_error}; recording stopped")
        self.publish_status()
        self.writer.abort()
        self.exit_status = WRITE_ERROR_STATUS

    # -- status ---------------------------------------------------------------------------------

    def status(self) -> DiagnosticStatus:
        """The current ``recorder_status`` message (see the module notes)."""
        msg = DiagnosticStatus()
        msg.name = self.get_fully_qualified_name()
        values = [("bag", str(self.writer.path.resolve())),
                  ("messages", str(self.writer.message_count))]
        if self.write_error:
            values.append(("error", self.write_error))
        waiting = failed = False
        for topic in self.topics:
            state = self._state[topic]
            info = self.writer.topics.get(topic)
            values += [(f"{topic}.type", state.type_name),
                       (f"{topic}.reliability", state.reliability),
                       (f"{topic}.publishers", str(state.publishers)),
                       (f"{topic}.matched_publishers", str(state.matched_publishers)),
                       (f"{topic}.messages", str(info.message_count if info else 0)),
                       (f"{topic}.lost", str(state.lost))]
            if state.error:
                values.append((f"{topic}.error", state.error))
                failed = True
            elif state.publishers and (not state.type_name
                                       or state.matched_publishers < state.publishers):
                waiting = True
        if self.write_error:
            msg.level, msg.message = DiagnosticStatus.ERROR, "write error"
        elif failed:
            msg.level, msg.message = DiagnosticStatus.ERROR, "error"
        elif waiting:
            msg.level, msg.message = DiagnosticStatus.WARN, "matching"
        else:
            msg.level, msg.message = DiagnosticStatus.OK, "recording"
        msg.values = [KeyValue(key=key, value=value) for key, value in values]
        return msg

    def publish_status(self) -> None:
        """Publish :meth:`status` (while the bag is open)."""
        if self.writer.closed and not self.write_error:
            return
        self._status_pub.publish(self.status())
        self._status_key = self._matching_key()

    def _matching_key(self):
        recorded = self.writer.topics
        return tuple((topic, s.type_name, s.reliability, s.publishers, s.matched_publishers,
                      s.error, topic in recorded and recorded[topic].message_count > 0,
                      s.lost > 0)
                     for topic, s in self._state.items())

    def _status_changed(self) -> None:
        """Publish the status if what it says about subscriptions, matches or whether a topic
        has messages changed; the message counts themselves wait for the timer (they change
        with every message)."""
        if self._status_key != self._matching_key():
            self.publish_status()

    # -- progress -------------------------------------------------------------------------------

    def _start_progress(self) -> None:
        """``recorder_progress``: the recorded count per topic, often enough to pace on."""
        period = float(self.get_parameter("progress_period").value)
        every = int(self.get_parameter("progress_messages").value)
        if not period > 0:
            raise ValueError(f"parameter progress_period: must be > 0, got {period}")
        if every <= 0:
            raise ValueError(f"parameter progress_messages: must be > 0, got {every}")
        self._progress_every = self._progress_due = every
        # Volatile: a pacing simulation needs counts from now on, not an old latched one.
        self._progress_pub = self.create_publisher(
            DiagnosticStatus, PROGRESS_TOPIC,
            QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE))
        self._progress_msg = DiagnosticStatus(name=self.get_fully_qualified_name())
        self._progress_timer = self.create_timer(period, self.publish_progress,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish_progress(self) -> None:
        """Publish ``recorder_progress`` (while the bag is open): ``values`` ``messages`` (in
        all) and per wanted topic ``<topic>.messages`` (recorded) and
        ``<topic>.matched_publishers``, numbers as decimal text."""
        self._progress_due = self._progress_every
        if self.writer.closed:
            return
        recorded = self.writer.topics
        values = [KeyValue(key="messages", value=str(self.writer.message_count))]
        for topic in self.topics:
            info = recorded.get(topic)
            values.append(KeyValue(key=f"{topic}.messages",
                                   value=str(info.message_count if info else 0)))
            values.append(KeyValue(key=f"{topic}.matched_publishers",
                                   value=str(self._state[topic].matched_publishers)))
        msg = self._progress_msg
        msg.values = values
        self._progress_pub.publish(msg)

    def close_bag(self):
        """Finish the bag (summary, statistics, the final loss counts, metadata.yaml); safe to
        call more than once, and a no-op after a write error."""
        if self.writer.closed:
            return None
        try:
            for topic, (_, _, type_name, _) in list(self._recorded.items()):
                if topic not in self.writer.topics:
                    try:
                        self._declare(topic, type_name)
                    except Exception:  # the graph may be gone at shutdown
                        self.writer.add_topic(topic, type_name)
            self._store_lost()
            return self.writer.close()
        except OSError as exc:
            self._write_failed(exc)
            return None

    # -- entry ----------------------------------------------------------------------------------

    @property
    def node(self) -> Node:
        """The rclpy node (itself), for :func:`.running.run_node`."""
        return self

    def finish(self, executor) -> None:
        """Take the messages already delivered to the recorder's readers before the bag is
        closed: after a signal the executor's queue may still hold what publishers sent just
        before (they are stopped first, and a busy recorder runs behind). Done when a wait of
        DRAIN_QUIET s found nothing to do (a timer that ran is not idleness), or after
        DRAIN_SECONDS s (a publisher may keep publishing)."""
        started = time.monotonic()
        while not self.writer.closed and self.exit_status is None:
            if time.monotonic() - started >= DRAIN_SECONDS:
                return
            count, waited = self.writer.message_count, time.monotonic()
            executor.spin_once(timeout_sec=DRAIN_QUIET)
            if (self.writer.message_count == count
                    and time.monotonic() - waited >= 0.9 * DRAIN_QUIET):
                return

    def destroy(self) -> None:
        """Finish the bag, then leave the graph (the last status reaches its subscribers
        first: a supervisor learns of a write error from it)."""
        started = time.monotonic()
        metadata = self.close_bag()
        if metadata is not None:
            print(f"recorder: wrote {self.writer.path} ({metadata.message_count} messages, "
                  f"finished in {time.monotonic() - started:.2f} s)", file=sys.stderr)
        if self.write_error:
            self._status_pub.wait_for_all_acked(Duration(seconds=1.0))
        self.destroy_node()


def main(args=None) -> int:
    """Record until SIGINT, SIGTERM or a write error (see :func:`.running.run_node`).

    Exit status 0, 2 after a bad start-up parameter, 1 after a write error.
    """
    return run_node("recorder", Recorder, args)


if __name__ == "__main__":
    sys.exit(main())
