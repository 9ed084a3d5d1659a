"""Benchmark: recording sim_node at real_time_factor 0, paced on the recorder and not.

    .venv/bin/python bench/bench_pacing.py [--seconds 8] [--publish-rate 100]

For each mode (unpaced, as before pacing existed; paced, ``pace_on:=recorder_progress``) the
benchmark starts ``recorder`` and ``sim_node`` (synovial, 0.5 Hz, ``publish_rate`` 100 Hz of
simulation time, ``real_time_factor`` 0, /clock on) in its own ROS domain, lets the simulation
run ``--seconds`` of wall time once the recorder records it, pauses it (``pause`` service),
takes the published counts from ``sim_status``, waits (bounded) until the recorder has stopped
taking messages, stops it and reads the bag back. It prints per mode the simulation rate (sim s
per wall s, from two ``sim_status`` messages), published and recorded counts of odom,
joint_states, cycle and /clock, the loss fraction and the largest gap of the recorded odom
stamps; the paced rate is the fastest zero-loss rate. Exits 1 if the paced run lost anything.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TOPICS = ("/odom", "/joint_states", "/cycle", "/clock")


def _bag_counts(bag_dir: Path) -> dict[str, int]:
    from swimmer_sim.recording.reader import open_bag

    if not any(bag_dir.glob("*.mcap")):
        return {}
    try:
        with open_bag(bag_dir) as bag:
            return {name: t.message_count for name, t in bag.topics.items()}
    except (OSError, ValueError):
        return {}


def _odom_stamps(bag_dir: Path) -> list[int]:
    """Header stamps (ns) of the recorded odom messages, in bag order."""
    import struct

    from swimmer_sim.recording.reader import open_bag

    stamps = []
    with open_bag(bag_dir) as bag:
        for msg in bag.messages(decode=False):
            if msg.topic == "/odom":
                sec, nsec = struct.unpack_from("<iI", msg.data, 4)
                stamps.append(sec * 1_000_000_000 + nsec)
    return stamps


def run_mode(paced: bool, seconds: float, rate: float, work: Path, window: float = 50.0
             ) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import SetBool

    bag = work / ("paced" if paced else "unpaced")
    bindir = Path(sys.executable).parent
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    recorder = subprocess.Popen(
        [str(bindir / "recorder"), "--ros-args", "-p", f"output:={bag}",
         "-p", "flush_period:=0.25", "-p", "discovery_period:=0.1",
         "-p", f"topics:=[{', '.join(repr(t) for t in TOPICS)}]"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sim_args = ["--params-file", str(ROOT / "config" / "synovial.yaml"),
                "-p", "drive_frequency:=0.5", "-p", "real_time_factor:=0.0",
                "-p", f"publish_rate:={rate!r}", "-p", "publish_clock:=true"]
    if paced:
        sim_args += ["-p", "pace_on:=recorder_progress", "-p", f"pace_window:={window!r}"]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_pacing", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    statuses = []
    node.create_subscription(
        DiagnosticStatus, "sim_status",
        lambda m: statuses.append((time.monotonic(), {kv.key: kv.value for kv in m.values},
                                   m.message)),
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    recorder_status = []
    node.create_subscription(
        DiagnosticStatus, "recorder_status",
        lambda m: recorder_status.append({kv.key: kv.value for kv in m.values}),
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def spin_until(predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")
            if recorder.poll() is not None or (sim is not None and sim.poll() is not None):
                raise RuntimeError(f"a node exited while waiting for {what}")
            executor.spin_once(timeout_sec=0.05)

    sim = None
    try:
        spin_until(lambda: recorder_status, 60.0, "the recorder")
        sim = subprocess.Popen([str(bindir / "sim_node"), "--ros-args", *sim_args], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # the measurement starts once the recorder records odom (start-up excluded)
        spin_until(lambda: int(recorder_status[-1].get("/odom.messages", 0)) > 0, 60.0,
                   "the first recorded odom message")
        spin_until(lambda: len(statuses) >= 1, 10.0, "sim_status")
        first = statuses[-1]
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        last = statuses[-1]
        client = node.create_client(SetBool, "pause")
        spin_until(client.service_is_ready, 10.0, "the pause service")
        future = client.call_async(SetBool.Request(data=True))
        spin_until(future.done, 10.0, "the pause response")
        spin_until(lambda: statuses[-1][2] == "paused", 10.0, "the paused sim_status")
        final = statuses[-1][1]
        published = {"/odom": int(final["samples_published"]),
                     "/joint_states": int(final["samples_published"]),
                     "/clock": int(final["samples_published"]),
                     "/cycle": int(final["cycles_published"])}
        # the recorder takes what is still queued; then its count stops growing
        previous, stable_since = None, time.monotonic()
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
            now = int(recorder_status[-1].get("messages", 0)) if recorder_status else 0
            if now != previous:
                previous, stable_since = now, time.monotonic()
            elif time.monotonic() - stable_since > 1.5:
                break
    finally:
        for proc in (sim, recorder):
            if proc is not None and proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
    rate_sim = ((float(last[1]["sim_time"]) - float(first[1]["sim_time"]))
                / max(1e-9, last[0] - first[0]))
    recorded = _bag_counts(bag)
    stamps = _odom_stamps(bag)
    step = round(1e9 / rate)
    gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
    return {"rate": rate_sim, "published": published,
            "recorded": {t: recorded.get(t, 0) for t in TOPICS},
            "largest_gap": (max(gaps) if gaps else 0) / 1e9,
            "off_grid": sum(1 for g in gaps if g != step)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="wall seconds per mode")
    parser.add_argument("--publish-rate", type=float, default=100.0,
                        help="state samples per simulated second")
    parser.add_argument("--pace-window", type=float, default=50.0,
                        help="sim_node's pace_window (messages; default 50, its default)")
    args = parser.parse_args(argv)
    from swimmer_sim.ros_domain import allocate_domain_id

    lease = allocate_domain_id()     # held until this process exits
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    work = Path(tempfile.mkdtemp(prefix="bench_pacing_"))
    print(f"sim_node synovial 0.5 Hz, publish_rate {args.publish_rate:g} Hz, real_time_factor "
          f"0, recorder on; {args.seconds:g} s of wall time per mode", flush=True)
    results = {}
    try:
        for paced in (False, True):
            label = "paced" if paced else "unpaced"
            r = results[label] = run_mode(paced, args.seconds, args.publish_rate, work,
                                          args.pace_window)
            pub, rec = sum(r["published"].values()), sum(r["recorded"].values())
            loss = 1.0 - rec / pub if pub else float("nan")
            r["loss"] = loss
            print(f"{label:>8}: {r['rate']:8.1f} sim-s/wall-s; recorded {rec} of {pub} "
                  f"messages (loss {loss:.4f}); odom largest stamp gap "
                  f"{r['largest_gap']:.3g} s, {r['off_grid']} gaps off the grid", flush=True)
            for topic in TOPICS:
                print(f"          {topic:<14} published {r['published'][topic]:>8} recorded "
                      f"{r['recorded'][topic]:>8}", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    paced, unpaced = results["paced"], results["unpaced"]
    print(f"fastest zero-loss rate (paced): {paced['rate']:.1f} sim-s/wall-s; unpaced: "
          f"{unpaced['rate']:.1f} sim-s/wall-s with loss {unpaced['loss']:.4f}", flush=True)
    return 0 if paced["published"] == paced["recorded"] else 1


if __name__ == "__main__":
    sys.exit(main())
