"""``swimmer-sim sweep-plot FILE --out fig.png``: the direction phase diagram of a sweep table.

Per fluid case, the sign and size of the net displacement per cycle over (m1, drive frequency)
as a heat map, with the flip curve where the direction reverses. The other axes of the sweep
must have one value each: ``--select AXIS=VALUE`` picks one, ``--facet AXIS`` draws one row
of panels per value. See :mod:`swimmer_sim.sweeps.plot`.
"""

from __future__ import annotations

import os

from ._common import fail, finite_float

NAME = "sweep-plot"
HELP = "direction phase diagram of a sweep table: sign and size of the net displacement " \
       "over (m1, frequency), with the flip curve"

_IMAGE_TYPES = (".png", ".pdf", ".svg")


def add_arguments(parser):
    from ..sweeps.grid import RATIO_AXES as FACET_AXES  # as sweeps.plot's, without matplotlib

    parser.add_argument("file", metavar="FILE", help="a sweep table (.parquet, .csv or .json)")
    parser.add_argument("--out", required=True, metavar="IMAGE",
                        help="output figure (.png, .pdf or .svg)")
    parser.add_argument("--facet", choices=FACET_AXES, metavar="AXIS",
                        help="one row of panels per value of AXIS (" + ", ".join(FACET_AXES)
                             + ")")
    parser.add_argument("--select", action="append", default=[], metavar="AXIS=VALUE",
                        help="keep only the rows with AXIS = VALUE (repeatable)")
    parser.add_argument("--fluid", nargs="+", metavar="NAME",
                        help="only these cases (a fluid name, or e.g. 'power beta=0.5')")
    parser.add_argument("--title", default="", help="figure title")


def _selection(items) -> dict:
    out = {}
    for item in items:
        axis, sep, value = item.partition("=")
        if not sep:
            fail(f"argument --select: expected AXIS=VALUE, got {item!r}")
        try:
            out[axis.strip().replace("-", "_")] = finite_float(value)
        except Exception:
            fail(f"argument --select: not a number: {value!r}")
    return out


def run(args) -> int:
    from ..sweeps.table import format_of

    if os.path.splitext(args.out)[1].lower() not in _IMAGE_TYPES:
        fail(f"argument --out: the figure must end in {', '.join(_IMAGE_TYPES)}")
    try:
        format_of(args.file)
    except ValueError as exc:
        fail(f"argument FILE: {exc}")
    if not os.path.isfile(args.file):
        fail(f"argument FILE: no such file: {args.file!r}")
    select = _selection(args.select)
    parent = os.path.dirname(os.path.abspath(args.out))
    if os.path.exists(parent) and not os.path.isdir(parent):
        fail(f"argument --out: {parent!r} is not a directory")

    from ..sweeps.plot import PlotError, phase_diagram
    from ..sweeps.table import read_table

    try:
        table, _ = read_table(args.file)
    except (OSError, ValueError, KeyError) as exc:
        fail(f"argument FILE: not a sweep table: {args.file!r} ({type(exc).__name__}: {exc})")
    os.makedirs(parent, exist_ok=True)
    try:
        info = phase_diagram(table, args.out, facet=args.facet, select=select,
                             fluids=args.fluid, title=args.title)
    except PlotError as exc:
        fail(str(exc))
    facets = "" if info["facets"] == [None] else f" x {len(info['facets'])} {args.facet}"
    print(f"{len(info['cases'])} cases{facets}; flip curves in {info['flips']} panels")
    print(f"wrote {args.out}")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
