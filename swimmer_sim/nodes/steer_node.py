"""steer_node: drive the swimmer to a goal position by switching its drive frequency.

In a Carreau-Yasuda fluid the sign of the inchworm's net displacement per cycle depends on the
drive frequency (paper, sec. "Inchworm in a Carreau-Yasuda Fluid", and the Discussion: "the
direction of motion can be controlled by the period of oscillation"); this node steers with
that single actuated degree of freedom. It reads the swimmer and fluid parameters of sim_node
(:mod:`.swimmer_params`, so one params file configures both), computes the swimmer's direction
map up to ``max_frequency`` (periodic orbits, :mod:`swimmer_sim.physics.atlas`), and leaves
every decision to :class:`swimmer_sim.control.planner.SteeringPlanner`.

Run ``ros2 run swimmer_sim steer_node --ros-args --params-file config/synovial.yaml -p goal:=0.5``
beside ``sim_node`` with the same params file (or ``steer_node`` from the venv).

Topics (relative names, so a namespace gives many swimmers)
------------------------------------------------------------
- sub ``odom`` (nav_msgs/Odometry): COM position and velocity, stamps in simulation time.
- sub ``cycle`` (geometry_msgs/Vector3Stamped): one summary per completed cycle (stamp = cycle
  start, x = net displacement m, y = period s, z = COM velocity at the end m/s).
- sub ``goal`` (std_msgs/Float64, m; reliable, depth 10): target COM position; NaN clears it.
- pub ``drive_frequency`` (std_msgs/Float64, Hz; reliable, depth 10): published when the
  command changes, and the command in force again whenever a subscription matches (one that
  matches after a command went out never gets it; to sim_node a repeat is a no-op); 0 = finish
  the cycle, then hold.
- pub ``steer_status`` (diagnostic_msgs/DiagnosticStatus; reliable, depth 10): ``name``
  steer_node, ``level`` OK / WARN (model distrusted, probing) / ERROR (unreachable),
  ``message`` the mode (waiting, idle, driving_forward, driving_backward, settling, holding,
  probing, unreachable), ``hardware_id`` the swimmer, and ``values`` (KeyValue, numbers as text,
  empty = unknown): goal, position, rest_position_estimate, distance_to_goal,
  commanded_frequency, best_forward_frequency, best_forward_speed, best_backward_frequency,
  best_backward_speed, predicted_step, measured_step, model_source (model | measured),
  predicted_time_to_goal, tolerance, cycles, moves, probes, measured_frequencies, reason.
  Published on every change of mode or command, after every cycle summary, and at
  ``status_rate`` (wall clock).

Parameters
----------
The swimmer and fluid (:data:`.swimmer_params.SWIMMER_PARAMETERS`) and ``max_frequency`` as for
sim_node, then: goal (m, NaN = none), tolerance (m), hysteresis (m), min_frequency (Hz, the
low end of the direction map), map_samples (log-spaced frequencies of the map before
refinement), rest_speed (m/s), max_cycle_map_slope, status_rate (Hz). ``goal``, ``tolerance``
and ``hysteresis`` may be changed at run time (ros2 param set); the others apply at start-up.
Bad values are refused with a reason naming the parameter.

Start-up cost: ~50 periodic orbits at rtol 1e-8 (a coarse log grid refined at the flips and the
fastest frequencies), about a second or two.
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from ..control.planner import FrequencyTable, PlannerSettings, SteeringPlanner
from .running import run_node
from .swimmer_params import (
    SWIMMER_PARAMETERS,
    NodeParameters,
    ParameterError,
    ParamSpec,
    swimmer_config,
)

__all__ = ["STEER_PARAMETERS", "SteerNode", "build_direction_map", "main"]


def _max_frequency_spec() -> ParamSpec:
    from .sim_node import NODE_PARAMETERS

    return next(spec for spec in NODE_PARAMETERS if spec.name == "max_frequency")


def _min_below_max(value, values):
    top = values.get("max_frequency")
    if top is not None and value >= top:
        return f"must be < max_frequency ({top:g} Hz), got {value!r}"
    return None


#: Parameters of the steering node itself (besides the swimmer's and max_frequency).
STEER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("goal", math.nan, "Target COM position (same as a message on the goal topic); "
              "NaN = no goal", unit="m", nan_unset=True, constraints="finite, or NaN"),
    ParamSpec("tolerance", 0.03, "A goal is reached when the swimmer is at rest within this "
              "distance of it", unit="m", range=(1e-6, 1e3), positive=True),
    ParamSpec("hysteresis", 0.02, "While holding at a goal, resume only when the swimmer is "
              "more than tolerance + hysteresis from it", unit="m", range=(0.0, 1e3)),
    ParamSpec("min_frequency", 0.01, "Lowest drive frequency of the direction map (and "
              "commanded)", unit="Hz", range=(1e-6, 1e6), positive=True,
              check=_min_below_max, constraints="> 0 and < max_frequency"),
    ParamSpec("map_samples", 24.0, "Log-spaced frequencies sampled for the direction map "
              "before refinement at flips and at the fastest frequencies", range=(4.0, 400.0)),
    ParamSpec("rest_speed", 1e-3, "The swimmer is at rest when |COM velocity| stays below "
              "this for rest_time", unit="m/s", range=(1e-12, 1e3), positive=True),
    ParamSpec("rest_time", 0.1, "How long (simulation time) the velocity must stay below "
              "rest_speed", unit="s", range=(0.0, 1e3)),
    ParamSpec("max_cycle_map_slope", 0.5, "Frequencies whose model cycle-map slope is above "
              "this (long transients) are not used", range=(1e-6, 1.0), positive=True),
    ParamSpec("status_rate", 2.0, "steer_status publications per wall-clock second (besides "
              "those on every change)", unit="Hz", range=(0.0, 1e3)),
)

_RUNTIME = ("goal", "tolerance", "hysteresis")


def build_direction_map(config, max_frequency: float, *, min_frequency: float = 0.01,
                        samples: int = 24, rtol: float = 1e-8):
    """Direction map and planner table of the configured swimmer (ROS-free).

    Parameters
    ----------
    config : :class:`~.swimmer_params.SwimmerConfig`
    max_frequency, min_frequency : range of drive frequencies, Hz.
    samples : log-spaced frequencies sampled before refinement.
    rtol : integration tolerance of each orbit (1e-8 gives net displacements to ~1e-8 m).

    Returns
    -------
    (DirectionMap, FrequencyTable)
        The map is :func:`swimmer_sim.physics.atlas.direction_map_from_function` of the
        periodic-orbit net displacement (what :func:`~swimmer_sim.physics.atlas.direction_map`
        computes), with refined flips and fastest frequencies. The table holds every orbit
        computed on the way (grid, refinement iterates) with, besides the net displacement per
        cycle, the first cycle from rest, the glide after a cycle on the orbit, the orbit's
        boundary velocity and its sensitivity dx(T)/dv(0), and the cycle-map slope.
    """
    from ..physics.atlas import DEFAULT_ZERO_TOL, direction_map_from_function
    from ..physics.gait import ReciprocalGait
    from ..physics.integrator import cycle_segment, hold_segment, integrate_segment
    from ..physics.steady import periodic_orbit

    model = config.model()
    amplitude, ratio = config.amplitude, config.contraction_ratio
    cache: dict[float, tuple[float, float, float]] = {}

    def net_fn(freqs):
        freqs = np.atleast_1d(np.asarray(freqs, dtype=float))
        todo = sorted({float(f) for f in freqs if float(f) not in cache})
        if todo:
            fa = np.array(todo)
            orbit = periodic_orbit(model, ReciprocalGait(1.0 / fa, amplitude, ratio), rtol=rtol)
            for f, net, v0, slope in zip(todo, np.atleast_1d(orbit.net_displacement_per_cycle),
                                         np.atleast_1d(orbit.v0),
                                         np.atleast_1d(orbit.cycle_map_slope), strict=True):
                cache[f] = (float(net), float(v0), float(slope))
        return np.array([cache[float(f)][0] for f in freqs])

    grid = np.geomspace(min_frequency, max_frequency, int(samples))
    dmap = direction_map_from_function(net_fn, grid, refine=True,
                                       atol=DEFAULT_ZERO_TOL * amplitude, xtol=1e-4,
                                       best_xtol=1e-3)
    freqs = np.array(sorted(f for f in cache if min_frequency <= f <= max_frequency))
    keep = np.concatenate([[True], np.diff(np.log(freqs)) > 1e-6])
    freqs = freqs[keep]
    net = np.array([cache[f][0] for f in freqs])
    v0 = np.array([cache[f][1] for f in freqs])
    slope = np.clip(np.array([cache[f][2] for f in freqs]), 0.0, 1.0)
    gait = ReciprocalGait(1.0 / freqs, amplitude, ratio)
    first = np.asarray(integrate_segment(model, cycle_segment(gait), 0.0, 0.0,
                                         rtol=rtol).com_displacement, dtype=float)
    sens = np.asarray(integrate_segment(model, cycle_segment(gait), v0, 0.0, rtol=rtol,
                                        sensitivity=True).displacement_sensitivity,
                      dtype=float)
    coast = np.zeros_like(v0)
    v = v0.copy()
    length = 1.0
    for _ in range(40):                 # glide with the drive stopped until at rest
        sol = integrate_segment(model, hold_segment(np.full(v.shape, length)), v, 0.0,
                                rtol=rtol)
        coast += np.asarray(sol.com_displacement, dtype=float)
        v = np.asarray(sol.com_velocity, dtype=float)
        if np.all(np.abs(v) <= 1e-12 * amplitude * max_frequency):
            break
        length *= 2.0
    label = f"{config.fluid}, m1 = {config.m1:g} kg"
    table = FrequencyTable(freqs, net, first, coast, slope, v0, sens, atol=float(dmap.atol),
                           amplitude=amplitude,
                           best_forward=(dmap.best_forward.frequency
                                         if dmap.best_forward is not None else None),
                           best_backward=(dmap.best_backward.frequency
                                          if dmap.best_backward is not None else None),
                           label=label)
    return dmap, table


def _settings(values) -> PlannerSettings:
    return PlannerSettings(tolerance=float(values["tolerance"]),
                           hysteresis=float(values["hysteresis"]),
                           rest_speed=float(values["rest_speed"]),
                           rest_time=float(values["rest_time"]),
                           max_cycle_map_slope=float(values["max_cycle_map_slope"]))


class SteerNode:
    """The steering node; ``SteerNode(...).node`` is the rclpy Node.

    Parameters
    ----------
    context, cli_args, parameter_overrides : passed to ``rclpy.node.Node``.
    node_name, namespace : of the rclpy node.

    Raises :class:`~.swimmer_params.ParameterError` (naming the parameter) for bad start-up
    parameters.
    """

    def __init__(self, *, context=None, cli_args=None, parameter_overrides=None,
                 node_name="steer_node", namespace=None):
        from rclpy.node import Node

        self.node = Node(node_name, namespace=namespace, context=context, cli_args=cli_args,
                         parameter_overrides=parameter_overrides)
        try:
            self._setup()
        except Exception:
            self.node.destroy_node()
            raise

    def _setup(self):
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.clock import Clock, ClockType
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        node = self.node
        self.parameters = NodeParameters(node, (*SWIMMER_PARAMETERS, _max_frequency_spec(),
                                                *STEER_PARAMETERS))
        self._values = self.parameters.values      # kept current by the parameter callbacks
        self.config = swimmer_config(self._values)
        logger = node.get_logger()
        values = self._values
        started = time.monotonic()
        self.direction_map, self.table = build_direction_map(
            self.config, float(values["max_frequency"]),
            min_frequency=float(values["min_frequency"]),
            samples=int(round(values["map_samples"])))
        self.startup_seconds = time.monotonic() - started
        dmap = self.direction_map
        logger.info(f"direction map of {self.config.describe()} over "
                    f"{values['min_frequency']:g}..{values['max_frequency']:g} Hz "
                    f"({self.table.frequency.size} orbits, {self.startup_seconds:.2f} s): "
                    f"forward bands {self._bands(dmap.forward_bands)}, backward bands "
                    f"{self._bands(dmap.backward_bands)}, flips at "
                    f"{', '.join(f'{f:.4g}' for f in dmap.flips) or 'none'} Hz")
        for word, best in (("forward", dmap.best_forward), ("backward", dmap.best_backward)):
            if best is None:
                logger.warning(f"no drive frequency in range moves the swimmer {word}")
            else:
                logger.info(f"fastest {word} (direction map): {best.frequency:.4g} Hz, "
                            f"{best.net_displacement_per_cycle:+.4g} m per cycle, predicted "
                            f"mean speed {best.mean_speed:+.4g} m/s")
        self.planner = SteeringPlanner(self.table, _settings(values))
        self._forward_log()

        command_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        state_qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE)
        self._Float64, self._DiagnosticStatus = Float64, DiagnosticStatus
        self._command = None          # the frequency in force (last published), Hz
        self._command_pub = node.create_publisher(
            Float64, "drive_frequency", command_qos,
            event_callbacks=PublisherEventCallbacks(matched=self._on_command_matched))
        self._status_pub = node.create_publisher(DiagnosticStatus, "steer_status", command_qos)
        self._odom_sub = node.create_subscription(Odometry, "odom", self._on_odom, state_qos)
        self._cycle_sub = node.create_subscription(Vector3Stamped, "cycle", self._on_cycle,
                                                   state_qos)
        self._goal_sub = node.create_subscription(Float64, "goal", self._on_goal, command_qos)
        self.parameters.watch(check=self._check_parameters, apply=self._apply_parameters)
        self._last_status_key = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        rate = float(values["status_rate"])
        self._timer = (node.create_timer(1.0 / rate, self._publish_status, clock=self._steady)
                       if rate > 0 else None)
        if math.isfinite(values["goal"]):
            self._run(self.planner.set_goal(float(values["goal"])))
        self._publish_status()

    @staticmethod
    def _bands(bands) -> str:
        return ", ".join(f"[{lo:.4g}, {hi:.4g}] Hz" for lo, hi in bands) or "none"

    # ------------------------------------------------------------------ callbacks
    def _on_odom(self, msg):
        stamp = msg.header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        self._run(self.planner.on_odom(t, msg.pose.pose.position.x, msg.twist.twist.linear.x),
                  status=False)

    def _on_cycle(self, msg):
        stamp = msg.header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        self._run(self.planner.on_cycle(t, msg.vector.x, msg.vector.y, msg.vector.z),
                  status=True)

    def _on_goal(self, msg):
        self._set_goal(msg.data, "goal topic")

    def _set_goal(self, value, source):
        value = float(value)
        if math.isinf(value):
            self.node.get_logger().warning(f"refused goal {value!r} m from {source}: not "
                                           f"finite")
            return
        self._run(self.planner.set_goal(None if math.isnan(value) else value), status=True)

    def _on_command_matched(self, status):
        # Commands are volatile and sent on change only: a subscription matched after the last
        # one (sim_node or a recorder discovered late, or restarted) would never get it.
        if status.total_count_change > 0 and self._command is not None:
            self._command_pub.publish(self._Float64(data=self._command))

    def _run(self, commands, status=False):
        for frequency in commands:
            self._command = float(frequency)
            self._command_pub.publish(self._Float64(data=self._command))
        self._forward_log()
        key = (self.planner.mode, self.planner.commanded)     # cheap: runs for every sample
        if commands or status or key != self._last_status_key:
            self._publish_status()

    def _forward_log(self):
        logger = self.node.get_logger()
        for event in self.planner.drain_log():
            # one call site per severity: rclpy refuses a severity change at one call site
            if event.level == "error":
                logger.error(event.text)
            elif event.level == "warning":
                logger.warning(event.text)
            else:
                logger.info(event.text)

    def _publish_status(self):
        st = self.planner.status()
        from diagnostic_msgs.msg import KeyValue

        msg = self._DiagnosticStatus()
        msg.name = "steer_node"
        msg.level = bytes([st.level])
        msg.message = st.mode
        msg.hardware_id = self.config.describe()
        msg.values = [KeyValue(key=k, value=v) for k, v in st.key_values()]
        self._status_pub.publish(msg)
        self._last_status_key = (self.planner.mode, self.planner.commanded)

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params):
        # the direction map, the planner table and the status timer are built at start-up
        specs = self.parameters.specs
        fixed = [p.name for p in params if p.name in specs and p.name not in _RUNTIME]
        if fixed:
            raise ParameterError(fixed[0], "applies at start-up only (restart the node to "
                                           "change it)")

    def _apply_parameters(self, changed):
        if "tolerance" in changed or "hysteresis" in changed:
            self.planner.settings = _settings(self._values)
            self.node.get_logger().info(
                f"tolerance {self._values['tolerance']:g} m, hysteresis "
                f"{self._values['hysteresis']:g} m")
        if "goal" in changed:
            self._set_goal(changed["goal"], "parameter")

    def destroy(self):
        self.node.destroy_node()


def main(args=None):
    """Console script ``steer_node``: steer until Ctrl-C (SIGINT), SIGTERM or shutdown.

    Exit status 0, or 2 after a bad start-up parameter (see :func:`.running.run_node`).
    """
    return run_node("steer_node", SteerNode, args)


if __name__ == "__main__":
    sys.exit(main())
