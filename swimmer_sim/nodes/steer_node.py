"""steer_node: drive one swimmer to a goal position by switching its drive frequency.

In a Carreau-Yasuda fluid the sign of the inchworm's net displacement per cycle depends on the
drive frequency (paper, sec. "Inchworm in a Carreau-Yasuda Fluid"); this node steers with that
single actuated degree of freedom. It reads sim_node's swimmer and fluid parameters (one params
file configures both), computes the swimmer's direction map up to ``max_frequency`` (~60
periodic orbits, a second or two) and leaves every decision to
:class:`swimmer_sim.control.planner.FleetPlanner` with one swimmer (``fleet_steer_node`` runs
it for many). It notices a simulation that went silent (``stale``) or restarted.

Run ``steer_node --ros-args --params-file config/synovial.yaml -p goal:=0.5`` (or ``ros2 run
swimmer_sim steer_node ...``) beside ``sim_node`` with the same params file.

Topics, status values and parameters: docs/ROS_INTERFACE.md (steer_node).
"""

from __future__ import annotations

import math
import sys
import time

from ..config import SWIMMER_PARAMETERS, ParameterError, ParamSpec, swimmer_config
from ..control.maps import build_fleet_maps
from ..control.planner import FleetPlanner
from ..throttle import RepeatThrottle
from .command_publisher import CommandPublisher
from .running import run_node
from .steering import (
    REFUSAL_PERIOD,
    RUNTIME_PARAMETERS,
    STEERING_PARAMETERS,
    PlannerBridge,
    planner_settings,
)
from .swimmer_params import NodeParameters
from .topic_types import WrongTypeWatch

__all__ = ["STEER_PARAMETERS", "SteerNode", "main"]


def _max_frequency_spec() -> ParamSpec:
    from .sim_node import NODE_PARAMETERS

    return next(spec for spec in NODE_PARAMETERS if spec.name == "max_frequency")


#: Parameters of the steering node itself (besides the swimmer's and max_frequency).
STEER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("goal", math.nan, "Target COM position; a message on the goal topic sets it "
              "(so it reads the goal in force); NaN = no goal", unit="m", nan_unset=True,
              constraints="finite, or NaN"),
    *STEERING_PARAMETERS,
)

_RUNTIME = ("goal", *RUNTIME_PARAMETERS)


class SteerNode:
    """The steering node; ``SteerNode(...).node`` is the rclpy Node.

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
        Messages on the goal topic, and those equal to the goal in force (no-ops).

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
        from rclpy.parameter import Parameter
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        self._Parameter = Parameter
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
        self.wrong_types = WrongTypeWatch(node, "goal", Float64)
        self.wrong_types.add("odom", Odometry)
        self.wrong_types.add("cycle", Vector3Stamped)
        self.bridge = PlannerBridge(node, self.planner, self.commands, "steer_status",
                                    "steer_node", self.config.describe(),
                                    float(values["status_rate"]),
                                    float(values["stale_timeout"]), ["odom"],
                                    self.wrong_types)
        self.refusals = RepeatThrottle(REFUSAL_PERIOD)
        self.goal_messages = 0        # received on the goal topic
        self.goal_repeats = 0         # of them equal to the goal in force: no-ops
        self._odom_sub = node.create_subscription(
            Odometry, "odom", lambda msg: self.bridge.on_odom(0, msg), state_qos)
        self._cycle_sub = node.create_subscription(
            Vector3Stamped, "cycle", lambda msg: self.bridge.on_cycle(0, msg), state_qos)
        self._goal_sub = node.create_subscription(Float64, "goal", self._on_goal, command_qos)
        self.parameters.watch(check=self._check_parameters, apply=self._apply_parameters)
        if math.isfinite(values["goal"]):
            self.bridge.run(self.planner.set_goal(float(values["goal"])))
        self.bridge.publish_status()

    @staticmethod
    def _bands(bands) -> str:
        return ", ".join(f"[{lo:.4g}, {hi:.4g}] Hz" for lo, hi in bands) or "none"

    # ------------------------------------------------------------------ callbacks
    def _on_goal(self, msg):
        # one path for a goal: the topic sets the parameter, whose callback applies it, so the
        # parameter always reads the goal in force; a repeated goal changes nothing
        self.goal_messages += 1
        value = float(msg.data)
        if math.isinf(value):
            self.refusals.warn(self.node.get_logger(), "not finite",
                               f"refused goal {value!r} m from the goal topic: not finite; "
                               f"keeping {self._values['goal']:g} m")
            return
        current = self._values["goal"]
        if value == current or (math.isnan(value) and math.isnan(current)):
            self.goal_repeats += 1
            return
        self.node.set_parameters([self._Parameter("goal", value=value)])

    def _set_goal(self, value):
        self.bridge.run(self.planner.set_goal(None if math.isnan(value) else float(value)),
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
        if "stale_timeout" in changed:
            self.bridge.set_stale_timeout(changed["stale_timeout"])
            self.node.get_logger().info(f"stale_timeout {changed['stale_timeout']:g} s")
        if "goal" in changed:
            self._set_goal(changed["goal"])

    def destroy(self):
        self.node.destroy_node()


def main(args=None):
    """Console script ``steer_node``: steer until Ctrl-C (SIGINT), SIGTERM or shutdown.

    Exit status 0, or 2 after a bad start-up parameter (see :func:`.running.run_node`).
    """
    return run_node("steer_node", SteerNode, args)


if __name__ == "__main__":
    sys.exit(main())
