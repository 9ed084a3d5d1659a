"""Benchmark: simulated seconds per wall second of sim_node at real_time_factor 0.

Starts the ``sim_node`` console script of this venv with ``config/synovial.yaml`` (drive
frequency 0.1854 Hz, a period of about lambda), ``real_time_factor 0`` and ``publish_rate 100``
(odom, joint_states and /clock at 100 Hz of simulation time), at m1 = 2^-8 kg and at
m1 = 2^-14 kg (stiff), and measures the simulation time of the ``cycle`` messages against the
wall clock after the first cycles (start-up and transients excluded). With ``--subscribe`` the
benchmark also subscribes to ``odom`` (raw), so the node delivers its state stream.

Baselines measured in the same run: the physics stepper alone (no ROS, the same 100 Hz
sampling), with its cycle cache (as in the node) and without (every cycle integrated). The
target is 200x real time.

    .venv/bin/python bench/bench_sim_node.py [--seconds 8] [--subscribe]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TARGET = 200.0
FREQUENCY = 0.1854            # Hz, config/synovial.yaml
RATE = 100.0
MASSES = ((-8, 2.0**-8), (-14, 2.0**-14))


def stepper_speed(m1, seconds, cycle_cache=True):
    """Sim-s per wall-s of the bare SwimmerStepper sampled at RATE Hz in batches of 256."""
    import numpy as np

    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper

    stepper = SwimmerStepper(Inchworm(make_drag("synovial"), m1=m1), frequency=FREQUENCY,
                             cycle_cache=cycle_cache)
    k = 0
    # start-up and transients: the first three cycles
    while stepper.cycles_completed < 3:
        stepper.advance(np.arange(k, k + 256) / RATE)
        k += 256
    t0, k0 = time.perf_counter(), k
    while time.perf_counter() - t0 < seconds:
        stepper.advance(np.arange(k, k + 256) / RATE)
        k += 256
    return (k - k0) / RATE / (time.perf_counter() - t0)


def node_speed(m1, seconds, subscribe):
    """Sim-s per wall-s of the sim_node process, from its cycle messages."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    env = dict(os.environ, PYTHONUNBUFFERED="1")
    cmd = [str(Path(sys.executable).parent / "sim_node"), "--ros-args", "--params-file",
           str(ROOT / "config" / "synovial.yaml"), "-p", f"m1:={m1!r}",
           "-p", "real_time_factor:=0.0", "-p", f"publish_rate:={RATE!r}",
           "-p", f"drive_frequency:={FREQUENCY!r}", "-p", "publish_clock:=true"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_sim_node", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    marks = []        # (wall receive time, simulation time of the cycle's end)
    counted = [0]

    def on_cycle(msg):
        end = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 + msg.vector.y
        marks.append((time.monotonic(), end))

    node.create_subscription(Vector3Stamped, "cycle", on_cycle, 1000)
    if subscribe:
        node.create_subscription(Odometry, "odom", lambda _: counted.__setitem__(
            0, counted[0] + 1), 100, raw=True)
    try:
        deadline = time.monotonic() + 120.0
        while len(marks) < 3:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("sim_node did not start: " + proc.stderr.read()[-2000:])
            executor.spin_once(timeout_sec=0.05)
        first = len(marks) - 1
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        (w0, s0), (w1, s1) = marks[first], marks[-1]
        if w1 <= w0:
            raise RuntimeError("too few cycles in the measuring window; use more --seconds")
        return (s1 - s0) / (w1 - w0), counted[0]
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        context.try_shutdown()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0,
                        help="wall seconds of each measurement (default 8)")
    parser.add_argument("--subscribe", action="store_true",
                        help="also subscribe to odom, so the node delivers its state stream")
    args = parser.parse_args(argv)
    from swimmer_sim.ros_domain import allocate_domain_id

    lease = allocate_domain_id()     # held until this process exits
    os.environ["ROS_DOMAIN_ID"] = str(lease.domain_id)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    print(f"synovial preset, drive {FREQUENCY} Hz, publish_rate {RATE:g} Hz, "
          f"real_time_factor 0, target {TARGET:g}x; {args.seconds:g} s per measurement"
          + ("; odom subscribed" if args.subscribe else ""), flush=True)
    stepper_speed(2.0**-8, 0.2)            # compile / load the kernels first
    for exponent, m1 in MASSES:
        label = f"synovial m1=2^{exponent}"
        speed, received = node_speed(m1, args.seconds, args.subscribe)
        extra = f", {received} odom messages received" if args.subscribe else ""
        print(f"sim_node {label}: {speed:.1f} sim-s/wall-s "
              f"(ratio {speed / TARGET:.1f}x of {TARGET:g}x target{extra})", flush=True)
        alone = stepper_speed(m1, args.seconds / 2)
        print(f"stepper alone (no ROS) {label}: {alone:.1f} sim-s/wall-s "
              f"(sim_node at {speed / alone:.2f}x of it)", flush=True)
        bare = stepper_speed(m1, args.seconds / 2, cycle_cache=False)
        print(f"stepper alone, cycle cache off, {label}: {bare:.1f} sim-s/wall-s "
              f"(ratio {bare / TARGET:.2f}x of {TARGET:g}x target)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
