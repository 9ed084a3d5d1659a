"""The fleet demo: several swimmers steered to their goals by one shared drive frequency.

    python -m swimmer_sim.demo --fleet config/fleets/pair.yaml       # or: --fleet pair
    python -m swimmer_sim.demo --fleet trio --real-time-factor 10
    python -m swimmer_sim.demo --fleet pair --goal s1=0.2,s2=-0.1 --duration 60
    make run ARGS="--fleet config/fleets/pair.yaml"

(``python -m swimmer_sim.fleet_demo --fleet FILE ...`` is the same program.)

1. ``recorder``, ``fleet_sim_node`` and ``fleet_steer_node`` start as subprocesses under
   :class:`swimmer_sim.supervisor.Supervisor`, the recorder first; every fleet topic (each
   swimmer's odom, joint_states, cycle and goal, ``/field/drive_frequency``, ``fleet_status``,
   ``fleet_markers``, ``/clock``) is recorded to ``bags/fleet-<UTC time>Z/`` (``--out``);
   fleet_sim_node paces on the recorder's progress, so nothing is lost for the bag.
   fleet_sim_node starts paused (``start_paused``); fleet_steer_node starts, with the goals,
   when the recorder records the simulation's topics and this process listens, and once it
   listens to every swimmer the simulation resumes at t = 0: the bag and the per-cycle lines
   have the whole run, without a long stretch at rest before it.
2. fleet_steer_node's direction maps and controllability margin are shown (from its log).
3. Live: one line per gait cycle (the cycles of all swimmers end together): simulation time,
   the shared frequency of that cycle and the one commanded now, and each swimmer's position
   at the cycle's end with its distance to its goal; a line at each change of the planner's
   mode. It ends when fleet_steer_node reports ``holding`` (every swimmer at rest within its
   tolerance of its goal), ``unreachable``, or after ``--duration`` wall seconds; the
   recorder is stopped last, with SIGINT, so the bag is complete.
4. Report: the bag summary (as ``swimmer-sim bag-info``), each swimmer's end state against its
   goal, read from the bag (:mod:`swimmer_sim.analysis.fleet_analysis`), and the figure
   ``<bag>/fleet.png`` (x(t) per swimmer with its goal dashed; the shared frequency). The node
   logs are kept in ``<bag>/logs/``.

Exit status 0 when every goal was reached, 1 when not (time out, unreachable goals, a node that
died), 130 after Ctrl-C or SIGTERM, which at any moment stop every node and leave a complete bag
(the report is still printed); 2 for bad arguments or a bad fleet file.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .commands._common import comma_list, finite_float
from .demo_support import DemoSession, output_dir, print_bag_summary, run_and_report

__all__ = ["main", "build_parser", "named_goal", "resolve_fleet", "CycleLines",
           "default_publish_rate"]

#: State samples per wall second and swimmer that the demo aims at (odom and joint_states of
#: each, and /clock, go to the recorder, fleet_steer_node and this process; at 400 per wall
#: second and swimmer a loaded two-core machine already loses samples).
SAMPLES_PER_WALL_SECOND = 100.0
#: The lowest publish rate (Hz of simulation time; also at real-time factor 0).
MIN_PUBLISH_RATE = 2.0
DEFAULT_REAL_TIME_FACTOR = 20.0
DEFAULT_DURATION = 90.0


def default_publish_rate(real_time_factor: float) -> float:
    """min(100, max(2, 100 / real_time_factor)) Hz of simulation time (10 at factor 0)."""
    if real_time_factor <= 0:
        return 10.0
    return min(100.0, max(MIN_PUBLISH_RATE, SAMPLES_PER_WALL_SECOND / real_time_factor))


def named_goal(text: str) -> tuple[str, float]:
    """``"s1=0.3"`` -> ``("s1", 0.3)`` (metres); ArgumentTypeError naming a bad item."""
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=X, got {text!r}")
    try:
        return name.strip(), finite_float(value)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} in {text!r}") from None


def resolve_fleet(value: str) -> Path:
    """A fleet file path, or the name of a shipped one (``pair`` -> config/fleets/pair.yaml)."""
    from .supervisor import fleet_file

    path = Path(value)
    if path.is_file():
        return path
    try:
        return fleet_file(value)
    except FileNotFoundError:
        raise FileNotFoundError(f"no fleet file {value!r} (neither a file nor one of "
                                "config/fleets/)") from None


# ---------------------------------------------------------------------------------- per cycle
class CycleLines:
    """The per-cycle lines of a fleet (ROS-free: fed from the topics by the demo).

    Feed every swimmer's odom samples (:meth:`on_odom`) and cycle summaries (:meth:`on_cycle`);
    :meth:`lines` returns a line for each cycle that every swimmer has reported, oldest first:
    the end time, the shared frequency of that cycle, the frequency commanded now
    (:attr:`commanded`), and each swimmer's exact position at the end with its distance to its
    goal (:class:`~swimmer_sim.analysis.fleet_analysis.CycleEnds`).
    """

    def __init__(self, names, goals=None):
        from .analysis.fleet_analysis import CycleEnds

        self.names = tuple(names)
        self.goals = [math.nan if goals is None or goals.get(n) is None else float(goals[n])
                      for n in self.names]
        self.commanded = math.nan
        self.ends = CycleEnds(len(self.names))
        self.positions: list[float] = [math.nan] * len(self.names)   # at the last line
        self.count = 0

    def on_odom(self, i: int, t: float, x: float) -> None:
        self.ends.on_odom(i, t, x)

    def on_cycle(self, i: int, start: float, period: float, net: float) -> None:
        self.ends.on_cycle(i, start, period, net)

    def lines(self) -> list[str]:
        out = []
        for t_end, period, positions in self.ends.rows():
            self.positions = positions
            self.count += 1
            out.append(self.format(t_end, 1.0 / period, positions))
        return out

    def format(self, t_end: float, frequency: float, positions) -> str:
        parts = [f"    t = {t_end:8.2f} s  cycle at {frequency:7.4g} Hz, commanded "
                 f"{self.commanded:7.4g} Hz"]
        for name, x, goal in zip(self.names, positions, self.goals, strict=True):
            to_go = f"{goal - x:+.4f}" if math.isfinite(goal) else "n/a"
            parts.append(f"{name} x = {x:+.4f} m (to go {to_go})")
        return " | ".join(parts)


# ---------------------------------------------------------------------------------- live
class FleetMonitor:
    """This process's view of the fleet: the topics behind :class:`CycleLines`, the shared
    frequency and fleet_steer_node's status (mode changes printed)."""

    def __init__(self, node, names, goals, on_line=print):
        from diagnostic_msgs.msg import DiagnosticStatus
        from geometry_msgs.msg import Vector3Stamped
        from nav_msgs.msg import Odometry
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64

        from .supervisor import FIELD_TOPIC

        self.names = tuple(names)
        self.goals = dict(goals)
        self.on_line = on_line
        self.lines = CycleLines(self.names, self.goals)
        self.status = None
        self.mode = None
        state_qos = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST,
                               reliability=ReliabilityPolicy.RELIABLE)
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        self.state_subs = []
        for i, name in enumerate(self.names):
            self.state_subs += [
                node.create_subscription(Odometry, f"/{name}/odom",
                                         lambda m, i=i: self._on_odom(i, m), state_qos),
                node.create_subscription(Vector3Stamped, f"/{name}/cycle",
                                         lambda m, i=i: self._on_cycle(i, m), state_qos)]
        self._subs = [node.create_subscription(DiagnosticStatus, "/fleet_status",
                                               self._on_status, qos),
                      node.create_subscription(Float64, FIELD_TOPIC, self._on_command, qos)]

    @staticmethod
    def _stamp(stamp) -> float:
        return stamp.sec + 1e-9 * stamp.nanosec

    def _on_odom(self, i, msg):
        self.lines.on_odom(i, self._stamp(msg.header.stamp), msg.pose.pose.position.x)

    def _on_cycle(self, i, msg):
        self.lines.on_cycle(i, self._stamp(msg.header.stamp), msg.vector.y, msg.vector.x)
        for line in self.lines.lines():
            self.on_line(line)

    def _on_command(self, msg):
        self.lines.commanded = float(msg.data)

    def values(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.status.values} if self.status else {}

    def _on_status(self, msg):
        self.status = msg
        if msg.message != self.mode:
            self.mode = msg.message
            values = self.values()
            extra = values.get("reason") or (f"plan {values['plan']}" if values.get("plan")
                                             else "")
            self.on_line(f"  fleet_steer_node: {self.mode}" + (f" ({extra})" if extra else ""))

    def connected(self) -> bool:
        """Every swimmer's odom and cycle subscription is matched with the simulation."""
        return all(s.get_publisher_count() > 0 for s in self.state_subs)

    def _at_goals(self) -> bool:
        values = self.values()
        for name, goal in self.goals.items():
            try:
                if float(values.get(f"{name}.goal", "nan")) != goal:
                    return False
            except ValueError:
                return False
        return True

    @property
    def reached(self) -> bool:
        return self.mode == "holding" and self._at_goals()

    @property
    def unreachable(self) -> bool:
        return self.mode == "unreachable" and self._at_goals()

    def describe(self) -> str:
        values = self.values()
        where = ", ".join(f"{n} at {values.get(f'{n}.position') or '?'} m (goal {g:+g} m)"
                          for n, g in self.goals.items())
        return f"fleet_steer_node {self.mode or 'silent'}; {where}"


def _steer_summary(log: str) -> list[str]:
    """fleet_steer_node's start-up lines about its maps, without the ROS log prefix."""
    out = []
    for line in log.splitlines():
        if "direction map of" in line or "fleet maps of" in line:
            out.append(line.split("]: ", 1)[-1])
    return out


def _resume(session) -> bool:
    """Resume fleet_sim_node (its ``pause`` service, bounded); False if that failed (printed)."""
    from std_srvs.srv import SetBool

    response = session.call(SetBool, "/pause", SetBool.Request(data=False), timeout=20.0)
    if response is None or not response.success:
        if not session.stopping:
            print("fleet demo: could not resume fleet_sim_node", file=sys.stderr)
        return False
    return True


def run_live(args, fleet, out: Path, log_dir: Path) -> int:
    """Start the nodes, steer, stop; returns the exit status."""
    from .supervisor import FIELD_TOPIC, fleet_recorder, fleet_sim_node, fleet_steer_node

    names, goals = fleet.names, args.goals
    rtf, rate = args.real_time_factor, args.publish_rate
    with DemoSession(log_dir, name="fleet demo") as session:
        print(f"\n== Live: fleet {args.fleet_path} ({len(names)} swimmers; goals "
              f"{', '.join(f'{n} {goals[n]:+g} m' for n in names)}), real-time factor "
              f"{rtf:g}, {rate:g} state samples per simulated second; recording to {out}",
              flush=True)
        goals_text = ",".join(f"{n}={goals[n]!r}" for n in names)
        rec = session.start(fleet_recorder(out, fleet, custom_data=[
            f"fleet.file={Path(args.fleet_path).resolve()}", f"fleet.names={','.join(names)}",
            f"demo.goals={goals_text}"])).spec
        node = session.ros_node("fleet_demo")
        monitor = FleetMonitor(node, names, goals,
                               on_line=lambda text: print(text, flush=True))
        # Paused (no time passes) until fleet_steer_node listens: no long stretch at rest.
        sim_params = {"drive_frequency": 0.0, "real_time_factor": rtf, "publish_rate": rate,
                      "start_paused": True}
        if args.marker_rate is not None:
            sim_params["marker_rate"] = args.marker_rate
        # paced on the recorder: the bag holds every message at any real-time factor
        session.start(fleet_sim_node(args.fleet_path, paced_by=rec, **sim_params))
        # fleet_status and the frequency topic exist now (this process subscribes): the
        # recorder records them, and every simulation topic, before the first command.
        wanted = [FIELD_TOPIC, "/fleet_status", "/fleet_markers", "/clock"] + [
            f"/{n}/{t}" for n in names for t in ("odom", "joint_states", "cycle")]
        if not session.wait_until(lambda: session.sup.recorder_subscribed(wanted)
                                  and monitor.connected(), 30.0,
                                  "the recorder's and this process's subscriptions"):
            session.status = 130 if session.stopping else 1
            return session.status
        steer_params = {}
        if args.tolerance is not None:
            steer_params["tolerance"] = args.tolerance
        spec = fleet_steer_node(args.fleet_path, goals=goals, **steer_params)
        spec.start_timeout = 120.0      # N direction maps (a fresh checkout compiles kernels)
        steer = session.start(spec)
        print(session.describe_started(), flush=True)
        for line in _steer_summary(steer.log_text()):
            print(f"  {line}", flush=True)
        # Resume once fleet_steer_node listens to every swimmer (its subscriptions are made
        # after its ready line): it then has the first samples and commands at once.
        listening = [f"/{n}/{t}" for n in names for t in ("odom", "cycle")]
        session.wait_until(lambda: all(
            any(i.node_name == "fleet_steer_node" for i in node.get_subscriptions_info_by_topic(t))
            for t in listening), 10.0, "fleet_steer_node's subscriptions")
        if not _resume(session):
            session.status = 130 if session.stopping else 1
            return session.status
        session.run_until(lambda: monitor.reached or monitor.unreachable, args.duration,
                          describe=monitor.describe)
        if session.status == 0 and monitor.unreachable:
            print(f"  not every goal is reachable: {monitor.values().get('reason', '')}",
                  flush=True)
            session.status = 1
        elif session.status == 0:
            t = monitor.lines.count
            print(f"  every goal reached ({t} cycles): fleet_steer_node holding", flush=True)
    return session.status


# ---------------------------------------------------------------------------------- report
def report(out: Path, names=None) -> Path | None:
    """Print the bag summary and each swimmer's end against its goal; write the figure."""
    from .analysis.fleet_analysis import analyze_fleet_bag, format_fleet_summary, plot_fleet

    if not print_bag_summary(out):
        return None
    analysis = analyze_fleet_bag(out, names)
    print(f"\n== Fleet (from the bag): {len(analysis.names)} swimmers, "
          f"{analysis.status_count} fleet_status messages")
    print(format_fleet_summary(analysis))
    figure = out / "fleet.png"
    plot_fleet(analysis, figure)
    print(f"\nfigure: {figure}")
    return figure


# ---------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m swimmer_sim.demo",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--fleet", required=True, metavar="FILE",
                        help="fleet file (config/fleets/*.yaml) or the name of a shipped one "
                             "(pair, trio, mirrored_pair)")
    parser.add_argument("--goal", action="append", metavar="NAME=X",
                        help="goal of a swimmer in m, overriding the file's; repeat or give a "
                             "comma list (s1=0.3,s2=-0.2). Every swimmer needs a goal")
    parser.add_argument("--tolerance", type=float, default=None,
                        help="goal tolerance in m (default: fleet_steer_node's, 0.05)")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION,
                        help=f"wall seconds for the live part at most (default "
                             f"{DEFAULT_DURATION:g}); a goal not reached by then: exit 1")
    parser.add_argument("--real-time-factor", type=float, default=DEFAULT_REAL_TIME_FACTOR,
                        help="simulated seconds per wall second (default "
                             f"{DEFAULT_REAL_TIME_FACTOR:g})")
    parser.add_argument("--publish-rate", type=float, default=None,
                        help="state samples per simulated second (default "
                             f"100 / real-time factor, within {MIN_PUBLISH_RATE:g}..100)")
    parser.add_argument("--marker-rate", type=float, default=None,
                        help="fleet_markers per wall second (default: fleet_sim_node's, 10; "
                             "0 = none)")
    parser.add_argument("--out", type=Path, default=None,
                        help="bag directory to create (default bags/fleet-<UTC time>)")
    return parser


def main(argv=None) -> int:
    from .fleet import FleetFileError, load_fleet

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.fleet_path = resolve_fleet(args.fleet)
        fleet = load_fleet(args.fleet_path)
    except (FileNotFoundError, FleetFileError) as exc:
        parser.error(f"argument --fleet: {exc}")
    try:
        named = dict(comma_list(args.goal, named_goal, required="goal")
                     if args.goal is not None else ())
    except argparse.ArgumentTypeError as exc:
        parser.error(f"argument --goal: {exc}")
    unknown = sorted(set(named) - set(fleet.names))
    if unknown:
        parser.error(f"argument --goal: no swimmer {unknown[0]!r} in {args.fleet_path} "
                     f"(swimmers: {', '.join(fleet.names)})")
    args.goals = {s.name: named.get(s.name, s.goal) for s in fleet.swimmers}
    missing = [n for n, g in args.goals.items() if g is None]
    if missing:
        parser.error(f"swimmer {missing[0]!r} has no goal in {args.fleet_path}: give one "
                     f"with --goal {missing[0]}=X")
    for name in ("duration", "tolerance", "real_time_factor", "publish_rate", "marker_rate"):
        value = getattr(args, name)
        zero_ok = name in ("real_time_factor", "marker_rate")
        if value is not None and not (math.isfinite(value) and (value >= 0 if zero_ok
                                                                else value > 0)):
            parser.error(f"argument --{name.replace('_', '-')}: must be a finite number "
                         f"{'>=' if zero_ok else '>'} 0, got {value}")
    if args.publish_rate is None:
        args.publish_rate = default_publish_rate(args.real_time_factor)
    try:
        out = output_dir(args.out, "fleet")
    except ValueError as exc:
        parser.error(f"argument --out: {exc}")
    return run_and_report(out, lambda out, log_dir: run_live(args, fleet, out, log_dir),
                          lambda out: report(out, fleet.names),
                          log_prefix="swimmer-sim-fleet-demo-logs-")


if __name__ == "__main__":
    sys.exit(main())
