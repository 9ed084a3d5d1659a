"""sim_node: the inchworm swimmer as a live ROS 2 simulation driven by frequency commands.

Run ``ros2 run swimmer_sim sim_node --ros-args --params-file config/synovial.yaml`` (system ROS 2
Jazzy, after ``colcon build``), or ``sim_node`` / ``python -m swimmer_sim.nodes.sim_node`` in
the project's venv. The physics is :class:`~swimmer_sim.physics.stepper.SwimmerStepper`, the
pacing on a recorder :mod:`swimmer_sim.nodes.recorder_pacing`; this node reads parameters,
forwards commands and publishes. Topics, services, parameters and timing:
``docs/ROS_INTERFACE.md`` (section sim_node).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..config import (
    SWIMMER_PARAMETERS,
    ParameterError,
    ParamSpec,
    ignored_parameters,
    swimmer_config,
)
from ..physics.stepper import SwimmerStepper
from ..throttle import RepeatThrottle
from .raw_cdr import RawTemplate as _RawTemplate
from .raw_cdr import field_setter as _set
from .raw_cdr import item_setter as _set_item
from .recorder_pacing import PACE_PARAMETERS, STATE_DEPTH, RecorderPacing
from .running import run_node
from .swimmer_params import NodeParameters
from .topic_types import WrongTypeWatch

__all__ = ["SimNode", "NODE_PARAMETERS", "STATUS_TOPIC", "refusal_reason", "sim_status",
           "main"]

NS_PER_S = 1_000_000_000
#: The node's own status topic (relative).
STATUS_TOPIC = "sim_status"
STATUS_PERIOD = 1.0       # s of wall time between two sim_status messages (besides changes)
REPEAT_PERIOD = 10.0      # s of wall time between two warnings of one refused value


def refusal_reason(value, max_frequency: float) -> str | None:
    """Why a drive-frequency command ``value`` (Hz) is refused, or None if it is valid."""
    if not isinstance(value, int | float) or isinstance(value, bool) or math.isnan(value):
        return "not a number"
    if math.isinf(value):
        return "not finite"
    if value < 0:
        return "negative"
    if value > max_frequency:
        return f"above max_frequency {max_frequency:g} Hz"
    return None


def _frequency_below_max(value, values):
    top = values.get("max_frequency")
    if top is not None and value > top:
        return f"must be <= max_frequency ({top:g} Hz), got {value!r}"
    return None


#: Parameters of the simulation node itself (besides the swimmer's).
NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("max_frequency", 100.0, "Highest drive frequency accepted", unit="Hz",
              range=(1e-6, 1e6), positive=True),
    ParamSpec("drive_frequency", 0.0, "Gait frequency at start-up (0 = at rest); setting it "
              "at run time acts like a command on the drive_frequency topic", unit="Hz",
              range=(0.0, 1e6), check=_frequency_below_max,
              constraints=">= 0 and <= max_frequency"),
    ParamSpec("publish_rate", 100.0, "State samples (odom, joint_states, /clock) per second of "
              "simulation time", unit="Hz", range=(1e-3, 1e6), positive=True),
    ParamSpec("real_time_factor", 1.0, "Simulation seconds per wall-clock second; 1 = wall "
              "clock, larger = faster, 0 = as fast as possible", range=(0.0, 1e6)),
    ParamSpec("publish_clock", True, "Publish /clock (rosgraph_msgs/Clock) with simulation "
              "time, for nodes with use_sim_time", kind=bool),
)

_SWIMMER_NAMES = frozenset(spec.name for spec in SWIMMER_PARAMETERS)
_BATCH = 256          # state samples per stepper call
_BUDGET = 0.05        # wall seconds of work per timer callback before commands are handled
_TIMER_MIN, _TIMER_MAX = 1e-3, 1e-2


def sim_status(sim):
    """The ``sim_status`` of a simulation node ``sim`` (a SimNode or a FleetSimNode): its
    counters, the drive frequency requested last and the state of its pacing."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    msg = DiagnosticStatus(name=sim.node.get_fully_qualified_name())
    pacing = sim.pacing
    state = "off" if pacing is None else pacing.state
    msg.level = DiagnosticStatus.WARN if state == "free" else DiagnosticStatus.OK
    msg.message = ("paused" if sim.paused else
                   "waiting for the recorder" if pacing is not None and pacing.waiting
                   else "running")
    values = {
        "sim_time": f"{sim.sim_time_ns / NS_PER_S:.9g}",
        "samples_published": sim.samples_published,
        "cycles_published": sim.cycles_published,
        "drive_frequency": f"{sim.stepper.requested_frequency:g}",
        "commands_accepted": sim.commands_accepted,
        "commands_refused": sim.commands_refused,
        "commands_repeated": sim.commands_repeated,
        "warnings_suppressed": sim.refusal_warnings.suppressed,
        "wrong_type_publishers": sim.wrong_types.describe(),
        "pacing": state,
    }
    if pacing is not None:
        values.update(pace_recorder=pacing.pacer.recorder, pace_syncs=pacing.pacer.syncs,
                      pace_fallbacks=pacing.pacer.fallbacks, pace_waits=pacing.waits,
                      pace_reason=pacing.pacer.reason,
                      pace_longest_silence=f"{pacing.pacer.longest_silence:.3f}")
    msg.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
    return msg


class SimNode:
    """The simulation node; ``SimNode(...).node`` is the rclpy Node.

    Parameters
    ----------
    context, cli_args, parameter_overrides : passed to ``rclpy.node.Node``.
    autostart : create the wall-clock timer that runs the simulation. With False nothing runs
        by itself and :meth:`advance_samples` drives the simulation (for tests and embedding).
    node_name, namespace : of the rclpy node.

    Raises :class:`~swimmer_sim.config.ParameterError` (naming the parameter) for bad start-up
    parameters.
    """

    def __init__(self, *, context=None, cli_args=None, parameter_overrides=None,
                 autostart=True, node_name="sim_node", namespace=None):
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
        self.parameters = NodeParameters(node, (*SWIMMER_PARAMETERS, *NODE_PARAMETERS,
                                                *PACE_PARAMETERS))
        self._values = self.parameters.values      # kept current by the parameter callbacks
        config = swimmer_config(self._values)
        for name in ignored_parameters(self._values):
            node.get_logger().warning(
                f"parameter '{name}' is set but does not apply to fluid "
                f"'{self._values['fluid']}'; ignored")
        self.config = config
        self.stepper = SwimmerStepper(config.model(), config.amplitude, config.contraction_ratio,
                                      float(self._values["drive_frequency"]))
        self._step_ns = self._rate_step(self._values["publish_rate"])
        self._origin_ns = 0
        self._next_index = 0          # next sample to publish: time origin + index * step
        self._paused = False
        self._anchor = None           # (wall monotonic s, simulation ns) of the pacing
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
        self._odom_pub = node.create_publisher(Odometry, "odom", state_qos)
        self._joint_pub = node.create_publisher(JointState, "joint_states", state_qos)
        self._cycle_pub = node.create_publisher(Vector3Stamped, "cycle", state_qos)
        self._clock_type, self._clock_qos = ClockMsg, clock_qos
        self._clock_pub = None
        self._update_clock_publisher()
        self._command_sub = node.create_subscription(Float64, "drive_frequency",
                                                     self._on_command, command_qos)
        self.wrong_types = WrongTypeWatch(node, "drive_frequency", Float64)
        self._reset_srv = node.create_service(Trigger, "reset", self._on_reset)
        self._pause_srv = node.create_service(SetBool, "pause", self._on_pause)

        odom = Odometry()
        odom.header.frame_id = "odom"
        odom.child_frame_id = "base_link"
        odom.pose.pose.orientation.w = 1.0
        joint = JointState()
        joint.name = ["shape"]
        joint.position, joint.velocity, joint.effort = [0.0], [0.0], [0.0]
        clock = ClockMsg()
        self._odom_msg, self._joint_msg, self._clock_msg = odom, joint, clock
        self._cycle_msg = Vector3Stamped()
        self._cycle_msg.header.frame_id = "odom"
        self._odom_raw = _RawTemplate(odom, [
            ("i", _set("header.stamp.sec")), ("I", _set("header.stamp.nanosec")),
            ("d", _set("pose.pose.position.x")), ("d", _set("twist.twist.linear.x"))])
        self._joint_raw = _RawTemplate(joint, [
            ("i", _set("header.stamp.sec")), ("I", _set("header.stamp.nanosec")),
            ("d", _set_item("position")), ("d", _set_item("velocity")),
            ("d", _set_item("effort"))])
        self._clock_raw = _RawTemplate(clock, [
            ("i", _set("clock.sec")), ("I", _set("clock.nanosec"))])
        self.raw_publishing = self._odom_raw.ok and self._joint_raw.ok and self._clock_raw.ok
        if not self.raw_publishing:
            node.get_logger().info("publishing message objects (raw CDR templates unavailable)")

        self.parameters.watch(check=self._check_parameters, apply=self._apply_parameters)

        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = None
        if autostart:
            self._timer = node.create_timer(self._timer_period(), self._on_timer,
                                            clock=self._steady)
        self.pacing = None
        if self._values["pace_on"]:
            self.pacing = RecorderPacing(node, self._values["pace_on"], self._paced_publishers,
                                         self._values["pace_window"],
                                         self._values["pace_timeout"], self._resume_timer)
            self.pacing.on_state = lambda state: self.publish_status()
        self._status_pub = node.create_publisher(
            DiagnosticStatus, STATUS_TOPIC,
            QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._status_timer = node.create_timer(STATUS_PERIOD, self.publish_status,
                                               clock=self._steady)
        self.publish_status()
        f = self.stepper.requested_frequency
        node.get_logger().info(
            f"simulating {config.describe()}; drive frequency {f:g} Hz, publish rate "
            f"{self._values['publish_rate']:g} Hz (simulation time), real-time factor "
            f"{self._values['real_time_factor']:g}")

    def _update_clock_publisher(self):
        """/clock is advertised only while publish_clock is true."""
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
        wall_step = self._step_ns / NS_PER_S / rtf
        return min(_TIMER_MAX, max(_TIMER_MIN, wall_step))

    # ------------------------------------------------------------------ pacing, status
    def _paced_publishers(self) -> dict[str, object]:
        """{absolute topic: publisher} of what the node publishes now."""
        pubs = [self._odom_pub, self._joint_pub, self._cycle_pub]
        if self._clock_pub is not None:
            pubs.append(self._clock_pub)
        return {p.topic_name: p for p in pubs}

    def _per_sample(self) -> dict[str, int]:
        """Most messages of each topic one state sample publishes: one, and for ``cycle``
        every cycle that ends within a sample step (at the highest frequency requested)."""
        f = max(self.stepper.frequency, self.stepper.requested_frequency)
        cycles = math.floor(f * self._step_ns / NS_PER_S) + 1
        return {self._cycle_pub.topic_name: cycles}

    def _credit(self, wanted: int) -> int:
        """How many of ``wanted`` samples the pacing allows now (all without pacing); 0 stops
        the timer until the recorder catches up (the pacing restarts it)."""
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

    # ------------------------------------------------------------------ properties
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

    def _publish_batch(self, n):
        first = self._next_index
        ns = [self._origin_ns + (first + k) * self._step_ns for k in range(n)]
        times = np.array(ns, dtype=float) * 1e-9
        samples, cycles = self.stepper.advance(times)
        self._next_index = first + n
        clock_on = self._clock_pub is not None
        odom_pub, joint_pub, clock_pub = self._odom_pub, self._joint_pub, self._clock_pub
        ci, n_cycles = 0, len(cycles)
        if self.raw_publishing:
            ns_arr = np.array(ns, dtype=np.int64)
            sec, nsec = ns_arr // NS_PER_S, ns_arr % NS_PER_S
            odoms = self._odom_raw.batch([sec, nsec, samples.position, samples.velocity])
            joints = self._joint_raw.batch([sec, nsec, samples.shape, samples.shape_rate,
                                            samples.force])
            clocks = self._clock_raw.batch([sec, nsec]) if clock_on else None
            for k in range(n):
                while ci < n_cycles and cycles[ci].end_time <= times[k]:
                    self._publish_cycle(cycles[ci])
                    ci += 1
                odom_pub.publish(odoms[k])
                joint_pub.publish(joints[k])
                if clock_on:
                    clock_pub.publish(clocks[k])
        else:
            odom, joint, clock = self._odom_msg, self._joint_msg, self._clock_msg
            x, v = samples.position.tolist(), samples.velocity.tolist()
            r, rd, f = (samples.shape.tolist(), samples.shape_rate.tolist(),
                        samples.force.tolist())
            for k in range(n):
                while ci < n_cycles and cycles[ci].end_time <= times[k]:
                    self._publish_cycle(cycles[ci])
                    ci += 1
                sec, nsec = divmod(ns[k], NS_PER_S)
                for stamp in (odom.header.stamp, joint.header.stamp, clock.clock):
                    stamp.sec, stamp.nanosec = sec, nsec
                odom.pose.pose.position.x, odom.twist.twist.linear.x = x[k], v[k]
                joint.position[0], joint.velocity[0], joint.effort[0] = r[k], rd[k], f[k]
                odom_pub.publish(odom)
                joint_pub.publish(joint)
                if clock_on:
                    clock_pub.publish(clock)
        for cycle in cycles[ci:]:
            self._publish_cycle(cycle)
        self.samples_published += n
        if self.pacing is not None:
            counts = {odom_pub.topic_name: n, joint_pub.topic_name: n,
                      self._cycle_pub.topic_name: n_cycles}
            if clock_on:
                counts[clock_pub.topic_name] = n
            self.pacing.note_published(counts)

    def _publish_cycle(self, cycle):
        msg = self._cycle_msg
        ns = round(cycle.start_time * NS_PER_S)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, NS_PER_S)
        msg.vector.x = cycle.displacement
        msg.vector.y = cycle.period
        msg.vector.z = cycle.end_velocity
        self._cycle_pub.publish(msg)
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
                f"{type(exc).__name__}: {exc}; paused (call reset, change parameters, then "
                f"resume with the pause service)")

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

    def _reanchor(self):
        self._anchor = None

    # ------------------------------------------------------------------ commands
    def _on_command(self, msg):
        self.command_frequency(msg.data, source="drive_frequency topic")

    def command_frequency(self, value, source="command") -> bool:
        """Apply a frequency command (as from the topic); False, with a warning, if refused.

        A valid command equal to the frequency requested last is a no-op (True, not logged).
        An accepted command from elsewhere than the parameter sets the ``drive_frequency``
        parameter to it (not applied again). Refusals of one value are warned once per
        :data:`REPEAT_PERIOD` s, with the count of those not warned.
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
        logger.info(f"drive frequency {value:g} Hz from {source}, {when}")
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
        response.message = (f"reset to rest at x = 0, phase 0, at t = "
                            f"{self.sim_time_ns / NS_PER_S:.9g} s; drive frequency "
                            f"{self.stepper.requested_frequency:g} Hz")
        self.node.get_logger().info(response.message)
        return response

    def _on_pause(self, request, response):
        pause = bool(request.data)
        t = self.sim_time_ns / NS_PER_S
        requested = f"drive frequency {self.stepper.requested_frequency:g} Hz requested"
        if pause == self._paused:
            response.message = (f"already {'paused' if pause else 'running'} at t = {t:.9g} s; "
                                f"{requested}")
        else:
            self._paused = pause
            self._reanchor()
            if self._timer is not None:       # no busy timer while paused
                if pause:
                    self._timer.cancel()
                else:
                    self._timer.reset()
            response.message = f"{'paused' if pause else 'resumed'} at t = {t:.9g} s; {requested}"
            self.node.get_logger().info(response.message)
            self.publish_status()
        response.success = True
        return response

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params):
        # The frequency in force may have come from the topic, not from the drive_frequency
        # parameter that the specs check against, so a lower max_frequency is compared here.
        names = {p.name: p.value for p in params}
        if "pace_on" in names:
            raise ParameterError("pace_on", "applies at start-up only (restart the node to "
                                            "change it)")
        if "max_frequency" in names and "drive_frequency" not in names:
            top = float(names["max_frequency"])
            if self.stepper.requested_frequency > top:
                raise ParameterError("max_frequency", f"{top:g} Hz is below the drive frequency "
                                     f"in force ({self.stepper.requested_frequency:g} Hz)")

    def _apply_parameters(self, changed):
        logger = self.node.get_logger()
        if not _SWIMMER_NAMES.isdisjoint(changed):
            self.config = swimmer_config(self._values)
            holding = self.stepper.holding
            self.stepper.set_model(self.config.model(), self.config.amplitude,
                                   self.config.contraction_ratio)
            logger.info(f"swimmer now {self.config.describe()} "
                        f"({'at once' if holding else 'from the next cycle boundary'})")
        if "drive_frequency" in changed and not self._syncing_parameter:
            self.command_frequency(changed["drive_frequency"], source="parameter")
        if "publish_rate" in changed:
            step = self._rate_step(changed["publish_rate"])
            if self._next_index > 0:
                self._origin_ns = self.sim_time_ns
                self._next_index = 1
            self._step_ns = step
            self._reanchor()
        if "real_time_factor" in changed:
            self._reanchor()
        if "publish_clock" in changed:
            self._update_clock_publisher()
        if self.pacing is not None and "pace_window" in changed:
            self.pacing.set_window(changed["pace_window"])
        if self.pacing is not None and "pace_timeout" in changed:
            self.pacing.set_timeout(changed["pace_timeout"])
        if self._timer is not None and ("real_time_factor" in changed
                                        or "publish_rate" in changed):
            self._timer.timer_period_ns = int(self._timer_period() * NS_PER_S)


def main(args=None):
    """Console script ``sim_node``: simulate until Ctrl-C (SIGINT), SIGTERM or shutdown.

    Exit status 0, or 2 after a bad start-up parameter (see :func:`.running.run_node`).
    """
    return run_node("sim_node", SimNode, args)


if __name__ == "__main__":
    sys.exit(main())
