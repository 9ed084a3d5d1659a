"""sim_node: commands, cycle boundaries, refusals, parameters, reset, pause, /clock, configs.

In-process tests drive the simulation by hand (``autostart=False``, :meth:`advance_samples`)
or let it run on its timer; subprocess tests start the ``sim_node`` console script of the venv.
Every wait is bounded (:func:`conftest.wait_for`).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import signal
import time
import uuid
from pathlib import Path

import pytest
import yaml
from conftest import KILLABLE_ENV, START_TIMEOUT, wait_for, wait_for_nodes

pytestmark = [pytest.mark.ros, pytest.mark.usefixtures("warm_kernels")]

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "config").glob("*.yaml"))
M1 = 2.0**-8


def orbit_net(period, fluid="synovial", m1=M1):
    """Net displacement per cycle from the ``swimmer-sim orbit`` command."""
    from swimmer_sim import cli

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["orbit", "--fluid", fluid, "--m1", repr(m1), "--period", repr(period),
                         "--json"]) == 0
    return json.loads(out.getvalue())["net_displacement_per_cycle"]


def stamp(header_stamp):
    return header_stamp.sec + header_stamp.nanosec * 1e-9


class Harness:
    """A SimNode and a listener node in one executor, with recorded messages."""

    def __init__(self, context, overrides=None, autostart=False, namespace=None, **kwargs):
        import rclpy
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from swimmer_sim.nodes.sim_node import SimNode

        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        self.sim = SimNode(context=context, parameter_overrides=params, autostart=autostart,
                           namespace=namespace, **kwargs)
        self.node = rclpy.create_node(f"listener_{uuid.uuid4().hex[:8]}", context=context,
                                      namespace=namespace)
        self.cycles, self.odom, self.joints, self.clock = [], [], [], []
        qos = 1000
        self.node.create_subscription(Vector3Stamped, "cycle", self.cycles.append, 10000)
        self.node.create_subscription(Odometry, "odom", self.odom.append, qos)
        self.node.create_subscription(JointState, "joint_states", self.joints.append, qos)
        self.node.create_subscription(
            Clock, "/clock", lambda m: self.clock.append((time.monotonic(), stamp(m.clock))),
            qos)
        self.command_pub = self.node.create_publisher(Float64, "drive_frequency", 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim.node)
        self.executor.add_node(self.node)
        self.spin = lambda t: self.executor.spin_once(timeout_sec=t)
        # both ends of every topic: the writers' matched subscriptions, the readers' matched
        # publishers (get_*_count are DDS match counts, not the graph)
        writers = [self.command_pub, self.sim._odom_pub, self.sim._joint_pub,
                   self.sim._cycle_pub, *([self.sim._clock_pub] if self.sim._clock_pub else [])]
        wait_for(lambda: (all(w.get_subscription_count() > 0 for w in writers)
                          and all(r.get_publisher_count() > 0 for r in self.node.subscriptions
                                  if r.topic_name != "/clock" or self.sim._clock_pub)),
                 10.0, spin=self.spin, message="matching between the sim and listener nodes")

    def handled(self) -> int:
        """Commands the sim node has taken (accepted, refused or repeated)."""
        sim = self.sim
        return sim.commands_accepted + sim.commands_refused + sim.commands_repeated

    def command(self, value):
        from std_msgs.msg import Float64

        handled = self.handled()
        self.command_pub.publish(Float64(data=float(value)))
        wait_for(lambda: self.handled() > handled, 10.0,
                 spin=self.spin, message=f"the node to handle command {value!r}")

    def advance(self, samples):
        """Publish ``samples`` state samples and wait until the listener has every state
        sample and cycle summary published so far (the node counts what it publishes)."""
        self.sim.advance_samples(samples)
        sim = self.sim
        wait_for(lambda: (len(self.odom) == len(self.joints) == sim.samples_published
                          and len(self.cycles) == sim.cycles_published),
                 10.0, spin=self.spin,
                 message=lambda: f"{sim.samples_published} states and {sim.cycles_published} "
                                 f"cycles (have {len(self.odom)} odom, {len(self.joints)} "
                                 f"joint_states, {len(self.cycles)} cycles)")

    def spin_for(self, seconds):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.spin(0.01)

    def call(self, srv_type, name, request):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=10.0), f"service {name} not available"
        future = client.call_async(request)
        wait_for(future.done, 10.0, spin=self.spin, message=f"a response from {name}")
        self.node.destroy_client(client)
        return future.result()

    def close(self):
        self.executor.shutdown(timeout_sec=1.0)
        self.sim.destroy()
        self.node.destroy_node()


@pytest.fixture
def harness(rclpy_context):
    made = []

    def make(overrides=None, **kwargs):
        h = Harness(rclpy_context, overrides, **kwargs)
        made.append(h)
        return h

    yield make
    for h in made:
        h.close()


BASE = dict(fluid="synovial", m1=M1, publish_rate=10.0, real_time_factor=0.0)


def test_commanded_frequency_moves_swimmer_as_predicted(harness):
    h = harness(dict(BASE, drive_frequency=0.0))
    h.command(0.5)                     # from rest (a hold): the first cycle starts at once
    assert h.sim.stepper.requested_frequency == 0.5
    h.advance(1 + 4 * 20)              # t = 0 .. 8 s, four 2 s cycles
    wait_for(lambda: len(h.cycles) >= 4, 10.0, spin=h.spin, message="4 cycle messages")
    net = orbit_net(2.0)
    assert [stamp(c.header.stamp) for c in h.cycles] == [0.0, 2.0, 4.0, 6.0]
    for c in h.cycles:
        assert c.header.frame_id == "odom"
        assert c.vector.y == pytest.approx(2.0, rel=1e-15)
    # z is the COM velocity at the cycle's end: the state sample at that instant (10 Hz grid)
    wait_for(lambda: len(h.odom) >= 81, 10.0, spin=h.spin, message="81 state samples")
    odom_v = {round(stamp(o.header.stamp) * 10): o.twist.twist.linear.x for o in h.odom}
    for c in h.cycles:
        end_v = odom_v[round((stamp(c.header.stamp) + 2.0) * 10)]
        assert c.vector.z == pytest.approx(end_v, rel=1e-9, abs=1e-12)
        assert abs(c.vector.z) > 1e-3
    for c in h.cycles[2:]:
        assert c.vector.x == pytest.approx(net, rel=1e-6)
    last = h.odom[-1]
    assert stamp(last.header.stamp) == pytest.approx(8.0, abs=1e-9)
    assert last.header.frame_id == "odom" and last.child_frame_id == "base_link"
    assert last.pose.pose.orientation.w == 1.0 and last.pose.pose.orientation.z == 0.0
    assert last.pose.pose.position.x == pytest.approx(sum(c.vector.x for c in h.cycles),
                                                      rel=1e-9)
    # synovial at T = 2 s moves backwards (at T = lambda it moves forwards)
    assert net < 0 and last.pose.pose.position.x < 0
    joint = h.joints[-1]
    assert list(joint.name) == ["shape"] and joint.position[0] == 0.0   # on a boundary
    mid = h.joints[5]                                       # t = 0.5 s, expansion stroke
    assert 0 < mid.position[0] < 1 and mid.velocity[0] > 0 and mid.effort[0] != 0


def test_raw_and_message_object_publishing_agree(harness):
    import numpy as np

    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper

    h = harness(dict(BASE, drive_frequency=0.5))
    assert h.sim.raw_publishing
    h.advance(7)
    h.sim.raw_publishing = False          # the fallback path
    h.advance(7)
    reference = SwimmerStepper(Inchworm(make_drag("synovial"), m1=M1), frequency=0.5)
    samples, _ = reference.advance((np.arange(14) * 100_000_000).astype(float) * 1e-9)
    assert [o.header.stamp.nanosec for o in h.odom] == [j.header.stamp.nanosec
                                                          for j in h.joints]
    for k, (o, j) in enumerate(zip(h.odom, h.joints, strict=True)):
        assert stamp(o.header.stamp) == pytest.approx(k * 0.1, abs=1e-12)
        assert o.pose.pose.position.x == samples.position[k]
        assert o.twist.twist.linear.x == samples.velocity[k]
        assert (j.position[0], j.velocity[0], j.effort[0]) == (
            samples.shape[k], samples.shape_rate[k], samples.force[k])
        assert o.header.frame_id == "odom" and o.child_frame_id == "base_link"
        assert list(j.name) == ["shape"]


def test_frequency_change_lands_on_cycle_boundary(harness):
    h = harness(dict(BASE, drive_frequency=0.5))
    h.advance(11)                      # t = 0 .. 1 s, mid-cycle
    h.command(2.0)
    assert h.sim.stepper.frequency == 0.5
    h.advance(35)                      # to t = 4.5 s
    wait_for(lambda: len(h.cycles) >= 5, 10.0, spin=h.spin, message="5 cycle messages")
    starts = [stamp(c.header.stamp) for c in h.cycles]
    periods = [c.vector.y for c in h.cycles]
    assert starts == pytest.approx([0.0, 2.0, 2.5, 3.0, 3.5, 4.0])
    assert periods == pytest.approx([2.0, 0.5, 0.5, 0.5, 0.5, 0.5])
    at_boundary = [j for j in h.joints if abs(stamp(j.header.stamp) - 2.0) < 1e-9]
    assert at_boundary and at_boundary[0].position[0] == 0.0
    assert at_boundary[0].velocity[0] == 0.0
    # just after the boundary the shape follows the 2 Hz gait: r(0.1 s) of a 0.5 s cycle
    from swimmer_sim.physics import ReciprocalGait

    after = [j for j in h.joints if abs(stamp(j.header.stamp) - 2.1) < 1e-9][0]
    assert after.position[0] == pytest.approx(float(ReciprocalGait(0.5).shape(0.1)[0]),
                                              rel=1e-12)


def test_bad_commands_are_refused_and_change_nothing(harness):
    h = harness(dict(BASE, drive_frequency=0.5, max_frequency=10.0))
    h.advance(5)
    before = h.sim.stepper.requested_frequency
    for bad in (math.nan, math.inf, -math.inf, -1.0, 10.5, 1e300):
        h.command(bad)
        assert h.sim.stepper.requested_frequency == before
        assert h.sim.stepper.frequency == 0.5
    assert h.sim.commands_refused == 6 and h.sim.commands_accepted == 0
    assert h.sim.command_frequency(10.0)          # the maximum itself is accepted
    assert h.sim.stepper.requested_frequency == 10.0


def test_repeated_command_changes_nothing(harness):
    """The command in force, sent again (steer_node does so for late subscribers), is a no-op:
    counted as repeated, no effect on the cycle in progress or on a pending switch."""
    h = harness(dict(BASE, drive_frequency=0.5))
    h.advance(11)                      # mid-cycle
    h.command(0.5)
    assert (h.sim.commands_accepted, h.sim.commands_repeated) == (0, 1)
    h.command(2.0)
    h.command(2.0)
    assert (h.sim.commands_accepted, h.sim.commands_repeated) == (1, 2)
    assert h.sim.stepper.frequency == 0.5 and h.sim.stepper.requested_frequency == 2.0
    h.advance(35)                      # to t = 4.5 s
    assert [stamp(c.header.stamp) for c in h.cycles] == pytest.approx([0.0, 2.0, 2.5, 3.0,
                                                                        3.5, 4.0])
    h.command(0.0)
    h.advance(10)                      # the 2 Hz cycle from 4.0 s ends at 4.5 s, then a hold
    h.command(0.0)
    assert h.sim.stepper.holding and h.sim.commands_repeated == 3


def test_zero_frequency_finishes_cycle_and_holds(harness):
    h = harness(dict(BASE, drive_frequency=0.5))
    h.advance(11)
    h.command(0.0)
    h.advance(40)                                    # to t = 5 s
    assert len(h.cycles) == 1 and h.cycles[0].vector.y == pytest.approx(2.0)
    late = [j for j in h.joints if stamp(j.header.stamp) >= 2.0]
    assert late and all(j.position[0] == 0.0 and j.velocity[0] == 0.0 for j in late)
    speeds = [abs(o.twist.twist.linear.x) for o in h.odom if stamp(o.header.stamp) >= 2.0]
    assert speeds[-1] < speeds[0] and speeds[-1] < 1e-6      # coasts, velocity decays


def _set_params(h, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    request = SetParameters.Request()
    request.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
    return h.call(SetParameters, f"/{h.sim.node.get_name()}/set_parameters", request).results


REFUSED = [
    ("m1", -1.0), ("m1", 0.0), ("m1", math.nan), ("m1", "heavy"), ("contraction_ratio", 0.0),
    ("mass_ratio", math.inf), ("publish_rate", 0.0), ("real_time_factor", -1.0),
    ("drive_frequency", 150.0), ("drive_frequency", -0.5), ("drive_frequency", math.nan),
    ("max_frequency", 0.1), ("fluid", "honey"), ("fluid", 3.0), ("n", 2.0), ("eta_inf", 10.0),
    ("beta", -1.0), ("publish_clock", 1.5), ("amplitude", True),
]


def test_out_of_range_parameters_are_refused(harness):
    h = harness(dict(BASE, drive_frequency=0.5))
    for name, value in REFUSED:
        before = h.sim.node.get_parameter(name).value
        (result,) = _set_params(h, **{name: value})
        assert not result.successful, (name, value)
        assert re.search(rf"\b{name}\b", result.reason), (name, value, result.reason)
        after = h.sim.node.get_parameter(name).value
        assert after == before or (math.isnan(after) and math.isnan(before)), (name, value)
    assert h.sim.stepper.requested_frequency == 0.5
    assert h.sim.stepper.model.m1 == M1
    # the same refusals through the node's own API
    from rclpy.parameter import Parameter

    (result,) = h.sim.node.set_parameters([Parameter("mu1", value=-3.0)])
    assert not result.successful and re.search(r"\bmu1\b", result.reason)


def test_valid_parameter_changes_apply(harness):
    h = harness(dict(BASE, drive_frequency=0.5))
    h.advance(5)
    results = _set_params(h, drive_frequency=1)             # an integer, as ros2 param set
    assert results[0].successful, results[0].reason
    assert h.sim.stepper.requested_frequency == 1.0
    assert h.sim.node.get_parameter("drive_frequency").value == 1.0
    (result,) = _set_params(h, m1=0.25)
    assert result.successful, result.reason
    assert h.sim.stepper.model.m1 == M1                      # waits for the boundary
    h.advance(20)                                            # past t = 2 s
    assert h.sim.stepper.model.m1 == 0.25
    (result,) = _set_params(h, fluid="power")                # beta unset: refused
    assert not result.successful and "beta" in result.reason
    (result,) = _set_params(h, publish_rate=20.0)
    assert result.successful
    t0 = h.sim.sim_time_ns
    h.advance(4)
    assert h.sim.sim_time_ns - t0 == 4 * 50_000_000


def test_reset_service(harness):
    from std_srvs.srv import Trigger

    h = harness(dict(BASE, drive_frequency=0.5))
    h.advance(1 + 50)                                        # to t = 5 s
    wait_for(lambda: len(h.cycles) >= 2, 10.0, spin=h.spin, message="2 cycle messages")
    first = h.cycles[0].vector.x
    response = h.call(Trigger, "reset", Trigger.Request())
    assert response.success and "reset" in response.message
    state = h.sim.stepper.state()
    assert state.position[0] == 0.0 and state.velocity[0] == 0.0 and state.shape[0] == 0.0
    assert h.sim.stepper.cycle_start_time == pytest.approx(5.0)
    h.advance(21)                                            # to t = 7.1 s
    wait_for(lambda: len(h.cycles) >= 3, 10.0, spin=h.spin, message="a cycle after reset")
    after = h.cycles[2]
    assert stamp(after.header.stamp) == pytest.approx(5.0)
    assert after.vector.x == first                           # the same cycle from rest
    odom_after = [o for o in h.odom if stamp(o.header.stamp) > 5.0]
    assert abs(odom_after[0].pose.pose.position.x) < abs(first)


def test_pause_and_resume(harness):
    from std_srvs.srv import SetBool

    h = harness(dict(BASE, drive_frequency=0.5, real_time_factor=5.0), autostart=True)
    wait_for(lambda: h.sim.sim_time_ns > 200_000_000, 10.0, spin=h.spin,
             message="the simulation to run")
    response = h.call(SetBool, "pause", SetBool.Request(data=True))
    assert response.success and h.sim.paused
    frozen = h.sim.sim_time_ns
    h.spin_for(0.3)            # the check: 0.3 s in which a running node would advance 1.5 s
    assert h.sim.sim_time_ns == frozen
    response = h.call(SetBool, "pause", SetBool.Request(data=False))
    assert response.success and not h.sim.paused
    wait_for(lambda: h.sim.sim_time_ns > frozen, 10.0, spin=h.spin,
             message="the simulation to resume")
    # resuming does not jump: the clock restarts from where it stopped
    assert h.sim.sim_time_ns - frozen < 2 * NS(1.0)


def test_runtime_real_time_factor_and_clock_switch(harness):
    from rclpy.parameter import Parameter

    h = harness(dict(BASE, drive_frequency=1.0, real_time_factor=0.0), autostart=True)
    wait_for(lambda: h.sim.sim_time_ns > NS(20.0), 10.0, spin=h.spin,
             message="the simulation to run as fast as possible")
    (result,) = h.sim.node.set_parameters([Parameter("real_time_factor", value=2.0)])
    assert result.successful
    assert h.sim._timer.timer_period_ns > 0
    start = h.sim.sim_time_ns
    wait_for(lambda: h.sim.sim_time_ns > start, 10.0, spin=h.spin, message="paced samples")
    start, wall = h.sim.sim_time_ns, time.monotonic()
    h.spin_for(0.5)            # the check: the pace over half a second of wall time
    elapsed = time.monotonic() - wall
    assert h.sim.sim_time_ns - start <= NS(2.0 * elapsed + 0.2)   # rtf 2, not flat out
    (result,) = h.sim.node.set_parameters([Parameter("publish_clock", value=False)])
    assert result.successful and h.sim._clock_pub is None
    off = h.sim.sim_time_ns / 1e9
    # samples go on without /clock; a /clock sent before the switch may still arrive
    wait_for(lambda: h.sim.sim_time_ns / 1e9 > off + 0.2, 10.0, spin=h.spin,
             message="0.2 s of simulation without /clock")
    assert max(s for _, s in h.clock) <= off + 1e-9
    (result,) = h.sim.node.set_parameters([Parameter("publish_clock", value=True)])
    wait_for(lambda: h.clock[-1][1] > off + 0.2, 10.0, spin=h.spin, message="/clock again")


def NS(seconds):   # noqa: N802 - reads as a unit
    return round(seconds * 1e9)


def test_same_states_whatever_the_real_time_factor(harness):
    """Runs at rtf 0 and 10 publish exactly the states of one offline stepper run.

    The rtf-0 run floods its listener, which keeps only part of it; every message received
    from either run must be the reference stepper's value at that stamp, bit for bit (the
    stepper itself does not depend on how it is sampled: test_stepper.py).
    """
    import numpy as np

    from swimmer_sim.physics import Inchworm, make_drag
    from swimmer_sim.physics.stepper import SwimmerStepper

    params = dict(BASE, drive_frequency=1.0, publish_rate=20.0)
    fast = harness(dict(params, real_time_factor=0.0), autostart=True, namespace="fast")
    paced = harness(dict(params, real_time_factor=10.0), autostart=True, namespace="paced")
    runs = (fast, paced)
    wait_for(lambda: len(paced.cycles) >= 4 and fast.cycles and len(fast.odom) > 10, 20.0,
             spin=lambda t: [h.spin(t / 2) for h in runs], message="cycles from both runs")
    received = [(o.header.stamp.sec * 10**9 + o.header.stamp.nanosec, o.pose.pose.position.x,
                 o.twist.twist.linear.x) for h in runs for o in h.odom]
    cycles = [(c.header.stamp.sec * 10**9 + c.header.stamp.nanosec, c.vector.x, c.vector.y,
               c.vector.z) for h in runs for c in h.cycles]
    step = 50_000_000
    last = max(ns for ns, *_ in received + cycles) // step + 40
    ns_grid = np.arange(last + 1, dtype=np.int64) * step
    reference = SwimmerStepper(Inchworm(make_drag("synovial"), m1=M1), frequency=1.0)
    samples, ref_cycles = reference.advance(ns_grid.astype(float) * 1e-9)
    by_start = {round(c.start_time * 1e9): (c.displacement, c.period, c.end_velocity)
                for c in ref_cycles}
    assert paced.cycles[0].header.stamp.sec == 0
    for ns, *values in cycles:
        assert tuple(values) == by_start[ns], ns                # bit for bit
    for ns, x, v in received:
        k = ns // step
        assert ns == k * step
        assert (x, v) == (samples.position[k], samples.velocity[k]), ns


@pytest.mark.parametrize("path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_config_files_start_the_node(rclpy_context, path):
    from swimmer_sim.nodes.sim_node import SimNode

    values = yaml.safe_load(path.read_text())["/**"]["ros__parameters"]
    sim = SimNode(context=rclpy_context, autostart=False,
                  cli_args=["--ros-args", "--params-file", str(path)])
    try:
        assert sim.config.fluid == values["fluid"]
        assert sim.stepper.requested_frequency == values["drive_frequency"]
        assert sim.node.get_parameter("m1").value == values["m1"]
        sim.advance_samples(3)
        assert sim.samples_published == 3
    finally:
        sim.destroy()
    assert {p.stem for p in CONFIGS} >= {"blood_tapered", "blood_large_artery", "synovial",
                                         "synovial_ha", "airway_mucus", "newtonian", "power"}


@pytest.mark.parametrize("text, name", [
    ("m1: -1.0", "m1"), ("m1: heavy", "m1"), ("fluid: honey", "fluid"),
    ("fluid: power", "beta"), ("eta_inf: 5.0", "eta_inf"), ("drive_frequency: 200.0",
                                                            "drive_frequency"),
    ("publish_rate: 0.0", "publish_rate"), ("n: 1.5", "n"),
])
def test_bad_params_file_names_the_parameter(rclpy_context, tmp_path, text, name):
    from swimmer_sim.config import ParameterError
    from swimmer_sim.nodes.sim_node import SimNode

    path = tmp_path / "bad.yaml"
    path.write_text("/**:\n  ros__parameters:\n    fluid: synovial\n    " + text + "\n")
    with pytest.raises(ParameterError) as info:
        SimNode(context=rclpy_context, autostart=False,
                cli_args=["--ros-args", "--params-file", str(path)])
    assert info.value.name == name and f"'{name}'" in str(info.value)


def test_params_file_integers_for_doubles_are_accepted(rclpy_context, tmp_path):
    from swimmer_sim.nodes.sim_node import SimNode

    path = tmp_path / "ints.yaml"
    path.write_text("/**:\n  ros__parameters:\n    mass_ratio: 10\n    drive_frequency: 1\n")
    sim = SimNode(context=rclpy_context, autostart=False,
                  cli_args=["--ros-args", "--params-file", str(path)])
    try:
        value = sim.node.get_parameter("mass_ratio").value
        assert value == 10.0 and isinstance(value, float)
        assert sim.stepper.requested_frequency == 1.0
    finally:
        sim.destroy()


# ---------------------------------------------------------------- subprocesses
def test_console_script_runs_commands_and_refuses_bad_ones(rclpy_context, start_node):
    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64

    proc = start_node("sim_node", "--params-file", str(ROOT / "config" / "synovial.yaml"),
                      "-p", "real_time_factor:=0.0", "-p", "drive_frequency:=0.0",
                      "-p", "publish_rate:=20.0")
    node = rclpy.create_node("probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    try:
        cycles = []
        sub = node.create_subscription(Vector3Stamped, "cycle", cycles.append, 100)
        pub = node.create_publisher(Float64, "drive_frequency", 10)
        wait_for_nodes([proc], lambda: (pub.get_subscription_count() > 0
                                        and sub.get_publisher_count() > 0),
                       START_TIMEOUT, spin=spin,
                       message="sim_node matched on drive_frequency and cycle")
        for bad in (math.nan, -2.0, 1e9):
            pub.publish(Float64(data=bad))
        period = 2.0
        for _ in range(3):            # a command repeated (as steer_node does) is a no-op
            pub.publish(Float64(data=1.0 / period))
        wait_for(lambda: len(cycles) >= 4, 60.0, spin=spin, message="4 cycles from sim_node")
        net = orbit_net(period)
        assert cycles[3].vector.y == pytest.approx(period)
        assert cycles[3].vector.x == pytest.approx(net, rel=1e-6)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        code, output = proc.stop()
    assert code == 0, output
    assert "refused drive frequency nan" in output
    assert "refused drive frequency -2.0" in output and "refused drive frequency 1000000000.0" \
        in output
    assert output.count("drive frequency 0.5 Hz from drive_frequency topic") == 1, output


@pytest.mark.realtime
def test_clock_advances_at_real_time_factor(rclpy_context, start_node):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    rtf = 4.0
    proc = start_node("sim_node", "-p", f"real_time_factor:={rtf}", "-p", "publish_rate:=50.0",
                      "-p", "drive_frequency:=0.5", "-p", "publish_clock:=true")
    node = rclpy.create_node("clock_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    ticks = []
    try:
        node.create_subscription(
            Clock, "/clock", lambda m: ticks.append((time.monotonic(), stamp(m.clock))), 100)
        wait_for_nodes([proc], lambda: len(ticks) > 0, START_TIMEOUT, spin=spin,
                       message="the first /clock message")
        first = len(ticks)
        wait_for(lambda: ticks[-1][0] - ticks[first - 1][0] >= 2.0, 10.0, spin=spin,
                 message="2 s of /clock")
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        code, output = proc.stop()
    assert code == 0, output
    (w0, s0), (w1, s1) = ticks[first - 1], ticks[-1]
    assert (s1 - s0) / (w1 - w0) == pytest.approx(rtf, rel=0.1)
    stamps = [s for _, s in ticks]
    assert stamps == sorted(stamps)
    assert all(b - a == pytest.approx(0.02, abs=1e-9)
               for a, b in zip(stamps, stamps[1:], strict=False))


def test_console_script_bad_parameter_stops_start_up(start_node):
    proc = start_node("sim_node", "-p", "contraction_ratio:=-0.2")
    try:
        code = proc.wait(timeout=START_TIMEOUT)
    finally:
        code, output = proc.stop()
    assert code != 0
    assert "contraction_ratio" in output


def test_console_script_bad_params_file_exits_2(start_node, tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("/**:\n  ros__parameters:\n    fluid: synovial\n    n: 1.5\n")
    proc = start_node("sim_node", "--params-file", str(path))
    proc.wait(timeout=START_TIMEOUT)
    code, output = proc.stop()
    assert code == 2, output
    assert "sim_node: error: parameter 'n'" in output and "Traceback" not in output


@pytest.mark.parametrize("sig, paused", [(signal.SIGINT, False), (signal.SIGTERM, True)],
                         ids=["SIGINT-flooding", "SIGTERM-paused"])
def test_console_script_signals_stop_it_with_status_0(rclpy_context, start_node, sig,
                                                      paused):
    """A signal stops sim_node cleanly both in the middle of a flood of state samples (rclpy
    busy converting and publishing) and while paused (no timer wakes the spin loop)."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import SetBool

    namespace = f"/signal_{uuid.uuid4().hex[:8]}"
    proc = start_node("sim_node", "-r", f"__ns:={namespace}", "-p", "real_time_factor:=0.0",
                      "-p", "publish_rate:=1000.0", "-p", "drive_frequency:=1.0")
    node = rclpy.create_node("signal_probe", context=rclpy_context, namespace=namespace)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    odom = []
    try:
        node.create_subscription(Odometry, "odom", odom.append, 100)
        wait_for_nodes([proc], lambda: len(odom) > 50, START_TIMEOUT, spin=spin,
                       message="odom from sim_node")
        if paused:
            client = node.create_client(SetBool, "pause")
            assert client.wait_for_service(timeout_sec=10.0)
            future = client.call_async(SetBool.Request(data=True))
            wait_for(future.done, 10.0, spin=spin, message="the pause service")
            assert future.result().success
            time.sleep(0.5)    # the scenario: the signal finds the paused node idle in its wait
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        started = time.monotonic()
        code, output = proc.stop(sig)
    assert code == 0, output
    assert "Traceback" not in output, output
    assert time.monotonic() - started < 10.0


# ------------------------------------------------------------------ commands: issue 16 item 7
def _get_parameters(h, node_name, *names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    response = h.call(GetParameters, f"/{node_name}/get_parameters",
                      GetParameters.Request(names=list(names)))
    return [parameter_value_to_python(v) for v in response.values]


def test_drive_frequency_parameter_reads_the_latest_topic_command(harness):
    """Through GetParameters: the parameter follows each accepted topic command, is not applied
    a second time (one accepted command, no repeat), and a refused command leaves it."""
    h = harness(dict(BASE, drive_frequency=0.5))
    h.advance(5)
    h.command(2.0)
    assert _get_parameters(h, "sim_node", "drive_frequency") == [2.0]
    assert (h.sim.commands_accepted, h.sim.commands_repeated) == (1, 0)
    h.command(math.nan)
    h.command(0.25)
    assert _get_parameters(h, "sim_node", "drive_frequency") == [0.25]
    assert (h.sim.commands_accepted, h.sim.commands_refused, h.sim.commands_repeated) == (2, 1, 0)
    assert h.sim.stepper.requested_frequency == 0.25


def test_fleet_drive_frequency_parameter_reads_the_latest_topic_command(rclpy_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from swimmer_sim.nodes.fleet_sim_node import FleetSimNode

    sim = FleetSimNode(context=rclpy_context, autostart=False, parameter_overrides=[
        Parameter("fleet_file", value=str(ROOT / "config" / "fleets" / "pair.yaml")),
        Parameter("real_time_factor", value=0.0)])
    node = rclpy.create_node("fleet_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(sim.node)
    executor.add_node(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    h = type("H", (), {"node": node, "spin": staticmethod(spin)})()
    h.call = lambda srv, name, req: Harness.call(h, srv, name, req)
    try:
        pub = node.create_publisher(Float64, sim.frequency_topic, 10)
        wait_for(lambda: pub.get_subscription_count() > 0, 10.0, spin=spin,
                 message="fleet_sim_node's subscription")
        for value in (1.5, 1.5, -1.0):
            pub.publish(Float64(data=value))
        wait_for(lambda: sim.commands_accepted + sim.commands_repeated
                 + sim.commands_refused == 3, 10.0, spin=spin, message="3 commands handled")
        assert (sim.commands_accepted, sim.commands_repeated, sim.commands_refused) == (1, 1, 1)
        assert _get_parameters(h, "fleet_sim_node", "drive_frequency") == [1.5]
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        sim.destroy()


def test_a_flood_of_one_bad_command_is_warned_once_with_counts(harness):
    """10 000 NaN commands: all refused, one warning (the rest counted as suppressed); another
    value is warned on its own; sim_status carries the counts."""
    h = harness(dict(BASE, drive_frequency=0.5, max_frequency=10.0))
    for _ in range(10_000):
        assert not h.sim.command_frequency(math.nan)
    assert not h.sim.command_frequency(11.0)
    warnings = h.sim.refusal_warnings
    assert h.sim.commands_refused == 10_001
    assert (warnings.logged, warnings.suppressed) == (2, 9_999)
    values = {kv.key: kv.value for kv in h.sim.status().values}
    assert values["commands_refused"] == "10001" and values["warnings_suppressed"] == "9999"


# ------------------------------------------------------------------ pacing on the recorder
class SimStatus:
    """The ``sim_status`` messages of a sim_node, as received by ``node`` (with wall times)."""

    def __init__(self, node, topic="/sim_status"):
        from diagnostic_msgs.msg import DiagnosticStatus
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        self.received = []
        node.create_subscription(
            DiagnosticStatus, topic,
            lambda m: self.received.append(
                (time.monotonic(), m.message, {kv.key: kv.value for kv in m.values})),
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))

    @property
    def values(self):
        return self.received[-1][2] if self.received else {}

    def count(self, key):
        return int(self.values.get(key) or 0)


def _paced_run(rclpy_context, start_node, recorder_status, tmp_path, *sim_args,
               recorder_env=None):
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    bag = tmp_path / "bag"
    recorder = start_node("recorder", "-p", f"output:={bag}", "-p", "flush_period:=0.2",
                          "-p", "discovery_period:=0.1",
                          "-p", "topics:=['/odom', '/joint_states', '/cycle', '/clock']",
                          env=recorder_env)
    rec = recorder_status()
    rec.wait(lambda: rec.latest is not None, START_TIMEOUT, [recorder], "the recorder's status")
    sim = start_node("sim_node", "--params-file", str(ROOT / "config" / "synovial.yaml"),
                     "-p", "real_time_factor:=0.0", "-p", "drive_frequency:=0.5",
                     "-p", "publish_rate:=100.0", "-p", "pace_on:=recorder_progress",
                     *sim_args)
    node = rclpy.create_node("pacing_probe", context=rclpy_context)
    # A plain subscriber, like `ros2 topic echo`, that never takes a message: it must not
    # slow the simulation down (it is not the recorder).
    idle = rclpy.create_node("idle_echo", context=rclpy_context)
    idle.create_subscription(Odometry, "/odom", lambda m: None, 10)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    status = SimStatus(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    return bag, recorder, sim, node, idle, executor, status, spin


def _stamps(bag, topic):
    import struct

    from swimmer_sim.recording.reader import open_bag

    with open_bag(bag) as b:
        return [sec * NS(1) + nsec for sec, nsec in (
            struct.unpack_from("<iI", m.data, 4) for m in b.messages(decode=False)
            if m.topic == topic)]


def test_paced_recording_at_real_time_factor_0_holds_every_message(
        rclpy_context, start_node, recorder_status, tmp_path, validate_bag):
    """sim_node as fast as it can, paced on the recorder (an idle subscriber beside it): the bag
    holds exactly what sim_node published on every topic, odom, joint_states and /clock on the
    unbroken grid k / publish_rate from t = 0 (unpaced, ~90 % is lost: bench_pacing.py)."""
    from std_srvs.srv import SetBool

    bag, recorder, sim, node, idle, executor, status, spin = _paced_run(
        rclpy_context, start_node, recorder_status, tmp_path)
    try:
        wait_for_nodes([sim, recorder], lambda: status.values.get("pacing") == "paced",
                       START_TIMEOUT, spin=spin, message=lambda: f"pacing ({status.values})")
        wait_for_nodes([sim, recorder], lambda: status.count("samples_published") >= 2000,
                       60.0, spin=spin, message="2000 samples")
        client = node.create_client(SetBool, "/pause")
        wait_for(client.service_is_ready, 10.0, spin=spin, message="the pause service")
        future = client.call_async(SetBool.Request(data=True))
        wait_for(lambda: future.done() and status.received[-1][1] == "paused", 10.0, spin=spin,
                 message="the paused sim_status")
        published = status.count("samples_published")
        cycles = status.count("cycles_published")
        expected = {"/odom": published, "/joint_states": published, "/clock": published,
                    "/cycle": cycles}
        from conftest import wait_bag_recorded

        wait_bag_recorded(bag, expected, 30.0, [recorder, sim])
        assert status.count("pace_fallbacks") == 0 and status.count("pace_syncs") == 1
        assert status.count("pace_waits") > 0       # it did wait for the recorder
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        idle.destroy_node()
        code, output = sim.stop()
    assert code == 0, output
    code, output = recorder.stop()
    assert code == 0, output
    grid = [k * NS(0.01) for k in range(published)]
    for topic in ("/odom", "/joint_states", "/clock"):
        assert _stamps(bag, topic) == grid, topic
    assert validate_bag(bag) == expected


def test_paced_fleet_recording_holds_every_message(rclpy_context, start_node, recorder_status,
                                                   tmp_path):
    """fleet_sim_node paced on the recorder at real_time_factor 0: every swimmer's states and
    /clock, exactly as published, on the unbroken grid."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import SetBool

    bag = tmp_path / "bag"
    topics = ["/s1/odom", "/s1/joint_states", "/s2/odom", "/s2/joint_states", "/clock"]
    recorder = start_node("recorder", "-p", f"output:={bag}", "-p", "flush_period:=0.2",
                          "-p", "discovery_period:=0.1", "-p",
                          "topics:=[" + ", ".join(repr(t) for t in topics) + "]")
    rec = recorder_status()
    rec.wait(lambda: rec.latest is not None, START_TIMEOUT, [recorder], "the recorder's status")
    sim = start_node("fleet_sim_node", "-p",
                     f"fleet_file:={ROOT / 'config' / 'fleets' / 'pair.yaml'}",
                     "-p", "real_time_factor:=0.0", "-p", "drive_frequency:=0.5",
                     "-p", "publish_rate:=100.0", "-p", "marker_rate:=0.0",
                     "-p", "pace_on:=recorder_progress")
    node = rclpy.create_node("fleet_pacing_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    status = SimStatus(node)
    spin = lambda t: executor.spin_once(timeout_sec=t)  # noqa: E731
    try:
        wait_for_nodes([sim, recorder], lambda: status.count("samples_published") >= 1000,
                       START_TIMEOUT, spin=spin, message=lambda: f"1000 samples "
                                                                 f"({status.values})")
        client = node.create_client(SetBool, "/pause")
        wait_for(client.service_is_ready, 10.0, spin=spin, message="the pause service")
        future = client.call_async(SetBool.Request(data=True))
        wait_for(lambda: future.done() and status.received[-1][1] == "paused", 10.0, spin=spin,
                 message="the paused sim_status")
        published = status.count("samples_published")
        from conftest import wait_bag_recorded

        wait_bag_recorded(bag, dict.fromkeys(topics, published), 30.0, [recorder, sim])
        assert status.values["pacing"] == "paced" and status.count("pace_fallbacks") == 0
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        code, output = sim.stop()
    assert code == 0, output
    code, output = recorder.stop()
    assert code == 0, output
    grid = [k * NS(0.01) for k in range(published)]
    for topic in topics:
        assert _stamps(bag, topic) == grid, topic


@pytest.mark.realtime
def test_a_killed_recorder_is_not_waited_on_beyond_pace_timeout(
        rclpy_context, start_node, recorder_status, tmp_path):
    """SIGKILL of the recorder mid-run (it stays matched in DDS): sim_node goes free running
    about pace_timeout later, says so in sim_status (and a warning), and publishes on.

    The recorder receives over UDP (:data:`conftest.KILLABLE_ENV`), as docs/FAULTS.md advises
    for a recorder that may be killed: over shared memory, one kill in 20 landed
    inside a receive and left its port's lock held, and Fast DDS then blocked sim_node's
    publishing to it for 2.5 to 6 s (1 s per attempt), a stall of the middleware this test
    would otherwise report as a late decision."""
    timeout = 1.0
    bag, recorder, sim, node, idle, executor, status, spin = _paced_run(
        rclpy_context, start_node, recorder_status, tmp_path, "-p", f"pace_timeout:={timeout}",
        recorder_env=KILLABLE_ENV)
    try:
        wait_for_nodes([sim, recorder], lambda: status.count("samples_published") >= 500,
                       START_TIMEOUT, spin=spin, message=lambda: f"500 samples ({status.values})")
        assert status.values["pacing"] == "paced", status.values
        recorder.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        recorder.wait(timeout=10)
        wait_for_nodes([sim], lambda: status.values.get("pacing") == "free", 10.0, spin=spin,
                       message=lambda: f"free running ({status.values})")
        freed, _, values = status.received[-1]
        # (on failure: every sim_status since the kill, to tell a stalled sim_node, one that
        # published nothing for seconds, from a late decision; seen once: free after 4.04 s)
        after = [(round(t - killed, 3), v.get("pacing"), v.get("samples_published"))
                 for t, _, v in status.received if t >= killed - 0.5]
        assert timeout - 0.1 <= freed - killed <= timeout + 1.0, (freed - killed, after)
        assert "no recorder progress" in values["pace_reason"]
        assert values["pace_fallbacks"] == "1", json.dumps(values)
        at_fallback = int(values["samples_published"])
        wait_for_nodes([sim], lambda: status.count("samples_published") > at_fallback + 5000,
                       20.0, spin=spin, message="sim_node publishing on")
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        idle.destroy_node()
        code, output = sim.stop()
    assert code == 0, output
    assert "[WARN]" in output and "running freely" in output


def test_a_wrong_type_publisher_on_drive_frequency_is_reported_and_changes_nothing(harness):
    """A std_msgs/String publisher on drive_frequency reaches nothing on this rmw and fires no
    event: sim_node finds it in the graph, names it in sim_status, and keeps simulating."""
    import rclpy
    from std_msgs.msg import String

    namespace = f"/wrong_{uuid.uuid4().hex[:8]}"
    h = harness(dict(BASE, drive_frequency=0.5), namespace=namespace)
    # Fast DDS refuses a second type for one topic within a participant: a context of its own
    other = rclpy.Context()
    rclpy.init(context=other)
    stranger = rclpy.create_node("wrong_type_probe", namespace=namespace, context=other)
    try:
        strings = stranger.create_publisher(String, "drive_frequency", 10)
        wait_for(lambda: h.sim.wrong_types.offenders, 10.0, spin=h.spin,
                 message="the String publisher on drive_frequency found")
        strings.publish(String(data="2.0"))
        (offender,) = h.sim.wrong_types.offenders
        assert offender.node == f"{namespace}/wrong_type_probe"
        assert offender.type == "std_msgs/msg/String"
        values = {kv.key: kv.value for kv in h.sim.status().values}
        assert "wrong_type_probe publishes std_msgs/msg/String" in values["wrong_type_publishers"]
        h.advance(50)
        assert h.sim.stepper.requested_frequency == 0.5
        h.command(2.0)                                  # a Float64 command still works
        assert h.sim.stepper.requested_frequency == 2.0
    finally:
        stranger.destroy_node()
        other.try_shutdown()
