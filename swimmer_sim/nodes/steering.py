"""What steer_node and fleet_steer_node share: planner parameters, commands, status and log.

Both nodes run the one planner, :class:`swimmer_sim.control.planner.FleetPlanner` (steer_node
with one swimmer). :data:`STEERING_PARAMETERS` are its ROS parameters (tolerance, rest
detection, the map's range and resolution, the status rate), :func:`planner_settings` turns
their values into :class:`~swimmer_sim.control.settings.PlannerSettings`, and
:class:`PlannerBridge` publishes what the planner decides: the commands (through a
:class:`~.command_publisher.CommandPublisher`, so the command in force reaches a simulation
that matches late), a diagnostic_msgs/DiagnosticStatus on every change of mode or command, after
every cycle summary and at ``status_rate`` (wall clock), and the planner's log lines.
"""

from __future__ import annotations

from ..config import ParamSpec
from ..control.settings import PlannerSettings

__all__ = ["STEERING_PARAMETERS", "RUNTIME_PARAMETERS", "planner_settings", "min_below_max",
           "PlannerBridge", "stamp_seconds"]


def min_below_max(value, values):
    """ParamSpec check: min_frequency below max_frequency."""
    top = values.get("max_frequency")
    if top is not None and value >= top:
        return f"must be < max_frequency ({top:g} Hz), got {value!r}"
    return None


def steering_parameters(tolerance: float = 0.03) -> tuple[ParamSpec, ...]:
    """The planner's parameters, with the node's default tolerance (m)."""
    return (
        ParamSpec("tolerance", tolerance, "A goal is reached when the swimmer is at rest "
                  "within this distance of it", unit="m", range=(1e-6, 1e3), positive=True),
        ParamSpec("hysteresis", 0.02, "While holding at a goal, resume only when the swimmer "
                  "is more than tolerance + hysteresis from it", unit="m", range=(0.0, 1e3)),
        ParamSpec("min_frequency", 0.01, "Lowest drive frequency of the direction map (and "
                  "commanded)", unit="Hz", range=(1e-6, 1e6), positive=True,
                  check=min_below_max, constraints="> 0 and < max_frequency"),
        ParamSpec("map_samples", 24.0, "Log-spaced frequencies sampled for the direction map "
                  "before refinement at flips and at the fastest frequencies",
                  range=(4.0, 400.0)),
        ParamSpec("rest_speed", 1e-3, "The swimmer is at rest when |COM velocity| stays below "
                  "this for rest_time", unit="m/s", range=(1e-12, 1e3), positive=True),
        ParamSpec("rest_time", 0.1, "How long (simulation time) the velocity must stay below "
                  "rest_speed", unit="s", range=(0.0, 1e3)),
        ParamSpec("max_cycle_map_slope", 0.5, "Frequencies whose model cycle-map slope is "
                  "above this (long transients) are not used", range=(1e-6, 1.0),
                  positive=True),
        ParamSpec("status_rate", 2.0, "Status publications per wall-clock second (besides "
                  "those on every change)", unit="Hz", range=(0.0, 1e3)),
    )


#: The planner's parameters (steer_node's defaults).
STEERING_PARAMETERS = steering_parameters()

#: Planner parameters that may change at run time (the others apply at start-up).
RUNTIME_PARAMETERS = ("tolerance", "hysteresis")


def planner_settings(values) -> PlannerSettings:
    """PlannerSettings from the parameter values (by name)."""
    return PlannerSettings(tolerance=float(values["tolerance"]),
                           hysteresis=float(values["hysteresis"]),
                           rest_speed=float(values["rest_speed"]),
                           rest_time=float(values["rest_time"]),
                           max_cycle_map_slope=float(values["max_cycle_map_slope"]))


def stamp_seconds(stamp) -> float:
    """A builtin_interfaces/Time in s."""
    return stamp.sec + stamp.nanosec * 1e-9


class PlannerBridge:
    """Publishes a planner's commands, status and log on a node.

    Parameters
    ----------
    node : rclpy.node.Node
    planner : FleetPlanner
    commands : CommandPublisher
        Where the commands go.
    status_topic : str
        The DiagnosticStatus topic (reliable, depth 10).
    status_name, hardware_id : str
        ``name`` and ``hardware_id`` of the status message.
    status_rate : float
        Periodic publications per wall-clock second (0: only on changes).
    """

    def __init__(self, node, planner, commands, status_topic: str, status_name: str,
                 hardware_id: str, status_rate: float):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        self.node = node
        self.planner = planner
        self.commands = commands
        self.status_name = status_name
        self.hardware_id = hardware_id
        self._DiagnosticStatus, self._KeyValue = DiagnosticStatus, KeyValue
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.status_pub = node.create_publisher(DiagnosticStatus, status_topic, qos)
        self._last_key = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = (node.create_timer(1.0 / status_rate, self.publish_status,
                                         clock=self._steady) if status_rate > 0 else None)
        self.forward_log()

    def run(self, commands, status: bool = False):
        """Publish ``commands`` (Hz, in order), the log, and the status when something changed
        (or ``status``)."""
        for frequency in commands:
            self.commands.publish(float(frequency))
        self.forward_log()
        key = (self.planner.mode, self.planner.commanded)     # cheap: runs for every sample
        if commands or status or key != self._last_key:
            self.publish_status()

    def forward_log(self):
        logger = self.node.get_logger()
        for event in self.planner.drain_log():
            # one call site per severity: rclpy refuses a severity change at one call site
            if event.level == "error":
                logger.error(event.text)
            elif event.level == "warning":
                logger.warning(event.text)
            else:
                logger.info(event.text)

    def publish_status(self):
        st = self.planner.status()
        msg = self._DiagnosticStatus()
        msg.name = self.status_name
        msg.level = bytes([st.level])
        msg.message = st.mode
        msg.hardware_id = self.hardware_id
        msg.values = [self._KeyValue(key=k, value=v) for k, v in st.key_values()]
        self.status_pub.publish(msg)
        self._last_key = (self.planner.mode, self.planner.commanded)
