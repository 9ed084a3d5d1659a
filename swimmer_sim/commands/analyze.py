"""``swimmer-sim analyze BAG [--plot FILE]``: per-cycle table of a recorded run, with the
offline prediction for each drive frequency, and optionally the figure.

Table columns: cycle start (s, simulation time), frequency (Hz, 1 / period), net displacement
of the cycle (m), mean speed (m/s), and the predicted steady-state net displacement per cycle
(m); the CSV also has the period (s) and the COM velocity at the cycle's end (m/s). The
figure (:func:`swimmer_sim.analysis.bag_analysis.plot_analysis`) shows the COM position and the
drive frequency over time with the predictions overlaid.

The swimmer's parameters: the paper's defaults (``--fluid synovial``, ``--m1`` 2^-8 kg, ratios
as in ``swimmer-sim orbit``), replaced by those stored in the bag's custom_data: the recorder
copies sim_node's parameters there as ``sim_node.<name>``, and ``swimmer.<name>`` entries can be
given with ``-p "custom_data:=['swimmer.fluid=synovial', 'swimmer.m1=0.01']"``; replaced by
the options given here.

When the bag holds the recorder's loss counts, the messages it lost are printed before the
table (a cycle with lost samples may be missing or mismeasured).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..analysis.bag_analysis import SwimmerParams, analyze_bag, format_table, plot_analysis
from ..physics import BIOFLUID_PRESETS, FLUID_NAMES
from ..recording.reader import open_bag
from ._common import finite_float, positive_float
from .bag_info import format_lost

NAME = "analyze"
HELP = "per-cycle table of a recorded run against the offline prediction; --plot for a figure"

_OPTIONS = ("fluid", "beta", "m1", "mass_ratio", "drag_ratio", "mu1", "amplitude",
            "contraction_ratio", "eta0", "eta_inf", "lam", "a", "n")
_OVERRIDES = ("eta0", "eta_inf", "lam", "a", "n")


def add_arguments(parser):
    parser.add_argument("bag", metavar="BAG", help="bag directory or .mcap file")
    parser.add_argument("--plot", metavar="FILE", help="save the figure (png, pdf, svg, ...)")
    parser.add_argument("--csv", metavar="FILE", help="also write the table as CSV")
    parser.add_argument("--namespace", help="the swimmer's namespace, if the bag has several")
    parser.add_argument("--no-predict", action="store_true",
                        help="skip the offline predictions")
    group = parser.add_argument_group(
        "swimmer", "default: the bag's swimmer.* custom_data, else the paper's set-up")
    group.add_argument("--fluid", choices=FLUID_NAMES, metavar="NAME",
                       help="newtonian, power (needs --beta) or a Table 1 preset (default "
                            "synovial)")
    group.add_argument("--beta", type=positive_float, help="power-law flow index (> 0)")
    group.add_argument("--m1", type=positive_float, help="mass of body 1 in kg (default 2^-8)")
    group.add_argument("--contraction-ratio", type=positive_float,
                       help="contraction time / expansion time (default 0.2)")
    group.add_argument("--mass-ratio", type=positive_float, help="m2 / m1 (default 10)")
    group.add_argument("--drag-ratio", type=positive_float, help="mu2 / mu1 (default 0.1)")
    group.add_argument("--mu1", type=positive_float, help="drag coefficient of body 1 (default 1)")
    group.add_argument("--amplitude", type=positive_float, help="stroke length in m (default 1)")
    for name, text in [("eta0", "zero-shear viscosity, Pa s"),
                       ("eta-inf", "infinite-shear viscosity, Pa s"),
                       ("lam", "time constant lambda, s"), ("a", "transition exponent a"),
                       ("n", "power index n")]:
        group.add_argument(f"--{name}", type=finite_float,
                           help=f"Carreau-Yasuda {text}, overrides the preset")


def _params(args, custom: dict[str, str]) -> SwimmerParams:
    params = SwimmerParams.from_custom_data(custom)
    given = {name: getattr(args, name) for name in _OPTIONS if getattr(args, name) is not None}
    if "fluid" in given and given["fluid"] != "power" and "beta" not in given:
        given["beta"] = None
    if "fluid" in given and given["fluid"] not in BIOFLUID_PRESETS:
        for name in _OVERRIDES:
            given.setdefault(name, None)
    try:
        return replace(params, **given)
    except ValueError as exc:
        raise ValueError(f"argument --{str(exc).split(':')[0].replace('_', '-')}: "
                         f"{str(exc).split(':', 1)[-1].strip()}") from None


def run(args) -> int:
    path = Path(args.bag)
    if not path.exists():
        raise ValueError(f"argument BAG: no such file or directory: {path}")
    try:
        bag = open_bag(path)
    except (FileNotFoundError, OSError) as exc:
        raise ValueError(f"argument BAG: {exc}") from None
    with bag:
        params = _params(args, bag.metadata.custom_data)
        analysis = analyze_bag(bag, params, namespace=args.namespace,
                               predict=not args.no_predict)
    p = params
    beta = f", beta {p.beta:g}" if p.beta is not None else ""
    overrides = "".join(f", {k} {v:g}" for k, v in p.overrides.items())
    print(f"swimmer: {p.fluid}{beta}{overrides}, m1 = {p.m1:g} kg, mass ratio "
          f"{p.mass_ratio:g}, mu1 = {p.mu1:g}, drag ratio {p.drag_ratio:g}, amplitude "
          f"{p.amplitude:g} m, contraction ratio {p.contraction_ratio:g}")
    if analysis.timeline.size:
        commands = ", ".join(f"{f:g} Hz at {t:.3f} s" for t, f in analysis.timeline[:12])
        more = " ..." if analysis.timeline.size > 12 else ""
        print(f"frequency commands: {commands}{more}")
    if analysis.predictions:
        print("predicted net displacement per cycle: " + ", ".join(
            f"{f:g} Hz: {d:+.6e} m" for f, d in sorted(analysis.predictions.items())))
    if analysis.lost:
        print(f"messages lost by the recorder: {format_lost(analysis.lost)}")
    print(f"cycles: {analysis.cycles.size}")
    print(format_table(analysis))
    if args.csv:
        import numpy as np

        table = analysis.table()
        np.savetxt(args.csv, np.column_stack([table[n] for n in table.dtype.names]),
                   delimiter=",", header=",".join(table.dtype.names), comments="")
        print(f"wrote {args.csv}")
    if args.plot:
        plot_analysis(analysis, args.plot)
        print(f"wrote {args.plot}")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
