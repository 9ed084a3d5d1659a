"""sim_node: the inchworm swimmer as a live ROS 2 simulation driven by frequency commands.

Run ``ros2 run swimmer_sim sim_node --ros-args --params-file config/synovial.yaml`` (system ROS 2
Jazzy, after ``colcon build``), or ``sim_node`` / ``python -m swimmer_sim.nodes.sim_node`` in
the project's venv. The physics is :class:`~swimmer_sim.physics.stepper.SwimmerStepper`; this
node only reads parameters, forwards commands and publishes.

Topics (relative names, so a namespace gives many swimmers)
------------------------------------------------------------
- sub ``drive_frequency`` (std_msgs/Float64, Hz; reliable, depth 10). A new frequency takes
  effect at the next cycle boundary; 0 finishes the cycle and then holds r = 0; during a hold a
  positive frequency starts a cycle at once. NaN, infinities, negative values and values above
  ``max_frequency`` are refused with a warning naming the value; the last valid frequency stays
  in force. A command equal to the frequency requested last changes nothing and is not logged
  (steer_node sends its command again to every subscription that matches late).
- pub ``odom`` (nav_msgs/Odometry): ``pose.pose.position.x`` = COM position x (m),
  ``twist.twist.linear.x`` = COM velocity (m/s), identity orientation, zero covariances,
  ``header.frame_id`` ``odom``, ``child_frame_id`` ``base_link``.
- pub ``joint_states`` (sensor_msgs/JointState): one joint ``shape``: ``position`` = r (m),
  ``velocity`` = r' (m/s), ``effort`` = actuator force f (N, the plant-inversion force).
- pub ``cycle`` (geometry_msgs/Vector3Stamped), once per completed cycle: ``header.stamp`` =
  simulation time of the cycle's START, ``header.frame_id`` ``odom``, ``vector.x`` = net COM
  displacement of the cycle (m), ``vector.y`` = its period (s), ``vector.z`` = the COM velocity
  at its end (m/s; the mean speed is x / y). Published when the cycle completes, before the
  state sample at or after its end. A cycle cut short by ``reset`` is not reported.
- pub ``/clock`` (rosgraph_msgs/Clock) when ``publish_clock`` is true, with every state sample
  (an absolute name: with several swimmers in namespaces, let only one publish it).

State topics are reliable, volatile, keep-last depth 100 (a default ``ros2 topic echo`` and a
recorder both receive); ``/clock`` is reliable depth 10 (it matches the best-effort
subscription of rclpy's TimeSource). All header stamps are simulation time.

Services
--------
- ``reset`` (std_srvs/Trigger): back to rest at x = 0, cycle phase 0, at the current simulation
  time (which keeps running); the frequency in force continues from phase 0.
- ``pause`` (std_srvs/SetBool): ``data: true`` pauses the simulation clock (nothing is
  published), ``data: false`` resumes it. Commands and resets are still accepted while paused.
  The response message gives the simulation time and the frequency requested last
  (``paused at t = 12.5 s; drive frequency 1 Hz requested``).

Parameters
----------
Swimmer and fluid (see :mod:`swimmer_sim.config`): fluid, beta, eta0, eta_inf, lam, a, n, m1,
mass_ratio, mu1, drag_ratio, amplitude, contraction_ratio. A change at run time applies at the
next cycle boundary (at once during a hold). Node: max_frequency, drive_frequency (initial
frequency; setting it at run time is the same as a command on the topic), publish_rate (state
samples per second of simulation time), real_time_factor (simulation seconds per wall second;
0 = as fast as possible), publish_clock. Out-of-range values are refused through the parameter
API with a reason; a bad value at start-up stops the node with a message naming the parameter.

Timing
------
The node runs its own simulation clock. State samples are at t_k = t_0 + k / publish_rate
(integer nanoseconds; a publish_rate change restarts the grid at the current sample). With a
real-time factor > 0 the samples are released when the wall clock (steady) reaches them;
with 0 they are produced as fast as possible, in batches between which commands and services
are handled. A command takes effect in the simulation at the time of the latest published
sample, so the same commands at the same simulation times give the same states whatever the
real-time factor.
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
from .raw_cdr import RawTemplate as _RawTemplate
from .raw_cdr import field_setter as _set
from .raw_cdr import item_setter as _set_item
from .running import run_node
from .swimmer_params import NodeParameters

__all__ = ["SimNode", "NODE_PARAMETERS", "main"]

NS_PER_S = 1_000_000_000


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
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock as ClockMsg
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import SetBool, Trigger

        node = self.node
        self.parameters = NodeParameters(node, (*SWIMMER_PARAMETERS, *NODE_PARAMETERS))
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

        state_qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE)
        command_qos = clock_qos = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST,
                                             reliability=ReliabilityPolicy.RELIABLE)
        self._odom_pub = node.create_publisher(Odometry, "odom", state_qos)
        self._joint_pub = node.create_publisher(JointState, "joint_states", state_qos)
        self._cycle_pub = node.create_publisher(Vector3Stamped, "cycle", state_qos)
        self._clock_type, self._clock_qos = ClockMsg, clock_qos
        self._clock_pub = None
        self._update_clock_publisher()
        self._command_sub = node.create_subscription(Float64, "drive_frequency",
                                                     self._on_command, command_qos)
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
                self.advance_samples(_BATCH)
                if time.monotonic() >= deadline:
                    return
        if self._anchor is None:
            self._anchor = (wall, self.sim_time_ns)
        wall0, sim0 = self._anchor
        target_ns = sim0 + rtf * (wall - wall0) * NS_PER_S
        due = math.floor((target_ns - self._origin_ns) / self._step_ns) + 1
        while self._next_index < due:
            self.advance_samples(min(_BATCH, due - self._next_index))
            if time.monotonic() >= deadline:
                break
        lag = (due - self._next_index) * self._step_ns / NS_PER_S / rtf
        if lag > 1.0 and wall - self._behind_warned > 10.0:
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
        """
        top = float(self._values["max_frequency"])
        reason = None
        if (not isinstance(value, int | float) or isinstance(value, bool)
                or math.isnan(value)):
            reason = "not a number"
        elif math.isinf(value):
            reason = "not finite"
        elif value < 0:
            reason = "negative"
        elif value > top:
            reason = f"above max_frequency {top:g} Hz"
        logger = self.node.get_logger()
        if reason is not None:
            logger.warning(f"refused drive frequency {value!r} Hz from {source}: {reason}; "
                           f"keeping {self.stepper.requested_frequency:g} Hz")
            self.commands_refused += 1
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
        return True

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
        response.success = True
        return response

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params):
        # The frequency in force may have come from the topic, not from the drive_frequency
        # parameter that the specs check against, so a lower max_frequency is compared here.
        names = {p.name: p.value for p in params}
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
        if "drive_frequency" in changed:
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
