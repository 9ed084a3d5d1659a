"""The recorder under faults: messages lost before it reads them are counted, a SIGKILL loses
at most the last ``flush_period`` of data, and a full disk stops it cleanly (issue 15).

The expectations are independent of the recorder: what this test published (a known integer
sequence, or sim_node's sample times t_k = t_0 + k / publish_rate), and the conservation
published = recorded + counted as lost. Measured numbers are in docs/FAULTS.md.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time

import pytest
import yaml
from conftest import BIN, read_live_bag, wait_for_nodes
from test_recorder_node import NS, log_text, start_recorder, stop_recorder, wait_matched

from swimmer_sim.recording.metadata import lost_counts, lost_key
from swimmer_sim.recording.reader import open_bag
from swimmer_sim.recording.repair import repair_bag

pytestmark = pytest.mark.ros

FLOOD = f"{NS}/flood"
FLUSH_PERIOD = 0.2       # s, what start_recorder gives the recorder


@pytest.fixture
def ros_node(rclpy_context):
    import rclpy

    node = rclpy.create_node("fault_publisher", context=rclpy_context)
    try:
        yield node
    finally:
        node.destroy_node()


def recorded_values(bag_dir) -> list[int]:
    """The Int64 values recorded on FLOOD, in file order (a live or repaired file)."""
    with open_bag(bag_dir) as bag:
        return [m.message.data for m in bag.messages(topics=[FLOOD])]


def live_custom_data(bag_dir) -> dict[str, str]:
    """custom_data as the file being written holds it (its MCAP metadata records)."""
    return read_live_bag(bag_dir, lambda bag: dict(bag.metadata.custom_data), {})


@pytest.mark.parametrize("reliability, stop", [("reliable", signal.SIGINT),
                                               ("best_effort", signal.SIGKILL)],
                         ids=["reliable-SIGINT", "best_effort-SIGKILL"])
def test_recorder_counts_lost_messages(tmp_path, ros_env, ros_node, recorder_status,
                                       validate_bag, reliability, stop):
    """A burst of 10000 messages far faster than the recorder reads, from a depth-1 writer
    history: the reader is told of every message it lost (``message_lost``), so recorded +
    lost = published, in ``recorder_status`` and in the bag; after SIGKILL the counts of the
    last flush survive ``bag-repair``.

    Reliable: the writer's keep-last history drops unacknowledged samples and tells the reader
    (a GAP). Best effort: the reader counts a loss only as a gap between two samples it
    received, so nothing before its first sample or after its last is counted. Single messages
    are therefore published until the recorder has one before the burst (right after matching,
    the first samples can be dropped unseen: 6 of 15 bursts in a stand-alone check), and single
    trailing messages after it until the count balances; the balance counts from the first
    message received, which the bag confirms.
    """
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int64

    burst = 10000
    proc = start_recorder(tmp_path, ros_env, "topics:=['flood']", "status_period:=0.2")
    status = recorder_status(NS)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=(ReliabilityPolicy.RELIABLE if reliability == "reliable"
                                  else ReliabilityPolicy.BEST_EFFORT))
    publisher = ros_node.create_publisher(Int64, FLOOD, qos)
    published = 0
    unseen = 0       # best effort: published before the recorder's first message, uncountable

    def balanced():
        return (status.count(FLOOD, "messages") + status.count(FLOOD, "lost")
                == published - unseen)

    try:
        wait_matched([publisher], proc, status)
        assert status.values[f"{FLOOD}.reliability"] == reliability
        if reliability == "best_effort":
            for _ in range(30):
                publisher.publish(Int64(data=published))
                published += 1
                if settle(status, lambda: status.count(FLOOD, "messages") > 0, 1.0, proc):
                    break
            assert status.count(FLOOD, "messages") == 1, status.describe([FLOOD])
            unseen = published - 1
        for _ in range(burst):
            publisher.publish(Int64(data=published))
            published += 1
        if reliability == "reliable":
            status.wait(balanced, 30.0, [proc], "recorded + lost = published")
        else:
            for _ in range(30):
                if settle(status, balanced, 1.0, proc):
                    break
                publisher.publish(Int64(data=published))
                published += 1
            assert balanced(), (f"{status.describe([FLOOD])}, lost "
                                f"{status.count(FLOOD, 'lost')}, published {published} "
                                f"({unseen} before the first received)")
        recorded, lost = status.count(FLOOD, "messages"), status.count(FLOOD, "lost")
        print(f"measured: {reliability}: published {published} ({unseen} before the first "
              f"received), recorded {recorded}, lost {lost}")
        assert lost > 0, "the burst lost nothing: it no longer tests loss"
        assert "lost" in log_text(proc) and f"of {FLOOD}" in log_text(proc)
        if stop == signal.SIGKILL:
            # the counts reach the file at the next flush
            wait_for_nodes([proc], lambda: live_custom_data(proc.bag).get(lost_key(FLOOD))
                           == str(lost), 10.0, interval=0.05,
                           message=lambda: f"{lost} lost in the file's custom_data "
                                           f"({live_custom_data(proc.bag)})")
    finally:
        code = stop_recorder(proc, stop)
    if stop == signal.SIGKILL:
        assert code == -signal.SIGKILL
        report = repair_bag(proc.bag)
        assert report.repaired
    else:
        assert code == 0, log_text(proc)
    values = recorded_values(proc.bag)
    assert values == sorted(set(values)) and set(values) <= set(range(published))
    if reliability == "best_effort":    # the count starts at the first message received
        assert values[0] == unseen
    with open_bag(proc.bag) as bag:
        assert bag.complete
        assert lost_counts(bag.metadata.custom_data) == {FLOOD: lost}
    if stop == signal.SIGINT:
        assert len(values) == recorded and len(values) + lost == published
    else:
        # the kill may cut the last chunk: never more than was recorded, and the bag still
        # accounts for everything from its first message to its last (recorded or counted lost)
        assert len(values) <= recorded and len(values) + lost >= values[-1] + 1 - unseen
    info = yaml.safe_load((proc.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["custom_data"][lost_key(FLOOD)] == str(lost)
    assert validate_bag(proc.bag) == {FLOOD: len(values)}


@pytest.mark.realtime
def test_recorder_sigkill_loses_at_most_the_last_flush_period(tmp_path, ros_env, ros_node,
                                                               recorder_status, validate_bag):
    """A steady 500 Hz sequence, the recorder SIGKILLed while it runs: the repaired bag holds
    exactly the first k messages published (no gap, no reordering), and those published
    more than ``flush_period`` (+ a delivery margin) before the kill are among them."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int64

    rate, margin = 500.0, 0.1     # Hz; s for delivery and the flush timer's own latency
    proc = start_recorder(tmp_path, ros_env, "topics:=['flood']")
    publisher = ros_node.create_publisher(
        Int64, FLOOD, QoSProfile(history=HistoryPolicy.KEEP_ALL,
                                 reliability=ReliabilityPolicy.RELIABLE))
    sent_at: list[float] = []      # monotonic publish time of value i
    killed_at = None
    try:
        wait_matched([publisher], proc, recorder_status(NS))
        start = time.monotonic()
        while killed_at is None:
            due = int((time.monotonic() - start) * rate)
            while len(sent_at) < due:
                publisher.publish(Int64(data=len(sent_at)))
                sent_at.append(time.monotonic())
            if len(sent_at) >= rate * 1.5:         # 1.5 s into the run, while it records
                proc.send_signal(signal.SIGKILL)
                killed_at = time.monotonic()
            time.sleep(0.001)                      # pacing the 500 Hz, not waiting on a state
    finally:
        code = stop_recorder(proc, signal.SIGKILL)
    assert code == -signal.SIGKILL
    report = repair_bag(proc.bag)
    assert report.repaired
    values = recorded_values(proc.bag)
    assert values == list(range(len(values))), "not a gap-free prefix of what was published"
    first_missing = len(values)
    before = sum(1 for t in sent_at if t < killed_at - FLUSH_PERIOD - margin)
    lost_span = killed_at - sent_at[first_missing] if first_missing < len(sent_at) else 0.0
    print(f"measured: SIGKILL after {len(sent_at)} published, {len(values)} recovered, "
          f"{lost_span:.3f} s lost")
    assert len(values) >= before, (f"{len(values)} recovered, {before} were published more than "
                                   f"{FLUSH_PERIOD + margin} s before the kill")
    assert validate_bag(proc.bag) == {FLOOD: len(values)}


def settle(status, predicate, timeout, proc) -> bool:
    """Whether a status makes ``predicate`` true within ``timeout`` s."""
    end = time.monotonic() + timeout
    status.wait(lambda: predicate() or time.monotonic() > end, timeout + 5.0, [proc])
    return predicate()


def _private_tmpfs_prefix(size: str) -> list[str]:
    """The command prefix that runs a shell in a private mount namespace (a user namespace
    too when not root) where a ``size`` tmpfs can be mounted; fails if this machine has none."""
    if shutil.which("unshare") is None:
        pytest.fail("unshare (util-linux) is needed for the disk-full test", pytrace=False)
    prefix = ["unshare", "-m"] if os.geteuid() == 0 else ["unshare", "-Urm"]
    probe = subprocess.run([*prefix, "sh", "-c", f"mount -t tmpfs -o size={size} tmpfs /mnt"],
                           capture_output=True, text=True, timeout=30)
    assert probe.returncode == 0, (f"cannot mount a tmpfs in a private mount namespace with "
                                   f"{' '.join(prefix)}: {probe.stderr.strip()}")
    return prefix


@pytest.mark.usefixtures("warm_kernels")
def test_recorder_stops_cleanly_on_a_full_disk(tmp_path, ros_env, rclpy_context, start_node,
                                               recorder_status, validate_bag):
    """The bag on a 128 KiB tmpfs (private mount namespace) that sim_node's 200 Hz samples
    fill: the recorder logs one error naming the bag and ENOSPC, says ERROR in its status and
    exits with status 1 (no traceback); sim_node goes on publishing; the bag copied off the
    full disk is repaired into a valid bag whose samples are gap-free, 1 / publish_rate apart.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    rate = 200.0
    prefix = _private_tmpfs_prefix("128k")
    disk, copied = tmp_path / "disk", tmp_path / "copied"
    disk.mkdir()
    copied.mkdir()
    status = recorder_status(NS)
    bag = disk / "bag"
    # The shell copies the bag off the private tmpfs once the recorder has exited: outside
    # the namespace the mount does not exist.
    script = (f"mount -t tmpfs -o size=128k tmpfs {disk} || exit 99; "
              f"{BIN / 'recorder'} --ros-args -r __ns:={NS} -p output:={bag} "
              f"-p flush_period:={FLUSH_PERIOD}; status=$?; cp -r {bag} {copied}/; exit $status")
    recorder = subprocess.Popen([*prefix, "sh", "-c", script], env=ros_env, text=True,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    listener = rclpy.create_node("odom_listener", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(listener)
    try:
        # the status probe is matched (and so gets the last status) before the disk fills
        status.wait(lambda: status.latest is not None, 30.0, [recorder], "the first status")
        sim = start_node("sim_node", "-r", f"__ns:={NS}", "-p", f"publish_rate:={rate}",
                         "-p", "drive_frequency:=2.0")
        status.wait(lambda: recorder.poll() is not None, 60.0, [sim],
                    "the recorder to stop on the full disk")
        output = recorder.stdout.read()
        code = recorder.returncode
        # sim_node goes on: a subscription made now (volatile) gets only later samples
        odom_count = [0]
        listener.create_subscription(Odometry, f"{NS}/odom",
                                     lambda _: odom_count.__setitem__(0, odom_count[0] + 1), 100)
        wait_for_nodes([sim], lambda: odom_count[0] >= rate / 2, 10.0,
                       spin=lambda t: executor.spin_once(timeout_sec=t),
                       message="sim_node's odom after the recorder stopped")
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait(timeout=10)
        recorder.stdout.close()
        executor.shutdown(timeout_sec=1.0)
        listener.destroy_node()
    assert status.latest.level == DiagnosticStatus.ERROR
    assert code == 1, output
    errors = [line for line in output.splitlines() if "[ERROR]" in line]
    assert len(errors) == 1 and f"cannot write the bag {bag}" in errors[0], output
    assert "No space left on device" in errors[0] and "ENOSPC" in errors[0]
    assert "Traceback" not in output, output
    assert status.latest.message == "write error"
    assert status.values["error"] == errors[0].split(": ", 1)[1].removesuffix(
        "; recording stopped")
    sim_code, sim_output = sim.stop()
    assert sim_code == 0, sim_output

    repaired = copied / "bag"
    report = repair_bag(repaired)
    assert report.repaired
    with open_bag(repaired) as salvaged:
        assert salvaged.complete
        stamps = [m.message.header.stamp.sec * 1_000_000_000 + m.message.header.stamp.nanosec
                  for m in salvaged.messages(topics=[f"{NS}/odom"])]
        counts = {name: t.message_count for name, t in salvaged.topics.items()}
    assert len(stamps) > 10
    assert {b - a for a, b in zip(stamps, stamps[1:], strict=False)} == {round(1e9 / rate)}
    print(f"measured: disk full: exit {code}, {sum(counts.values())} messages recovered "
          f"({counts}); {odom_count[0]} odom received from sim_node after the recorder exited")
    assert validate_bag(repaired) == counts


def test_recorder_write_error_is_one_logged_reason_and_an_error_status(tmp_path, rclpy_context,
                                                                        monkeypatch):
    """An I/O error in a flush (EIO here; ENOSPC in the test above): exit_status 1, the bag
    closed without a summary, ERROR / ``write error`` with the path and the errno text."""
    import errno

    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.parameter import Parameter

    from swimmer_sim.nodes.recorder import WRITE_ERROR_STATUS, Recorder

    recorder = Recorder(context=rclpy_context, parameter_overrides=[
        Parameter("output", value=str(tmp_path / "bag")), Parameter("topics", value=["/x"])])
    errors = []
    monkeypatch.setattr(recorder.get_logger(), "error", errors.append, raising=False)
    try:
        assert recorder.exit_status is None

        def failing_flush():
            raise OSError(errno.EIO, os.strerror(errno.EIO))

        monkeypatch.setattr(recorder.writer, "flush", failing_flush)
        recorder.flush()
        recorder.flush()                    # a second failure is not logged again
        assert recorder.exit_status == WRITE_ERROR_STATUS and recorder.writer.closed
        expected = f"cannot write the bag {tmp_path / 'bag'}: Input/output error (EIO)"
        assert errors == [f"{expected}; recording stopped"]
        status = recorder.status()
        assert (status.level, status.message) == (DiagnosticStatus.ERROR, "write error")
        assert {kv.key: kv.value for kv in status.values}["error"] == expected
        assert recorder.close_bag() is None
        assert not (tmp_path / "bag" / "metadata.yaml").exists()
    finally:
        recorder.destroy_node()


def test_run_node_returns_the_exit_status_a_callback_sets():
    """run_node's loop ends when the node sets ``exit_status`` and returns it, after
    ``destroy()`` (the recorder's path after a write error)."""
    import rclpy
    from rclpy.node import Node

    from swimmer_sim.nodes.running import run_node

    class Failing:
        def __init__(self):
            self.node = Node("failing_node")
            self.exit_status = None
            self.destroyed = False
            self.node.create_timer(0.01, self.fail)

        def fail(self):
            self.exit_status = 7

        def destroy(self):
            self.destroyed = True
            self.node.destroy_node()

    built = []
    assert run_node("failing_node", lambda: built.append(Failing()) or built[0], args=[]) == 7
    assert built[0].destroyed and not rclpy.ok()


def test_recorder_refuses_an_existing_bag_with_one_line(tmp_path, start_node):
    """A bag is never overwritten: exit status 2 and one line naming the parameter."""
    (tmp_path / "bag").mkdir()
    proc = start_node("recorder", "-p", f"output:={tmp_path / 'bag'}")
    proc.wait(timeout=60)                  # it exits by itself
    code, output = proc.stop()
    assert code == 2, output
    assert output.strip() == (f"recorder: error: parameter 'output': bag directory "
                              f"{tmp_path / 'bag'} exists already, not overwriting")


def test_messages_queued_at_a_stop_are_recorded(tmp_path, ros_env, ros_node, recorder_status,
                                                validate_bag):
    """A burst that the recorder has acknowledged (it is in its reader's queue) but not yet
    taken when SIGINT arrives is recorded whole: the recorder takes what is queued before it
    closes the bag, as a supervisor stopping the publishers first expects."""
    from rclpy.duration import Duration
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Int64

    burst = 5000
    proc = start_recorder(tmp_path, ros_env, "topics:=['flood']")
    status = recorder_status(NS)
    # a history that holds the whole burst: nothing is lost on the writer's side
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=burst,
                     reliability=ReliabilityPolicy.RELIABLE)
    publisher = ros_node.create_publisher(Int64, FLOOD, qos)
    try:
        wait_matched([publisher], proc, status)
        for value in range(burst):
            publisher.publish(Int64(data=value))
        assert publisher.wait_for_all_acked(Duration(seconds=30.0))
    finally:
        code = stop_recorder(proc, signal.SIGINT)
    assert code == 0, log_text(proc)
    assert recorded_values(proc.bag) == list(range(burst))
    with open_bag(proc.bag) as bag:
        assert lost_counts(bag.metadata.custom_data) == {FLOOD: 0}
    assert validate_bag(proc.bag) == {FLOOD: burst}
