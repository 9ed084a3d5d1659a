"""``swimmer-sim atlas``: which way each drive frequency moves one swimmer, and how fast.

For each drive frequency (``--num`` of them from ``--fmin`` to ``--fmax``, log-spaced unless
``--linear``) it prints the net displacement per cycle on the periodic orbit and the mean speed
(net x f), then the frequency bands that move the swimmer forward (+x, towards body 1) and
backward, the flip frequencies between them (refined by root-finding unless ``--no-refine``)
and the fastest frequency in each direction. ``--json`` prints one JSON object with the keys
``frequencies`` (Hz), ``net_displacement_per_cycle`` (m), ``mean_speed`` (m/s),
``best_forward``, ``best_backward`` (Hz, null where no frequency in range moves that way),
``best_forward_mean_speed`` / ``best_backward_mean_speed``, ``forward_bands`` and
``backward_bands`` (lists of [low, high] Hz), ``flip_frequencies``, ``direction`` and the
set-up. ``--plot FILE`` also draws the map to a PNG.
"""

from __future__ import annotations

import json
import os

import numpy as np

from ._common import add_swimmer_arguments, fail, integer_in, model_from_args, positive_float

NAME = "atlas"
HELP = "direction map: net displacement and mean speed against drive frequency"



def add_arguments(parser):
    add_swimmer_arguments(parser)
    parser.add_argument("--fmin", type=positive_float, default=0.01,
                        help="lowest drive frequency in Hz (default 0.01)")
    parser.add_argument("--fmax", type=positive_float, default=10.0,
                        help="highest drive frequency in Hz (default 10)")
    parser.add_argument("--num", type=integer_in(2, 10_000), default=31,
                        help="number of frequencies (default 31)")
    parser.add_argument("--linear", action="store_true",
                        help="linearly spaced frequencies (default: log-spaced)")
    parser.add_argument("--no-refine", action="store_true",
                        help="report sampled flips/best frequencies without extra orbits")
    parser.add_argument("--rtol", type=positive_float, default=None,
                        help="target relative error of each orbit's net displacement "
                             "(default: periodic_orbit's, 1e-9)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plot", metavar="FILE", help="also draw the map to a PNG file")


def _fmt_bands(bands) -> str:
    return ", ".join(f"{lo:.6g} - {hi:.6g} Hz" for lo, hi in bands) or "none"


def run(args) -> int:
    if args.m1 is None:
        fail("argument --m1: required")
    if args.fmax <= args.fmin:
        fail(f"argument --fmax: must be > --fmin ({args.fmin:g}), got {args.fmax:g}")
    if args.rtol is not None and not 0 < args.rtol < 1e-3:
        fail(f"argument --rtol: must be in (0, 1e-3), got {args.rtol:g}")
    if args.plot is not None:
        parent = os.path.dirname(os.path.abspath(args.plot))
        if not os.path.isdir(parent):
            fail(f"argument --plot: directory {parent!r} does not exist")
    model = model_from_args(args)

    from ..physics.atlas import direction_map

    spacing = np.linspace if args.linear else np.geomspace
    freqs = spacing(args.fmin, args.fmax, args.num)
    gait_kwargs = dict(amplitude=args.amplitude, contraction_ratio=args.contraction_ratio)
    tolerance = {} if args.rtol is None else {"rtol": args.rtol}
    dmap = direction_map(model, gait_kwargs, freqs, refine=not args.no_refine, **tolerance)
    if args.plot is not None:
        from ..analysis.figures import plot_direction_map

        plot_direction_map(dmap, args.plot,
                           title=f"{model.drag.describe()}, m1 = {args.m1:g} kg")
    if args.json:
        result = dmap.to_dict()
        result.update(fluid=args.fluid, beta=args.beta, m1=args.m1, mass_ratio=args.mass_ratio,
                      drag_ratio=args.drag_ratio, mu1=args.mu1, amplitude=args.amplitude,
                      contraction_ratio=args.contraction_ratio, drag=model.drag.describe(),
                      refined=not args.no_refine, plot=args.plot)
        print(json.dumps(result))
        return 0
    print(f"fluid: {model.drag.describe()}")
    print(f"swimmer: m1 = {args.m1:g} kg, m2 = {float(model.m2):g} kg, mu1 = {args.mu1:g}, "
          f"mu2 = {float(model.mu2):g}; amplitude {args.amplitude:g} m, contraction/expansion "
          f"{args.contraction_ratio:g}")
    print(f"{'f (Hz)':>12} {'T (s)':>12} {'net/cycle (m)':>16} {'mean speed (m/s)':>17}  dir")
    arrow = {1: "fwd", -1: "back", 0: "-"}
    for f, net, speed, d in zip(dmap.frequencies, dmap.net_displacement_per_cycle,
                                dmap.mean_speed, dmap.direction, strict=True):
        print(f"{f:12.6g} {1 / f:12.6g} {net:+16.6e} {speed:+17.6e}  {arrow[int(d)]}")
    print(f"forward bands (+x):  {_fmt_bands(dmap.forward_bands)}")
    print(f"backward bands (-x): {_fmt_bands(dmap.backward_bands)}")
    print("direction flips: " + (", ".join(f"{f:.6g} Hz" for f in dmap.flips) or "none"))
    for name, best in (("forward", dmap.best_forward), ("backward", dmap.best_backward)):
        if best is None:
            print(f"fastest {name}: none in range")
        else:
            print(f"fastest {name}: {best.frequency:.6g} Hz (mean speed "
                  f"{best.mean_speed:+.4e} m/s, {best.net_displacement_per_cycle:+.4e} m/cycle)")
    if args.plot is not None:
        print(f"wrote {args.plot}")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
