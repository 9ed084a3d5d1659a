"""``make run``: the inchworm swimmer steered to goals in both directions, recorded to MCAP.

    python -m swimmer_sim.demo                        # synovial, m1 = 2^-8 kg, +0.5 m, -0.5 m
    python -m swimmer_sim.demo --goal 0.3 --goal -0.2 # or --goal 0.3,-0.2
    python -m swimmer_sim.demo --fluid blood_tapered --real-time-factor 20
    make run ARGS="--goal 0.4,-0.4 --duration 60"

1. ``recorder``, ``sim_node`` and ``steer_node`` start as subprocesses under
   :class:`swimmer_sim.supervisor.Supervisor` (no launch system), the recorder first; every
   topic is recorded to ``bags/demo-<time>/`` (``--out``). sim_node paces on the recorder's
   progress (``pace_on``), so the bag holds every message at any ``--real-time-factor``.
2. Offline, computed while the nodes start: the direction map of the swimmer (paper,
   "Inchworm in a Carreau-Yasuda Fluid"): the net displacement per cycle over drive frequency,
   and where the direction flips.
3. Live: the goals are sent one after another
   (:class:`swimmer_sim.scripts.send_goals.GoalSequencer`), one line per gait cycle. It ends
   when the last goal is reached or after ``--duration`` wall seconds; the recorder is stopped
   last, with SIGINT, so the bag is complete.
4. Report: the bag summary (as ``swimmer-sim bag-info``), the per-cycle table with the
   offline prediction (as ``swimmer-sim analyze``) and the figure ``<bag>/demo.png``. The
   node logs are kept in ``<bag>/logs/``.

The whole demo ends by itself within two minutes of wall time with the defaults. Ctrl-C (or
SIGTERM) at any moment stops every node and leaves a complete bag (an interrupted start waits
for the recorder to open its bag, then closes it); the report is still printed. ``--offline``
prints only the direction map (no ROS, no bag).

``--fleet FILE`` runs the fleet demo instead (:mod:`swimmer_sim.fleet_demo`): several swimmers
steered to their goals by one shared frequency.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from .commands._common import comma_list
from .demo_support import output_dir, run_and_report
from .physics import FLUID_NAMES, Inchworm, make_drag

__all__ = ["main", "fluid_config"]

DEFAULT_GOALS = (0.5, -0.5)
LIVE_FLUIDS = tuple(f for f in FLUID_NAMES if f != "power")
# State samples per wall second that the demo aims at (recorder, steer_node and this process
# all take every one): enough for a smooth figure, light on a two-core machine.
SAMPLES_PER_WALL_SECOND = 100.0


def fluid_config(fluid: str) -> tuple[Path, dict]:
    """The fluid's params file and its ``ros__parameters``."""
    import yaml

    from .supervisor import config_file

    path = config_file(fluid)
    data = yaml.safe_load(path.read_text())
    params = next(iter(data.values()))["ros__parameters"]
    return path, params


# ---------------------------------------------------------------------------------- offline
def direction_map_text(fluid: str, m1: float, centre: float) -> str:
    """The direction map over two and a half decades around ``centre`` Hz, as text."""
    from .physics.atlas import direction_map

    frequencies = np.geomspace(centre / 8.0, centre * 25.0, 13)
    model = Inchworm(make_drag(fluid), m1=m1)
    dmap = direction_map(model, None, frequencies, refine=False)
    lines = [f"== Offline: {model.drag.describe()}; m1 = {m1:g} kg, m2 = 10 m1, "
             "mu2 = mu1 / 10",
             f"{'f [Hz]':>10} {'net/cycle [m]':>14} {'speed [m/s]':>12}  direction"]
    names = {1: "forward", -1: "backward", 0: "none"}
    for f, step, speed, d in zip(dmap.frequencies, dmap.net_displacement_per_cycle,
                                 dmap.mean_speed, dmap.direction, strict=True):
        lines.append(f"{f:10.4g} {step:+14.6f} {speed:+12.6f}  {names[int(d)]}")
    for flip in dmap.flips:
        lines.append(f"direction flips at about {flip:.4g} Hz")
    if not len(dmap.flips):
        lines.append("no direction flip in this range: goals in both directions may be "
                     "unreachable")
    for name, best in (("forward", dmap.best_forward), ("backward", dmap.best_backward)):
        if best is not None:
            lines.append(f"fastest {name} sample: {best.frequency:.4g} Hz, "
                         f"{best.mean_speed:+.4g} m/s")
    return "\n".join(lines)


class _Background:
    """Run ``fn`` in a daemon thread; :meth:`result` polls so that Ctrl-C is not blocked."""

    def __init__(self, fn, *args):
        import threading

        self.value = None
        self.error = None

        def target():
            try:
                self.value = fn(*args)
            except Exception as exc:  # noqa: BLE001 - reported by result()
                self.error = exc

        self.thread = threading.Thread(target=target, daemon=True, name="direction-map")
        self.thread.start()

    def result(self, stop=lambda: False, timeout=60.0):
        deadline = time.monotonic() + timeout
        while self.thread.is_alive():
            if stop() or time.monotonic() > deadline:
                return None
            self.thread.join(timeout=0.05)
        if self.error is not None:
            return f"(direction map failed: {type(self.error).__name__}: {self.error})"
        return self.value


# ---------------------------------------------------------------------------------- live
def run_live(args, out: Path, log_dir: Path) -> tuple[int, list]:
    """Start the nodes, send the goals, stop. Returns (status, the positions reached)."""
    from .demo_support import DemoSession
    from .scripts.send_goals import GoalSequencer
    from .supervisor import recorder
    from .supervisor import sim_node as sim_spec
    from .supervisor import steer_node as steer_spec

    config, defaults = fluid_config(args.fluid)
    rtf = args.real_time_factor
    rate = args.publish_rate
    swimmer = {"m1": float(args.m1)}
    seq = None
    with DemoSession(log_dir) as session:
        print(f"\n== Live: {args.fluid}, m1 = {args.m1:g} kg, goals "
              f"{', '.join(f'{g:+g} m' for g in args.goals)}, real-time factor {rtf:g}, "
              f"{rate:g} state samples per simulated second; recording to {out}", flush=True)
        goals_text = ",".join(repr(g) for g in args.goals)
        rec = session.start(recorder(out, custom_data=[f"demo.goals={goals_text}",
                                                       f"demo.fluid={args.fluid}"])).spec
        # The offline map is computed while the other nodes start.
        dmap = None if args.no_map else _Background(
            direction_map_text, args.fluid, args.m1, float(defaults.get("drive_frequency", 0.2)))
        # paced on the recorder: the bag holds every message at any real-time factor
        session.start(sim_spec(config, drive_frequency=0.0, real_time_factor=rtf,
                               publish_rate=rate, paced_by=rec, **swimmer))
        steer_params = dict(swimmer, real_time_factor=rtf, publish_rate=rate)
        if args.tolerance is not None:
            steer_params["tolerance"] = args.tolerance
        session.start(steer_spec(config, **steer_params))
        print(session.describe_started(), flush=True)
        if dmap is not None:
            text = dmap.result(stop=lambda: session.stopping)
            if text:
                print("\n" + text + "\n", flush=True)

        node = session.ros_node("demo")
        tolerance = args.tolerance if args.tolerance is not None else _steer_tolerance(
            node, session)

        def show_cycle(t_end, x_end, f, net):
            print(f"    t = {t_end:8.2f} s  x = {x_end:+8.4f} m  cycle at {f:7.4g} Hz: "
                  f"{net:+.4f} m", flush=True)

        seq = GoalSequencer(node, args.goals, tolerance=tolerance,
                            on_event=lambda text: print(f"  {text}", flush=True),
                            on_cycle=show_cycle, min_subscribers=2)
        # The recorder records the swimmer's topics and steer_node is connected: a goal sent
        # earlier could miss the bag, or steer_node's first command miss sim_node.
        wanted = ["/odom", "/cycle", "/drive_frequency", "/goal"]
        if not session.wait_until(lambda: session.sup.recorder_subscribed(wanted) and seq.ready(),
                                  30.0, "the nodes' connection"):
            session.status = 130 if session.stopping else 1
            return session.status, []
        status = session.run_until(lambda: seq.done, args.duration, update=seq.update,
                                   describe=seq.describe)
        if status == 0 and seq.failed:
            session.status = 1
        elif status == 0:
            # a moment to see the swimmer hold at the last goal
            end = time.monotonic() + 1.0
            while time.monotonic() < end and not session.stopping:
                session.spin()
    return session.status, (seq.reached_x if seq is not None else [])


def _steer_tolerance(node, session, default=0.05) -> float:
    """steer_node's ``tolerance`` parameter (bounded wait), else ``default``."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    client = node.create_client(GetParameters, "/steer_node/get_parameters")
    try:
        deadline = time.monotonic() + 5.0
        while not client.service_is_ready():
            if time.monotonic() > deadline or session.stopping:
                return default
            session.spin()
        future = client.call_async(GetParameters.Request(names=["tolerance"]))
        while not future.done():
            if time.monotonic() > deadline or session.stopping:
                return default
            session.spin()
        values = future.result().values
        value = parameter_value_to_python(values[0]) if values else None
        return float(value) if isinstance(value, int | float) and value > 0 else default
    finally:
        node.destroy_client(client)


# ---------------------------------------------------------------------------------- report
def report(out: Path, max_rows: int = 60) -> Path | None:
    """Print the bag summary and the per-cycle table; write the figure. Returns its path."""
    from .analysis.bag_analysis import analyze_bag, format_table, plot_analysis
    from .demo_support import print_bag_summary

    if not print_bag_summary(out):
        return None
    analysis = analyze_bag(out)
    print(f"\n== Per-cycle table ({analysis.cycles.size} cycles; predicted = offline steady "
          "state at that frequency)")
    lines = format_table(analysis).splitlines()
    if len(lines) > max_rows + 1:
        half = max_rows // 2
        skipped = len(lines) - 1 - 2 * half
        lines = [*lines[:half + 1], f"  ... {skipped} cycles ...", *lines[-half:]]
    print("\n".join(lines))
    figure = out / "demo.png"
    plot_analysis(analysis, figure)
    print(f"\nfigure: {figure}")
    print(f"again: swimmer-sim analyze {out} --plot {figure}")
    return figure


# ---------------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m swimmer_sim.demo",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--fluid", default="synovial", choices=LIVE_FLUIDS,
                        help="fluid preset (config/<fluid>.yaml; default synovial)")
    parser.add_argument("--m1", type=float, default=2.0**-8,
                        help="mass of body 1, kg (default 2^-8)")
    parser.add_argument("--goal", action="append", metavar="X",
                        help="goal position in m; repeat or give a comma list (default "
                             "+0.5,-0.5: forward, then backward)")
    parser.add_argument("--tolerance", type=float, default=None,
                        help="goal tolerance in m (default: steer_node's)")
    parser.add_argument("--duration", type=float, default=75.0,
                        help="wall seconds for the live part at most (default 75)")
    parser.add_argument("--real-time-factor", type=float, default=None,
                        help="simulated seconds per wall second (default: 5x the fluid's "
                             "params file, 5 for synovial)")
    parser.add_argument("--publish-rate", type=float, default=None,
                        help="state samples per simulated second (default: the params "
                             f"file's, at most {SAMPLES_PER_WALL_SECOND:g} per wall second)")
    parser.add_argument("--out", type=Path, default=None,
                        help="bag directory to create (default bags/demo-<time>)")
    parser.add_argument("--offline", action="store_true",
                        help="only print the offline direction map")
    parser.add_argument("--no-map", action="store_true", help="skip the offline direction map")
    parser.add_argument("--fleet", metavar="FILE", default=None,
                        help="steer a fleet of swimmers with one shared frequency instead "
                             "(a fleet file, e.g. config/fleets/pair.yaml, or its name); its "
                             "options: python -m swimmer_sim.demo --fleet pair --help")
    return parser


def _fleet_requested(argv) -> bool:
    """``--fleet`` is given (before the single demo's parser sees fleet-only options)."""
    probe = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    probe.add_argument("--fleet")
    known, _ = probe.parse_known_args(argv)
    return known.fleet is not None


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if _fleet_requested(argv):
        from .fleet_demo import main as fleet_main

        return fleet_main(argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.fleet is not None:                    # an abbreviation of --fleet
        from .fleet_demo import main as fleet_main

        return fleet_main(argv)
    try:
        args.goals = (comma_list(args.goal, required="goal") if args.goal is not None
                      else list(DEFAULT_GOALS))
    except argparse.ArgumentTypeError as exc:
        parser.error(f"argument --goal: {exc}")
    for name in ("m1", "duration"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            parser.error(f"argument --{name}: must be a finite number > 0, got {value}")
    if args.tolerance is not None and not (math.isfinite(args.tolerance) and args.tolerance > 0):
        parser.error("argument --tolerance: must be a finite number > 0")
    _, defaults = fluid_config(args.fluid)
    if args.real_time_factor is None:
        args.real_time_factor = 5.0 * float(defaults.get("real_time_factor", 1.0) or 1.0)
    if not (math.isfinite(args.real_time_factor) and args.real_time_factor >= 0):
        parser.error("argument --real-time-factor: must be >= 0")
    if args.publish_rate is None:
        rate = float(defaults.get("publish_rate", 100.0))
        if args.real_time_factor > 0:
            rate = min(rate, SAMPLES_PER_WALL_SECOND / args.real_time_factor)
        args.publish_rate = rate
    if not (math.isfinite(args.publish_rate) and args.publish_rate > 0):
        parser.error("argument --publish-rate: must be a finite number > 0")

    if args.offline:
        try:
            print(direction_map_text(args.fluid, args.m1,
                                     float(defaults.get("drive_frequency", 0.2))))
        except KeyboardInterrupt:
            return 130
        return 0

    try:
        out = output_dir(args.out, "demo")
    except ValueError as exc:
        parser.error(f"argument --out: {exc}")
    return run_and_report(out, lambda out, log_dir: run_live(args, out, log_dir)[0], report)


if __name__ == "__main__":
    sys.exit(main())
