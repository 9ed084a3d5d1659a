"""steer_node: drive the swimmer to a goal position by switching its drive frequency.

In a Carreau-Yasuda fluid the sign of the inchworm's net displacement per cycle depends on the
drive frequency (paper, sec. "Inchworm in a Carreau-Yasuda Fluid", and the Discussion: "the
direction of motion can be controlled by the period of oscillation"); this node steers with
that single actuated degree of freedom. It reads the swimmer and fluid parameters of sim_node
(:mod:`swimmer_sim.config`, so one params file configures both), computes the swimmer's direction
map up to ``max_frequency`` (:func:`swimmer_sim.control.maps.build_direction_map`) and leaves
every decision to :class:`swimmer_sim.control.planner.FleetPlanner`, the fleet planner with one
swimmer (``fleet_steer_node`` runs the same planner for many).

Run ``ros2 run swimmer_sim steer_node --ros-args --params-file config/synovial.yaml -p goal:=0.5``
beside ``sim_node`` with the same params file (or ``steer_node`` from the venv).

Topics (relative names, so a namespace gives many swimmers)
------------------------------------------------------------
- sub ``odom`` (nav_msgs/Odometry): COM position and velocity, stamps in simulation time.
- sub ``cycle`` (geometry_msgs/Vector3Stamped): one summary per completed cycle (stamp = cycle
  start, x = net displacement m, y = period s, z = COM velocity at the end m/s).
- sub ``goal`` (std_msgs/Float64, m; reliable, depth 10): target COM position; NaN clears it.
- pub ``drive_frequency`` (std_msgs/Float64, Hz; reliable, depth 10): published when the
  command changes, and the command in force again when a new subscription matches (a
  simulation that joins late gets it); 0 = finish the cycle, then hold.
- pub ``steer_status`` (diagnostic_msgs/DiagnosticStatus; reliable, depth 10): ``name``
  steer_node, ``level`` OK / WARN (model distrusted, probing) / ERROR (unreachable),
  ``message`` the mode (waiting, idle, driving_forward, driving_backward, settling, holding,
  probing, unreachable), ``hardware_id`` the swimmer, and ``values`` (KeyValue, numbers as text,
  empty = unknown): goal, position, rest_position_estimate, distance_to_goal,
  best_forward_frequency, best_forward_speed, best_backward_frequency, best_backward_speed,
  predicted_step, measured_step, commanded_frequency, model_source (model | measured),
  predicted_time_to_goal, tolerance, cycles, moves, probes, measured_frequencies, plan,
  reason. Published on every change of mode or command, after every cycle summary, and at
  ``status_rate`` (wall clock).

Parameters
----------
The swimmer and fluid (:data:`swimmer_sim.config.SWIMMER_PARAMETERS`) and ``max_frequency`` as for
sim_node, then: goal (m, NaN = none), tolerance (m), hysteresis (m), min_frequency (Hz, the
low end of the direction map), map_samples (log-spaced frequencies of the map before
refinement), rest_speed (m/s), rest_time (s), max_cycle_map_slope, status_rate (Hz). ``goal``,
``tolerance`` and ``hysteresis`` may be changed at run time (ros2 param set); the others apply
at start-up. Bad values are refused with a reason naming the parameter.

Start-up cost: ~60 periodic orbits (a log grid refined at the flip and the fastest frequencies,
in batched calls), about a second or two with today's orbit solver.
"""

from __future__ import annotations

import math
import sys
import time

from ..config import SWIMMER_PARAMETERS, ParameterError, ParamSpec, swimmer_config
from ..control.maps import build_fleet_maps
from ..control.planner import FleetPlanner
from .command_publisher import CommandPublisher
from .running import run_node
from .steering import (
    RUNTIME_PARAMETERS,
    STEERING_PARAMETERS,
    PlannerBridge,
    planner_settings,
    stamp_seconds,
)
from .swimmer_params import NodeParameters

__all__ = ["STEER_PARAMETERS", "SteerNode", "main"]


def _max_frequency_spec() -> ParamSpec:
    from .sim_node import NODE_PARAMETERS

    return next(spec for spec in NODE_PARAMETERS if spec.name == "max_frequency")


#: Parameters of the steering node itself (besides the swimmer's and max_frequency).
STEER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("goal", math.nan, "Target COM position (same as a message on the goal topic); "
              "NaN = no goal", unit="m", nan_unset=True, constraints="finite, or NaN"),
    *STEERING_PARAMETERS,
)

_RUNTIME = ("goal", *RUNTIME_PARAMETERS)


class SteerNode:
    """The steering node; ``SteerNode(...).node`` is the rclpy Node.

    Parameters
    ----------
    context, cli_args, parameter_overrides : passed to ``rclpy.node.Node``.
    node_name, namespace : of the rclpy node.

    Raises :class:`~swimmer_sim.config.ParameterError` (naming the parameter) for bad start-up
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
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        node = self.node
        self.parameters = NodeParameters(node, (*SWIMMER_PARAMETERS, _max_frequency_spec(),
                                                *STEER_PARAMETERS))
        self._values = values = self.parameters.values   # kept current by the callbacks
        self.config = swimmer_config(values)
        logger = node.get_logger()
        started = time.monotonic()
        maps = build_fleet_maps([self.config], float(values["max_frequency"]),
                                min_frequency=float(values["min_frequency"]),
                                samples=int(round(values["map_samples"])))
        self.direction_map, self.table = maps.direction_maps[0], maps.tables[0]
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
        self.planner = FleetPlanner([self.table], planner_settings(values))

        command_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        state_qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE)
        self.commands = CommandPublisher(
            node, "drive_frequency", command_qos,
            on_resend=lambda f: logger.info(f"drive_frequency {f:g} Hz sent again: a new "
                                            "subscriber matched"))
        self.bridge = PlannerBridge(node, self.planner, self.commands, "steer_status",
                                    "steer_node", self.config.describe(),
                                    float(values["status_rate"]))
        self._odom_sub = node.create_subscription(Odometry, "odom", self._on_odom, state_qos)
        self._cycle_sub = node.create_subscription(Vector3Stamped, "cycle", self._on_cycle,
                                                   state_qos)
        self._goal_sub = node.create_subscription(Float64, "goal", self._on_goal, command_qos)
        self.parameters.watch(check=self._check_parameters, apply=self._apply_parameters)
        if math.isfinite(values["goal"]):
            self.bridge.run(self.planner.set_goal(float(values["goal"])))
        self.bridge.publish_status()

    @staticmethod
    def _bands(bands) -> str:
        return ", ".join(f"[{lo:.4g}, {hi:.4g}] Hz" for lo, hi in bands) or "none"

    # ------------------------------------------------------------------ callbacks
    def _on_odom(self, msg):
        self.bridge.run(self.planner.on_odom(stamp_seconds(msg.header.stamp),
                                             msg.pose.pose.position.x,
                                             msg.twist.twist.linear.x))

    def _on_cycle(self, msg):
        self.bridge.run(self.planner.on_cycle(stamp_seconds(msg.header.stamp), msg.vector.x,
                                              msg.vector.y, msg.vector.z), status=True)

    def _on_goal(self, msg):
        self._set_goal(msg.data, "goal topic")

    def _set_goal(self, value, source):
        value = float(value)
        if math.isinf(value):
            self.node.get_logger().warning(f"refused goal {value!r} m from {source}: not "
                                           f"finite")
            return
        self.bridge.run(self.planner.set_goal(None if math.isnan(value) else value),
                        status=True)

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
            self.planner.settings = planner_settings(self._values)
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
