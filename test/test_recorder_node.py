"""The recorder node as a subprocess: what it records equals what was published.

Each test starts ``recorder`` (isolated ROS domain from conftest), publishes with its own rclpy
publishers, waits (bounded) until the recorder's flushed chunks hold the messages, then stops it
with SIGINT, SIGTERM or SIGKILL and reads the bag back with rosbags (directory and bare .mcap),
the ``mcap`` reader with the ``mcap_ros2`` decoder, and the project's reader.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from conftest import wait_for
from test_recording import assert_same

from swimmer_sim.recording.metadata import lost_key
from swimmer_sim.recording.reader import open_bag
from swimmer_sim.recording.repair import repair_bag

pytestmark = pytest.mark.ros

RECORDER = Path(sys.prefix) / "bin" / "recorder"
NS = "/swimmer1"


def start_recorder(tmp_path, ros_env, *params, namespace=NS):
    bag = tmp_path / "bag"
    log = open(tmp_path / "recorder.log", "w")  # noqa: SIM115 - closed by stop_recorder
    cmd = [str(RECORDER), "--ros-args", "-r", f"__ns:={namespace}",
           "-p", f"output:={bag}", "-p", "flush_period:=0.2", "-p", "discovery_period:=0.1"]
    for p in params:
        cmd += ["-p", p]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=log, stderr=subprocess.STDOUT)
    proc.log_file = log
    proc.bag = bag
    return proc


def stop_recorder(proc, sig, timeout=30.0):
    proc.send_signal(sig)
    try:
        code = proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        proc.log_file.close()
    return code


def log_text(proc) -> str:
    if not proc.log_file.closed:
        proc.log_file.flush()
    return Path(proc.log_file.name).read_text()


def recorded_counts(bag_dir: Path) -> dict[str, int]:
    """Per-topic counts of the messages in the flushed chunks (works on a live file)."""
    if not any(bag_dir.glob("*.mcap")):
        return {}
    with open_bag(bag_dir) as bag:
        return {name: t.message_count for name, t in bag.topics.items()}


def wait_recorded(proc, expected: dict[str, int], timeout=30.0):
    def done():
        assert proc.poll() is None, f"recorder exited:\n{log_text(proc)}"
        counts = recorded_counts(proc.bag)
        return all(counts.get(topic, 0) >= n for topic, n in expected.items())

    wait_for(done, timeout, interval=0.1,
             message=f"the recorder to write {expected} (has {recorded_counts(proc.bag)})")


@pytest.fixture
def ros_node(rclpy_context):
    import rclpy

    node = rclpy.create_node("test_publisher", context=rclpy_context)
    try:
        yield node
    finally:
        node.destroy_node()


def reliable(depth=100):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def wait_matched(publishers, proc, status, timeout=30.0):
    """Until the recorder's subscriptions and ``publishers`` are matched, counted on both ends:
    each DDS writer here has a matched subscription, and the recorder's status counts the
    writers of each topic as matched publishers (the graph shows both sides before either)."""
    def matched():
        assert proc.poll() is None, f"recorder exited:\n{log_text(proc)}"
        return all(p.get_subscription_count() > 0 for p in publishers)

    wait_for(matched, timeout, message="the recorder to subscribe")
    per_topic: dict[str, int] = {}
    for publisher in publishers:
        per_topic[publisher.topic_name] = per_topic.get(publisher.topic_name, 0) + 1
    status.wait_matched(per_topic, timeout, procs=[proc])


def make_messages(i):
    """One message per swimmer topic, distinct per i."""
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    odom = Odometry()
    odom.header.stamp.sec, odom.header.stamp.nanosec = i, 1000 * i
    odom.header.frame_id, odom.child_frame_id = "odom", "base_link"
    odom.pose.pose.position.x = 0.25 * i - 1.0
    odom.twist.twist.linear.x = 1.0 / (i + 3)
    joint = JointState()
    joint.header = odom.header
    joint.name = ["shape"]
    joint.position, joint.velocity, joint.effort = [0.1 * i], [0.2 * i], [-0.3 * i]
    cycle = Vector3Stamped()
    cycle.header.stamp.sec = i
    cycle.vector.x, cycle.vector.y, cycle.vector.z = -0.15 * i, 0.5, -0.3 * i
    return {
        "drive_frequency": Float64(data=0.5 * i),
        "odom": odom,
        "joint_states": joint,
        "cycle": cycle,
        "goal": Float64(data=-2.0 * i),
    }


TOPIC_TYPES = {
    "drive_frequency": "std_msgs/msg/Float64",
    "odom": "nav_msgs/msg/Odometry",
    "joint_states": "sensor_msgs/msg/JointState",
    "cycle": "geometry_msgs/msg/Vector3Stamped",
    "goal": "std_msgs/msg/Float64",
    "steer_status": "std_msgs/msg/String",
}


def publish_run(node, proc, status, n=15, *, sim_time=False):
    """Publish n messages on every swimmer topic (+ /clock); steer_status appears late.

    Returns {full topic name: [published messages]}.
    """
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String

    classes = {"drive_frequency": Float64, "odom": Odometry, "joint_states": JointState,
               "cycle": Vector3Stamped, "goal": Float64}
    pubs = {name: node.create_publisher(cls, f"{NS}/{name}", reliable())
            for name, cls in classes.items()}
    clock_pub = node.create_publisher(Clock, "/clock", reliable())
    wait_matched([*pubs.values(), clock_pub], proc, status)
    published = {f"{NS}/{name}": [] for name in pubs}
    published["/clock"] = []
    clock = Clock()
    clock.clock.sec = 100
    clock_pub.publish(clock)
    published["/clock"].append(clock)
    if sim_time:  # the recorder's clock must have taken the first /clock before the data
        wait_recorded(proc, {"/clock": 1})
    for i in range(n):
        for name, msg in make_messages(i).items():
            pubs[name].publish(msg)
            published[f"{NS}/{name}"].append(msg)
    # a topic that appears after recording started is picked up
    steer = node.create_publisher(String, f"{NS}/steer_status", reliable())
    wait_matched([steer], proc, status)
    published[f"{NS}/steer_status"] = []
    for i in range(5):
        msg = String(data=f"steering {i}")
        steer.publish(msg)
        published[f"{NS}/steer_status"].append(msg)
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 100, 500_000_000
    clock_pub.publish(clock)
    published["/clock"].append(clock)
    wait_recorded(proc, {topic: len(msgs) for topic, msgs in published.items()})
    hashes = {topic: str(node.get_publishers_info_by_topic(topic)[0].topic_type_hash)
              for topic in published}
    return published, hashes


def by_topic(items):
    out: dict[str, list] = {}
    for topic, msg in items:
        out.setdefault(topic, []).append(msg)
    return out


def check_bag(bag_dir: Path, published, hashes):
    """Every reader gets back exactly the published messages, field by field, in order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    expected_counts = {t: len(m) for t, m in published.items()}
    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {t: topics[t]["message_count"] for t in published} == expected_counts
    for topic in published:
        meta = topics[topic]["topic_metadata"]
        assert meta["type_description_hash"] == hashes[topic]
        offered = meta["offered_qos_profiles"]
        assert len(offered) == 1 and offered[0]["reliability"] == "reliable"
        assert offered[0]["durability"] == "volatile"
    assert topics[f"{NS}/steer_status"]["topic_metadata"]["type"] == "std_msgs/msg/String"
    mcap_file = bag_dir / "bag_0.mcap"

    store = get_typestore(Stores.ROS2_JAZZY)
    for target in (bag_dir, mcap_file):
        with AnyReader([target], default_typestore=store) as reader:
            got = by_topic((c.topic, reader.deserialize(raw, c.msgtype))
                           for c, _, raw in reader.messages())
        assert {t: len(m) for t, m in got.items()} == expected_counts, target
        for topic, msgs in published.items():
            for expected, actual in zip(msgs, got[topic], strict=True):
                assert_same(expected, actual, topic)

    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        got = by_topic((m.channel.topic, m.decoded_message)
                       for m in reader.iter_decoded_messages(log_time_order=True))
    for topic, msgs in published.items():
        for expected, actual in zip(msgs, got[topic], strict=True):
            assert_same(expected, actual, topic)

    with open_bag(bag_dir) as bag:
        assert bag.complete
        got = by_topic((m.topic, m.message) for m in bag.messages())
        times = [m.log_time_ns for m in bag.messages(decode=False)]
    assert times == sorted(times)
    for topic, msgs in published.items():
        for expected, actual in zip(msgs, got[topic], strict=True):
            assert_same(expected, actual, topic)
    return times


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_recorder_bag_equals_published(tmp_path, ros_env, ros_node, recorder_status,
                                       validate_bag, sig):
    sim_time = sig == signal.SIGTERM  # also covers use_sim_time for the log times
    proc = start_recorder(tmp_path, ros_env, f"use_sim_time:={str(sim_time).lower()}")
    try:
        published, hashes = publish_run(ros_node, proc, recorder_status(NS), sim_time=sim_time)
    finally:
        code = stop_recorder(proc, sig)
    assert code == 0, log_text(proc)
    times = check_bag(proc.bag, published, hashes)
    if sim_time:
        # stamped by the simulation clock: 100 s (before the last /clock) .. 100.5 s
        assert min(times) >= 100_000_000_000 and max(times) <= 100_500_000_000
    else:
        assert min(times) > 1_000_000_000_000_000_000  # wall clock, ns since the epoch
    assert validate_bag(proc.bag) == {t: len(m) for t, m in published.items()}


def test_recorder_sigkill_keeps_flushed_chunks(tmp_path, ros_env, ros_node, recorder_status,
                                               validate_bag):
    from rosbags.highlevel import AnyReader

    proc = start_recorder(tmp_path, ros_env, "custom_data:=['swimmer.fluid=power']")
    try:
        published, _ = publish_run(ros_node, proc, recorder_status(NS), n=10)
        # more data after everything above was flushed; the kill may cut into it
        late = ros_node.create_publisher(type(published[f"{NS}/goal"][0]), f"{NS}/goal",
                                         reliable())
        for i in range(50):
            msg = type(published[f"{NS}/goal"][0])(data=1000.0 + i)
            late.publish(msg)
            published[f"{NS}/goal"].append(msg)
    finally:
        code = stop_recorder(proc, signal.SIGKILL)
    assert code == -signal.SIGKILL
    assert not (proc.bag / "metadata.yaml").exists()
    first = {topic: (10 if topic.startswith(NS) else 2) for topic in published}
    first[f"{NS}/steer_status"] = 5
    with open_bag(proc.bag) as bag:
        assert not bag.complete
        got = by_topic((m.topic, m.message) for m in bag.messages())
    for topic, msgs in published.items():
        # everything flushed before the kill is read, in order, unchanged
        assert first[topic] <= len(got[topic]) <= len(msgs), topic
        for expected, actual in zip(msgs, got[topic], strict=False):
            assert_same(expected, actual, topic)
    salvaged = sum(len(m) for m in got.values())
    report = repair_bag(proc.bag)
    assert report.repaired and report.message_count == salvaged
    with AnyReader([proc.bag]) as reader:
        assert sum(1 for _ in reader.messages()) == salvaged
    # custom_data survives the kill (an MCAP metadata record written when it was set), with
    # the loss counts of every subscribed topic (stored at each flush; none lost here)
    info = yaml.safe_load((proc.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"] == {"swimmer.fluid": "power",
                                   **{lost_key(topic): "0" for topic in published}}
    assert sum(validate_bag(proc.bag).values()) == salvaged      # the repaired file


def test_recorder_copies_sim_node_parameters(tmp_path, ros_env, rclpy_context, validate_bag):
    import math
    import threading

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from swimmer_sim.analysis.bag_analysis import SwimmerParams

    proc = start_recorder(tmp_path, ros_env)
    sim = rclpy.create_node("sim_node", namespace=NS, context=rclpy_context)
    for name, value in [("fluid", "power"), ("beta", 1.5), ("m1", 0.01), ("eta0", math.nan),
                        ("publish_clock", True)]:
        sim.declare_parameter(name, value)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(sim)
    thread = threading.Thread(target=executor.spin, daemon=True)
    thread.start()
    try:
        wait_for(lambda: f"parameters of {NS}/sim_node" in log_text(proc), 30,
                 interval=0.1, message="the recorder to copy sim_node's parameters")
    finally:
        code = stop_recorder(proc, signal.SIGTERM)
        executor.shutdown(timeout_sec=5)
        thread.join(timeout=10)
        sim.destroy_node()
    assert code == 0, log_text(proc)
    info = yaml.safe_load((proc.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    custom = info["custom_data"]
    assert custom["sim_node.fluid"] == "power" and custom["sim_node.beta"] == "1.5"
    assert custom["sim_node.eta0"] == "nan" and custom["sim_node.publish_clock"] == "true"
    assert SwimmerParams.from_custom_data(custom) == SwimmerParams(fluid="power", beta=1.5,
                                                                   m1=0.01)
    validate_bag(proc.bag)


def test_recorder_counts_under_1khz_load(tmp_path, ros_env, ros_node, recorder_status,
                                         validate_bag):
    """5 s at 1000 msg/s aggregate over the swimmer's topics: every message is recorded."""
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    duration, rate = 5.0, 1000.0
    shares = {f"{NS}/odom": (Odometry, 0.4), f"{NS}/joint_states": (JointState, 0.4),
              "/clock": (Clock, 0.15), f"{NS}/drive_frequency": (Float64, 0.05)}
    proc = start_recorder(tmp_path, ros_env)
    try:
        # depth 100: the keep-last history sim_node gives its state publishers
        pubs = {t: ros_node.create_publisher(cls, t, reliable(depth=100))
                for t, (cls, _) in shares.items()}
        wait_matched(list(pubs.values()), proc, recorder_status(NS))
        msgs = {t: cls() for t, (cls, _) in shares.items()}
        published = dict.fromkeys(shares, 0)
        start = time.monotonic()
        while True:
            elapsed = min(time.monotonic() - start, duration)
            for topic, (_, share) in shares.items():
                for _ in range(int(elapsed * rate * share) - published[topic]):
                    pubs[topic].publish(msgs[topic])
                    published[topic] += 1
            if elapsed >= duration:
                break
            time.sleep(0.001)
        assert sum(published.values()) == int(duration * rate)
        wait_recorded(proc, published, timeout=60.0)
    finally:
        code = stop_recorder(proc, signal.SIGINT)
    assert code == 0, log_text(proc)
    with open_bag(proc.bag) as bag:
        assert bag.complete
        assert {t: bag.topics[t].message_count for t in published} == published
    assert {t: n for t, n in validate_bag(proc.bag).items() if t in published} == published


def test_recorder_adapts_to_a_best_effort_publisher(tmp_path, ros_env, ros_node,
                                                    recorder_status, validate_bag):
    """Subscribed reliable while only a subscriber existed, then re-subscribed best effort."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    proc = start_recorder(tmp_path, ros_env, "topics:=['goal']")
    status = recorder_status(NS)
    topic = f"{NS}/goal"
    ros_node.create_subscription(Float64, topic, lambda _: None, 10)  # the topic exists
    status.wait(lambda: status.values.get(f"{topic}.reliability") == "reliable", 30, [proc],
                "the recorder to subscribe (reliable) to a topic without publishers")
    pub = ros_node.create_publisher(
        Float64, topic, QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    status.wait(lambda: (status.values.get(f"{topic}.reliability") == "best_effort"
                         and status.matched({topic: 1})), 30, [proc],
                "the recorder to re-subscribe best effort, matched with the publisher")
    sent = []

    def recorded_some():
        msg = Float64(data=float(len(sent)))
        pub.publish(msg)  # best effort: delivery is not guaranteed even when matched
        sent.append(msg)
        return recorded_counts(proc.bag).get(topic, 0) >= 5

    try:
        wait_for(recorded_some, 30, interval=0.05, message="best-effort messages recorded")
    finally:
        code = stop_recorder(proc, signal.SIGINT)
    assert code == 0, log_text(proc)
    assert "offers best effort only" in log_text(proc)
    info = yaml.safe_load((proc.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    meta = info["topics_with_message_count"][0]["topic_metadata"]
    assert meta["name"] == topic
    assert [q["reliability"] for q in meta["offered_qos_profiles"]] == ["best_effort"]
    with open_bag(proc.bag) as bag:
        values = [m.message.data for m in bag.messages(topic)]
    assert len(values) >= 5 and values == sorted(values)
    assert set(values) <= {m.data for m in sent}
    assert validate_bag(proc.bag) == {topic: len(values)}


def test_recorder_status_reports_subscriptions_matches_and_counts(tmp_path, ros_env, ros_node,
                                                                   recorder_status,
                                                                   validate_bag):
    """``recorder_status``: the first one (transient local) before any publisher; subscribed,
    typed and matched once a publisher appears; messages counted (at ``status_period``); a
    second publisher matched too, and a destroyed one no longer."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from nav_msgs.msg import Odometry

    proc = start_recorder(tmp_path, ros_env, "topics:=['odom', 'goal']", "status_period:=0.2")
    status = recorder_status(NS)
    odom, goal = f"{NS}/odom", f"{NS}/goal"
    try:
        status.wait(lambda: status.latest is not None, 30, [proc], "the first status")
        first = status.latest
        assert first.name == f"{NS}/recorder"
        assert (first.level, first.message) == (DiagnosticStatus.OK, "recording")
        values = status.values
        assert values["bag"] == str(proc.bag.resolve()) and values["messages"] == "0"
        for topic in (odom, goal):
            assert [values[f"{topic}.{field}"] for field in
                    ("type", "reliability", "publishers", "matched_publishers", "messages",
                     "lost")] == ["", "", "0", "0", "0", "0"]

        publishers = [ros_node.create_publisher(Odometry, odom, reliable())]
        wait_matched(publishers, proc, status)
        values = status.values
        assert values[f"{odom}.type"] == "nav_msgs/msg/Odometry"
        assert values[f"{odom}.reliability"] == "reliable"
        assert values[f"{odom}.publishers"] == "1" and values[f"{goal}.type"] == ""
        for _ in range(7):
            publishers[0].publish(Odometry())
        status.wait_recorded({odom: 7}, 30, [proc])
        assert status.values["messages"] == "7" and status.latest.message == "recording"

        publishers.append(ros_node.create_publisher(Odometry, odom, reliable()))
        wait_matched(publishers, proc, status)
        assert status.count(odom, "matched_publishers") == 2
        ros_node.destroy_publisher(publishers.pop())
        status.wait(lambda: (status.count(odom, "matched_publishers") == 1
                             and status.count(odom, "publishers") == 1), 30, [proc],
                    "the recorder to drop the destroyed publisher")
        assert status.latest.level == DiagnosticStatus.OK
    finally:
        code = stop_recorder(proc, signal.SIGINT)
    assert code == 0, log_text(proc)
    assert validate_bag(proc.bag) == {odom: 7}


def test_recorder_status_levels(tmp_path, rclpy_context, monkeypatch):
    """WARN (``matching``) between subscribing and the matched event, OK once matched, ERROR
    (``error``, with the reason) for a topic whose type cannot be loaded."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from swimmer_sim.nodes import recorder as recorder_module

    recorder = recorder_module.Recorder(context=rclpy_context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "bag")),
        Parameter("topics", value=["/level_a", "/level_b"])])
    other = rclpy.create_node("level_publisher", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(recorder)
    try:
        assert recorder.status().level == DiagnosticStatus.OK
        other.create_publisher(Float64, "/level_a", reliable())
        wait_for(lambda: recorder.count_publishers("/level_a") == 1, 10.0,
                 message="the publisher in the graph")
        recorder.discover()                   # subscribes; the matched event is not taken yet
        status = recorder.status()
        assert (status.level, status.message) == (DiagnosticStatus.WARN, "matching")
        wait_for(lambda: recorder.status().level == DiagnosticStatus.OK, 10.0,
                 spin=lambda t: executor.spin_once(timeout_sec=t), message="the match")

        real = recorder_module.message_class

        def missing(type_name):
            if type_name == "std_msgs/msg/String":
                raise ImportError("no module named std_msgs (pretend)")
            return real(type_name)

        monkeypatch.setattr(recorder_module, "message_class", missing)
        from std_msgs.msg import String

        other.create_publisher(String, "/level_b", reliable())
        wait_for(lambda: recorder.count_publishers("/level_b") == 1, 10.0,
                 message="the second publisher in the graph")
        recorder.discover()
        status = recorder.status()
        values = {kv.key: kv.value for kv in status.values}
        assert (status.level, status.message) == (DiagnosticStatus.ERROR, "error")
        assert "pretend" in values["/level_b.error"] and values["/level_b.type"] == ""
    finally:
        executor.shutdown(timeout_sec=1.0)
        recorder.close_bag()
        recorder.destroy_node()
        other.destroy_node()
