"""fleet_steer_node: drive every swimmer of a fleet to its goal with the shared frequency only.

The swimmers of a fleet file (``config/fleets/*.yaml``) have their own direction maps d_i(f)
(:func:`swimmer_sim.control.maps.build_fleet_maps`); one frequency sequence moves the whole
vector of positions, and :class:`swimmer_sim.control.planner.FleetPlanner` chooses it (steer_node
is the same planner with one swimmer). It notices a simulation that went silent (``stale``) or
restarted.

Run ``fleet_steer_node --ros-args -p fleet_file:=config/fleets/pair.yaml`` beside
``fleet_sim_node`` with the same file; goals come from the file, from the parameters
``<name>.goal`` or from each swimmer's ``goal`` topic.

Topics, status values and parameters: docs/ROS_INTERFACE.md (fleet_steer_node).
"""

from __future__ import annotations

import math
import sys
import time

from ..config import ParameterError, ParamSpec
from ..control.maps import build_fleet_maps
from ..control.planner import FleetPlanner
from ..throttle import RepeatThrottle
from .command_publisher import CommandPublisher
from .fleet_sim_node import FLEET_PARAMETERS, load_fleet_parameter
from .running import run_node
from .steering import (
    REFUSAL_PERIOD,
    RUNTIME_PARAMETERS,
    PlannerBridge,
    planner_settings,
    steering_parameters,
)
from .swimmer_params import NodeParameters
from .topic_types import WrongTypeWatch

__all__ = ["FLEET_STEER_PARAMETERS", "FleetSteerNode", "main"]

#: The fleet steering node's parameters (besides one ``<name>.goal`` per swimmer).
FLEET_STEER_PARAMETERS: tuple[ParamSpec, ...] = (
    *FLEET_PARAMETERS,
    ParamSpec("max_frequency", 5.0, "Highest drive frequency of the direction maps (and "
              "commanded)", unit="Hz", range=(1e-6, 1e6), positive=True),
    *steering_parameters(tolerance=0.05),
)


def _goal_spec(name: str, default: float) -> ParamSpec:
    return ParamSpec(f"{name}.goal", default, f"Goal of swimmer {name}; a message on "
                     f"{name}/goal sets it (so it reads the goal in force); NaN = none", unit="m",
                     nan_unset=True, constraints="finite, or NaN")


class FleetSteerNode:
    """The fleet steering node; ``FleetSteerNode(...).node`` is the rclpy Node.

    Parameters
    ----------
    context, cli_args, parameter_overrides : passed to ``rclpy.node.Node``.
    node_name, namespace : of the rclpy node.

    Attributes
    ----------
    planner : FleetPlanner
    bridge : PlannerBridge
        Feeds the planner, publishes its commands and status, watches liveness.
    wrong_types : WrongTypeWatch
        Publishers of another type on the goal, odom and cycle topics.
    refusals : RepeatThrottle
        The refused (infinite) goals.
    goal_messages, goal_repeats : int
        Messages on the goal topics, and those equal to the goal in force (no-ops).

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
        from rclpy.parameter import Parameter
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        self._Parameter = Parameter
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
        self.wrong_types = WrongTypeWatch(node, f"{self.names[0]}/goal", Float64)
        for name in self.names:
            self.wrong_types.add(f"{name}/goal", Float64)     # the first one again: no change
            self.wrong_types.add(f"{name}/odom", Odometry)
            self.wrong_types.add(f"{name}/cycle", Vector3Stamped)
        self.bridge = PlannerBridge(node, self.planner, self.commands, "fleet_status",
                                    "fleet_steer_node", self.fleet.source,
                                    float(values["status_rate"]),
                                    float(values["stale_timeout"]),
                                    [f"{name}/odom" for name in self.names], self.wrong_types)
        self.refusals = RepeatThrottle(REFUSAL_PERIOD)
        self.goal_messages = 0        # received on the goal topics
        self.goal_repeats = 0         # of them equal to the goal in force: no-ops
        bridge = self.bridge
        self._subs = []
        for i, name in enumerate(self.names):
            self._subs += [
                node.create_subscription(Odometry, f"{name}/odom",
                                         lambda msg, i=i: bridge.on_odom(i, msg), state_qos),
                node.create_subscription(Vector3Stamped, f"{name}/cycle",
                                         lambda msg, i=i: bridge.on_cycle(i, msg), state_qos),
                node.create_subscription(Float64, f"{name}/goal",
                                         lambda msg, i=i: self._on_goal(i, msg), command_qos)]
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
    def _on_goal(self, i, msg):
        # one path for a goal: the topic sets <name>.goal, whose callback applies it, so the
        # parameter always reads the goal in force; a repeated goal changes nothing
        self.goal_messages += 1
        key = f"{self.names[i]}.goal"
        value = float(msg.data)
        current = self.goal_parameters.values[key]
        if math.isinf(value):
            self.refusals.warn(self.node.get_logger(), "not finite",
                               f"refused goal {value!r} m from {self.names[i]}/goal: not "
                               f"finite; keeping {current:g} m")
            return
        if value == current or (math.isnan(value) and math.isnan(current)):
            self.goal_repeats += 1
            return
        self.node.set_parameters([self._Parameter(key, value=value)])

    def _set_goal(self, i, value):
        self.bridge.run(self.planner.set_goal(None if math.isnan(value) else float(value),
                                              swimmer=i), status=True)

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
        if "stale_timeout" in changed:
            self.bridge.set_stale_timeout(changed["stale_timeout"])
            self.node.get_logger().info(f"stale_timeout {changed['stale_timeout']:g} s")

    def _apply_goals(self, changed):
        for key, value in changed.items():
            self._set_goal(self.names.index(key[:-len(".goal")]), value)

    def destroy(self):
        self.node.destroy_node()


def main(args=None):
    """Console script ``fleet_steer_node``: steer until Ctrl-C (SIGINT), SIGTERM or shutdown.

    Exit status 0, or 2 after a bad start-up parameter or fleet file (one line naming it).
    """
    return run_node("fleet_steer_node", FleetSteerNode, args)


if __name__ == "__main__":
    sys.exit(main())
