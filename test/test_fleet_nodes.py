"""Fleets end to end (issue 14, item 8): fleet_sim_node + fleet_steer_node + the recorder as
subprocesses, asserted on the recorded MCAP bag.

Every test starts the nodes through :class:`swimmer_sim.supervisor.Supervisor` in this run's
isolated ROS domain (conftest), listens with an in-process rclpy node only to know when to
stop (the fleet's status) and to send goals, stops everything (the recorder last), then reads
the bag with the project's reader. Every wait is bounded.

1. The pair (config/fleets/pair.yaml) to its goals of opposite sign, at real-time factor 20.
2. The trio (config/fleets/trio.yaml) to three different goals, at real-time factor 10.
3. An uncontrollable fleet (config/fleets/mirrored_pair.yaml, d_2 = -d_1): goals off its line
   reported unreachable with no frequency command in the bag; then goals on it, sent on the
   swimmers' goal topics, reached - at real-time factor 40.
In each, every swimmer ends at rest within 0.05 m of its goal, and every swimmer's cycles in
the bag start at the same instants with the same periods (a frequency change lands at the same
boundary for all, at each of these real-time factors).
4. Bad fleet files: both nodes exit with status 2 and one line naming the file's field.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import START_TIMEOUT, read_live_bag, wait_for

from swimmer_sim import supervisor as sv

pytestmark = pytest.mark.ros

TOLERANCE = 0.05
FLEET_START = 120.0        # s: fleet_steer_node builds N direction maps before it is ready


@pytest.fixture(scope="module", autouse=True)
def warm_kernels():
    """Compile (or load from cache) the kernels before the first node starts."""
    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper

    stepper = SwimmerStepper(Inchworm(make_drag("synovial")), frequency=1.0)
    stepper.advance_to(1.5)
    stepper.request_frequency(0.0)
    stepper.advance_to(3.5)


class FleetRun:
    """The fleet's nodes under a Supervisor, a bag, and an in-process listener."""

    def __init__(self, tmp_path: Path, env: dict, context, fleet: str):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from swimmer_sim.fleet import load_fleet

        self.path = sv.fleet_file(fleet)
        self.fleet = load_fleet(self.path)
        self.bag = tmp_path / "bag"
        self.sup = sv.Supervisor(log_dir=tmp_path / "logs", env=env)
        self.node = rclpy.create_node("fleet_scenario", context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.status: list = []
        self.node.create_subscription(
            DiagnosticStatus, "/fleet_status", self.status.append,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.goal_pubs = {}

    def start(self, rtf: float, goals: dict | None = None, publish_rate: float = 10.0):
        spec = sv.fleet_recorder(self.bag, self.path)
        spec.start_timeout = START_TIMEOUT
        self.sup.start(spec)
        spec = sv.fleet_sim_node(self.path, real_time_factor=rtf, publish_rate=publish_rate)
        spec.start_timeout = START_TIMEOUT
        self.sup.start(spec)
        # Goals from the file start the steering at once: the recorder has to hold every
        # swimmer's topics before, or the bag misses the first cycles of some (CI: one of a
        # pair's, where the recorder discovered the swimmers' topics 3 s after the sim began;
        # the sim holds still until the first drive frequency).
        topics = [f"/{name}/{topic}" for name in self.fleet.names for topic in ("odom", "cycle")]
        self.wait(lambda: self.sup.recorder_subscribed(topics), START_TIMEOUT,
                  "the recorder to subscribe to every swimmer's odom and cycle")
        spec = sv.fleet_steer_node(self.path, goals=goals, tolerance=TOLERANCE)
        spec.start_timeout = FLEET_START
        self.sup.start(spec)

    def spin(self, seconds=0.02):
        self.executor.spin_once(timeout_sec=seconds)

    def wait(self, predicate, timeout, message):
        def ok():
            self.sup.check()
            return predicate()

        wait_for(ok, timeout, spin=self.spin, message=message)

    def values(self, msg) -> dict:
        return {kv.key: kv.value for kv in msg.values}

    def wait_mode(self, mode, goals, timeout):
        """Until the fleet's status says ``mode`` for these goals {name: m}."""
        def done():
            if not self.status:
                return False
            values = self.values(self.status[-1])
            return self.status[-1].message == mode and all(
                values.get(f"{name}.goal") and float(values[f"{name}.goal"]) == goal
                for name, goal in goals.items())
        self.wait(done, timeout, f"fleet_status {mode} for goals {goals}")

    def wait_recorded_mode(self, mode, timeout):
        """Until the recorder's flushed chunks hold a ``/fleet_status`` saying ``mode``. The
        recorder gets the status on its own subscription: stopping the nodes as soon as this
        node has seen it once left a bag without it (1 run of 5)."""
        next_read = [0.0]

        def recorded():
            if time.monotonic() < next_read[0]:
                return False
            next_read[0] = time.monotonic() + 0.25           # (a scan of the whole file)
            return read_live_bag(self.bag, lambda bag: any(
                m.message.message == mode for m in bag.messages(["/fleet_status"])), False)

        self.wait(recorded, timeout, f"a recorded /fleet_status saying {mode}")

    def send_goals(self, goals: dict, timeout=20.0):
        """Publish each swimmer's goal on its topic once fleet_steer_node and the recorder
        are matched at the DDS level (a message before the match would be lost)."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from swimmer_sim.nodes.command_publisher import CommandPublisher

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        for name in goals:
            if name not in self.goal_pubs:
                self.goal_pubs[name] = CommandPublisher(self.node, f"/{name}/goal", qos)
        self.wait(lambda: all(p.matched >= 2 for p in self.goal_pubs.values()), timeout,
                  "fleet_steer_node and the recorder to match the goal publishers")
        for name, goal in goals.items():
            self.goal_pubs[name].publish(goal)

    def stop(self):
        codes = self.sup.stop()
        for name, code in codes.items():
            log = self.sup.get(name).log_text()
            if name == "recorder" and code == 1 and "recorder: wrote" in log:
                continue          # the known rclpy shutdown race after the bag was finished
            assert code == 0, f"{name} exited {code}:\n{log[-3000:]}"

    def log(self, name) -> str:
        return self.sup.get(name).log_text()

    def report(self) -> str:
        return "\n".join(f"--- {p.name} ({p.log_path}):\n{p.log_tail(30)}"
                         for p in self.sup.processes)

    def close(self):
        try:
            self.sup.stop()
        finally:
            self.executor.shutdown(timeout_sec=1.0)
            self.node.destroy_node()


@pytest.fixture
def fleet_run(tmp_path, ros_env, rclpy_context):
    runs = []

    def make(fleet):
        run = FleetRun(tmp_path, ros_env, rclpy_context, fleet)
        runs.append(run)
        return run

    yield make
    for run in runs:
        run.close()


def read_bag(run):
    """Per swimmer trajectory and cycle table, the commands and the statuses of the bag."""
    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.recording.tables import com_trajectory, cycle_table

    with open_bag(run.bag) as bag:
        assert bag.complete
        traj = {n: com_trajectory(bag, namespace=n) for n in run.fleet.names}
        cycles = {n: cycle_table(bag, namespace=n) for n in run.fleet.names}
        commands = [(m.log_time_ns, m.message.data) for m in bag.messages([sv.FIELD_TOPIC])]
        status = [(m.log_time_ns, m.message) for m in bag.messages(["/fleet_status"])]
        frames = {n: {m.message.header.frame_id + ">" + m.message.child_frame_id
                      for m in bag.messages([f"/{n}/odom"])} for n in run.fleet.names}
    return traj, cycles, commands, status, frames


def assert_reached(run, traj, goals):
    for name, goal in goals.items():
        x, v = traj[name]["x"][-1], traj[name]["v"][-1]
        assert abs(x - goal) <= TOLERANCE, (name, x, goal)
        assert abs(v) < 1e-2, (name, v)


def assert_lockstep(cycles, names, *, switched):
    """Every swimmer's cycles: the same starts and periods (they switched together); with
    ``switched``, at two periods at least (for goals that no one frequency's steps reach)."""
    reference = cycles[names[0]]
    assert reference.size > 0
    for name in names[1:]:
        assert cycles[name].size == reference.size
        np.testing.assert_array_equal(cycles[name]["start"], reference["start"])
        np.testing.assert_array_equal(cycles[name]["period"], reference["period"])
    if switched:
        assert len(set(reference["period"].tolist())) >= 2


def steer_to_file_goals(fleet_run, fleet, rtf, timeout, switched):
    run = fleet_run(fleet)
    goals = {s.name: s.goal for s in run.fleet.swimmers}
    try:
        run.start(rtf)
        run.wait_mode("holding", goals, timeout)
        holding = run.status[-1]
        run.wait_recorded_mode("holding", 20.0)
        run.stop()
        traj, cycles, commands, status, frames = read_bag(run)
        values = run.values(holding)
        for name in goals:
            assert abs(float(values[f"{name}.distance_to_goal"])) <= TOLERANCE
        assert values["commanded_frequency"] == "0"
        assert_reached(run, traj, goals)
        assert_lockstep(cycles, run.fleet.names, switched=switched)
        assert commands and commands[-1][1] == 0.0 and any(f > 0 for _, f in commands)
        assert any(s.message == "holding" for _, s in status)
        for name in goals:
            assert frames[name] == {f"{name}/odom>{name}/base_link"}
    except BaseException:
        print(run.report(), file=sys.stdout)
        raise
    print(f"\n{fleet}: " + ", ".join(f"{n} at {traj[n]['x'][-1]:+.4f} m (goal {g:+.2f})"
                                     for n, g in goals.items())
          + f"; {len(commands)} commands, {cycles[run.fleet.names[0]].size} cycles")
    return run, values


def test_pair_to_goals_of_opposite_sign(fleet_run):
    # no one frequency's cycles (first, steady, glide) end within the tolerance of both goals
    # (the closest, 55 at 0.356 Hz, misses by 0.060 m): the frequency must change
    run, _ = steer_to_file_goals(fleet_run, "pair", rtf=20.0, timeout=90.0, switched=True)
    assert run.fleet.goals[0] > 0 > run.fleet.goals[1]
    assert "controllable" in run.log("fleet_steer_node")


def test_trio_to_three_goals(fleet_run):
    # 7 cycles at 0.424 Hz end within 0.015 m of all three goals: one frequency may do
    run, _ = steer_to_file_goals(fleet_run, "trio", rtf=10.0, timeout=90.0, switched=False)
    assert len(set(run.fleet.goals)) == 3


def test_uncontrollable_fleet_unreachable_then_reached_inside_its_cone(fleet_run):
    """mirrored_pair.yaml: goals (0.2, 0.2) are off the line x_2 = -x_1 its steps span:
    unreachable, reported with the reason, and no command is sent; then goals (0.2, -0.2) on
    the line, on the goal topics: reached."""
    run = fleet_run("mirrored_pair")
    outside = {"s1": 0.2, "s2": 0.2}
    inside = {"s1": 0.2, "s2": -0.2}
    try:
        run.start(40.0, goals=outside)
        run.wait_mode("unreachable", outside, 30.0)
        unreachable = run.status[-1]
        deadline = time.monotonic() + 1.0           # nothing is commanded afterwards either
        while time.monotonic() < deadline:
            run.spin(0.05)
        sent_at = time.time_ns()
        run.send_goals(inside)
        run.wait_mode("holding", inside, 60.0)
        run.stop()
        traj, cycles, commands, status, _ = read_bag(run)
        values = run.values(unreachable)
        assert unreachable.level == b"\x02"
        assert "outside the positive cone" in values["reason"] and "(+0.707, +0.707)" in values[
            "reason"]
        assert "NOT controllable" in run.log("fleet_steer_node")
        # the bag: the unreachable status, and not a single frequency command before the goals
        # inside the cone were sent
        first_unreachable = min(t for t, s in status if s.message == "unreachable")
        assert first_unreachable < sent_at
        assert commands and all(t > sent_at for t, _ in commands), commands[:3]
        for name in inside:                   # at rest at x = 0 until the first cycle
            before = traj[name]["x"][traj[name]["t"] < cycles[name]["start"][0]]
            assert before.size and np.all(before == 0.0)
        assert_reached(run, traj, inside)
        # every step of this fleet is on the goals' line: one frequency can do it (CI: six
        # cycles at 0.2346 Hz, where a quiet run takes three and two at 0.1678 Hz)
        assert_lockstep(cycles, run.fleet.names, switched=False)
    except BaseException:
        print(run.report(), file=sys.stdout)
        raise


@pytest.mark.parametrize("node", ["fleet_sim_node", "fleet_steer_node"])
@pytest.mark.parametrize("content, field", [
    ("fluid: synovial\nswimmers:\n  - {name: s1, m1: -1.0}\n", "swimmers[0].m1"),
    ("fluid: synovial\nswimmers:\n  - {name: s1, wings: 2}\n", "swimmers[0].wings"),
], ids=["negative mass", "unknown field"])
def test_bad_fleet_file_exits_2(start_node, tmp_path, node, content, field):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    proc = start_node(node, "-p", f"fleet_file:={path}")
    proc.wait(timeout=START_TIMEOUT)
    code, output = proc.stop()
    assert code == 2, output
    errors = [line for line in output.splitlines() if "error" in line]
    assert len(errors) == 1 and f"{field}:" in errors[0], output
    assert errors[0].startswith(f"{node}: error: parameter 'fleet_file': fleet file ")
    assert "Traceback" not in output


def test_missing_fleet_file_parameter_exits_2(start_node):
    proc = start_node("fleet_sim_node")
    proc.wait(timeout=START_TIMEOUT)
    code, output = proc.stop()
    assert code == 2 and "parameter 'fleet_file': must be set" in output, output


def test_fleet_nodes_in_process(rclpy_context):
    """In process: fleet_sim_node's per-swimmer topics and frames, its refusals;
    fleet_steer_node's goals from the file and from ``<name>.goal`` parameters, refusals."""
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from swimmer_sim.nodes.fleet_sim_node import FleetSimNode
    from swimmer_sim.nodes.fleet_steer_node import FleetSteerNode

    trio = sv.fleet_file("trio")
    ns = "/fleet_in_process"
    sim = FleetSimNode(context=rclpy_context, autostart=False, namespace=ns, cli_args=[
        "--ros-args", "-p", f"fleet_file:={trio}", "-p", "publish_rate:=20.0",
        "-p", "publish_clock:=false", "-p", "frequency_topic:=field/drive_frequency"])
    import rclpy

    listener = rclpy.create_node("listener", context=rclpy_context, namespace=ns)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(sim.node)
    executor.add_node(listener)
    got = {"odom": [], "cycle": []}
    for name in ("s1", "s2", "s3"):
        listener.create_subscription(Odometry, f"{name}/odom",
                                     lambda m, n=name: got["odom"].append((n, m)), 1000)
        listener.create_subscription(Vector3Stamped, f"{name}/cycle",
                                     lambda m, n=name: got["cycle"].append((n, m)), 1000)
    steer = None
    try:
        assert sim.frequency_topic == "field/drive_frequency" and len(sim.swimmers) == 3
        assert sim.command_frequency(2.0) and not sim.command_frequency(-1.0)
        assert not sim.command_frequency(math.inf) and sim.commands_refused == 2
        wait_for(lambda: all(w.odom_pub.get_subscription_count() and
                             w.cycle_pub.get_subscription_count() for w in sim.swimmers),
                 10.0, spin=lambda t: executor.spin_once(timeout_sec=t),
                 message="the listener's readers matched with every swimmer's publishers")
        sim.advance_samples(40)         # t = 0 .. 1.95 s: three whole 0.5 s cycles
        wait_for(lambda: len(got["odom"]) >= 120 and len(got["cycle"]) >= 9, 10.0,
                 spin=lambda t: executor.spin_once(timeout_sec=t), message="the messages")
        frames = {(n, m.header.frame_id, m.child_frame_id) for n, m in got["odom"]}
        assert frames == {(n, f"{n}/odom", f"{n}/base_link") for n in ("s1", "s2", "s3")}
        starts = {}
        for n, m in got["cycle"]:
            starts.setdefault(n, []).append((m.header.stamp.sec, m.header.stamp.nanosec,
                                             m.vector.y))
        assert starts["s1"] == starts["s2"] == starts["s3"] and len(starts["s1"]) == 3
        (result,) = sim.node.set_parameters([Parameter("fleet_file", value="other.yaml")])
        assert not result.successful and "fleet_file" in result.reason

        mirrored = sv.fleet_file("mirrored_pair")
        steer = FleetSteerNode(context=rclpy_context, namespace=ns, cli_args=[
            "--ros-args", "-p", f"fleet_file:={mirrored}", "-p", "map_samples:=8.0",
            "-p", "s2.goal:=-0.3", "-p", "status_rate:=0.0"])
        assert steer.planner.goals.tolist() == [0.2, -0.3]       # s1 from the file
        assert not steer.controllability.controllable
        (result,) = steer.node.set_parameters([Parameter("s1.goal", value=0.3)])
        assert result.successful and steer.planner.goals.tolist() == [0.3, -0.3]
        for name, value in (("tolerance", -1.0), ("s1.goal", math.inf),
                            ("max_frequency", 3.0), ("fleet_file", "x.yaml")):
            (result,) = steer.node.set_parameters([Parameter(name, value=value)])
            assert not result.successful and name in result.reason, (name, result)
        (result,) = steer.node.set_parameters([Parameter("tolerance", value=0.08)])
        assert result.successful and steer.planner.settings.tolerance == 0.08
    finally:
        executor.shutdown(timeout_sec=1.0)
        listener.destroy_node()
        if steer is not None:
            steer.destroy()
        sim.destroy()


def test_command_in_force_reaches_a_late_subscriber(rclpy_context):
    """The steering nodes' CommandPublisher: a subscription that matches after the command
    gets the command in force; before the first command nothing is sent."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from swimmer_sim.nodes.command_publisher import CommandPublisher

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    talker = rclpy.create_node("talker", context=rclpy_context, namespace="/late")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(talker)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    listeners = []
    try:
        pub = CommandPublisher(talker, "field/drive_frequency", qos)
        early = rclpy.create_node("early", context=rclpy_context, namespace="/late")
        listeners.append(early)
        executor.add_node(early)
        got_early = []
        early.create_subscription(Float64, "field/drive_frequency",
                                  lambda m: got_early.append(m.data), qos)
        wait_for(lambda: pub.matched == 1, 10.0, spin=spin, message="the first match")
        assert pub.sent == 0 and got_early == []          # nothing in force yet
        pub.publish(0.7)
        wait_for(lambda: got_early == [0.7], 10.0, spin=spin, message="the command")
        late = rclpy.create_node("late", context=rclpy_context, namespace="/late")
        listeners.append(late)
        executor.add_node(late)
        got_late = []
        late.create_subscription(Float64, "field/drive_frequency",
                                 lambda m: got_late.append(m.data), qos)
        wait_for(lambda: got_late == [0.7], 10.0, spin=spin,
                 message="the command in force at the late subscriber")
        assert pub.resent == 1 and pub.matched == 2 and pub.last == 0.7
    finally:
        executor.shutdown(timeout_sec=1.0)
        for node in listeners:
            node.destroy_node()
        talker.destroy_node()


def test_fleet_sim_node_start_paused(rclpy_context):
    """start_paused: no time passes and nothing is published until the pause service resumes;
    it applies at start-up only."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_srvs.srv import SetBool

    from swimmer_sim.nodes.fleet_sim_node import FleetSimNode

    sim = FleetSimNode(context=rclpy_context, namespace="/start_paused", cli_args=[
        "--ros-args", "-p", f"fleet_file:={sv.fleet_file('pair')}", "-p", "publish_rate:=20.0",
        "-p", "real_time_factor:=10.0", "-p", "start_paused:=true"])
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(sim.node)
    try:
        assert sim.paused and sim._timer.is_canceled() and sim.samples_published == 0
        (result,) = sim.node.set_parameters([Parameter("start_paused", value=False)])
        assert not result.successful and "start-up only" in result.reason
        response = sim._on_pause(SetBool.Request(data=False), SetBool.Response())
        assert response.success and "resumed at t = 0 s" in response.message
        wait_for(lambda: sim.samples_published > 0, 10.0,
                 spin=lambda t: executor.spin_once(timeout_sec=t), message="the first samples")
        assert not sim.paused
    finally:
        executor.shutdown(timeout_sec=1.0)
        sim.destroy()
