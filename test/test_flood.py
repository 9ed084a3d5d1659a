"""A command flood (issue 15, item 3e): ~10 kHz on ``drive_frequency`` and on ``goal`` for 10 s
with sim_node, steer_node and the recorder running.

The flood (:mod:`flood_publisher`, a subprocess) sends what a runaway client would: the
frequency in force again and again (valid, a no-op for sim_node), and goals alternating a
valid repeated one (the goal in force: a no-op) and an infinite one (refused, a throttled
warning). Expected:

* no node exits; the flood reaches at least :data:`MIN_FLOOD_RATE` per topic;
* sim_node's odom rate, counted by this process over wall time, holds within
  :data:`RATE_TOLERANCE` of its rate before the flood (at 200 samples per wall second the
  windows hold >= 600 samples, so timer jitter is ~1 %; a simulation starved by its command
  callbacks would fall behind by far more);
* sim_node's and steer_node's resident memory (VmRSS) after the flood is within
  :data:`RSS_GROWTH` of what it was after a warm-up, before it (repeated commands keep
  nothing; the recorder's is printed);
* steer_node applied and logged the goal once, and its refusals are throttled: at most one
  warning per 5 s.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from conftest import START_TIMEOUT, wait_for_nodes
from test_steer_node import MAX_FREQUENCY, SYNOVIAL

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures("warm_kernels")]

FLOOD = Path(__file__).resolve().parent / "flood_publisher.py"
FLOOD_SECONDS = 10.0
FLOOD_RATE = 10_000.0          # Hz asked for, per topic
MIN_FLOOD_RATE = 5_000.0       # Hz reached per topic, at least (one Python publisher)
PUBLISH_RATE = 200.0           # sim_node's samples per simulation second, at real time
RATE_TOLERANCE = 0.10
RSS_GROWTH = 0.10
BEFORE_SECONDS = 3.0           # s of odom measured before the flood


def rss_bytes(pid: int) -> int:
    """VmRSS of a process (bytes), from /proc/<pid>/status."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmRSS in /proc/{pid}/status")


@pytest.mark.realtime
def test_command_flood(rclpy_context, start_node, ros_env, tmp_path, recorder_status):
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    namespace = f"/flood_{uuid.uuid4().hex[:8]}"
    ns = ["-r", f"__ns:={namespace}"]
    common = ["--params-file", str(SYNOVIAL), "-p", f"max_frequency:={MAX_FREQUENCY}"]
    sim = start_node("sim_node", *common, "-p", "drive_frequency:=0.0",
                     "-p", "publish_clock:=false", "-p", f"publish_rate:={PUBLISH_RATE}",
                     "-p", "real_time_factor:=1.0", *ns)
    steer = start_node("steer_node", *common, "-p", "goal:=0.0", *ns)
    bag = tmp_path / "flood_bag"
    recorder = start_node("recorder", "-p", f"output:={bag}", *ns)
    procs = (sim, steer, recorder)
    status = recorder_status(namespace)
    node = rclpy.create_node("flood_probe", namespace=namespace, context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    arrivals = []
    node.create_subscription(
        Odometry, "odom", lambda m: arrivals.append(
            (time.monotonic(), m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)), 1000)
    flood = None
    try:
        status.wait_matched({f"{namespace}/odom": 1, f"{namespace}/steer_status": 1},
                            START_TIMEOUT, procs)
        # a warm-up: sim_node catching up with real time after its start (seen: 300 to 360
        # samples per wall second over the first 3 s), then the rate before the flood
        warm_until = time.monotonic() + 2.0 * BEFORE_SECONDS
        wait_for_nodes(procs, lambda: time.monotonic() >= warm_until, 2.0 * BEFORE_SECONDS + 1.0,
                       spin=spin, message="the warm-up")
        rss_before = {p.name: rss_bytes(p.pid) for p in procs}
        launched = time.monotonic()
        flood = subprocess.Popen([sys.executable, str(FLOOD), namespace, str(FLOOD_SECONDS),
                                  str(FLOOD_RATE)], env=ros_env, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
        deadline = time.monotonic() + FLOOD_SECONDS + 40.0
        while flood.poll() is None:           # spin the odom counter while it floods
            for proc in procs:
                assert proc.poll() is None, f"{proc.name} exited during the flood"
            assert time.monotonic() < deadline, "the flood did not end"
            spin(0.01)
        output, _ = flood.communicate(timeout=10)
        report = json.loads(output.strip().splitlines()[-1])
        assert "error" not in report, output
        settle_until = time.monotonic() + 1.0         # the queues drain
        wait_for_nodes(procs, lambda: time.monotonic() >= settle_until, 2.0, spin=spin)
        rss_after = {p.name: rss_bytes(p.pid) for p in procs}
        status.wait(lambda: status.count(f"{namespace}/goal", "messages") > 0, 10.0, procs,
                    "the recorder to record goals")
        recorded = {t: status.count(f"{namespace}/{t}", "messages")
                    for t in ("goal", "drive_frequency", "odom")}
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
            flood.wait(timeout=5)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    code_rec, rec_output = recorder.stop()
    code_steer, steer_output = steer.stop()
    code_sim, sim_output = sim.stop()
    start, end = report["start"], report["end"]

    def rate(t0, t1):
        """Samples per wall second that sim_node published in [t0, t1): the simulation time
        its samples advanced (their stamps, on the grid k / publish_rate) over the wall time
        between the first and the last received in the window. Counting arrivals instead
        depends on when this process gets to run its callbacks, which a loaded machine moves
        across the window's edges (seen: 181 Hz counted for 200 Hz published)."""
        inside = [(t, stamp) for t, stamp in arrivals if t0 <= t < t1]
        (wall0, sim0), (wall1, sim1) = inside[0], inside[-1]
        return PUBLISH_RATE * (sim1 - sim0) / (wall1 - wall0)

    # the end of the warm-up: the flood's own start (imports, rclpy, discovery by every node)
    # precedes its first message, and in the seconds before that sim_node was seen at 179 Hz
    # (CI)
    before = rate(launched - BEFORE_SECONDS, launched)
    during = rate(start + 1.0, end - 0.5)
    growth = {name: rss_after[name] / rss_before[name] - 1.0 for name in rss_before}
    refusals = steer_output.count("refused goal inf m")
    # what steer_node took off its goal queue (keep-last 10: the rest was dropped by DDS):
    # every refusal, logged or counted in a later one, and as many valid goals between them
    held = sum(int(n) for n in re.findall(r"\((\d+) more like it in the last", steer_output))
    goals_taken = 2 * (refusals + held) / (end - start)
    print(f"\nflood: {report['rate_per_topic']:.0f} Hz per topic on drive_frequency and goal "
          f"for {end - start:.1f} s ({report['sent_per_topic']} each); sim_node odom "
          f"{before:.1f} Hz before, {during:.1f} Hz during; RSS growth "
          + ", ".join(f"{n} {g * 100:+.2f} % ({rss_before[n] / 2**20:.1f} MiB)"
                      for n, g in growth.items())
          + f"; recorded {recorded}; steer_node took ~{goals_taken:.0f} goals/s off its queue "
          f"and logged {refusals} refusal warnings")
    assert code_sim == 0 and code_steer == 0 and code_rec == 0, (
        sim_output[-2000:] + steer_output[-2000:] + rec_output[-2000:])
    assert report["rate_per_topic"] >= MIN_FLOOD_RATE
    assert before == pytest.approx(PUBLISH_RATE, rel=RATE_TOLERANCE)
    assert during == pytest.approx(before, rel=RATE_TOLERANCE)
    # the recorder's growth is printed, not bounded: it keeps chunks until they are written
    assert all(growth[p.name] < RSS_GROWTH for p in (sim, steer)), growth
    assert steer_output.count("]: goal 0 m\n") == 1, steer_output[-3000:]   # applied once
    assert 1 <= refusals <= FLOOD_SECONDS / 5.0 + 1
    assert "Traceback" not in sim_output + steer_output + rec_output
