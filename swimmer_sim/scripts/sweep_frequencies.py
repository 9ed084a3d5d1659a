"""Sweep drive frequencies: command each for a few cycles and print the measured net
displacement per cycle next to the offline prediction.

    python -m swimmer_sim.scripts.sweep_frequencies 0.1 0.25 0.5 1 2
    python -m swimmer_sim.scripts.sweep_frequencies 0.2,0.4,0.8 --cycles 5 --settle 2
    python -m swimmer_sim.scripts.sweep_frequencies 0.25 1.0 --no-predict --stop

For each frequency it publishes a std_msgs/Float64 on ``drive_frequency``, waits until the
``cycle`` messages (geometry_msgs/Vector3Stamped: ``vector.x`` net displacement, ``vector.y``
period, ``vector.z`` COM velocity at the cycle's end, stamp = cycle start) report cycles of
that period, skips ``--settle`` of them (the transient after the switch; sim_node switches at
the next cycle boundary), then prints ``--cycles`` of them. The prediction is the periodic
steady state of :func:`swimmer_sim.physics.periodic_orbit` for the swimmer sim_node simulates
(its fluid, mass and gait parameters are read from the node; ``--fluid``/``--m1`` are the
fallback when it does not answer). In a Carreau-Yasuda fluid such as synovial fluid, low
frequencies move the swimmer forward (+x) and high ones backward: the sign flips between them.

Every wait is bounded: per frequency ``--timeout`` wall seconds plus the time the cycles take
at sim_node's ``real_time_factor``. ``--stop`` sends 0 Hz at the end.

The same with the ROS 2 command line, one frequency at a time::

    ros2 topic pub --once /drive_frequency std_msgs/msg/Float64 "{data: 0.25}"
    ros2 topic echo /cycle --field vector     # x: net displacement (m), y: period (s)
    swimmer-sim orbit --fluid synovial --m1 0.00390625 --period 4   # the offline prediction
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from ._common import (
    ScriptNode,
    add_common_arguments,
    comma_list,
    command_qos,
    positive_float,
    run_main,
    state_qos,
    swimmer_params_from_node,
    topic,
)

__all__ = ["main"]


def _same_period(period: float, frequency: float) -> bool:
    return abs(period * frequency - 1.0) <= 1e-9


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m swimmer_sim.scripts.sweep_frequencies",
        description=__doc__.splitlines()[0] + " " + __doc__.splitlines()[1])
    parser.add_argument("frequencies", nargs="+", metavar="F",
                        help="drive frequencies in Hz (> 0), separate or comma lists")
    parser.add_argument("--cycles", type=int, default=3, metavar="N",
                        help="cycles measured per frequency (default 3)")
    parser.add_argument("--settle", type=int, default=1, metavar="K",
                        help="cycles at the new frequency skipped first (default 1)")
    parser.add_argument("--no-predict", action="store_true", help="skip the offline predictions")
    parser.add_argument("--stop", action="store_true", help="send 0 Hz at the end")
    parser.add_argument("--fluid", default="synovial",
                        help="fallback fluid for the predictions (default synovial)")
    parser.add_argument("--m1", type=positive_float, default=2.0**-8,
                        help="fallback mass of body 1, kg (default 2^-8)")
    add_common_arguments(parser, timeout=30.0)
    args = parser.parse_args(argv)
    try:
        args.frequencies = comma_list(args.frequencies, positive_float,
                                      required="frequency")
    except argparse.ArgumentTypeError as exc:
        parser.error(f"argument F: {exc}")
    if args.cycles < 1 or args.settle < 0:
        parser.error("argument --cycles must be >= 1 and --settle >= 0")
    return run_main(lambda: _run(args))


def _run(args) -> int:
    from geometry_msgs.msg import Vector3Stamped
    from std_msgs.msg import Float64

    from ..analysis.bag_analysis import SwimmerParams

    with ScriptNode("sweep_frequencies") as script:
        cycles: list = []
        script.node.create_subscription(Vector3Stamped, topic(args.namespace, "cycle"),
                                        cycles.append, state_qos())
        pub = script.create_publisher(Float64, topic(args.namespace, "drive_frequency"),
                                      command_qos())
        if not script.wait_for_subscribers(pub, args.timeout):
            print(f"sweep_frequencies: nobody subscribes to "
                  f"{topic(args.namespace, 'drive_frequency')} after {args.timeout:g} s "
                  f"(is sim_node running, in this ROS_DOMAIN_ID?)", file=sys.stderr)
            return 1
        params, rtf = swimmer_params_from_node(script, args.namespace)
        source = "sim_node's parameters"
        if params is None:
            params, source = SwimmerParams(fluid=args.fluid, m1=args.m1), "--fluid/--m1"
        predicted = {}
        if not args.no_predict:
            print(f"offline predictions for {params.fluid}, m1 = {params.m1:g} kg (from "
                  f"{source}) ...", flush=True)
            for f in args.frequencies:
                predicted[f] = params.predicted_displacement(f)
        print(f"{'f [Hz]':>8} {'cycle':>5} {'start [s]':>11} {'measured [m]':>13} "
              f"{'predicted [m]':>14} {'difference':>11}", flush=True)
        status = 0
        summary = []
        for f in args.frequencies:
            seen = len(cycles)
            pub.publish(Float64(data=f))   # no ack wait: it can take a heartbeat period
            wanted = args.settle + args.cycles
            budget = args.timeout
            if rtf:
                budget += 1.5 * (wanted + 1) / f / rtf
            deadline = time.monotonic() + budget
            measured = []

            def at_f(start=seen, f=f):
                return [c for c in cycles[start:] if _same_period(c.vector.y, f)]

            while len(measured) < args.cycles:
                got = at_f()
                measured = got[args.settle:]
                if len(measured) >= args.cycles:
                    break
                if time.monotonic() > deadline:
                    break
                script.spin(0.05)
            for k, c in enumerate(measured[:args.cycles]):
                start = c.header.stamp.sec + 1e-9 * c.header.stamp.nanosec
                p = predicted.get(f)
                tail = (f"{p:+14.6e} {c.vector.x - p:+11.2e}" if p is not None
                        else f"{'':>14} {'':>11}")
                print(f"{f:8.4g} {k:5d} {start:11.3f} {c.vector.x:+13.6e} {tail}", flush=True)
            if len(measured) < args.cycles:
                print(f"sweep_frequencies: {f:g} Hz: only {len(measured)} of {args.cycles} "
                      f"cycles within {budget:.0f} s", file=sys.stderr)
                status = 1
            if measured:
                mean = sum(c.vector.x for c in measured[:args.cycles]) / min(
                    len(measured), args.cycles)
                summary.append((f, mean, predicted.get(f)))
        if args.stop:
            script.publish_reliably(pub, Float64(data=0.0))
        print("summary (mean measured net displacement per cycle):")
        for f, mean, p in summary:
            direction = "forward" if mean > 0 else "backward" if mean < 0 else "none"
            rel = (f", {abs(mean - p) / abs(p):.1e} relative to the prediction"
                   if p and math.isfinite(p) else "")
            print(f"  {f:g} Hz: {mean:+.6e} m ({direction}{rel})")
    return status


if __name__ == "__main__":
    sys.exit(main())
