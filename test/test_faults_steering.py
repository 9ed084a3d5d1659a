"""Steering under faults (issue 15, item 3): a simulation killed and started again, publishers of
the wrong type, goals through the parameter (issue 16, item 7).

1. steer_node + sim_node as subprocesses: SIGKILL sim_node while the swimmer is driven; the
   status says ``stale`` (level STALE) within ``stale_timeout`` + :data:`MARGIN` of the kill and
   no later than the timeout allows; no command after the one 0 Hz; a new sim_node (time and
   position from 0) is reported as a restart and the swimmer is steered to the goal again.
2. The same for fleet_steer_node + fleet_sim_node (the pair): stale, then the restart counted
   once for the fleet and steering resumed. (fleet_sim_node is discovered slowly enough that
   its time is often past the old one's by its first message: then the restart is known from
   the new odom publisher in the graph, not from the time.)
3. In process, odom from a probe: a pause is not a restart; a new publisher whose time is past
   the old one's is.
4. In process: a std_msgs/String publisher on ``goal`` is warned about and listed in the
   status, and the node goes on; goals from the topic read back through the GetParameters
   service, a repeated goal is neither applied nor logged again, refused goals are throttled.
"""

from __future__ import annotations

import math
import signal
import time
import uuid
from pathlib import Path

import pytest
from conftest import KILLABLE_ENV, START_TIMEOUT, wait_for, wait_for_nodes
from test_steer_node import MAX_FREQUENCY, SYNOVIAL, Probe

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures("warm_kernels")]

ROOT = Path(__file__).resolve().parents[1]
STALE_TIMEOUT = 1.0      # s: shorter than the default 2 s, to keep the tests short
#: s: the liveness check period (0.1 s) plus the status's way to the probe and the probe's
#: spin interval, with room for a loaded 2-core machine
MARGIN = 0.5
STALE_LEVEL = b"\x03"    # diagnostic_msgs/DiagnosticStatus.STALE


class Timed:
    """Wall-clock arrival times of the commands and statuses, received by ``node``."""

    def __init__(self, node, status_topic="steer_status", command_topic="drive_frequency"):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.commands, self.status = [], []
        node.create_subscription(
            Float64, command_topic, lambda m: self.commands.append((time.monotonic(), m.data)),
            reliable)
        node.create_subscription(
            DiagnosticStatus, status_topic,
            lambda m: self.status.append((time.monotonic(), m)), reliable)

    @staticmethod
    def values(msg):
        return {kv.key: kv.value for kv in msg.values}

    def first(self, predicate, since=0.0):
        return next(((t, m) for t, m in self.status if t >= since and predicate(m)), None)


def _kill(proc):
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    return proc.stop()


@pytest.mark.realtime
def test_steer_node_survives_a_killed_and_restarted_sim_node(rclpy_context, start_node):
    namespace = f"/fault_{uuid.uuid4().hex[:8]}"
    ns = ["-r", f"__ns:={namespace}"]
    common = ["--params-file", str(SYNOVIAL), "-p", f"max_frequency:={MAX_FREQUENCY}"]
    sim_args = [*common, "-p", "drive_frequency:=0.0", "-p", "publish_clock:=false",
                "-p", "publish_rate:=50.0", "-p", "real_time_factor:=20.0", *ns]
    # (receiving over UDP: killed inside a shared-memory receive, it would block steer_node's
    # commands to it for seconds, docs/FAULTS.md)
    sim = start_node("sim_node", *sim_args, env=KILLABLE_ENV)
    steer = start_node("steer_node", *common, "-p", f"stale_timeout:={STALE_TIMEOUT}", *ns)
    probe = Probe(rclpy_context, namespace)
    timed = Timed(probe.node)
    goal = 0.5                                    # forward band: ~15 cycles of ~4 s
    failure = None
    try:
        wait_for_nodes((sim, steer), lambda: (
            timed.status and probe.odom and probe.goal_pub.get_subscription_count() > 0
            and all(s.get_publisher_count() > 0 for s in probe.node.subscriptions)),
            START_TIMEOUT, spin=probe.spin, message="sim_node and steer_node")
        probe.send_goal(goal)
        # driving: a positive command and two cycles completed under it
        wait_for_nodes((sim, steer), lambda: (
            any(f > 0 for _, f in timed.commands) and len(probe.cycles) >= 2),
            30.0, spin=probe.spin, message="steer_node driving")
        before = timed.status[-1][1]
        assert before.message == "driving_forward", before
        x_before = float(Timed.values(before)["rest_position_estimate"])
        assert x_before < goal - 0.1              # still far from the goal
        killed_at = time.monotonic()
        _kill(sim)
        wait_for(lambda: timed.first(lambda m: m.message == "stale", killed_at), 10.0,
                 spin=probe.spin, message="status stale")
        stale_at, stale = timed.first(lambda m: m.message == "stale", killed_at)
        detection = stale_at - killed_at
        # nothing more is commanded while it is stale (watch for 2 timeouts)
        quiet_until = time.monotonic() + 2 * STALE_TIMEOUT
        wait_for(lambda: time.monotonic() >= quiet_until, 3 * STALE_TIMEOUT, spin=probe.spin)
        after_kill = [f for t, f in timed.commands if t > killed_at]
        still_stale = timed.status[-1][1].message == "stale"

        sim2 = start_node("sim_node", *sim_args)
        restarted_at = time.monotonic()
        wait_for_nodes((sim2, steer), lambda: timed.first(
            lambda m: m.message != "stale" and Timed.values(m)["restarts"] == "1",
            restarted_at), START_TIMEOUT, spin=probe.spin, message="the restart detected")
        probe.wait_holding(goal, 60.0, (sim2, steer))
        x_end = probe.odom[-1][1]
        commands_after = [f for t, f in timed.commands if t > restarted_at]
    except AssertionError as exc:
        failure = exc
    finally:
        probe.close()
        code_steer, output = steer.stop()
    if failure is not None:
        raise AssertionError(f"{failure}\nsteer_node's log:\n{output[-5000:]}") from failure
    assert code_steer == 0, output
    values = Timed.values(stale)
    print(f"\nSIGKILL of sim_node (rest position estimate {x_before:.3f} m): stale reported after "
          f"{detection:.3f} s (stale_timeout {STALE_TIMEOUT} s), state_age "
          f"{values['state_age']} s; commands after the kill {after_kill}; after the restart "
          f"{commands_after}, at rest at {x_end:+.4f} m")
    assert STALE_TIMEOUT - 0.1 <= detection <= STALE_TIMEOUT + MARGIN
    assert stale.level == STALE_LEVEL
    assert float(values["state_age"]) >= STALE_TIMEOUT
    assert "stale: no odom or cycle message" in values["reason"]
    assert values["wrong_type_publishers"] == ""          # sim_node's types are the expected
    assert after_kill == [0.0] and still_stale        # one stop, then nothing
    assert abs(x_end - goal) <= float(values["tolerance"])
    assert any(f > 0 for f in commands_after) and commands_after[-1] == 0.0
    assert output.count("simulation restarted (restart 1)") == 1
    assert "commanding 0 Hz and waiting for the simulation" in output


@pytest.mark.realtime
def test_fleet_steer_node_survives_a_killed_and_restarted_fleet_sim_node(rclpy_context,
                                                                        start_node):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    namespace = f"/fault_{uuid.uuid4().hex[:8]}"
    fleet = ["-p", f"fleet_file:={ROOT / 'config' / 'fleets' / 'pair.yaml'}",
             "-p", f"frequency_topic:={namespace}/field/drive_frequency",
             "-r", f"__ns:={namespace}"]
    sim_args = [*fleet, "-p", "real_time_factor:=20.0", "-p", "publish_rate:=50.0"]
    sim = start_node("fleet_sim_node", *sim_args, env=KILLABLE_ENV)
    steer = start_node("fleet_steer_node", *fleet, "-p", f"stale_timeout:={STALE_TIMEOUT}",
                       "-p", "map_samples:=12.0")
    node = rclpy.create_node("fleet_fault_probe", namespace=namespace, context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    timed = Timed(node, "fleet_status", f"{namespace}/field/drive_frequency")
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    failure = None
    try:
        def driving():
            return any(f > 0 for _, f in timed.commands) and timed.status and (
                int(Timed.values(timed.status[-1][1])["cycles"]) >= 1)
        wait_for_nodes((sim, steer), driving, START_TIMEOUT + 60.0, spin=spin,
                       message="fleet_steer_node driving the pair to the file's goals")
        killed_at = time.monotonic()
        _kill(sim)
        wait_for(lambda: timed.first(lambda m: m.message == "stale", killed_at), 10.0,
                 spin=spin, message="fleet status stale")
        stale_at, stale = timed.first(lambda m: m.message == "stale", killed_at)
        sim2 = start_node("fleet_sim_node", *sim_args)
        restarted_at = time.monotonic()
        # the restart in a status, then a command to move (the two topics are not ordered
        # with respect to each other)
        wait_for_nodes((sim2, steer), lambda: timed.first(
            lambda m: m.message != "stale" and Timed.values(m)["restarts"] == "1",
            restarted_at), START_TIMEOUT, spin=spin, message="the restart detected")
        resumed = timed.first(lambda m: m.message != "stale", restarted_at)[1]
        wait_for_nodes((sim2, steer), lambda: any(
            t > restarted_at and f > 0 for t, f in timed.commands), 30.0, spin=spin,
            message="steering resumed after the restart")
        after_kill = [f for t, f in timed.commands if killed_at < t < restarted_at]
    except AssertionError as exc:
        failure = exc
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        code_steer, output = steer.stop()
    if failure is not None:
        raise AssertionError(f"{failure}\nfleet_steer_node's log:\n{output[-5000:]}") from (
            failure)
    assert code_steer == 0, output
    assert output.count("simulation restarted") == 1, output      # one clock: one restart
    detection = stale_at - killed_at
    how = "a new odom publisher" if "a new odom publisher" in output else "time went back"
    print(f"\nSIGKILL of fleet_sim_node: stale reported after {detection:.3f} s "
          f"(stale_timeout {STALE_TIMEOUT} s); then {Timed.values(resumed)['restarts']} "
          f"restart ({how}), "
          f"mode {resumed.message}")
    assert STALE_TIMEOUT - 0.1 <= detection <= STALE_TIMEOUT + MARGIN
    assert stale.level == STALE_LEVEL
    assert after_kill == [0.0]
    assert Timed.values(resumed)["restarts"] == "1" and resumed.message != "stale", output
    assert Timed.values(resumed)["wrong_type_publishers"] == ""


def test_wrong_type_publisher_and_goal_parameter(rclpy_context, capfd):
    """In process: steer_node and a probe node in one executor."""
    import rclpy
    from rcl_interfaces.srv import GetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64, String

    from swimmer_sim.nodes.steer_node import SteerNode

    namespace = f"/wrong_{uuid.uuid4().hex[:8]}"
    steer = SteerNode(context=rclpy_context, cli_args=[
        "--ros-args", "--params-file", str(ROOT / "config" / "steer_synovial.yaml"),
        "-p", "map_samples:=10.0", "-p", "status_rate:=0.0", "-r", f"__ns:={namespace}"])
    node = rclpy.create_node("goal_probe", namespace=namespace, context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(steer.node)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    client = node.create_client(GetParameters, f"{namespace}/steer_node/get_parameters")

    def goal_parameter():
        future = client.call_async(GetParameters.Request(names=["goal"]))
        wait_for(future.done, 10.0, spin=spin, message="GetParameters")
        return future.result().values[0].double_value

    # Fast DDS refuses a second type for a topic within one participant: the String publisher
    # gets a context (participant) of its own
    other = rclpy.Context()
    rclpy.init(context=other)
    stranger = rclpy.create_node("wrong_type_probe", namespace=namespace, context=other)
    try:
        strings = stranger.create_publisher(String, "goal", reliable)
        wait_for(lambda: steer.wrong_types.offenders, 10.0, spin=spin,
                 message="the String publisher on goal found")
        for _ in range(3):
            strings.publish(String(data="0.4"))            # delivers nothing
        (offender,) = steer.wrong_types.offenders
        assert offender.node == f"{namespace}/wrong_type_probe"
        assert offender.type == "std_msgs/msg/String"
        assert offender.expected == "std_msgs/msg/Float64"
        steer.bridge.publish_status()
        listed = dict(steer.bridge.liveness_values())["wrong_type_publishers"]
        assert "wrong_type_probe publishes std_msgs/msg/String" in listed

        goals = node.create_publisher(Float64, "goal", reliable)
        assert client.wait_for_service(timeout_sec=10.0)
        wait_for(lambda: goals.get_subscription_count() > 0, 10.0, spin=spin,
                 message="steer_node's goal subscription matched")
        assert math.isnan(goal_parameter())
        sent = [0.3, 0.3, 0.3, math.inf, 0.3, -math.inf, 0.3]
        for value in sent:
            goals.publish(Float64(data=value))
        wait_for(lambda: steer.goal_messages == len(sent), 10.0, spin=spin,
                 message=lambda: f"{len(sent)} goals received (got {steer.goal_messages})")
        assert goal_parameter() == 0.3 and steer.planner.goal == 0.3
        assert steer.goal_repeats == 4                    # 0.3 four more times: no-ops
        assert steer.refusals.logged == 1 and steer.refusals.suppressed == 1   # throttled
        goals.publish(Float64(data=math.nan))              # NaN clears it
        wait_for(lambda: steer.goal_messages == len(sent) + 1, 10.0, spin=spin,
                 message="the NaN goal received")
        assert math.isnan(goal_parameter()) and steer.planner.goal is None
        # still there, not warned again; the Float64 publisher is not one
        assert [o.type for o in steer.wrong_types.check()] == ["std_msgs/msg/String"]
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        stranger.destroy_node()
        other.try_shutdown()
        steer.destroy()
    err = capfd.readouterr().err
    assert err.count("publishes std_msgs/msg/String on") == 1, err
    assert err.count("goal 0.3 m") == 1, err              # applied and logged once
    assert err.count("refused goal inf m from the goal topic") == 1, err
    assert "refused goal -inf" not in err


def test_restart_known_from_a_new_publisher_and_pause_is_not_a_restart(rclpy_context):
    """In process, odom from a probe: a pause (the same publisher, time going on) is resumed,
    not a restart; a new publisher whose time is already past the old one's is a restart."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    from swimmer_sim.nodes.steer_node import SteerNode

    namespace = f"/newpub_{uuid.uuid4().hex[:8]}"
    timeout = 0.2                        # s: the smallest stale_timeout allowed is 0.05 s
    steer = SteerNode(context=rclpy_context, cli_args=[
        "--ros-args", "--params-file", str(ROOT / "config" / "steer_synovial.yaml"),
        "-p", "map_samples:=10.0", "-p", "status_rate:=0.0", "-p", f"stale_timeout:={timeout}",
        "-r", f"__ns:={namespace}"])
    node = rclpy.create_node("odom_probe", namespace=namespace, context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(steer.node)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    live = steer.bridge.liveness
    try:
        def publish(pub, t0, samples):
            msg = Odometry()
            for k in range(samples):             # at rest at x = 0, 100 samples per second
                t = t0 + k * 0.01
                msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), int(t % 1 * 1e9)
                pub.publish(msg)
                spin(0.005)

        first = node.create_publisher(Odometry, "odom", 100)
        wait_for(lambda: first.get_subscription_count() > 0, 10.0, spin=spin,
                 message="steer_node's odom subscription matched")
        publish(first, 0.0, 20)
        wait_for(lambda: live.stale, 5.0, spin=spin, message="stale")
        publish(first, 10.0, 5)                  # the same publisher, later: a pause ended
        wait_for(lambda: not live.stale, 5.0, spin=spin, message="resumed")
        assert live.restarts == 0 and steer.planner.mode != "stale"
        wait_for(lambda: live.stale, 5.0, spin=spin, message="stale again")
        node.destroy_publisher(first)
        second = node.create_publisher(Odometry, "odom", 100)
        wait_for(lambda: second.get_subscription_count() > 0, 10.0, spin=spin,
                 message="the new publisher matched")
        publish(second, 30.0, 5)                 # past the old time, from a new publisher
        wait_for(lambda: not live.stale, 5.0, spin=spin, message="the new publisher heard")
        assert live.restarts == 1 and live.restart_jump == pytest.approx((10.04, 30.0), abs=1e-6)
        assert steer.planner.mode != "stale"
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        steer.destroy()
