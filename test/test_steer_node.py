"""steer_node against sim_node, both as subprocesses (the console scripts of the venv).

Each test runs in this run's isolated ROS domain (conftest), listens with an in-process node,
and bounds every wait. Expected times to goal come from the direction map alone (steady
periodic orbits of :func:`swimmer_sim.physics.atlas.direction_map`, an independent computation):
the least total period of a sequence of cycles whose map steps add up to the distance within
half the tolerance (:func:`map_time_to_cover`).

The simulation runs faster than real time; at a real-time factor R a cycle of period T lasts
T / R of wall time, and steer_node has to receive a cycle summary and answer before the cycle
after it starts. The tests keep T / R >= ~40 ms for the cycles the steering uses.
"""

from __future__ import annotations

import math
import re
import signal
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from conftest import START_TIMEOUT, wait_for, wait_for_nodes

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures("warm_kernels")]

ROOT = Path(__file__).resolve().parents[1]
SYNOVIAL = ROOT / "config" / "synovial.yaml"
M1 = 2.0**-8
MAX_FREQUENCY = 5.0          # Hz: the backward band's steps peak at ~0.5 m per cycle near it
TOLERANCE = 0.03


def map_time_to_cover(dmap, distance, tolerance, points=600):
    """Least total period (s) of cycles whose direction-map steps sum to ``distance`` (m).

    The map's net displacement per cycle is interpolated (linearly in log f) between its
    samples; a plan ends when the remainder is within tolerance / 2. Dynamic programming on
    a 1 mm grid of the distance.
    """
    f = np.geomspace(dmap.frequencies[0], dmap.frequencies[-1], points)
    step = np.interp(np.log(f), np.log(dmap.frequencies), dmap.net_displacement_per_cycle)
    sign = np.sign(distance)
    ok = sign * step > 1e-6
    step, period = np.abs(step[ok]), 1.0 / f[ok]
    h = 1e-3
    n = int(math.ceil(abs(distance) / h)) + 1
    best = np.full(n, np.inf)        # best[k]: time to cover k * h
    reach = tolerance / 2
    for k in range(n):
        d = k * h
        if d <= reach:
            best[k] = 0.0
            continue
        rest = d - step
        # remainder within reach (overshoot allowed up to reach) or a previous grid point
        land = np.abs(rest) <= reach
        cost = np.where(land, period, np.inf)
        inner = (rest > reach)
        idx = np.clip(np.round(rest / h).astype(int), 0, n - 1)
        cost = np.minimum(cost, np.where(inner, period + best[idx], np.inf))
        best[k] = cost.min()
    return float(best[-1])


def stamp(s):
    return s.sec + s.nanosec * 1e-9


class Probe:
    """Listener node: odom, cycles, commands and status; publishes goals."""

    def __init__(self, context, namespace):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        self.namespace = namespace
        self.node = rclpy.create_node("steer_probe", context=context, namespace=namespace)
        self.odom, self.cycles, self.commands, self.status = [], [], [], []
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.node.create_subscription(
            Odometry, "odom",
            lambda m: self.odom.append((stamp(m.header.stamp), m.pose.pose.position.x,
                                        m.twist.twist.linear.x)), 1000)
        self.node.create_subscription(
            Vector3Stamped, "cycle",
            lambda m: self.cycles.append((stamp(m.header.stamp), m.vector.x, m.vector.y)), 1000)
        self.node.create_subscription(
            Float64, "drive_frequency",
            lambda m: self.commands.append((self.sim_time, m.data)), reliable)
        self.node.create_subscription(DiagnosticStatus, "steer_status", self.status.append,
                                      reliable)
        self.goal_pub = self.node.create_publisher(Float64, "goal", reliable)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.spin = lambda t: self.executor.spin_once(timeout_sec=t)
        self._Float64 = Float64

    @property
    def sim_time(self):
        return self.odom[-1][0] if self.odom else 0.0

    def values(self, msg=None):
        msg = msg if msg is not None else self.status[-1]
        return {kv.key: kv.value for kv in msg.values}

    def send_goal(self, goal):
        self.goal_pub.publish(self._Float64(data=float(goal)))

    def wait_holding(self, goal, timeout, procs):
        def done():
            if not self.status:
                return False
            last = self.status[-1]
            return last.message == "holding" and float(self.values(last)["goal"]) == goal
        wait_for_nodes(procs, done, timeout, spin=self.spin, interval=0.02,
                       message=f"steer_node holding at goal {goal} m")
        # this listener may lag behind the odom stream: catch up to the swimmer at rest
        end = self.cycles[-1][0] + self.cycles[-1][2] if self.cycles else 0.0
        wait_for(lambda: self.odom and self.odom[-1][0] > end + 0.2
                 and abs(self.odom[-1][2]) < 1e-3, 20.0, spin=self.spin,
                 message="odom of the swimmer at rest")

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def _set_rtf(probe, value):
    """Set sim_node's real_time_factor through the parameter service."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    client = probe.node.create_client(SetParameters, f"{probe.namespace}/sim_node/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    request = SetParameters.Request()
    request.parameters = [Parameter("real_time_factor", value=float(value)).to_parameter_msg()]
    future = client.call_async(request)
    wait_for(future.done, 10.0, spin=probe.spin, message="set real_time_factor")
    assert future.result().results[0].successful
    probe.node.destroy_client(client)


def settle_time(odom, goal, tolerance, t0, t1):
    """First sim time in [t0, t1] after which the swimmer stays within tolerance of goal."""
    inside = None
    for t, x, _ in odom:
        if t < t0 or t > t1:
            continue
        if abs(x - goal) > tolerance:
            inside = None
        elif inside is None:
            inside = t
    return inside


def _nodes(start_node, sim_args, steer_args):
    """sim_node and steer_node in a namespace of their own (relative topic names), so that no
    other node of the machine's ROS domain can interfere; returns (sim, steer, namespace)."""
    namespace = f"/steer_test_{uuid.uuid4().hex[:8]}"
    ns = ["-r", f"__ns:={namespace}"]
    sim = start_node("sim_node", *sim_args, "-p", "drive_frequency:=0.0",
                     "-p", "publish_clock:=false", "-p", "publish_rate:=50.0", *ns)
    steer = start_node("steer_node", *steer_args, *ns)
    return sim, steer, namespace


def _wait_ready(probe, procs):
    # matched on both ends: the probe's goal writer with steer_node's reader, and each of the
    # probe's readers with its publisher (get_*_count are DDS match counts, not the graph)
    def ready():
        return (probe.status and probe.odom
                and probe.goal_pub.get_subscription_count() > 0
                and all(sub.get_publisher_count() > 0 for sub in probe.node.subscriptions))
    wait_for_nodes(procs, ready, START_TIMEOUT, spin=probe.spin,
                   message="sim_node and steer_node")


@pytest.mark.realtime
def test_steers_to_goals_ahead_and_behind(rclpy_context, start_node):
    """Synovial, m1 = 2^-8 kg: +0.5 m (forward band) then -0.5 m (backward band).

    The forward leg runs ~15 cycles of ~4 s at real-time factor 20; the backward leg, one or two
    cycles of 0.36 s, at 1 (the factor changes only the pacing, not the physics). Each time
    to goal is from the start of the leg's first cycle until the swimmer stays within the
    tolerance, and must be within 30 % of :func:`map_time_to_cover`. steer_node's commands
    must reach sim_node within a cycle of wall time / rtf (0.2 s, 0.36 s): realtime, because
    on a loaded machine a late command costs the backward leg a cycle (seen at rtf 2 with the
    other pytest worker and another process busy: 1.08 s for 0.40 s predicted).
    """
    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.atlas import direction_map

    dmap = direction_map(Inchworm(make_drag("synovial"), m1=M1),
                         dict(amplitude=1.0, contraction_ratio=0.2),
                         np.geomspace(0.01, MAX_FREQUENCY, 40), refine=False, rtol=1e-8)
    common = ["--params-file", str(SYNOVIAL), "-p", f"max_frequency:={MAX_FREQUENCY}"]
    sim, steer, namespace = _nodes(start_node, [*common, "-p", "real_time_factor:=20.0"],
                        [*common, "-p", f"tolerance:={TOLERANCE}"])
    probe = Probe(rclpy_context, namespace)
    failure = None
    try:
        _wait_ready(probe, (sim, steer))
        first = probe.values()
        assert float(first["best_forward_frequency"]) < dmap.flips[0] < float(
            first["best_backward_frequency"])
        results = []
        x0 = probe.odom[-1][1]
        for goal, rtf in ((0.5, 20.0), (-0.5, 1.0)):
            _set_rtf(probe, rtf)
            start_cycles = len(probe.cycles)
            start_commands = len(probe.commands)
            predicted = map_time_to_cover(dmap, goal - x0, TOLERANCE)
            probe.send_goal(goal)
            probe.wait_holding(goal, 10.0 + 4.0 * predicted / rtf, (sim, steer))
            t_start = probe.cycles[start_cycles][0]          # the leg's first cycle starts
            t_end = probe.sim_time
            reached = settle_time(probe.odom, goal, TOLERANCE, t_start, t_end)
            publishers = len(probe.node.get_publishers_info_by_topic(f"{namespace}/odom"))
            assert reached is not None, (t_start, t_end, probe.odom[-3:], probe.commands,
                                         probe.cycles[-4:], publishers)
            x_end = probe.odom[-1][1]
            assert abs(x_end - goal) <= TOLERANCE
            commands = [f for _, f in probe.commands[start_commands:]]
            results.append((goal, reached - t_start, predicted, commands))
            x0 = x_end
    except AssertionError as exc:
        failure = exc
    finally:
        probe.close()
        code_steer, output = steer.stop()
        code_sim, sim_output = sim.stop()
    if failure is not None:
        raise AssertionError(f"{failure}\nsteer_node's log:\n{output[-5000:]}\nsim_node's log:"
                             f"\n{sim_output[-3000:]}") from failure
    assert code_steer == 0 and code_sim == 0, output + sim_output
    print("\n".join(f"goal {g:+.2f} m: reached in {t:.3f} s of simulation time, direction map "
                    f"predicts {p:.3f} s; commands {np.round(c, 4).tolist()}"
                    for g, t, p, c in results))
    (g1, t1, p1, c1), (g2, t2, p2, c2) = results
    # the forward goal uses the forward band, the backward goal the backward band
    moving1 = [f for f in c1 if f > 0]
    moving2 = [f for f in c2 if f > 0]
    assert moving1 and all(dmap.direction_at(f) > 0 for f in moving1), c1
    assert moving2 and any(dmap.direction_at(f) < 0 for f in moving2), c2
    assert c1[-1] == 0.0 and c2[-1] == 0.0
    assert t1 == pytest.approx(p1, rel=0.3)
    assert t2 == pytest.approx(p2, rel=0.3)
    assert "fastest forward" in output and "fastest backward" in output
    assert "goal 0.5 m reached" in output and "goal -0.5 m reached" in output


@pytest.mark.parametrize("fluid, m1", [("blood_tapered", M1), ("synovial", 2.0**-9)],
                         ids=["blood_tapered", "m1=2^-9"])
def test_reaches_goal_with_a_wrong_model(rclpy_context, start_node, fluid, m1):
    """steer_node believes synovial at m1 = 2^-8 kg; the simulation runs another swimmer.

    Blood (tapered arteries) moves backward at every frequency of the synovial model's bands
    (its own forward band lies below 0.05 Hz, with a few mm per cycle), so the goal is behind
    the swimmer: -0.5 m. The model is first trusted, then found wrong, and steer_node goes on
    with what it measured.
    """
    goal = -0.5
    steer_args = ["--params-file", str(SYNOVIAL), "-p", f"max_frequency:={MAX_FREQUENCY}"]
    sim_args = ["--params-file", str(ROOT / "config" / f"{fluid}.yaml"), "-p", f"m1:={m1!r}",
                "-p", f"max_frequency:={MAX_FREQUENCY}", "-p", "real_time_factor:=2.0"]
    sim, steer, namespace = _nodes(start_node, sim_args, steer_args)
    probe = Probe(rclpy_context, namespace)
    failure = None
    try:
        _wait_ready(probe, (sim, steer))
        wall0 = time.monotonic()
        start_cycles = len(probe.cycles)
        probe.send_goal(goal)
        probe.wait_holding(goal, 120.0, (sim, steer))
        wall = time.monotonic() - wall0
        t_start = probe.cycles[start_cycles][0]
        reached = settle_time(probe.odom, goal, TOLERANCE, t_start, probe.sim_time)
        x_end = probe.odom[-1][1]
        values = probe.values()
        level = probe.status[-1].level
    except AssertionError as exc:
        failure = exc
    finally:
        probe.close()
        code_steer, output = steer.stop()
        code_sim, sim_output = sim.stop()
    if failure is not None:
        raise AssertionError(f"{failure}\nsteer_node's log:\n{output[-6000:]}") from failure
    assert code_steer == 0 and code_sim == 0, output + sim_output
    print(f"\nsimulating {fluid} at m1 = {m1:g} kg, steering with the synovial m1 = 2^-8 kg "
          f"model: goal {goal} m reached in {reached - t_start:.2f} s of simulation time "
          f"({wall:.1f} s wall at real-time factor 2), at rest at {x_end:+.4f} m; "
          f"{values['moves']} moves, {values['probes']} probes")
    assert abs(x_end - goal) <= TOLERANCE
    assert values["model_source"] == "measured"
    assert level == b"\x01"                      # WARN: steering on measured values
    assert "model disagrees with measurements" in output


@pytest.mark.parametrize("goal", [0.5, -0.5])
def test_unreachable_goal_is_reported_without_driving(rclpy_context, start_node, goal):
    """Newtonian drag: no frequency moves the swimmer (scallop theorem) either way."""
    config = ["--params-file", str(ROOT / "config" / "newtonian.yaml"),
              "-p", f"max_frequency:={MAX_FREQUENCY}"]
    sim, steer, namespace = _nodes(start_node, [*config, "-p", "real_time_factor:=5.0"], config)
    probe = Probe(rclpy_context, namespace)
    try:
        _wait_ready(probe, (sim, steer))
        probe.send_goal(goal)
        wait_for(lambda: probe.status[-1].message == "unreachable", 10.0, spin=probe.spin,
                 message="status unreachable")
        status = probe.status[-1]
        deadline = time.monotonic() + 2.0           # nothing is commanded afterwards either
        while time.monotonic() < deadline:
            probe.spin(0.05)
        values = probe.values()
        x_end = probe.odom[-1][1]
        cycles = list(probe.cycles)
    finally:
        probe.close()
        code_steer, output = steer.stop()
        code_sim, _ = sim.stop()
    assert code_steer == 0 and code_sim == 0, output
    word = "forward" if goal > 0 else "backward"
    print(f"\nstatus: {status.message}, reason: {values['reason']}")
    assert status.level == b"\x02"                 # ERROR
    assert probe.status[-1].message == "unreachable"
    assert "unreachable" in values["reason"] and word in values["reason"]
    assert f"goal {goal:g} m unreachable: no drive frequency" in output
    assert all(f == 0.0 for _, f in probe.commands), probe.commands
    assert not cycles and x_end == 0.0


def test_sigterm_stops_it_with_status_0(rclpy_context, start_node):
    """Waiting for a goal without any message (only the spin loop's timeout wakes it)."""
    namespace = f"/steer_test_{uuid.uuid4().hex[:8]}"
    steer = start_node("steer_node", "--params-file", str(SYNOVIAL), "-p",
                       f"max_frequency:={MAX_FREQUENCY}", "-p", "map_samples:=8.0", "-p",
                       "status_rate:=0.0", "-r", f"__ns:={namespace}")
    probe = Probe(rclpy_context, namespace)
    try:
        # with status_rate 0 the one status at start-up may precede discovery: wait for the
        # goal subscription, made once the direction map is built
        wait_for_nodes([steer], lambda: probe.goal_pub.get_subscription_count() > 0,
                       START_TIMEOUT, spin=probe.spin, message="steer_node to subscribe goal")
        time.sleep(0.5)    # the scenario: the signal finds it idle in its spin loop's wait
    finally:
        probe.close()
        started = time.monotonic()
        code, output = steer.stop(signal.SIGTERM)
    assert code == 0, output
    assert "Traceback" not in output, output
    assert time.monotonic() - started < 10.0


def test_bad_params_file_exits_2(start_node, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("/**:\n  ros__parameters:\n    fluid: synovial\n    hysteresis: -0.1\n")
    steer = start_node("steer_node", "--params-file", str(path))
    steer.wait(timeout=START_TIMEOUT)
    code, output = steer.stop()
    assert code == 2, output
    assert "steer_node: error: parameter 'hysteresis'" in output and "Traceback" not in output


def test_parameters_config_file_and_refusals(rclpy_context, tmp_path):
    """In process: the shared params file, run-time goal/tolerance, refusals naming the name."""
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter

    from swimmer_sim.config import ParameterError
    from swimmer_sim.nodes.steer_node import SteerNode

    path = ROOT / "config" / "steer_synovial.yaml"
    steer = SteerNode(context=rclpy_context, cli_args=["--ros-args", "--params-file", str(path),
                                                       "-p", "map_samples:=10.0"])
    try:
        node = steer.node
        assert steer.config.fluid == "synovial" and steer.config.m1 == M1
        assert steer.table.frequency[-1] == MAX_FREQUENCY
        assert steer.planner.settings.tolerance == 0.03
        for name in ("goal", "tolerance", "hysteresis", "min_frequency", "rest_speed"):
            desc = node.describe_parameters([name])[0]
            assert desc.description and desc.type == ParameterType.PARAMETER_DOUBLE
        assert node.describe_parameters(["tolerance"])[0].floating_point_range
        for name, value in (("tolerance", -1.0), ("tolerance", "wide"), ("hysteresis", -0.1),
                            ("m1", 0.5), ("max_frequency", 10.0), ("goal", math.inf)):
            (result,) = node.set_parameters([Parameter(name, value=value)])
            assert not result.successful and re.search(rf"\b{name}\b", result.reason), (
                name, result)
        (result,) = node.set_parameters([Parameter("tolerance", value=0.05)])
        assert result.successful and steer.planner.settings.tolerance == 0.05
        (result,) = node.set_parameters([Parameter("goal", value=0.3)])
        assert result.successful and steer.planner.goal == 0.3
        (result,) = node.set_parameters([Parameter("goal", value=math.nan)])
        assert result.successful and steer.planner.goal is None
    finally:
        steer.destroy()
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    fluid: synovial\n    tolerance: -1.0\n")
    with pytest.raises(ParameterError) as info:
        SteerNode(context=rclpy_context, cli_args=["--ros-args", "--params-file", str(bad)])
    assert info.value.name == "tolerance"


def test_command_in_force_reaches_a_late_subscriber(rclpy_context):
    """In process: steer_node commands on change only, so a subscription that matches after
    the command went out (sim_node or a recorder discovered late) gets it sent again."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from swimmer_sim.nodes.steer_node import SteerNode

    path = ROOT / "config" / "steer_synovial.yaml"
    steer = SteerNode(context=rclpy_context, cli_args=[
        "--ros-args", "--params-file", str(path), "-p", "map_samples:=10.0",
        "-p", "status_rate:=0.0", "-p", "goal:=0.5", "-r", "__ns:=/late"])
    node = rclpy.create_node("late_probe", namespace="/late", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(steer.node)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    try:
        early = []
        node.create_subscription(Float64, "drive_frequency", lambda m: early.append(m.data),
                                 reliable)
        odom_pub = node.create_publisher(Odometry, "odom", 100)
        wait_for(lambda: (odom_pub.get_subscription_count() > 0
                          and steer.commands.publisher.get_subscription_count() > 0), 10.0,
                 spin=spin, message="steer_node matched with the probe")
        odom = Odometry()
        for k in range(20):                  # at rest at x = 0 for 0.2 s of simulation
            odom.header.stamp.nanosec = k * 10_000_000
            odom_pub.publish(odom)
        wait_for(lambda: early, 10.0, spin=spin, message="steer_node's first command")
        commanded = early[-1]
        assert commanded > 0
        late = []
        sub = node.create_subscription(Float64, "drive_frequency", lambda m: late.append(m.data),
                                       reliable)
        wait_for(lambda: late, 10.0, spin=spin,
                 message=f"the command in force for a late subscriber "
                         f"(matched publishers {sub.get_publisher_count()})")
        assert late == [commanded] and early[-1] == commanded     # the same command, again
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        steer.destroy()
