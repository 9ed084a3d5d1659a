"""Bags written by swimmer_sim.recording: format, read-back by rosbags / mcap, salvage, analysis.

These tests need no ROS graph: messages are serialized with rclpy's serializer (the same CDR
bytes a raw subscription delivers) and written with the BagWriter API.
"""

from __future__ import annotations

import array
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from swimmer_sim.cli import main as cli_main
from swimmer_sim.recording.metadata import (
    BagMetadata,
    QosProfile,
    dump_qos_profiles,
    lost_counts,
    lost_key,
)
from swimmer_sim.recording.reader import open_bag, read_messages, scan_mcap
from swimmer_sim.recording.repair import repair_bag
from swimmer_sim.recording.schemas import DELIMITER, message_definition, type_hash
from swimmer_sim.recording.tables import com_trajectory, cycle_table, frequency_timeline
from swimmer_sim.recording.writer import BagWriter

TYPES = ["std_msgs/msg/Float64", "nav_msgs/msg/Odometry", "sensor_msgs/msg/JointState",
         "geometry_msgs/msg/Vector3Stamped", "rosgraph_msgs/msg/Clock"]


# --- helpers -------------------------------------------------------------------------------------

def assert_same(expected, actual, path="msg"):
    """Field-by-field equality of an rclpy message and a decoded one (any reader's objects)."""
    if hasattr(expected, "get_fields_and_field_types"):
        for name in expected.get_fields_and_field_types():
            assert_same(getattr(expected, name), getattr(actual, name), f"{path}.{name}")
    elif isinstance(expected, list | tuple | array.array | np.ndarray):
        actual = list(actual)
        assert len(actual) == len(expected), f"{path}: length {len(actual)} != {len(expected)}"
        for i, (e, a) in enumerate(zip(expected, actual, strict=True)):
            assert_same(e, a, f"{path}[{i}]")
    elif isinstance(expected, float):
        assert float(actual) == expected or (math.isnan(expected) and math.isnan(actual)), \
            f"{path}: {actual!r} != {expected!r}"
    else:
        assert actual == expected, f"{path}: {actual!r} != {expected!r}"


def sample_messages():
    """(topic, type, message, log_time_ns) for a small run with every swimmer topic type."""
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    out = []
    for i in range(120):
        t = 1_000_000_000 + i * 10_000_000
        sec, nsec = divmod(t, 1_000_000_000)
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = sec, nsec
        out.append(("/clock", "rosgraph_msgs/msg/Clock", clock, t))
        odom = Odometry()
        odom.header.stamp.sec, odom.header.stamp.nanosec = sec, nsec
        odom.header.frame_id, odom.child_frame_id = "odom", "base_link"
        odom.pose.pose.position.x = 0.01 * i - 0.3
        odom.twist.twist.linear.x = -0.125 + 1e-3 * i
        odom.pose.covariance[0] = float(i)
        out.append(("/odom", "nav_msgs/msg/Odometry", odom, t + 1))
        joint = JointState()
        joint.header = odom.header
        joint.name = ["shape"]
        joint.position, joint.velocity, joint.effort = [0.5 * i], [-1.5], [math.pi * i]
        out.append(("/joint_states", "sensor_msgs/msg/JointState", joint, t + 2))
        if i % 40 == 0:
            out.append(("/drive_frequency", "std_msgs/msg/Float64", Float64(data=1.0 + i / 40),
                        t + 3))
        if i % 10 == 9:
            cycle = Vector3Stamped()
            cycle.header.stamp.sec, cycle.header.stamp.nanosec = sec, nsec
            cycle.vector.x, cycle.vector.y, cycle.vector.z = -0.15 * i, 0.1, -1.5
            out.append(("/cycle", "geometry_msgs/msg/Vector3Stamped", cycle, t + 4))
    return out


def write_sample_bag(path, messages=None, **kwargs):
    from rclpy.serialization import serialize_message

    messages = sample_messages() if messages is None else messages
    qos = [QosProfile(history="unknown", reliability="reliable", durability="volatile")]
    with BagWriter(path, **kwargs) as writer:
        for topic, type_name, _, _ in messages:
            writer.add_topic(topic, type_name, offered_qos_profiles=qos)
        writer.add_topic("/goal", "std_msgs/msg/Float64", offered_qos_profiles=qos)  # no data
        for topic, _, msg, t in messages:
            writer.write(topic, serialize_message(msg), t, t + 7)
    return messages


@pytest.fixture(scope="module")
def sample_bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "sample"
    messages = write_sample_bag(path, chunk_size=4096)
    return path, messages


# --- schemas -------------------------------------------------------------------------------------

def _share(type_name, ext=".msg"):
    pkg, ns, name = type_name.split("/")
    return (Path(sys.prefix) / "share" / pkg / ns / f"{name}{ext}").read_text()


def test_schema_is_rosbag2_concatenation_of_msg_files():
    text = message_definition("geometry_msgs/msg/Vector3Stamped").text
    parts = text.split("\n" + DELIMITER)
    assert parts[0] == _share("geometry_msgs/msg/Vector3Stamped")
    headers = [p.split("\n", 1)[0] for p in parts[1:]]
    # sorted dependencies per definition, depth first, each once, no "/msg/" in the headers
    assert headers == ["MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header",
                       "MSG: builtin_interfaces/Time"]
    for part in parts[1:]:
        header, body = part.split("\n", 1)
        pkg, name = header[len("MSG: "):].split("/")
        assert body == _share(f"{pkg}/msg/{name}")
    odom = message_definition("nav_msgs/msg/Odometry")
    assert odom.encoding == "ros2msg"
    assert [line for line in odom.text.splitlines() if line.startswith("MSG: ")] == [
        "MSG: geometry_msgs/PoseWithCovariance", "MSG: geometry_msgs/Pose",
        "MSG: geometry_msgs/Point", "MSG: geometry_msgs/Quaternion",
        "MSG: geometry_msgs/TwistWithCovariance", "MSG: geometry_msgs/Twist",
        "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]


@pytest.mark.parametrize("type_name", TYPES)
def test_schema_carries_every_dependency(type_name):
    """rosbags rebuilds the type from the schema alone and gets the published RIHS01 hash."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(type_name).text, type_name))
    expected = json.loads(_share(type_name, ".json"))["type_hashes"][0]["hash_string"]
    assert type_hash(type_name) == expected
    assert store.hash_rihs01(type_name) == expected
    assert get_typestore(Stores.ROS2_JAZZY).hash_rihs01(type_name) == expected


def test_unknown_type_has_empty_unknown_schema():
    assert message_definition("no_such_pkg/msg/Thing") == ("unknown", "")
    assert type_hash("no_such_pkg/msg/Thing") is None


# --- metadata ------------------------------------------------------------------------------------

def test_metadata_yaml_layout_and_round_trip(sample_bag):
    path, messages = sample_bag
    text = (path / "metadata.yaml").read_text()
    data = yaml.safe_load(text)
    info = data["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time",
                          "message_count", "topics_with_message_count", "compression_format",
                          "compression_mode", "relative_file_paths", "files", "custom_data",
                          "ros_distro"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["relative_file_paths"] == ["sample_0.mcap"]
    assert info["message_count"] == len(messages)
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["topics_with_message_count"]}
    expected = {}
    for topic, *_ in messages:
        expected[topic] = expected.get(topic, 0) + 1
    assert counts == {**expected, "/goal": 0}
    odom = next(t["topic_metadata"] for t in info["topics_with_message_count"]
                if t["topic_metadata"]["name"] == "/odom")
    assert odom["type"] == "nav_msgs/msg/Odometry"
    assert odom["type_description_hash"] == type_hash("nav_msgs/msg/Odometry")
    assert odom["offered_qos_profiles"][0]["reliability"] == "reliable"
    assert odom["offered_qos_profiles"][0]["deadline"] == {"sec": 9223372036,
                                                           "nsec": 854775807}
    assert "    - topic_metadata:\n" in text and "  custom_data: ~\n" in text
    assert BagMetadata.from_yaml(text).to_yaml() == text
    times = [m[3] for m in messages]
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)


def test_qos_channel_metadata_text():
    text = dump_qos_profiles([QosProfile(history=3, reliability=2, durability=1)])
    assert text.splitlines()[:4] == ["- history: unknown", "  depth: 0",
                                     "  reliability: best_effort",
                                     "  durability: transient_local"]
    assert dump_qos_profiles([]) == "[]"


# --- read back -----------------------------------------------------------------------------------

def test_mcap_file_layout(sample_bag):
    from mcap.reader import make_reader

    path, _ = sample_bag
    with open(path / "sample_0.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    assert header.profile == "ros2"
    assert summary.statistics.chunk_count > 1 and summary.chunk_indexes
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["history"] == \
            "unknown"
    stored = BagMetadata.from_yaml(metadata[0].metadata["serialized_metadata"])
    assert metadata[0].name == "rosbag2" and stored.message_count == \
        summary.statistics.message_count


def test_topic_without_messages_has_its_channel_in_the_data_section(tmp_path, validate_bag):
    """A topic declared but never written, after a flush (the recorder's state at close when
    it subscribed to a topic nobody published on): its Schema and Channel records are in the
    data section too, not only in the summary."""
    from mcap.records import Channel, DataEnd, Schema
    from mcap.stream_reader import StreamReader
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    with BagWriter(tmp_path / "bag") as writer:
        writer.add_topic("/drive_frequency", "std_msgs/msg/Float64")
        writer.add_topic("/steer_status", "std_msgs/msg/String")
        writer.write("/drive_frequency", serialize_message(Float64(data=0.5)), 1000)
        writer.flush()
    in_data = []
    with open(tmp_path / "bag" / "bag_0.mcap", "rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, DataEnd):
                break
            if isinstance(record, Schema | Channel):
                in_data.append(record.name if isinstance(record, Schema) else record.topic)
    assert sorted(in_data) == ["/drive_frequency", "/steer_status", "std_msgs/msg/Float64",
                               "std_msgs/msg/String"]
    assert validate_bag(tmp_path / "bag") == {"/drive_frequency": 1, "/steer_status": 0}


@pytest.mark.parametrize("mode", ["directory", "mcap"])
def test_rosbags_anyreader_reads_every_message(sample_bag, mode):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path, messages = sample_bag
    target = path if mode == "directory" else path / "sample_0.mcap"
    with AnyReader([target], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype))
               for c, t, raw in reader.messages()]
        assert {c.topic: c.msgcount for c in reader.connections}["/goal"] == 0
    assert len(got) == len(messages)
    expected = sorted(messages, key=lambda m: m[3])
    for (topic, _, msg, t), (got_topic, got_t, decoded) in zip(expected, got, strict=True):
        assert (got_topic, got_t) == (topic, t)
        assert_same(msg, decoded)


def test_mcap_ros2_decoder_reads_every_message(sample_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path, messages = sample_bag
    with open(path / "sample_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        got = list(reader.iter_decoded_messages(log_time_order=True))
    expected = sorted(messages, key=lambda m: m[3])
    assert len(got) == len(expected)
    for (topic, type_name, msg, t), item in zip(expected, got, strict=True):
        assert item.channel.topic == topic and item.schema.name == type_name
        assert item.message.log_time == t and item.message.publish_time == t + 7
        assert_same(msg, item.decoded_message)


def test_project_reader_by_topic_in_log_time_order(sample_bag):
    path, messages = sample_bag
    with open_bag(path) as bag:
        assert bag.complete and bag.message_count == len(messages)
        assert bag.topics["/odom"].type == "nav_msgs/msg/Odometry"
        odom = list(bag.messages("/odom"))
    expected = [m for m in messages if m[0] == "/odom"]
    assert [m.log_time_ns for m in odom] == [m[3] for m in expected]
    for m, (_, _, msg, _) in zip(odom, expected, strict=True):
        assert_same(msg, m.message)
    both = list(read_messages(path / "sample_0.mcap", ["/cycle", "/drive_frequency"]))
    assert [m.log_time_ns for m in both] == sorted(m.log_time_ns for m in both)
    assert {m.topic for m in both} == {"/cycle", "/drive_frequency"}


# --- salvage and repair --------------------------------------------------------------------------

def _truncated_copy(tmp_path, cut):
    """A bag written with flushes, copied as it was on disk mid-recording, ``cut`` bytes short."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    src = tmp_path / "live"
    writer = BagWriter(src, chunk_size=1 << 20).open()
    writer.add_topic("/goal", "std_msgs/msg/Float64")
    for i in range(300):
        writer.write("/goal", serialize_message(Float64(data=float(i))), 1000 * i)
        if i % 50 == 49:
            writer.flush()  # what the recorder's flush timer does
    dst = tmp_path / "killed"
    dst.mkdir()
    data = writer.mcap_path.read_bytes()  # no summary yet: the state a SIGKILL leaves
    (dst / "killed_0.mcap").write_bytes(data[:len(data) - cut])
    writer.close()
    return dst


@pytest.mark.parametrize(("cut", "expected"), [
    (0, 300),     # killed right after a flush
    (1, 300),     # killed while writing the message index after the last chunk
    (1500, 250),  # killed while writing the last chunk: the chunks before it are read
])
def test_truncated_bag_reads_complete_chunks_and_repairs(tmp_path, validate_bag, cut, expected):
    from rosbags.highlevel import AnyReader

    bag_dir = _truncated_copy(tmp_path, cut)
    with open_bag(bag_dir) as bag:
        assert not bag.complete
        values = [m.message.data for m in bag.messages()]
    assert values == [float(i) for i in range(expected)]
    report = repair_bag(bag_dir)
    assert report.repaired and report.metadata_written and report.message_count == expected
    assert (bag_dir / "killed_0.mcap.truncated").is_file()
    with open_bag(bag_dir) as bag:
        assert bag.complete and bag.message_count == expected
    with AnyReader([bag_dir]) as reader:
        assert sum(1 for _ in reader.messages()) == expected
    assert scan_mcap(bag_dir / "killed_0.mcap").complete
    again = repair_bag(bag_dir)
    assert not again.repaired
    assert validate_bag(bag_dir) == {"/goal": expected}


def test_cli_bag_info_and_bag_repair(tmp_path, sample_bag, capsys):
    path, messages = sample_bag
    assert cli_main(["bag-info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "Storage id:        mcap" in out
    assert f"Messages:          {len(messages)}" in out
    assert "Topic: /odom | Type: nav_msgs/msg/Odometry | Count: 120 | " \
           "Serialization Format: cdr" in out
    assert "Duration:          1.190000004s" in out
    killed = _truncated_copy(tmp_path, 1500)
    assert cli_main(["bag-info", str(killed)]) == 0
    assert "INCOMPLETE" in capsys.readouterr().out
    assert cli_main(["bag-repair", str(killed)]) == 0
    assert "repaired, 250 messages salvaged" in capsys.readouterr().out
    assert cli_main(["bag-info", str(tmp_path / "missing")]) == 2
    assert "argument BAG" in capsys.readouterr().err


def test_lost_counts_are_the_topic_keys_of_custom_data():
    custom = {"/a/odom.lost": "3", "/clock.lost": " 0 ", "sim_node.lost": "5",
              "/b.lost": "many", "/c.lost": "-1", "/d": "7"}
    assert lost_counts(custom) == {"/a/odom": 3, "/clock": 0}
    assert lost_key("/a/odom") == "/a/odom.lost"


def test_loss_counts_survive_a_kill_and_show_in_bag_info(tmp_path, capsys, validate_bag):
    """The counts the recorder stores with update_custom_data (an MCAP metadata record) are in
    the file cut after the last flush, and bag-repair puts them into metadata.yaml."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    writer = BagWriter(tmp_path / "live", custom_data={"swimmer.fluid": "power"}).open()
    writer.add_topic("/goal", "std_msgs/msg/Float64")
    writer.add_topic("/odom", "std_msgs/msg/Float64")
    for i in range(20):
        writer.write("/goal", serialize_message(Float64(data=float(i))), 1000 * i)
    writer.update_custom_data({lost_key("/goal"): "4", lost_key("/odom"): "0"})
    writer.flush()
    data = writer.mcap_path.read_bytes()
    writer.abort()          # what a write error leaves: no summary, no metadata.yaml
    assert not (writer.path / "metadata.yaml").exists()
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed_0.mcap").write_bytes(data)
    assert repair_bag(killed).message_count == 20
    info = yaml.safe_load((killed / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"] == {"swimmer.fluid": "power", "/goal.lost": "4",
                                   "/odom.lost": "0"}
    assert cli_main(["bag-info", str(killed)]) == 0
    out = capsys.readouterr().out
    assert "Lost messages:     4 (/goal: 4)" in out
    assert "Custom data:       swimmer.fluid=power\n" in out + "\n"
    assert validate_bag(killed) == {"/goal": 20}


# --- tables and analysis -------------------------------------------------------------------------

def test_tables_from_sample_bag(sample_bag):
    path, messages = sample_bag
    with open_bag(path) as bag:
        timeline = frequency_timeline(bag)
        traj = com_trajectory(bag)
        cycles = cycle_table(bag)
    assert timeline["frequency"].tolist() == [1.0, 2.0, 3.0]
    # log time t + 3 ns maps through /clock (log t -> clock t) to sim time t + 3 ns
    np.testing.assert_allclose(timeline["t"], [1.0, 1.4, 1.8], atol=1e-8)
    odom = [m[2] for m in messages if m[0] == "/odom"]
    np.testing.assert_array_equal(traj["x"], [o.pose.pose.position.x for o in odom])
    np.testing.assert_array_equal(traj["v"], [o.twist.twist.linear.x for o in odom])
    assert traj["t"][0] == 1.0
    assert len(cycles) == 12
    np.testing.assert_allclose(cycles["frequency"], 10.0)
    assert cycles["displacement"][0] == -0.15 * 9 and cycles["end_velocity"][0] == -1.5
    np.testing.assert_allclose(cycles["mean_speed"], cycles["displacement"] / 0.1, rtol=1e-15)


def _analysis_bag(path, params):
    """A synthetic run that moves exactly as the offline steady state predicts."""
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    msgs, t, x = [], 0.0, 0.0
    plan = [(1.0, 3), (2.0, 4)]
    for f, n in plan:
        msgs.append(("/drive_frequency", "std_msgs/msg/Float64", Float64(data=f),
                     int(t * 1e9)))
        d = params.predicted_displacement(f)
        for _ in range(n):
            for k in range(5):
                tk = t + k / (5 * f)
                ns = round(tk * 1e9)
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = divmod(ns, 1_000_000_000)
                msgs.append(("/clock", "rosgraph_msgs/msg/Clock", clock, ns))
                odom = Odometry()
                odom.header.stamp = clock.clock
                odom.pose.pose.position.x = x + d * k / 5
                msgs.append(("/odom", "nav_msgs/msg/Odometry", odom, ns + 1))
            cycle = Vector3Stamped()
            cycle.header.stamp.sec, cycle.header.stamp.nanosec = divmod(round(t * 1e9),
                                                                        1_000_000_000)
            cycle.vector.x, cycle.vector.y, cycle.vector.z = d, 1 / f, d * f
            t += 1 / f
            x += d
            msgs.append(("/cycle", "geometry_msgs/msg/Vector3Stamped", cycle, round(t * 1e9)))
    write_sample_bag(path, sorted(msgs, key=lambda m: m[3]),
                     custom_data={"swimmer.fluid": "power", "swimmer.beta": "1.5",
                                  "swimmer.m1": "0.01", lost_key("/odom"): "2",
                                  lost_key("/clock"): "0"})


def test_analyze_cli_table_and_figure(tmp_path, capsys):
    from swimmer_sim.analysis.bag_analysis import SwimmerParams, analyze_bag

    params = SwimmerParams(fluid="power", beta=1.5, m1=0.01)
    bag = tmp_path / "run"
    _analysis_bag(bag, params)
    analysis = analyze_bag(bag)  # parameters from the bag's custom_data
    assert analysis.params == params
    table = analysis.table()
    assert len(table) == 7
    np.testing.assert_allclose(table["frequency"], [1, 1, 1, 2, 2, 2, 2])
    np.testing.assert_allclose(table["displacement"], table["predicted"], rtol=1e-12)
    assert 0.1 < table["predicted"][0] < table["predicted"][-1]
    figure = tmp_path / "run.png"
    csv = tmp_path / "run.csv"
    assert cli_main(["analyze", str(bag), "--plot", str(figure), "--csv", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "swimmer: power, beta 1.5, m1 = 0.01 kg" in out and "cycles: 7" in out
    assert analysis.lost == {"/clock": 0, "/odom": 2}
    assert "messages lost by the recorder: 2 (/odom: 2)" in out
    rows = [line for line in out.splitlines() if line.strip().split(" ")[0].isdigit()]
    assert len(rows) == 7
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert csv.read_text().splitlines()[0] == ("start,frequency,period,displacement,mean_speed,"
                                               "end_velocity,predicted")
    assert np.loadtxt(csv, delimiter=",", skiprows=1).shape == (7, 7)
    # options override the bag's custom_data
    assert cli_main(["analyze", str(bag), "--m1", "0.02", "--no-predict"]) == 0
    assert "m1 = 0.02 kg" in capsys.readouterr().out
    assert cli_main(["analyze", str(bag), "--fluid", "newtonian", "--no-predict"]) == 0
    assert "swimmer: newtonian, m1 = 0.01 kg" in capsys.readouterr().out
    assert cli_main(["analyze", str(bag), "--beta", "0.5", "--fluid", "synovial"]) == 2
    assert "--beta" in capsys.readouterr().err


# --- the project's MCAP checker (Foxglove's readers, test/mcap_check) ----------------------------

@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_mcap_checker_accepts_the_writers_bags(tmp_path, validate_bag, compression):
    messages = write_sample_bag(tmp_path / "bag", chunk_size=4096, compression=compression)
    counts = validate_bag(tmp_path / "bag")
    expected: dict[str, int] = {"/goal": 0}
    for topic, *_ in messages:
        expected[topic] = expected.get(topic, 0) + 1
    assert counts == expected


def test_mcap_checker_without_node_fails_under_ci_and_skips_otherwise(monkeypatch):
    """No node/npm on the PATH: under CI=true the bag checks fail, saying how to install them;
    elsewhere they skip, with that reason alone."""
    import conftest

    monkeypatch.setattr(conftest.shutil, "which", lambda name: None)
    checker = conftest.McapChecker()
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match=r"CI=true: .*apt-get install nodejs npm"):
        checker.check([])
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception) as skipped:
        checker.check([])
    assert skipped.value.msg == f"node or npm not found: {conftest.NODE_MISSING}"


def _broken(data: bytes, how: str) -> bytes:
    """``data`` (a complete sample bag) damaged in one way."""
    out = bytearray(data)
    if how == "truncated":
        return data[:len(data) // 2]
    if how == "chunk_byte":
        out[len(out) // 3] ^= 0x40            # inside a chunk's records
    elif how == "summary_byte":
        out[-200] ^= 0x01                     # inside the summary section
    elif how == "trailing_byte":
        out += b"\0"
    return bytes(out)


@pytest.mark.parametrize(("how", "problem"), [
    ("truncated", "incomplete"),
    ("chunk_byte", "CRC"),
    ("summary_byte", "summary CRC"),
    ("trailing_byte", "remaining after MCAP footer"),
])
def test_mcap_checker_rejects_a_damaged_file(tmp_path, mcap_checker, how, problem):
    write_sample_bag(tmp_path / "bag", chunk_size=4096)
    damaged = tmp_path / "damaged_0.mcap"
    damaged.write_bytes(_broken((tmp_path / "bag" / "bag_0.mcap").read_bytes(), how))
    with pytest.raises(AssertionError, match=problem):
        mcap_checker.check([damaged])


@pytest.mark.parametrize(("change", "problem"), [
    ({"serialization_format": "json"}, 'message encoding "json", not "cdr"'),
    ({"definition": ("ros2msg", "float64 data\nnot a field line")}, "does not parse"),
    ({"definition": ("ros2msg", "uint8 data")}, "decodes from 5 of its 12 bytes"),
])
def test_mcap_checker_rejects_what_foxglove_cannot_decode(tmp_path, mcap_checker, change,
                                                          problem):
    """A wrong message encoding, a schema that does not parse, a schema shorter than the
    payload (Float64 messages declared as uint8)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    with BagWriter(tmp_path / "bag") as writer:
        writer.add_topic("/goal", "std_msgs/msg/Float64", **change)
        writer.write("/goal", serialize_message(Float64(data=1.5)), 1000)
    with pytest.raises(AssertionError, match=problem):
        mcap_checker.check(sorted((tmp_path / "bag").glob("*.mcap")))


def test_reading_and_analysis_do_not_import_rclpy():
    code = ("import sys; import swimmer_sim.recording, swimmer_sim.recording.tables, "
            "swimmer_sim.analysis.bag_analysis, swimmer_sim.commands.analyze, "
            "swimmer_sim.commands.bag_info, swimmer_sim.commands.bag_repair; "
            "sys.exit(int('rclpy' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
