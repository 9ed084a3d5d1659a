"""``swimmer-sim figures``: regenerate the paper's figures, the Fig. 5 data and the claims.

Writes into ``--out`` the PNGs ``fig1_gait.png`` .. ``fig6_direction_map.png``, the numbers
behind Fig. 5 (``figure5_sweep.csv`` and ``.json``) and the numbers behind every claim
(``claims.json``); with ``--results FILE`` also the Results document (Markdown, linking the
figures as ``figures/<name>``, i.e. meant for ``docs/RESULTS.md`` beside ``docs/figures``).
``--fast`` uses coarse grids (a smoke test, not the published figures).
"""

from __future__ import annotations

import os
import shlex
import sys
import time

from ._common import fail

NAME = "figures"
HELP = "regenerate the paper's figures, the Fig. 5 data and the claims table"


def add_arguments(parser):
    parser.add_argument("--out", required=True, metavar="DIR",
                        help="directory for the PNGs and data files (created if missing)")
    parser.add_argument("--results", metavar="FILE",
                        help="also write the Results document (Markdown) to FILE")
    parser.add_argument("--fast", action="store_true",
                        help="coarse grids and fewer masses (quick check, not the published set)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        fail(f"argument --out: {args.out!r} exists and is not a directory")
    if args.results is not None and os.path.isdir(args.results):
        fail(f"argument --results: {args.results!r} is a directory, not a file")

    from tqdm import tqdm

    from ..analysis.figures import figure_orbit_count, make_figures

    command = "swimmer-sim figures " + " ".join(
        shlex.quote(a) for a in (["--out", args.out]
                                 + (["--results", args.results] if args.results else [])
                                 + (["--fast"] if args.fast else [])))
    if args.results is not None:
        os.makedirs(os.path.dirname(os.path.abspath(args.results)), exist_ok=True)
    start = time.monotonic()
    with tqdm(total=figure_orbit_count(args.fast), unit="orbit", file=sys.stderr,
              disable=True if args.no_progress else None, desc="figures") as bar:
        result = make_figures(args.out, fast=args.fast, results_path=args.results,
                              command=command, progress=bar.update)
    elapsed = time.monotonic() - start
    for path in result["paths"]:
        print(f"wrote {path}")
    counts = {}
    for claim in result["claims"]:
        counts[claim.status] = counts.get(claim.status, 0) + 1
        print(f"  ({claim.key}) {claim.status}")
    print("claims: " + ", ".join(f"{v} {k}" for k, v in counts.items())
          + f"; {elapsed:.0f} s")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
