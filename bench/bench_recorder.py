"""Benchmark: does the recorder keep up with the swimmer's topics at 1 kHz aggregate?

    .venv/bin/python bench/bench_recorder.py                 # 60 s at 1000 msg/s
    .venv/bin/python bench/bench_recorder.py --duration 10 --rate 2000

Starts ``recorder`` as a subprocess (its own isolated ROS domain, localhost discovery), publishes
``odom`` (40 %), ``joint_states`` (40 %), ``/clock`` (15 %), ``cycle`` (2.5 %) and
``drive_frequency`` (2.5 %) at the aggregate rate for the duration with reliable publishers
(``--depth`` deep keep-last history, default 10 like a typical node), waits until the
recorder's flushed chunks hold every message (bounded), stops it with SIGINT and reads the bag
back. Prints published vs recorded counts per topic and a ratio line; exits 1 if any count
differs.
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

SHARES = {"odom": 0.40, "joint_states": 0.40, "/clock": 0.15, "cycle": 0.025,
          "drive_frequency": 0.025}


def _counts(bag_dir: Path) -> dict[str, int]:
    from swimmer_sim.recording.reader import open_bag

    files = list(bag_dir.glob("*.mcap"))
    if not files:
        return {}
    try:
        with open_bag(bag_dir) as bag:
            return {name: t.message_count for name, t in bag.topics.items()}
    except (OSError, ValueError):
        return {}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="publishing time, s")
    parser.add_argument("--rate", type=float, default=1000.0, help="aggregate messages/s")
    parser.add_argument("--depth", type=int, default=10,
                        help="publisher keep-last depth (0: keep all)")
    parser.add_argument("--output", help="bag directory (default: a temporary one, removed)")
    parser.add_argument("--drain-timeout", type=float, default=60.0,
                        help="max wait for the recorder to catch up after publishing, s")
    args = parser.parse_args(argv)

    from swimmer_sim.ros_domain import allocate_domain_id

    lease = allocate_domain_id()     # held until this process exits
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    tmp = None
    if args.output:
        bag_dir = Path(args.output)
    else:
        tmp = Path(tempfile.mkdtemp(prefix="bench_recorder_"))
        bag_dir = tmp / "bag"
    recorder = [str(Path(sys.prefix) / "bin" / "recorder"), "--ros-args",
                "-p", f"output:={bag_dir}", "-p", "flush_period:=0.25"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(recorder, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    if args.depth > 0:
        qos = QoSProfile(depth=args.depth, reliability=ReliabilityPolicy.RELIABLE)
    else:
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE)
    types = {"odom": Odometry, "joint_states": JointState, "/clock": Clock,
             "cycle": Vector3Stamped, "drive_frequency": Float64}
    pubs = {name: node.create_publisher(cls, name, qos) for name, cls in types.items()}
    published = dict.fromkeys(pubs, 0)
    try:
        deadline = time.monotonic() + 30
        while any(p.get_subscription_count() == 0 for p in pubs.values()):
            if time.monotonic() > deadline or proc.poll() is not None:
                print("recorder did not subscribe within 30 s", file=sys.stderr)
                return 2
            time.sleep(0.05)
        odom, joint, clock = Odometry(), JointState(), Clock()
        joint.name = ["shape"]
        cycle, freq = Vector3Stamped(), Float64()
        print(f"publishing {args.rate:g} msg/s for {args.duration:g} s "
              f"(depth {args.depth or 'keep-all'}) ...", flush=True)
        start = time.monotonic()
        tick = 1.0 / max(args.rate, 1.0)
        while True:
            elapsed = time.monotonic() - start
            if elapsed >= args.duration:
                elapsed = args.duration
            for name, share in SHARES.items():
                due = int(elapsed * args.rate * share) - published[name]
                for _ in range(due):
                    n = published[name]
                    sec, nsec = divmod(int(n * 1e9 / (args.rate * share)), 1_000_000_000)
                    if name == "odom":
                        odom.header.stamp.sec, odom.header.stamp.nanosec = sec, nsec
                        odom.pose.pose.position.x = n * 1e-3
                        pubs[name].publish(odom)
                    elif name == "joint_states":
                        joint.header.stamp.sec, joint.header.stamp.nanosec = sec, nsec
                        joint.position = [float(n)]
                        pubs[name].publish(joint)
                    elif name == "/clock":
                        clock.clock.sec, clock.clock.nanosec = sec, nsec
                        pubs[name].publish(clock)
                    elif name == "cycle":
                        cycle.header.stamp.sec, cycle.header.stamp.nanosec = sec, nsec
                        cycle.vector.x = float(n)
                        pubs[name].publish(cycle)
                    else:
                        freq.data = float(n % 5)
                        pubs[name].publish(freq)
                    published[name] += 1
            if elapsed >= args.duration:
                break
            time.sleep(tick)
        wall = time.monotonic() - start
        total = sum(published.values())
        print(f"published {total} messages in {wall:.2f} s ({total / wall:.0f} msg/s)")
        full = {_full(k): v for k, v in published.items()}
        deadline = time.monotonic() + args.drain_timeout
        drained_at = None
        while time.monotonic() < deadline:
            counts = _counts(bag_dir)
            if all(counts.get(k, 0) >= v for k, v in full.items()):
                drained_at = time.monotonic() - start - wall
                break
            time.sleep(0.25)
        print("recorder caught up "
              + (f"{drained_at:.2f} s after the last publish" if drained_at is not None
                 else f"NOT within {args.drain_timeout:g} s"))
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
        node.destroy_node()
        rclpy.try_shutdown()
    counts = _counts(bag_dir)
    print(f"recorder exit status {proc.returncode}; bag {bag_dir}")
    print(f"{'topic':<18}{'published':>10}{'recorded':>10}{'ratio':>9}")
    ok = True
    for name, n in published.items():
        rec = counts.get(_full(name), 0)
        ok &= rec == n
        print(f"{_full(name):<18}{n:>10}{rec:>10}{rec / n if n else float('nan'):>9.4f}")
    total_pub = sum(published.values())
    total_rec = sum(counts.get(_full(k), 0) for k in published)
    print(f"ratio recorded/published: {total_rec / total_pub:.6f} ({total_rec}/{total_pub}) at "
          f"{args.rate:g} msg/s for {args.duration:g} s: {'OK' if ok else 'MISMATCH'}")
    if not ok:
        print(out[-2000:], file=sys.stderr)
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0 if ok else 1


def _full(name: str) -> str:
    return name if name.startswith("/") else "/" + name


if __name__ == "__main__":
    sys.exit(main())
