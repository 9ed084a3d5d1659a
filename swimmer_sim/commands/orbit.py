"""``swimmer-sim orbit``: the periodic steady state of one swimmer.

With ``--json`` it prints one JSON object with at least ``net_displacement_per_cycle`` (m),
``v0`` (m/s, COM velocity at the cycle start; null with ``--zero-re``), ``reynolds`` and
``period`` (s).
"""

from __future__ import annotations

import json

from ..physics import ReciprocalGait, periodic_orbit, zero_re_net_displacement
from ._common import add_swimmer_arguments, model_from_args, positive_float

NAME = "orbit"
HELP = "periodic steady state: net displacement per cycle, v0, Reynolds number"


def add_arguments(parser):
    add_swimmer_arguments(parser, mass_required=False)
    mass = parser.add_mutually_exclusive_group(required=True)
    mass.add_argument("--m1", type=positive_float, help="mass of body 1 in kg")
    mass.add_argument("--zero-re", action="store_true",
                      help="zero-Reynolds limit (the motility map) instead of a mass")
    parser.add_argument("--period", type=positive_float, required=True,
                        help="gait period T in s")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    gait = ReciprocalGait(args.period, args.amplitude, args.contraction_ratio)
    if args.zero_re:
        # The zero-Re map depends on masses only through m2 / m1; any m1 serves.
        model = model_from_args(args, m1=1.0)
        net = float(zero_re_net_displacement(model, gait))
        result = dict(net_displacement_per_cycle=net, v0=None, reynolds=0.0,
                      cycle_map_slope=None)
    else:
        model = model_from_args(args)
        orbit = periodic_orbit(model, gait)
        net = float(orbit.net_displacement_per_cycle)
        result = dict(net_displacement_per_cycle=net, v0=float(orbit.v0),
                      reynolds=float(orbit.reynolds),
                      cycle_map_slope=float(orbit.cycle_map_slope))
    result.update(
        period=float(gait.period), frequency=float(gait.frequency),
        mean_speed=net / float(gait.period), fluid=args.fluid, beta=args.beta,
        m1=None if args.zero_re else args.m1, mass_ratio=args.mass_ratio, mu1=args.mu1,
        drag_ratio=args.drag_ratio, amplitude=args.amplitude,
        contraction_ratio=args.contraction_ratio,
        drag=model.drag.describe(),
    )
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"fluid: {result['drag']}")
    mass = "zero-Re limit" if args.zero_re else f"m1 = {args.m1:g} kg, m2 = {float(model.m2):g} kg"
    print(f"swimmer: {mass}, mu1 = {args.mu1:g}, mu2 = {float(model.mu2):g}")
    print(f"gait: period {gait.period:g} s ({gait.frequency:g} Hz), amplitude {args.amplitude:g} m,"
          f" contraction/expansion {args.contraction_ratio:g}")
    print(f"net displacement per cycle: {net:+.10e} m")
    print(f"mean speed: {result['mean_speed']:+.6e} m/s")
    if not args.zero_re:
        print(f"v0 (COM velocity at cycle start): {result['v0']:+.10e} m/s")
        print(f"effective Reynolds number: {result['reynolds']:.4g}")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
