"""What steer_node and fleet_steer_node share: planner parameters, commands, status and log.

Both nodes run the one planner, :class:`swimmer_sim.control.planner.FleetPlanner` (steer_node
with one swimmer). :data:`STEERING_PARAMETERS` are its ROS parameters (tolerance, rest
detection, the map's range and resolution, the status rate, the stale timeout),
:func:`planner_settings` turns their values into
:class:`~swimmer_sim.control.settings.PlannerSettings`, and :class:`PlannerBridge`
publishes what the planner decides: the commands (through a
:class:`~.command_publisher.CommandPublisher`, so the command in force reaches a simulation
that matches late), a diagnostic_msgs/DiagnosticStatus on every change of mode or command, after
every cycle summary and at ``status_rate`` (wall clock), and the planner's log lines. It also
feeds the planner the state messages and watches their arrival: a simulation silent for
``stale_timeout`` is ``stale`` (0 Hz, no decisions), one whose time goes backwards has
restarted (the planner forgets the swimmers' state and replans). Refused goals are warned at
most once per :data:`REFUSAL_PERIOD` s (:class:`~swimmer_sim.throttle.RepeatThrottle`),
so a flood of bad messages does not flood the log.
"""

from __future__ import annotations

import time

from ..config import ParamSpec
from ..control.settings import PlannerSettings

__all__ = ["STEERING_PARAMETERS", "RUNTIME_PARAMETERS", "planner_settings", "min_below_max",
           "PlannerBridge", "REFUSAL_PERIOD", "stamp_seconds"]

#: s of wall time between two warnings of refused goals (a flood logs one line per period).
REFUSAL_PERIOD = 5.0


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
        ParamSpec("stale_timeout", 2.0, "Silence of a swimmer's odom and cycle topics (wall "
                  "clock; at least 5 typical odom spacings) after which the simulation is "
                  "stale: 0 Hz, no commands until it is back", unit="s", range=(0.05, 1e3),
                  positive=True),
    )


#: The planner's parameters (steer_node's defaults).
STEERING_PARAMETERS = steering_parameters()

#: Planner parameters that may change at run time (the others apply at start-up).
RUNTIME_PARAMETERS = ("tolerance", "hysteresis", "stale_timeout")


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
    """Feeds a planner the state messages, publishes its commands, status and log on a node,
    and watches the simulation's liveness (:class:`~swimmer_sim.control.liveness.StateLiveness`).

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
    stale_timeout : float
        s (wall clock): silence after which the simulation is stale.
    odom_topics : sequence of str
        Each swimmer's odom topic (as the node subscribes it): a publisher there that was not
        in the graph when the simulation went stale means a new simulation.
    wrong_types : WrongTypeWatch, optional
        Its offenders are listed in the status (``wrong_type_publishers``).

    The status carries the planner's values, then ``state_age`` (s since the last state
    message of the stalest swimmer, wall clock), ``stale_timeout`` (s), ``restarts`` and
    ``wrong_type_publishers``.
    """

    #: Looks for silence at most this often (s, wall clock); the stale detection lags the
    #: timeout by up to this.
    LIVENESS_PERIOD = 0.1

    def __init__(self, node, planner, commands, status_topic: str, status_name: str,
                 hardware_id: str, status_rate: float, stale_timeout: float,
                 odom_topics, wrong_types=None):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        from ..control.liveness import StateLiveness

        self.node = node
        self.planner = planner
        self.commands = commands
        self.status_name = status_name
        self.hardware_id = hardware_id
        self.wrong_types = wrong_types
        self.liveness = StateLiveness(planner.n, stale_timeout)
        self.odom_topics = [node.resolve_topic_name(t) for t in odom_topics]
        self._stale_publishers: set[bytes] = set()     # odom writers in the graph at stale
        self._DiagnosticStatus, self._KeyValue = DiagnosticStatus, KeyValue
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.status_pub = node.create_publisher(DiagnosticStatus, status_topic, qos)
        self._last_key = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = (node.create_timer(1.0 / status_rate, self.publish_status,
                                         clock=self._steady) if status_rate > 0 else None)
        self._liveness_timer = node.create_timer(
            min(self.LIVENESS_PERIOD, stale_timeout / 10.0), self.check_liveness,
            clock=self._steady)
        self.forward_log()

    # ------------------------------------------------------------------ state messages
    def on_odom(self, swimmer: int, msg) -> None:
        """A nav_msgs/Odometry of ``swimmer``."""
        t = stamp_seconds(msg.header.stamp)
        self._heard(swimmer, t)
        self.run(self.planner.on_odom(t, msg.pose.pose.position.x, msg.twist.twist.linear.x,
                                      swimmer=swimmer))

    def on_cycle(self, swimmer: int, msg) -> None:
        """A geometry_msgs/Vector3Stamped cycle summary of ``swimmer``."""
        self._heard(swimmer, None)
        self.run(self.planner.on_cycle(stamp_seconds(msg.header.stamp), msg.vector.x,
                                       msg.vector.y, msg.vector.z, swimmer=swimmer),
                 status=True)

    def _heard(self, swimmer, stamp):
        live = self.liveness
        silent = live.stale_since
        event = live.heard(swimmer, time.monotonic(), stamp)
        if event == "restart":
            before, after = live.restart_jump
            self.run(self.planner.restart(
                f"simulation restarted (restart {live.restarts}): odom time went back from "
                f"{before:.6g} s to {after:.6g} s"), status=True)
        elif event == "resumed" and self._odom_publishers(swimmer) - self._stale_publishers:
            # time went on, but from a publisher that was not there: a new simulation that ran
            # past the old one's last time before its first message arrived
            live.declare_restart(swimmer)
            before, after = live.restart_jump
            self.run(self.planner.restart(
                f"simulation restarted (restart {live.restarts}): a new odom publisher, at "
                f"t = {after:.6g} s (the last one stopped at {before:.6g} s)"), status=True)
        elif event == "resumed":
            self.run(self.planner.restart(
                f"state messages again after {time.monotonic() - silent:.2f} s of silence"),
                status=True)

    def check_liveness(self) -> None:
        """Timer: the simulation goes stale after ``stale_timeout`` of silence."""
        live = self.liveness
        now = time.monotonic()
        if live.check(now):
            self._stale_publishers = set().union(
                *(self._odom_publishers(k) for k in range(self.planner.n)))
            i = live.silent_swimmer(now)
            who = "" if self.planner.n == 1 or i is None else f" of {self.planner.names[i]}"
            age = now - live.stale_since
            self.run(self.planner.lose_contact(
                f"stale: no odom or cycle message{who} for {age:.2f} s (timeout "
                f"{live.timeout(i if i is not None else 0):.3g} s): the simulation stopped, "
                "paused or died"), status=True)

    def _odom_publishers(self, swimmer: int) -> set[bytes]:
        """The endpoint GIDs of the odom publishers of ``swimmer`` in the ROS graph."""
        return {bytes(info.endpoint_gid)
                for info in self.node.get_publishers_info_by_topic(self.odom_topics[swimmer])}

    def set_stale_timeout(self, value: float) -> None:
        """Change the stale timeout (s); the check period stays as at start-up."""
        self.liveness.set_timeout(value)

    # ------------------------------------------------------------------ output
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

    def liveness_values(self) -> list[tuple[str, str]]:
        """The status values of the liveness and graph watches."""
        live = self.liveness
        age = live.silent_for(time.monotonic())
        return [("state_age", "" if age != age else f"{age:.3f}"),
                ("stale_timeout", f"{live.stale_timeout:g}"),
                ("restarts", str(live.restarts)),
                ("wrong_type_publishers",
                 self.wrong_types.describe() if self.wrong_types is not None else "")]

    def publish_status(self):
        st = self.planner.status()
        msg = self._DiagnosticStatus()
        msg.name = self.status_name
        msg.level = bytes([st.level])
        msg.message = st.mode
        msg.hardware_id = self.hardware_id
        msg.values = [self._KeyValue(key=k, value=v)
                      for k, v in (*st.key_values(), *self.liveness_values())]
        self.status_pub.publish(msg)
        self._last_key = (self.planner.mode, self.planner.commanded)
