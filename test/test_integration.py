"""End-to-end scenarios: the nodes as subprocesses, recorded to MCAP, asserted on the bag.

Every test starts ``recorder``, ``sim_node`` (and ``steer_node`` for steering) through
:class:`swimmer_sim.supervisor.Supervisor` (subprocesses of the venv's console scripts, in the
isolated ROS domain of conftest: a leased ROS_DOMAIN_ID, LOCALHOST discovery), waits until
the scenario's publishers and subscriptions are matched on both ends (this node's writers'
matched subscriptions, the recorder's ``recorder_status``; a recorded message where only the
other node sees its side), drives the scenario from an in-process rclpy node, stops everything
(the recorder last, with SIGINT), then reads the bag with the project's reader (and rosbags)
and the MCAP checker of conftest, and asserts on what is in it:

1. a steady frequency: the per-cycle displacement matches the offline periodic orbit;
2. a frequency switch across the flip point reverses the direction within two cycles;
3. the steering goal sequence is reached in both directions within tolerance;
4. bad commands (NaN, negative, huge, a 1 kHz burst) are in the bag and changed nothing in
   the motion; the simulation kept its publish rate;
5. no message lost: what was published while recording equals what was recorded.

Every wait is bounded; a failing test prints the bag summary (``swimmer-sim bag-info``), the
per-cycle table and the tails of the node logs.
"""

from __future__ import annotations

import functools
import math
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import RecorderStatus, read_live_bag, recorded_counts, wait_for

from swimmer_sim import supervisor as sv

pytestmark = pytest.mark.ros

M1 = 2.0**-8
FLIP_HZ = 0.3727            # synovial, m1 = 2^-8: forward below, backward above
START_TIMEOUT = 90.0        # a fresh checkout compiles the numba kernels on first start


@pytest.fixture(scope="module", autouse=True)
def warm_kernels():
    """Compile (or load from cache) the kernels before the first node starts."""
    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper

    stepper = SwimmerStepper(Inchworm(make_drag("synovial"), m1=M1), frequency=1.0)
    stepper.advance_to(1.5)
    stepper.request_frequency(0.0)
    stepper.advance_to(3.5)


def stamp(s) -> float:
    return s.sec + 1e-9 * s.nanosec


def stamp_ns(s) -> int:
    return s.sec * 1_000_000_000 + s.nanosec


def check_recorder_exit(code, log: str):
    """The recorder exited with status 0 (it finished its bag)."""
    assert code == 0, f"recorder exited {code}:\n{log}"


class SwimmerRun:
    """Nodes under a Supervisor, a bag, and an in-process rclpy node to drive the scenario."""

    def __init__(self, tmp_path: Path, env: dict, context):
        import rclpy
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import Float64

        from swimmer_sim.scripts._common import command_qos, state_qos

        self.tmp_path = tmp_path
        self.bag = tmp_path / "bag"
        self.sup = sv.Supervisor(log_dir=tmp_path / "logs", env=env)
        self.node = rclpy.create_node("scenario", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.cycles: list = []
        self.odom: list = []
        self.status: list = []
        self.node.create_subscription(Vector3Stamped, "/cycle", self.cycles.append, state_qos())
        # deep history: a 1 kHz burst must reach the recorder whole (sim_node keeps 10)
        deep = command_qos()
        deep.depth = 2000
        self.command_pub = self.node.create_publisher(Float64, "/drive_frequency", deep)
        self.goal_pub = self.node.create_publisher(Float64, "/goal", command_qos())
        self.recorder_status = RecorderStatus(self.node)
        self._odom_sub = None
        self._odom_type = Odometry
        self.stopped = False

    # -- starting ---------------------------------------------------------------------------
    def start(self, sim=None, steer=None, topics=None, record=True):
        """Recorder (unless ``record`` is False), sim_node with ``sim`` overrides of
        config/synovial.yaml, steer_node with ``steer`` overrides (if given); then wait until
        the scenario's messages cannot be lost to discovery (:meth:`wait_connected`)."""
        from swimmer_sim.nodes.recorder import DEFAULT_TOPICS

        config = sv.config_file("synovial")
        if record:
            extra = {"topics": list(topics)} if topics else {}
            spec = sv.recorder(self.bag, status_period=0.2, **extra)
            spec.start_timeout = START_TIMEOUT
            self.sup.start(spec)
        sim = {"m1": M1, **(sim or {})}
        spec = sv.sim_node(config, **sim)
        spec.start_timeout = START_TIMEOUT
        self.sup.start(spec)
        if steer is not None:
            spec = sv.steer_node(config, **{"m1": M1, **steer})
            spec.start_timeout = START_TIMEOUT
            self.sup.start(spec)
        recorded = {"/" + t.lstrip("/") for t in (topics or DEFAULT_TOPICS)} if record else set()
        publishers = {"/odom": 1, "/joint_states": 1, "/cycle": 1,
                      "/clock": int(sim.get("publish_clock", True)),
                      "/drive_frequency": 1 + (steer is not None), "/goal": 1,
                      "/steer_status": int(steer is not None)}
        self.wait_connected(
            subscribers={self.command_pub: 1 + ("/drive_frequency" in recorded),
                         self.goal_pub: (steer is not None) + ("/goal" in recorded)},
            recorded={t: n for t, n in publishers.items() if t in recorded and n})

    def wait_connected(self, subscribers, recorded, timeout=30.0):
        """Until this node's publishers and the recorder are matched, counted on both ends.

        ``subscribers``: {publisher: n}, each DDS writer matched with n subscriptions and with
        every one the graph lists; ``recorded``: {topic: n}, the recorder's reader matched with
        n publishers (its ``recorder_status``). The graph lists an endpoint before the DDS
        match, and a volatile message sent in between is lost for the late side.
        """
        from swimmer_sim.scripts._common import all_matched

        def ready():
            return (all(p.get_subscription_count() >= n and all_matched(self.node, p)
                        for p, n in subscribers.items() if n)
                    and self.recorder_status.matched(recorded))

        def state():
            matched = {p.topic_name: f"{p.get_subscription_count()} of {n}"
                       for p, n in subscribers.items()}
            return (f"matched subscribers {matched}, the recorder matched with {recorded} "
                    f"({self.recorder_status.describe(recorded)})")

        self.wait(ready, timeout, state)

    def watch_odom(self):
        if self._odom_sub is None:
            from swimmer_sim.scripts._common import state_qos

            self._odom_sub = self.node.create_subscription(self._odom_type, "/odom",
                                                           self.odom.append, state_qos())

    # -- waiting ----------------------------------------------------------------------------
    def spin(self, seconds=0.01):
        self.executor.spin_once(timeout_sec=seconds)

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.sup.check()
            self.spin(0.01)

    def wait(self, predicate, timeout, message):
        def ok():
            self.sup.check()
            return predicate()

        wait_for(ok, timeout, spin=self.spin, message=message)

    def wait_cycles(self, n, timeout=60.0, predicate=None):
        pick = predicate or (lambda c: True)
        self.wait(lambda: sum(1 for c in self.cycles if pick(c)) >= n, timeout,
                  f"{n} cycle messages")

    def recorded_counts(self) -> dict[str, int]:
        return recorded_counts(self.bag)

    def wait_for_bag(self, predicate, timeout, message):
        """Until ``predicate(bag)`` holds for the recorder's flushed chunks (a live file)."""
        def check():
            self.sup.check()
            return read_live_bag(self.bag, predicate, False)

        wait_for(check, timeout, spin=self.spin, interval=0.1, message=message)

    @staticmethod
    def last_log_time(bag, topic) -> float:
        """Log time (s) of the last message of ``topic`` in ``bag`` (-inf if none)."""
        return max((m.log_time_ns * 1e-9 for m in bag.messages([topic], decode=False)),
                   default=-math.inf)

    def wait_recorded(self, expected: dict[str, int], timeout=30.0):
        wait_for(lambda: all(self.recorded_counts().get(t, 0) >= n for t, n in expected.items()),
                 timeout, spin=self.spin, interval=0.1,
                 message=f"the recorder to write {expected} (has {self.recorded_counts()})")

    # -- commands ---------------------------------------------------------------------------
    def command(self, value):
        from std_msgs.msg import Float64

        self.command_pub.publish(Float64(data=float(value)))

    def call(self, srv_type, name, request, timeout=10.0):
        client = self.node.create_client(srv_type, name)
        try:
            self.wait(client.service_is_ready, timeout, f"service {name}")
            future = client.call_async(request)
            self.wait(future.done, timeout, f"a response from {name}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def pause(self, pause=True) -> float:
        """Pause (or resume) sim_node; the simulation time of its latest published sample."""
        found = re.search(r"at t = ([-+0-9.eE]+) s", self._pause(pause))
        assert found, self._last_pause
        return float(found.group(1))

    def reset(self) -> float:
        """Reset sim_node to rest, phase 0; the simulation time at which it did."""
        from std_srvs.srv import Trigger

        response = self.call(Trigger, "/reset", Trigger.Request())
        assert response.success, response.message
        found = re.search(r"at t = ([-+0-9.eE]+) s", response.message)
        assert found, response.message
        return float(found.group(1))

    def requested_frequency(self) -> float:
        """The frequency sim_node requested last, as its pause service says when asked to
        pause again (call it while paused: otherwise this pauses it)."""
        found = re.search(r"drive frequency ([-+0-9.eE]+) Hz requested", self._pause(True))
        assert found, self._last_pause
        return float(found.group(1))

    def _pause(self, pause) -> str:
        from std_srvs.srv import SetBool

        response = self.call(SetBool, "/pause", SetBool.Request(data=pause))
        assert response.success, response.message
        self._last_pause = response.message
        return response.message

    # -- stopping and reading ---------------------------------------------------------------
    def stop(self):
        """Stop every node (recorder last, SIGINT); the recorder must exit cleanly."""
        if self.stopped:
            return
        self.stopped = True
        codes = self.sup.stop()
        if "recorder" in codes:
            check_recorder_exit(codes["recorder"], self.log("recorder"))

    def log(self, name) -> str:
        try:
            return self.sup.get(name).log_text()
        except KeyError:
            return ""

    def report(self) -> str:
        """Bag summary, per-cycle table and log tails (printed when a test fails)."""
        parts = []
        if (self.bag / "metadata.yaml").exists() or any(self.bag.glob("*.mcap")):
            from swimmer_sim.analysis.bag_analysis import analyze_bag, format_table
            from swimmer_sim.commands.bag_info import info_text

            try:
                parts.append("bag summary (swimmer-sim bag-info):\n" + info_text(self.bag))
                parts.append("cycles:\n" + format_table(analyze_bag(self.bag, predict=False)))
            except Exception as exc:  # noqa: BLE001 - a report must not hide the failure
                parts.append(f"(bag unreadable: {type(exc).__name__}: {exc})")
        else:
            parts.append(f"(no bag at {self.bag})")
        for proc in self.sup.processes:
            parts.append(f"--- {proc.name} log tail ({proc.log_path}):\n{proc.log_tail(25)}")
        return "\n".join(parts)

    def close(self):
        try:
            self.sup.stop()
        finally:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()


@pytest.fixture
def swimmer(tmp_path, ros_env, rclpy_context):
    run = SwimmerRun(tmp_path, ros_env, rclpy_context)
    try:
        yield run
    finally:
        run.close()


def prints_bag_summary_on_failure(test):
    """On failure, print the run's bag summary, cycle table and node logs, then re-raise."""

    @functools.wraps(test)
    def wrapper(*args, **kwargs):
        try:
            return test(*args, **kwargs)
        except BaseException:
            run = kwargs.get("swimmer")
            if run is not None:
                try:
                    run.stop()
                except BaseException as exc:  # noqa: BLE001 - report, then the real failure
                    print(f"(stopping the nodes failed: {exc})")
                print(run.report(), file=sys.stdout)
            raise

    return wrapper


def offline_net(frequency, m1=M1) -> float:
    from swimmer_sim.physics import Inchworm, ReciprocalGait, make_drag, periodic_orbit

    orbit = periodic_orbit(Inchworm(make_drag("synovial"), m1=m1), ReciprocalGait(1.0 / frequency))
    return float(orbit.net_displacement_per_cycle)


def read(bag, topic):
    from swimmer_sim.recording.reader import read_messages

    return [m for m in read_messages(bag, topics=[topic])]


# ------------------------------------------------------------------------------------------ 1
@prints_bag_summary_on_failure
def test_steady_frequency_matches_offline_orbit(swimmer, validate_bag):
    """Scenario 1: at a constant frequency, from rest, every cycle after the first two in the
    bag has the offline orbit's net displacement; the bag's analysis predicts the same (from
    the sim_node parameters the recorder stored). At real_time_factor 100: a cycle takes 10 ms
    of wall time. (At 0, as fast as possible, sim_node publishes thousands of cycles per
    second, more than its keep-last history of 100 lets a busy recorder take without loss.)

    The recorder's status shows its reader matched with sim_node's /cycle writer, but not the
    writer matched with the reader: when the two participants discover each other late that
    side can follow much later (seen: the first three cycles missing from the bag). A cycle in
    the bag shows it; then sim_node is reset to rest at a known simulation time, and the
    scenario's cycles are those from the reset on."""
    from rosbags.highlevel import AnyReader

    from swimmer_sim.analysis.bag_analysis import analyze_bag
    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.recording.tables import cycle_table

    f = 1.0
    swimmer.start(sim=dict(drive_frequency=0.0, real_time_factor=100.0, publish_rate=2.0),
                  topics=["cycle", "drive_frequency", "/clock"])
    swimmer.command(f)
    swimmer.wait_recorded({"/cycle": 1}, timeout=60.0)
    swimmer.pause()
    t_reset = swimmer.reset()
    swimmer.pause(False)
    swimmer.wait_for_bag(
        lambda bag: sum(stamp(m.message.header.stamp) >= t_reset - 1e-6
                        for m in bag.messages(["/cycle"])) >= 12,
        60.0, "12 cycles after the reset in the bag")
    swimmer.pause()
    swimmer.stop()

    net = offline_net(f)
    assert net < 0                                # 1 Hz is above the flip: backward
    with open_bag(swimmer.bag) as bag:
        assert bag.complete
        recorded = cycle_table(bag)
    cycles = recorded[recorded["start"] >= t_reset - 1e-6]   # t_reset: 9 digits
    assert cycles.size >= 12 and cycles["start"][0] == pytest.approx(t_reset, abs=1e-6)
    np.testing.assert_allclose(cycles["period"], 1.0 / f, rtol=1e-12)
    np.testing.assert_allclose(np.diff(cycles["start"]), 1.0 / f, rtol=1e-9)
    np.testing.assert_allclose(cycles["displacement"][2:], net, rtol=1e-6)
    assert abs(cycles["displacement"][0] - net) > 1e-6 * abs(net)   # the start-up transient
    analysis = analyze_bag(swimmer.bag)
    assert analysis.params.fluid == "synovial" and analysis.params.m1 == M1
    np.testing.assert_allclose(analysis.predicted, net, rtol=1e-9)

    # The same numbers through rosbags (directory mode: metadata.yaml + the .mcap).
    with AnyReader([swimmer.bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/cycle"]
        got = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(conns)]
    assert len(got) == recorded.size
    assert [c.vector.x for c in got] == list(recorded["displacement"])
    assert [c.vector.y for c in got] == list(recorded["period"])
    validate_bag(swimmer.bag)


# ------------------------------------------------------------------------------------------ 2
@prints_bag_summary_on_failure
def test_frequency_switch_across_flip_reverses_within_two_cycles(swimmer, validate_bag):
    """Scenario 2: forward at 0.2 Hz, then a command of 1 Hz (across the flip at ~0.37 Hz):
    the switch lands on the next cycle boundary and the swimmer moves backward from the
    first cycle after it (so within two cycles of the command).

    The command goes out while sim_node is paused, so its simulation time is known exactly
    (sim_node applies a command at its latest sample). Sent while running, its time would be
    a guess: from the bag, the recorder's reception mapped through /clock, which a busy
    recorder skews by its /clock backlog; from here, a command sent just before a boundary can
    arrive after it and land a cycle later."""
    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.recording.tables import com_trajectory, cycle_table, frequency_timeline

    slow, fast = 0.2, 1.0
    assert slow < FLIP_HZ < fast
    swimmer.start(sim=dict(drive_frequency=slow, real_time_factor=25.0, publish_rate=10.0))
    swimmer.wait_cycles(3, timeout=60.0)
    swimmer.wait(lambda: swimmer.recorded_counts().get("/cycle", 0) >= 3, 30.0,
                 "the recorder to have the first cycles")
    t_command = swimmer.pause()
    swimmer.command(fast)
    swimmer.wait(lambda: swimmer.requested_frequency() == fast, 10.0,
                 "sim_node to take the command while paused")
    assert swimmer.pause() == t_command
    swimmer.pause(False)
    swimmer.wait_cycles(4, timeout=60.0, predicate=lambda c: c.vector.y == 1.0 / fast)
    swimmer.pause()
    swimmer.stop()

    with open_bag(swimmer.bag) as bag:
        assert bag.complete
        timeline = frequency_timeline(bag)
        cycles = cycle_table(bag)
        traj = com_trajectory(bag)
    assert list(timeline["frequency"]) == [fast]
    # (a pause that lands on a boundary sample has begun the next slow cycle already: CI,
    # paused at t = 80 s, the command took effect at 85 s, as sim_node logged)
    before = cycles[cycles["start"] <= t_command]
    after = cycles[cycles["start"] > t_command]
    assert before.size >= 3 and after.size >= 4
    np.testing.assert_allclose(before["period"], 1.0 / slow, rtol=1e-12)
    np.testing.assert_allclose(after["period"], 1.0 / fast, rtol=1e-12)
    assert (before["displacement"] > 0).all()                       # forward
    boundary = before["start"][-1] + before["period"][-1]
    assert after["start"][0] == pytest.approx(boundary, abs=1e-9)    # at the next boundary
    assert 0 < boundary - t_command <= 1.0 / slow                   # the cycle in progress
    assert (after["displacement"][:2] < 0).any()                     # reversed within two
    assert (after["displacement"] < 0).all()
    np.testing.assert_allclose(after["displacement"][2:], offline_net(fast), rtol=1e-5)
    # the COM itself: two cycles after the boundary it is behind where it was at the boundary
    x = np.interp([boundary, boundary + 2.0 / fast], traj["t"], traj["x"])
    assert x[1] < x[0]
    validate_bag(swimmer.bag)


# ------------------------------------------------------------------------------------------ 3
@prints_bag_summary_on_failure
def test_steering_goal_sequence_both_directions(swimmer, ros_env, validate_bag):
    """Scenario 3: goals +0.3 m then -0.3 m (forward needs a low frequency, backward a high
    one), sent with the ``send_goals`` script: steer_node reaches each within its tolerance
    (at rest), and the bag shows both directions and where the swimmer stopped."""
    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.recording.tables import com_trajectory, cycle_table, frequency_timeline

    tolerance = 0.05
    goals = [0.3, -0.3]
    swimmer.start(sim=dict(drive_frequency=0.0, real_time_factor=40.0, publish_rate=10.0),
                  steer=dict(tolerance=tolerance))
    swimmer.watch_odom()
    out_path = swimmer.tmp_path / "send_goals.out"
    with open(out_path, "w") as out:
        script = subprocess.Popen(
            [sys.executable, "-m", "swimmer_sim.scripts.send_goals", ",".join(map(str, goals)),
             "--tolerance", str(tolerance), "--timeout", "90", "--subscribers", "2"],
            env=ros_env, stdout=out, stderr=subprocess.STDOUT, text=True)
        try:   # a node that dies fails the test at once (sup.check), with its log
            swimmer.wait(lambda: script.poll() is not None, 150.0, "send_goals to finish")
        finally:
            if script.poll() is None:
                script.kill()
                script.wait(timeout=10)
            print(out_path.read_text())
    assert script.returncode == 0
    stdout = out_path.read_text()
    reached = [(float(m.group(1)), float(m.group(2))) for m in re.finditer(
        r"reached goal \d+/\d+ \([-+0-9.e]+ m\): x = ([-+0-9.e]+) m at t = ([0-9.e+]+) s",
        stdout)]
    assert len(reached) == len(goals)
    # the swimmer stays at the last goal: 5 s of simulation after it was reached
    swimmer.wait(lambda: swimmer.odom and stamp(swimmer.odom[-1].header.stamp)
                 >= reached[-1][1] + 5.0, 30.0, "5 s of simulation at the last goal")
    swimmer.pause()
    swimmer.stop()

    with open_bag(swimmer.bag) as bag:
        assert bag.complete
        goal_msgs = [m.message.data for m in bag.messages(["/goal"])]
        status = [m.message for m in bag.messages(["/steer_status"])]
        timeline = frequency_timeline(bag)
        cycles = cycle_table(bag)
        traj = com_trajectory(bag)
    assert goal_msgs == goals
    commanded = timeline["frequency"][timeline["frequency"] > 0]
    assert (commanded < FLIP_HZ).any() and (commanded > FLIP_HZ).any()   # both directions
    assert (cycles["displacement"] > 0).any() and (cycles["displacement"] < 0).any()
    assert any(s.message == "holding" for s in status)
    for goal, (x_reached, t_reached) in zip(goals, reached, strict=True):
        assert abs(x_reached - goal) <= tolerance, (goal, x_reached)
        # the bag agrees: the recorded position at that time, and the swimmer at rest there
        k = int(np.argmin(np.abs(traj["t"] - t_reached)))
        assert traj["t"][k] == pytest.approx(t_reached, abs=0.06)
        assert abs(traj["x"][k] - goal) <= tolerance
    # it stopped at the last goal and stayed there
    assert abs(traj["x"][-1] - goals[-1]) <= tolerance
    assert abs(traj["v"][-1]) < 1e-2
    validate_bag(swimmer.bag)


# ------------------------------------------------------------------------------------------ 4
BAD = [math.nan, -1.0, -math.inf, math.inf, 1e9, 150.0, -0.0001]


@pytest.mark.realtime
@prints_bag_summary_on_failure
def test_bad_commands_recorded_and_change_nothing(swimmer, validate_bag):
    """Scenario 4: NaN, negative, infinite and huge commands and a 1 kHz burst of them are in
    the bag, every state in the bag is the offline stepper's at the one valid frequency, and
    the simulation kept its publish rate (no gap, simulation time kept pace with the wall
    clock at the real-time factor while the burst went on)."""
    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper
    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.recording.tables import cycle_table

    f, rtf, rate = 0.5, 10.0, 20.0
    swimmer.start(sim=dict(drive_frequency=f, real_time_factor=rtf, publish_rate=rate,
                           max_frequency=100.0))
    swimmer.wait(lambda: swimmer.recorded_counts().get("/odom", 0) >= 5, 30.0,
                 "the recorder to have the first states")
    sent = []
    for value in BAD:
        swimmer.command(value)
        sent.append(value)
        swimmer.spin_for(0.13)          # the scenario: single bad commands while it swims
    burst = [(math.nan, -2.0, 1e12, math.inf)[k % 4] for k in range(1000)]
    t0 = time.monotonic()
    burst_wall = [time.time()]
    for k, value in enumerate(burst):
        # 1 kHz, sleeping to each slot: a busy wait here would take a core from the nodes
        ahead = t0 + k * 1e-3 - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
        swimmer.command(value)
        sent.append(value)
        if k % 50 == 0:
            swimmer.spin(0.0)
    burst_wall.append(time.time())
    assert burst_wall[1] - burst_wall[0] < 2.0
    # the rate check below looks at the states logged up to 0.5 s after the burst
    swimmer.wait_for_bag(lambda bag: swimmer.last_log_time(bag, "/odom") > burst_wall[1] + 0.5,
                         30.0, "states recorded 0.5 s after the burst")
    swimmer.wait(lambda: swimmer.recorded_counts().get("/drive_frequency", 0) >= len(sent),
                 30.0, "the recorder to have every command")
    t_end = swimmer.pause()
    swimmer.stop()

    with open_bag(swimmer.bag) as bag:
        assert bag.complete
        commands = [(m.log_time_ns, m.message.data) for m in bag.messages(["/drive_frequency"])]
        odom = [(m.log_time_ns, stamp_ns(m.message.header.stamp), m.message.pose.pose.position.x,
                 m.message.twist.twist.linear.x) for m in bag.messages(["/odom"])]
        cycles = cycle_table(bag)
    # every bad command is in the bag, in order (NaN compared as NaN)
    assert len(commands) == len(sent)
    for (_, got), want in zip(commands, sent, strict=True):
        assert (math.isnan(got) and math.isnan(want)) or got == want

    # nothing changed in the motion: all cycles at f, every state the offline stepper's
    assert cycles.size >= 3
    np.testing.assert_allclose(cycles["period"], 1.0 / f, rtol=1e-12)
    step = round(1e9 / rate)
    stamps = np.array([o[1] for o in odom])
    assert (np.diff(stamps) == step).all(), "gap or repeat in the odom stream"
    assert stamps[-1] == pytest.approx(t_end * 1e9, abs=1e3)
    reference = SwimmerStepper(Inchworm(make_drag("synovial"), m1=M1), frequency=f)
    samples, _ = reference.advance(stamps.astype(float) * 1e-9)
    np.testing.assert_allclose([o[2] for o in odom], samples.position, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose([o[3] for o in odom], samples.velocity, rtol=1e-12, atol=1e-13)

    # the publish rate held during the burst: simulation time advanced at rtf x wall time
    log = np.array([o[0] for o in odom]) * 1e-9
    inside = (log >= burst_wall[0]) & (log <= burst_wall[1] + 0.5)
    assert inside.sum() >= 0.5 * rate * rtf * (burst_wall[1] - burst_wall[0])
    sim_span = (stamps[inside][-1] - stamps[inside][0]) * 1e-9
    wall_span = log[inside][-1] - log[inside][0]
    assert sim_span / wall_span == pytest.approx(rtf, rel=0.25)
    refused = swimmer.log("sim_node").count("refused drive frequency")
    assert refused >= len(BAD)
    validate_bag(swimmer.bag)


# ------------------------------------------------------------------------------------------ 5
@prints_bag_summary_on_failure
def test_no_message_lost(swimmer, validate_bag):
    """Scenario 5: counts published = counts recorded. sim_node is paused once the recorder has
    every one of its topics; what it publishes between resume (t0) and the next pause (t1) is
    known exactly (the states on the sample grid in (t0, t1], the cycles that end in it), and
    so is what this test publishes (commands and goals). Checked with the project's reader
    and with rosbags."""
    from rosbags.highlevel import AnyReader

    from swimmer_sim.recording.reader import open_bag

    rate, rtf = 20.0, 10.0
    swimmer.start(sim=dict(drive_frequency=1.0, real_time_factor=rtf, publish_rate=rate))
    sim_topics = ["/odom", "/joint_states", "/clock", "/cycle"]
    swimmer.wait_recorded({t: 1 for t in sim_topics}, timeout=30.0)
    t0 = swimmer.pause()
    swimmer.pause(False)
    from std_msgs.msg import Float64

    commands = [0.25, 2.0, 0.7, 1.0]
    goals = [0.1 * k for k in range(20)]
    for k, value in enumerate(commands):
        swimmer.command(value)
        for g in goals[5 * k:5 * k + 5]:
            swimmer.goal_pub.publish(Float64(data=g))
        swimmer.spin_for(0.7)       # the scenario: each command runs for a while
    t1 = swimmer.pause()
    swimmer.stop()

    step = round(1e9 / rate)
    t0_ns, t1_ns = round(t0 * 1e9), round(t1 * 1e9)
    expected_grid = list(range(t0_ns + step, t1_ns + 1, step))
    assert len(expected_grid) >= 0.5 * rate * rtf * 2.8 - 1
    with open_bag(swimmer.bag) as bag:
        assert bag.complete
        counts = {name: t.message_count for name, t in bag.topics.items()}
        by = {t: [m.message for m in bag.messages([t])] for t in
              ["/odom", "/joint_states", "/clock", "/cycle", "/drive_frequency", "/goal"]}
    for topic in ("/odom", "/joint_states"):
        got = [stamp_ns(m.header.stamp) for m in by[topic]]
        window = [t for t in got if t0_ns < t <= t1_ns]
        assert window == expected_grid, f"{topic}: {len(window)} of {len(expected_grid)}"
        assert max(got) == t1_ns          # nothing after the pause
    clock = [stamp_ns(m.clock) for m in by["/clock"]]
    assert [t for t in clock if t0_ns < t <= t1_ns] == expected_grid
    # cycles: a gapless chain of starts, and every cycle that ended by t1 is there
    starts = [stamp(m.header.stamp) for m in by["/cycle"]]
    periods = [m.vector.y for m in by["/cycle"]]
    for k in range(1, len(starts)):
        assert starts[k] == pytest.approx(starts[k - 1] + periods[k - 1], abs=1e-9)
    assert starts[-1] + periods[-1] <= t1 + 1e-9
    assert t1 - (starts[-1] + periods[-1]) < 1.0 / min(commands) + 1e-9
    assert [m.data for m in by["/drive_frequency"]] == commands
    assert [m.data for m in by["/goal"]] == goals
    assert counts["/drive_frequency"] == len(commands) and counts["/goal"] == len(goals)
    # rosbags sees exactly the same counts (directory mode)
    with AnyReader([swimmer.bag]) as reader:
        rb_counts = {}
        for conn, _, _ in reader.messages():
            rb_counts[conn.topic] = rb_counts.get(conn.topic, 0) + 1
    assert {t: n for t, n in rb_counts.items() if n} == {t: n for t, n in counts.items() if n}

    assert validate_bag(swimmer.bag) == counts          # Foxglove's readers count the same


# ------------------------------------------------------------------------ the control scripts
def test_control_scripts_set_frequency_and_sweep(swimmer, ros_env):
    """``set_frequency`` and ``sweep_frequencies`` against a running sim_node: the sweep's
    measured displacement per cycle agrees with its offline prediction, in both directions."""
    swimmer.start(sim=dict(drive_frequency=0.0, real_time_factor=20.0, publish_rate=10.0),
                  record=False)

    def script(*argv, timeout=120):
        done = subprocess.run([sys.executable, "-m", *argv], env=ros_env, capture_output=True,
                              text=True, timeout=timeout)
        print(done.stdout, done.stderr)
        return done

    done = script("swimmer_sim.scripts.set_frequency", "1.0", "--cycles", "2")
    assert done.returncode == 0
    assert "sent drive_frequency 1 Hz" in done.stdout
    rows = [line.split() for line in done.stdout.splitlines()[2:]]
    assert len(rows) == 2 and all(float(r[1]) == pytest.approx(1.0) for r in rows[1:])

    done = script("swimmer_sim.scripts.sweep_frequencies", "0.25,2", "--cycles", "2",
                  "--settle", "2", "--stop")
    assert done.returncode == 0
    summary = dict(re.findall(r"^  ([0-9.]+) Hz: ([-+0-9.e]+) m", done.stdout, re.M))
    assert float(summary["0.25"]) > 0 and float(summary["2"]) < 0
    assert float(summary["0.25"]) == pytest.approx(offline_net(0.25), rel=1e-5)
    assert float(summary["2"]) == pytest.approx(offline_net(2.0), rel=1e-5)
    assert "from sim_node's parameters" in done.stdout

    done = script("swimmer_sim.scripts.set_frequency", "nan")
    assert done.returncode == 2 and "finite" in done.stderr
