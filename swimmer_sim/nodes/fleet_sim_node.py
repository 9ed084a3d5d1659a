"""fleet_sim_node: every swimmer of a fleet in one simulation, in lockstep, under one frequency.

Magnetically driven microrobots share one field, so they all get the same drive frequency.
This node simulates the swimmers of a fleet file (``config/fleets/*.yaml``,
:mod:`swimmer_sim.fleet`) together (:class:`swimmer_sim.lockstep.FleetStepper`): one clock,
one frequency command for all, so a change of frequency takes effect at the same cycle
boundary for every swimmer, at any real-time factor. Its physics, timing, commands and pacing
on a recorder are sim_node's (:mod:`swimmer_sim.nodes.sim_node`); it only reads parameters,
forwards commands and publishes.

Run ``fleet_sim_node --ros-args -p fleet_file:=config/fleets/pair.yaml`` (or
``ros2 run swimmer_sim fleet_sim_node ...``), beside ``fleet_steer_node`` with the same file.
Topics, services and parameters: ``docs/ROS_INTERFACE.md`` (section fleet_sim_node).

Hooks: :attr:`FleetSimNode.swimmers` (name, config, publishers of each swimmer) and
:meth:`FleetSimNode.on_states` (called with every batch of state samples, after they are
published; it feeds :attr:`FleetSimNode.markers`) are where visualisations attach.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from ..config import ParameterError, ParamSpec
from ..fleet import FleetFileError, load_fleet
from ..lockstep import FleetStepper
from ..throttle import RepeatThrottle
from .fleet_markers import MARKER_PARAMETERS, FleetMarkers
from .raw_cdr import RawTemplate, field_setter, item_setter
from .recorder_pacing import PACE_PARAMETERS, STATE_DEPTH, RecorderPacing
from .running import run_node
from .sim_node import (
    NODE_PARAMETERS,
    REPEAT_PERIOD,
    STATUS_PERIOD,
    STATUS_TOPIC,
    refusal_reason,
    sim_status,
)
from .swimmer_params import NodeParameters
from .topic_types import WrongTypeWatch

__all__ = ["FLEET_PARAMETERS", "START_PARAMETERS", "FleetSimNode", "SwimmerOutputs",
           "load_fleet_parameter", "main"]

NS_PER_S = 1_000_000_000
_BATCH = 256          # state samples per stepper call
_BUDGET = 0.05        # wall seconds of work per timer callback before commands are handled
_TIMER_MIN, _TIMER_MAX = 1e-3, 1e-2

#: Parameters of the fleet nodes that name the fleet and the shared field.
FLEET_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("fleet_file", "", "Fleet file (YAML, config/fleets/): the fluid and the swimmers, "
              "each with its name (namespace) and design", kind=str,
              constraints="path of a fleet file"),
    ParamSpec("frequency_topic", "/field/drive_frequency", "The shared drive-frequency topic "
              "(the field every swimmer obeys)", kind=str),
)

#: fleet_sim_node's own start-up parameters.
START_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("start_paused", False, "Start paused: no simulation time passes and nothing is "
              "published until the pause service resumes (e.g. once every other node "
              "listens)", kind=bool),
)

_RUNTIME = ("drive_frequency", "publish_rate", "real_time_factor", "publish_clock",
            "max_frequency", "marker_rate", "lane_spacing", "pace_window", "pace_timeout")


def load_fleet_parameter(values):
    """The fleet of the ``fleet_file`` parameter; ParameterError naming it (and the file's
    field) when it is missing or bad."""
    path = values.get("fleet_file", "")
    if not path:
        raise ParameterError("fleet_file", "must be set (a fleet file, e.g. "
                                           "config/fleets/pair.yaml)")
    try:
        return load_fleet(path)
    except FleetFileError as exc:
        raise ParameterError("fleet_file", str(exc)) from None


@dataclass
class SwimmerOutputs:
    """One swimmer's name, configuration and publishers (with their CDR templates)."""

    name: str
    config: object
    odom_pub: object
    joint_pub: object
    cycle_pub: object
    odom_msg: object
    joint_msg: object
    cycle_msg: object
    odom_raw: RawTemplate
    joint_raw: RawTemplate


class FleetSimNode:
    """The fleet simulation node; ``FleetSimNode(...).node`` is the rclpy Node.

    Parameters
    ----------
    context, cli_args, parameter_overrides : passed to ``rclpy.node.Node``.
    autostart : create the wall-clock timer that runs the simulation (False: drive it with
        :meth:`advance_samples`, for tests).
    node_name, namespace : of the rclpy node.

    Raises :class:`~swimmer_sim.config.ParameterError` (naming the parameter) for bad start-up
    parameters, a bad fleet file included.
    """

    def __init__(self, *, context=None, cli_args=None, parameter_overrides=None,
                 autostart=True, node_name="fleet_sim_node", namespace=None):
        from rclpy.node import Node

        self.node = Node(node_name, namespace=namespace, context=context, cli_args=cli_args,
                         parameter_overrides=parameter_overrides)
        try:
            self._setup(autostart)
        except Exception:
            self.node.destroy_node()
            raise

    # ------------------------------------------------------------------ set-up
    def _setup(self, autostart):
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock as ClockMsg
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import SetBool, Trigger

        node = self.node
        self.parameters = NodeParameters(node, (*FLEET_PARAMETERS, *NODE_PARAMETERS,
                                                *MARKER_PARAMETERS, *START_PARAMETERS,
                                                *PACE_PARAMETERS))
        self._values = values = self.parameters.values
        self.fleet = load_fleet_parameter(values)
        self.stepper = FleetStepper([s.config for s in self.fleet.swimmers],
                                    float(values["drive_frequency"]))
        self._step_ns = self._rate_step(values["publish_rate"])
        self._origin_ns = 0
        self._next_index = 0
        self._paused = bool(values["start_paused"])
        self._anchor = None
        self._behind_warned = 0.0
        self.samples_published = 0
        self.cycles_published = 0
        self.commands_accepted = 0
        self.commands_refused = 0
        self.commands_repeated = 0    # valid, equal to the frequency requested last: no-ops
        self.refusal_warnings = RepeatThrottle(REPEAT_PERIOD)
        self._syncing_parameter = False

        # /clock as deep as the state topics: pacing keeps every topic within one window.
        state_qos = clock_qos = QoSProfile(depth=STATE_DEPTH, history=HistoryPolicy.KEEP_LAST,
                                           reliability=ReliabilityPolicy.RELIABLE)
        command_qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                                 reliability=ReliabilityPolicy.RELIABLE)
        self.swimmers: list[SwimmerOutputs] = []
        for s in self.fleet.swimmers:
            odom = Odometry()
            odom.header.frame_id = f"{s.name}/odom"
            odom.child_frame_id = f"{s.name}/base_link"
            odom.pose.pose.orientation.w = 1.0
            joint = JointState()
            joint.header.frame_id = ""
            joint.name = ["shape"]
            joint.position, joint.velocity, joint.effort = [0.0], [0.0], [0.0]
            cycle = Vector3Stamped()
            cycle.header.frame_id = f"{s.name}/odom"
            stamp = [("i", field_setter("header.stamp.sec")),
                     ("I", field_setter("header.stamp.nanosec"))]
            self.swimmers.append(SwimmerOutputs(
                s.name, s.config,
                node.create_publisher(Odometry, f"{s.name}/odom", state_qos),
                node.create_publisher(JointState, f"{s.name}/joint_states", state_qos),
                node.create_publisher(Vector3Stamped, f"{s.name}/cycle", state_qos),
                odom, joint, cycle,
                RawTemplate(odom, [*stamp, ("d", field_setter("pose.pose.position.x")),
                                   ("d", field_setter("twist.twist.linear.x"))]),
                RawTemplate(joint, [*stamp, ("d", item_setter("position")),
                                    ("d", item_setter("velocity")),
                                    ("d", item_setter("effort"))])))
        self._clock_msg = ClockMsg()
        self._clock_raw = RawTemplate(self._clock_msg, [("i", field_setter("clock.sec")),
                                                        ("I", field_setter("clock.nanosec"))])
        self.raw_publishing = self._clock_raw.ok and all(
            w.odom_raw.ok and w.joint_raw.ok for w in self.swimmers)
        self._clock_type, self._clock_qos = ClockMsg, clock_qos
        self._clock_pub = None
        self._update_clock_publisher()
        self.markers = FleetMarkers(node, self.fleet, rate=values["marker_rate"],
                                    lane_spacing=values["lane_spacing"])
        self.frequency_topic = values["frequency_topic"]
        self._command_sub = node.create_subscription(Float64, self.frequency_topic,
                                                     self._on_command, command_qos)
        self.wrong_types = WrongTypeWatch(node, self.frequency_topic, Float64)
        self._reset_srv = node.create_service(Trigger, "reset", self._on_reset)
        self._pause_srv = node.create_service(SetBool, "pause", self._on_pause)
        self.parameters.watch(check=self._check_parameters, apply=self._apply_parameters)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        if autostart:
            self._timer = node.create_timer(self._timer_period(), self._on_timer,
                                            clock=self._steady)
            if self._paused:
                self._timer.cancel()
        self.pacing = None
        if values["pace_on"]:
            self.pacing = RecorderPacing(node, values["pace_on"], self._paced_publishers,
                                         values["pace_window"], values["pace_timeout"],
                                         self._resume_timer)
            self.pacing.on_state = lambda state: self.publish_status()
        self._status_pub = node.create_publisher(
            DiagnosticStatus, STATUS_TOPIC,
            QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._status_timer = node.create_timer(STATUS_PERIOD, self.publish_status,
                                               clock=self._steady)
        self.publish_status()
        names = ", ".join(f"{w.name} ({w.config.describe()})" for w in self.swimmers)
        node.get_logger().info(
            f"simulating a fleet of {len(self.swimmers)} from {self.fleet.source} on "
            f"{self.frequency_topic}: {names}; drive frequency "
            f"{self.stepper.requested_frequency:g} Hz, publish rate "
            f"{values['publish_rate']:g} Hz (simulation time), real-time factor "
            f"{values['real_time_factor']:g}; markers at {values['marker_rate']:g} Hz (wall "
            f"time), lanes {values['lane_spacing']:g} m apart"
            + ("; paused until the pause service resumes it" if self._paused else ""))

    def _update_clock_publisher(self):
        if self._values["publish_clock"] and self._clock_pub is None:
            self._clock_pub = self.node.create_publisher(self._clock_type, "/clock",
                                                         self._clock_qos)
        elif not self._values["publish_clock"] and self._clock_pub is not None:
            self.node.destroy_publisher(self._clock_pub)
            self._clock_pub = None

    @staticmethod
    def _rate_step(rate) -> int:
        return max(1, round(NS_PER_S / float(rate)))

    def _timer_period(self) -> float:
        rtf = float(self._values["real_time_factor"])
        if rtf == 0:
            return 0.0
        return min(_TIMER_MAX, max(_TIMER_MIN, self._step_ns / NS_PER_S / rtf))

    # ------------------------------------------------------------------ pacing, status
    def _paced_publishers(self) -> dict[str, object]:
        """{absolute topic: publisher} of what the node publishes now."""
        pubs = [p for w in self.swimmers for p in (w.odom_pub, w.joint_pub, w.cycle_pub)]
        if self._clock_pub is not None:
            pubs.append(self._clock_pub)
        return {p.topic_name: p for p in pubs}

    def _per_sample(self) -> dict[str, int]:
        """Most messages of each topic one state sample publishes (see sim_node's)."""
        # every swimmer runs the same frequency (lockstep): the first one's stands for all
        f = max(self.stepper.steppers[0].frequency, self.stepper.requested_frequency)
        cycles = math.floor(f * self._step_ns / NS_PER_S) + 1
        return {w.cycle_pub.topic_name: cycles for w in self.swimmers}

    def _credit(self, wanted: int) -> int:
        """How many of ``wanted`` samples the pacing allows now (see sim_node's)."""
        if self.pacing is None:
            return wanted
        credit = self.pacing.credit(self._per_sample())
        if credit is None:
            return wanted
        if credit == 0 and self._timer is not None:
            self._timer.cancel()        # no busy timer while waiting; commands still run
        return min(wanted, credit)

    def _resume_timer(self):
        if self._timer is not None and not self._paused:
            self._timer.reset()

    def status(self):
        """The current ``sim_status`` (diagnostic_msgs/DiagnosticStatus)."""
        return sim_status(self)

    def publish_status(self):
        self._status_pub.publish(self.status())

    @property
    def sim_time_ns(self) -> int:
        """Simulation time of the latest published sample, ns (0 before the first)."""
        return self._origin_ns + max(0, self._next_index - 1) * self._step_ns

    @property
    def paused(self) -> bool:
        return self._paused

    def destroy(self):
        self.node.destroy_node()

    # ------------------------------------------------------------------ simulation
    def advance_samples(self, count: int) -> int:
        """Simulate and publish the next ``count`` state samples; returns the count."""
        done = 0
        while done < count:
            n = min(_BATCH, count - done)
            self._publish_batch(n)
            done += n
        return done

    def on_states(self, times, samples) -> None:
        """Hook: called with every batch after it is published (``times`` s, one
        :class:`~swimmer_sim.physics.stepper.StateSamples` per swimmer); publishes the fleet's
        markers when due."""
        self.markers.on_states(times, samples)

    def _publish_batch(self, n):
        first = self._next_index
        ns = [self._origin_ns + (first + k) * self._step_ns for k in range(n)]
        times = np.array(ns, dtype=float) * 1e-9
        samples, cycles = self.stepper.advance(times)
        self._next_index = first + n
        clock_pub = self._clock_pub
        swimmers = self.swimmers
        ci, n_cycles = 0, len(cycles[0])
        if self.raw_publishing:
            ns_arr = np.array(ns, dtype=np.int64)
            sec, nsec = ns_arr // NS_PER_S, ns_arr % NS_PER_S
            odoms = [w.odom_raw.batch([sec, nsec, s.position, s.velocity])
                     for w, s in zip(swimmers, samples, strict=True)]
            joints = [w.joint_raw.batch([sec, nsec, s.shape, s.shape_rate, s.force])
                      for w, s in zip(swimmers, samples, strict=True)]
            clocks = self._clock_raw.batch([sec, nsec]) if clock_pub is not None else None
            for k in range(n):
                while ci < n_cycles and cycles[0][ci].end_time <= times[k]:
                    self._publish_cycles(cycles, ci)
                    ci += 1
                for j, w in enumerate(swimmers):
                    w.odom_pub.publish(odoms[j][k])
                    w.joint_pub.publish(joints[j][k])
                if clock_pub is not None:
                    clock_pub.publish(clocks[k])
        else:
            columns = [(s.position.tolist(), s.velocity.tolist(), s.shape.tolist(),
                        s.shape_rate.tolist(), s.force.tolist()) for s in samples]
            clock = self._clock_msg
            for k in range(n):
                while ci < n_cycles and cycles[0][ci].end_time <= times[k]:
                    self._publish_cycles(cycles, ci)
                    ci += 1
                sec, nsec = divmod(ns[k], NS_PER_S)
                for w, (x, v, r, rd, f) in zip(swimmers, columns, strict=True):
                    odom, joint = w.odom_msg, w.joint_msg
                    for stamp in (odom.header.stamp, joint.header.stamp):
                        stamp.sec, stamp.nanosec = sec, nsec
                    odom.pose.pose.position.x, odom.twist.twist.linear.x = x[k], v[k]
                    joint.position[0], joint.velocity[0], joint.effort[0] = r[k], rd[k], f[k]
                    w.odom_pub.publish(odom)
                    w.joint_pub.publish(joint)
                if clock_pub is not None:
                    clock.clock.sec, clock.clock.nanosec = sec, nsec
                    clock_pub.publish(clock)
        while ci < n_cycles:
            self._publish_cycles(cycles, ci)
            ci += 1
        self.samples_published += n
        if self.pacing is not None:
            counts = {}
            for w in swimmers:
                counts[w.odom_pub.topic_name] = counts[w.joint_pub.topic_name] = n
                counts[w.cycle_pub.topic_name] = n_cycles
            if clock_pub is not None:
                counts[clock_pub.topic_name] = n
            self.pacing.note_published(counts)
        self.on_states(times, samples)

    def _publish_cycles(self, cycles, index):
        """Every swimmer's summary of the cycle ``index`` of the batch (a common boundary)."""
        for w, per in zip(self.swimmers, cycles, strict=True):
            cycle = per[index]
            msg = w.cycle_msg
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                round(cycle.start_time * NS_PER_S), NS_PER_S)
            msg.vector.x = cycle.displacement
            msg.vector.y = cycle.period
            msg.vector.z = cycle.end_velocity
            w.cycle_pub.publish(msg)
            self.cycles_published += 1

    def _on_timer(self):
        if self._paused:
            return
        try:
            self._run_due_samples()
        except Exception as exc:  # noqa: BLE001 - keep the node up; the operator can reset
            self._paused = True
            self._timer.cancel()
            self.node.get_logger().error(
                f"simulation failed at t = {self.sim_time_ns / NS_PER_S:.9g} s: "
                f"{type(exc).__name__}: {exc}; paused (call reset, then resume with the "
                f"pause service)")

    def _run_due_samples(self):
        wall = time.monotonic()
        deadline = wall + _BUDGET
        rtf = float(self._values["real_time_factor"])
        if rtf == 0:
            while True:
                n = self._credit(_BATCH)
                if n == 0:
                    return
                self.advance_samples(n)
                if time.monotonic() >= deadline:
                    return
        if self._anchor is None:
            self._anchor = (wall, self.sim_time_ns)
        wall0, sim0 = self._anchor
        target_ns = sim0 + rtf * (wall - wall0) * NS_PER_S
        due = math.floor((target_ns - self._origin_ns) / self._step_ns) + 1
        held = False
        while self._next_index < due:
            n = self._credit(min(_BATCH, due - self._next_index))
            if n == 0:
                held = True       # the recorder sets the pace: not a lag of this node
                break
            self.advance_samples(n)
            if time.monotonic() >= deadline:
                break
        lag = (due - self._next_index) * self._step_ns / NS_PER_S / rtf
        if not held and lag > 1.0 and wall - self._behind_warned > 10.0:
            self._behind_warned = wall
            self.node.get_logger().warning(
                f"falling behind real_time_factor {rtf:g} by {lag:.1f} s of wall time")

    # ------------------------------------------------------------------ commands
    def _on_command(self, msg):
        self.command_frequency(msg.data, source=self.frequency_topic)

    def command_frequency(self, value, source="command") -> bool:
        """Apply a frequency command to every swimmer; False, with a warning, if refused.

        As sim_node's :meth:`~swimmer_sim.nodes.sim_node.SimNode.command_frequency`: repeats
        are no-ops, the ``drive_frequency`` parameter follows accepted commands, refusals of
        one value are warned once per :data:`~swimmer_sim.nodes.sim_node.REPEAT_PERIOD` s.
        """
        reason = refusal_reason(value, float(self._values["max_frequency"]))
        logger = self.node.get_logger()
        if reason is not None:
            self.commands_refused += 1
            self.refusal_warnings.warn(
                logger, repr(value), f"refused drive frequency {value!r} Hz from {source}: "
                f"{reason}; keeping {self.stepper.requested_frequency:g} Hz")
            return False
        value = float(value)
        if value == self.stepper.requested_frequency:
            self.commands_repeated += 1
            return True
        holding = self.stepper.holding
        self.stepper.request_frequency(value)
        t = self.sim_time_ns / NS_PER_S
        if value > 0 and holding:
            when = f"now (t = {t:.9g} s, from a hold)"
        elif self.stepper.next_boundary is not None:
            when = f"at the next cycle boundary t = {self.stepper.next_boundary:.9g} s"
        else:
            when = f"now (t = {t:.9g} s)"
        logger.info(f"drive frequency {value:g} Hz from {source}, {when}, for all "
                    f"{len(self.swimmers)} swimmers")
        self.commands_accepted += 1
        if source != "parameter":
            self._sync_parameter(value)
        return True

    def _sync_parameter(self, value: float):
        """The ``drive_frequency`` parameter reads the command in force (set, not applied)."""
        from rclpy.parameter import Parameter

        self._syncing_parameter = True
        try:
            self.node.set_parameters([Parameter("drive_frequency", Parameter.Type.DOUBLE,
                                                value)])
        finally:
            self._syncing_parameter = False

    def _on_reset(self, request, response):
        self.stepper.reset()
        response.success = True
        response.message = (f"reset every swimmer to rest at x = 0, phase 0, at t = "
                            f"{self.sim_time_ns / NS_PER_S:.9g} s; drive frequency "
                            f"{self.stepper.requested_frequency:g} Hz")
        self.node.get_logger().info(response.message)
        return response

    def _on_pause(self, request, response):
        pause = bool(request.data)
        t = self.sim_time_ns / NS_PER_S
        if pause == self._paused:
            response.message = f"already {'paused' if pause else 'running'} at t = {t:.9g} s"
        else:
            self._paused = pause
            self._anchor = None
            if self._timer is not None:
                if pause:
                    self._timer.cancel()
                else:
                    self._timer.reset()
            response.message = f"{'paused' if pause else 'resumed'} at t = {t:.9g} s"
            self.node.get_logger().info(response.message)
            self.publish_status()
        response.success = True
        return response

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params):
        specs = self.parameters.specs
        fixed = [p.name for p in params if p.name in specs and p.name not in _RUNTIME]
        if fixed:
            raise ParameterError(fixed[0], "applies at start-up only (restart the node to "
                                           "change it)")
        names = {p.name: p.value for p in params}
        if "max_frequency" in names and "drive_frequency" not in names:
            top = float(names["max_frequency"])
            if self.stepper.requested_frequency > top:
                raise ParameterError("max_frequency", f"{top:g} Hz is below the drive frequency "
                                     f"in force ({self.stepper.requested_frequency:g} Hz)")

    def _apply_parameters(self, changed):
        if "drive_frequency" in changed and not self._syncing_parameter:
            self.command_frequency(changed["drive_frequency"], source="parameter")
        if "publish_rate" in changed:
            step = self._rate_step(changed["publish_rate"])
            if self._next_index > 0:
                self._origin_ns = self.sim_time_ns
                self._next_index = 1
            self._step_ns = step
            self._anchor = None
        if "real_time_factor" in changed:
            self._anchor = None
        if "publish_clock" in changed:
            self._update_clock_publisher()
        if "marker_rate" in changed:
            self.markers.rate = changed["marker_rate"]
        if "lane_spacing" in changed:
            self.markers.lane_spacing = changed["lane_spacing"]
        if self.pacing is not None and "pace_window" in changed:
            self.pacing.set_window(changed["pace_window"])
        if self.pacing is not None and "pace_timeout" in changed:
            self.pacing.set_timeout(changed["pace_timeout"])
        if self._timer is not None and ("real_time_factor" in changed
                                        or "publish_rate" in changed):
            self._timer.timer_period_ns = int(self._timer_period() * NS_PER_S)


def main(args=None):
    """Console script ``fleet_sim_node``: simulate until Ctrl-C (SIGINT), SIGTERM or shutdown.

    Exit status 0, or 2 after a bad start-up parameter or fleet file (one line naming it).
    """
    return run_node("fleet_sim_node", FleetSimNode, args)


if __name__ == "__main__":
    sys.exit(main())
