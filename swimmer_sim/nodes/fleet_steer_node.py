"""fleet_steer_node: drive every swimmer of a fleet to its goal with the shared frequency only.

The swimmers of a fleet file (``config/fleets/*.yaml``) have their own direction maps d_i(f)
(:func:`swimmer_sim.control.maps.build_fleet_maps`, batched over swimmers x frequencies); one
frequency sequence moves the whole vector of positions, and
:class:`swimmer_sim.control.planner.FleetPlanner` chooses it: decisions at the common cycle
boundaries, a plan over frequencies of the predicted displacement vector (first cycle from
rest and glide after a stop included), learning each swimmer's real steps from its cycle
summaries, 0 Hz when every swimmer is within tolerance, ``unreachable`` (with the reason and no
command) when the goal vector is outside the fleet's cone. steer_node is the same planner with
one swimmer.

Run ``fleet_steer_node --ros-args -p fleet_file:=config/fleets/pair.yaml`` beside
``fleet_sim_node`` with the same file; goals come from the file, from parameters
``<name>.goal`` or from each swimmer's ``goal`` topic.

Topics
------
- sub ``<name>/odom`` (nav_msgs/Odometry) and ``<name>/cycle`` (geometry_msgs/Vector3Stamped)
  of every swimmer (relative names: in the node's namespace), as fleet_sim_node publishes them.
- sub ``<name>/goal`` (std_msgs/Float64, m; reliable, depth 10): that swimmer's goal; NaN
  clears it (the swimmer then moves freely with the others).
- pub ``frequency_topic`` (default ``/field/drive_frequency``; std_msgs/Float64, Hz; reliable,
  depth 10): published when the command changes, and the command in force again when a new
  subscription matches (a simulation that joins late gets it); 0 = finish the cycle, hold.
- pub ``fleet_status`` (diagnostic_msgs/DiagnosticStatus; reliable, depth 10): ``name``
  fleet_steer_node, ``level`` OK / WARN (model distrusted, probing) / ERROR (unreachable),
  ``message`` the mode (waiting, idle, driving, settling, holding, probing, unreachable),
  ``hardware_id`` the fleet file, ``values``: commanded_frequency, model_source,
  predicted_time_to_goal, tolerance, cycles, moves, probes, measured_frequencies, plan (the
  least-time steady split of what remains), reason, then per swimmer ``<name>.goal``,
  ``<name>.position``, ``<name>.rest_position_estimate``, ``<name>.distance_to_goal``,
  ``<name>.best_forward_frequency``, ... (numbers as text, empty = unknown). Published on every
  change of mode or command, after every cycle summary and at ``status_rate``.

Parameters
----------
``fleet_file`` (string, required), ``frequency_topic``, ``max_frequency`` (Hz, default 5: the
maps' upper end; fleet_sim_node refuses commands above its own), the planner's (tolerance,
default 0.05 m; hysteresis; min_frequency; map_samples; rest_speed; rest_time;
max_cycle_map_slope; status_rate), and one ``<name>.goal`` (m, NaN = the file's goal or none)
per swimmer. Goals, tolerance and hysteresis may change at run time; the others apply at
start-up. A bad fleet file stops the node with exit status 2 and one line naming its field.
"""

from __future__ import annotations

import math
import sys
import time

from ..config import ParameterError, ParamSpec
from ..control.maps import build_fleet_maps
from ..control.planner import FleetPlanner
from .command_publisher import CommandPublisher
from .fleet_sim_node import FLEET_PARAMETERS, load_fleet_parameter
from .running import run_node
from .steering import (
    RUNTIME_PARAMETERS,
    PlannerBridge,
    planner_settings,
    stamp_seconds,
    steering_parameters,
)
from .swimmer_params import NodeParameters

__all__ = ["FLEET_STEER_PARAMETERS", "FleetSteerNode", "main"]

#: The fleet steering node's parameters (besides one ``<name>.goal`` per swimmer).
FLEET_STEER_PARAMETERS: tuple[ParamSpec, ...] = (
    *FLEET_PARAMETERS,
    ParamSpec("max_frequency", 5.0, "Highest drive frequency of the direction maps (and "
              "commanded)", unit="Hz", range=(1e-6, 1e6), positive=True),
    *steering_parameters(tolerance=0.05),
)


def _goal_spec(name: str, default: float) -> ParamSpec:
    return ParamSpec(f"{name}.goal", default, f"Goal of swimmer {name} (same as a message on "
                     f"{name}/goal); NaN = none", unit="m", nan_unset=True,
                     constraints="finite, or NaN")


class FleetSteerNode:
    """The fleet steering node; ``FleetSteerNode(...).node`` is the rclpy Node.

    Parameters
    ----------
    context, cli_args, parameter_overrides : passed to ``rclpy.node.Node``.
    node_name, namespace : of the rclpy node.

    Raises :class:`~swimmer_sim.config.ParameterError` (naming the parameter) for bad start-up
    parameters, a bad fleet file included.
    """

    def __init__(self, *, context=None, cli_args=None, parameter_overrides=None,
                 node_name="fleet_steer_node", namespace=None):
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
        logger = node.get_logger()
        self.parameters = NodeParameters(node, FLEET_STEER_PARAMETERS)
        self._values = values = self.parameters.values
        self.fleet = load_fleet_parameter(values)
        self.names = self.fleet.names
        self.goal_parameters = NodeParameters(node, [
            _goal_spec(s.name, math.nan if s.goal is None else s.goal)
            for s in self.fleet.swimmers])
        started = time.monotonic()
        self.maps = build_fleet_maps([s.config for s in self.fleet.swimmers],
                                     float(values["max_frequency"]), names=self.names,
                                     min_frequency=float(values["min_frequency"]),
                                     samples=int(round(values["map_samples"])))
        self.startup_seconds = time.monotonic() - started
        for name, dmap in zip(self.names, self.maps.direction_maps, strict=True):
            logger.info(f"direction map of {name} over {values['min_frequency']:g}.."
                        f"{values['max_frequency']:g} Hz: forward bands "
                        f"{self._bands(dmap.forward_bands)}, backward bands "
                        f"{self._bands(dmap.backward_bands)}, flips at "
                        f"{', '.join(f'{f:.4g}' for f in dmap.flips) or 'none'} Hz")
        from ..control.controllability import analyse

        verdict = analyse(self.maps.frequencies, self.maps.net_displacement_per_cycle,
                          self.maps.atol)
        self.controllability = verdict
        text = (f"fleet maps of {len(self.names)} swimmers ({self.maps.frequencies.size} "
                f"frequencies, {self.startup_seconds:.2f} s): margin {verdict.margin:+.4g}, "
                + ("controllable" if verdict.controllable else
                   "NOT controllable: only goals inside the positive cone of the steps are "
                   "reachable"))
        (logger.info if verdict.controllable else logger.warning)(text)
        self.planner = FleetPlanner(self.maps.tables, planner_settings(values),
                                    names=self.names)

        command_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        state_qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE)
        self.commands = CommandPublisher(
            node, values["frequency_topic"], command_qos,
            on_resend=lambda f: logger.info(f"{values['frequency_topic']} {f:g} Hz sent again: "
                                            "a new subscriber matched"))
        self.bridge = PlannerBridge(node, self.planner, self.commands, "fleet_status",
                                    "fleet_steer_node", self.fleet.source,
                                    float(values["status_rate"]))
        self._subs = []
        for i, name in enumerate(self.names):
            self._subs += [
                node.create_subscription(Odometry, f"{name}/odom",
                                         lambda msg, i=i: self._on_odom(i, msg), state_qos),
                node.create_subscription(Vector3Stamped, f"{name}/cycle",
                                         lambda msg, i=i: self._on_cycle(i, msg), state_qos),
                node.create_subscription(Float64, f"{name}/goal",
                                         lambda msg, i=i: self._set_goal(
                                             i, msg.data, f"{self.names[i]}/goal"),
                                         command_qos)]
        self.parameters.watch(check=self._check_parameters, apply=self._apply_parameters)
        self.goal_parameters.watch(apply=self._apply_goals)
        goals = [self.goal_parameters.values[f"{n}.goal"] for n in self.names]
        if any(math.isfinite(g) for g in goals):
            self.bridge.run(self.planner.set_goals([g if math.isfinite(g) else None
                                                    for g in goals]))
        self.bridge.publish_status()

    @staticmethod
    def _bands(bands) -> str:
        return ", ".join(f"[{lo:.4g}, {hi:.4g}] Hz" for lo, hi in bands) or "none"

    # ------------------------------------------------------------------ callbacks
    def _on_odom(self, i, msg):
        self.bridge.run(self.planner.on_odom(stamp_seconds(msg.header.stamp),
                                             msg.pose.pose.position.x,
                                             msg.twist.twist.linear.x, swimmer=i))

    def _on_cycle(self, i, msg):
        self.bridge.run(self.planner.on_cycle(stamp_seconds(msg.header.stamp), msg.vector.x,
                                              msg.vector.y, msg.vector.z, swimmer=i),
                        status=True)

    def _set_goal(self, i, value, source):
        value = float(value)
        if math.isinf(value):
            self.node.get_logger().warning(f"refused goal {value!r} m from {source}: not "
                                           f"finite")
            return
        self.bridge.run(self.planner.set_goal(None if math.isnan(value) else value, swimmer=i),
                        status=True)

    # ------------------------------------------------------------------ parameters
    def _check_parameters(self, params):
        specs = self.parameters.specs
        fixed = [p.name for p in params if p.name in specs and p.name not in RUNTIME_PARAMETERS]
        if fixed:
            raise ParameterError(fixed[0], "applies at start-up only (restart the node to "
                                           "change it)")

    def _apply_parameters(self, changed):
        if "tolerance" in changed or "hysteresis" in changed:
            self.planner.settings = planner_settings(self._values)
            self.node.get_logger().info(
                f"tolerance {self._values['tolerance']:g} m, hysteresis "
                f"{self._values['hysteresis']:g} m")

    def _apply_goals(self, changed):
        for key, value in changed.items():
            name = key[:-len(".goal")]
            self._set_goal(self.names.index(name), value, f"parameter {key}")

    def destroy(self):
        self.node.destroy_node()


def main(args=None):
    """Console script ``fleet_steer_node``: steer until Ctrl-C (SIGINT), SIGTERM or shutdown.

    Exit status 0, or 2 after a bad start-up parameter or fleet file (one line naming it).
    """
    return run_node("fleet_steer_node", FleetSteerNode, args)


if __name__ == "__main__":
    sys.exit(main())
