"""``swimmer-sim sweep``: periodic orbits over a design-space grid, to Parquet, CSV or JSON.

Every swimmer and gait parameter is a list axis: ``--fluid`` (x ``--beta`` for ``power``),
``--m1`` (or m1 = 2^n kg for n = ``--n-min`` .. ``--n-max`` step ``--n-step``), ``--period`` |
``--frequency`` | ``--period-lambda`` (Carreau-Yasuda fluids only), ``--contraction-ratio``,
``--mass-ratio``, ``--drag-ratio``, ``--mu1``, ``--amplitude``. The cases are each fluid (x each
beta) x every other axis. ``--out FILE`` picks the format by its extension (``.parquet``,
``.csv``, ``.json``); the columns are those of :mod:`swimmer_sim.sweeps.table`.

Runs in-process by default, on a Dask ``LocalCluster`` with ``--workers N``, or on an existing
Dask cluster with ``--scheduler ADDRESS``; finished chunks go to ``FILE.parts/`` and
``--resume`` continues an interrupted sweep. See docs/SWEEPS.md.
"""

from __future__ import annotations

import math
import shlex
import sys

import numpy as np

from ..physics import FLUID_NAMES
from ._common import add_ratio_arguments, fail, finite_float, integer_in, positive_float

NAME = "sweep"
HELP = "periodic orbits over a fluid x mass x gait x frequency grid (Parquet, CSV or JSON)"

#: Grid axis -> the option that gives it.
_OPTIONS = dict(fluid="--fluid", beta="--beta", m1="--m1", mass_ratio="--mass-ratio",
                drag_ratio="--drag-ratio", mu1="--mu1", amplitude="--amplitude",
                contraction_ratio="--contraction-ratio", period="--period",
                frequency="--frequency", period_lambda="--period-lambda")



def add_arguments(parser):
    parser.add_argument("--out", required=True, metavar="FILE",
                        help="output table: FILE.parquet, FILE.csv or FILE.json")
    parser.add_argument("--fluid", nargs="+", required=True, choices=FLUID_NAMES,
                        metavar="NAME", help="fluids: newtonian, power (needs --beta) or Table 1 "
                                             "presets: " + ", ".join(FLUID_NAMES[2:]))
    parser.add_argument("--beta", nargs="+", type=positive_float, metavar="B",
                        help="power-law flow indices (> 0), only with --fluid power")
    mass = parser.add_mutually_exclusive_group()
    mass.add_argument("--m1", nargs="+", type=positive_float, metavar="KG",
                      help="masses of body 1 in kg")
    mass.add_argument("--n-min", type=finite_float, help="m1 = 2^n kg from n = N_MIN (-20)")
    parser.add_argument("--n-max", type=finite_float, help="... to n = N_MAX (4)")
    parser.add_argument("--n-step", type=positive_float, help="... in steps of N_STEP (1)")
    period = parser.add_mutually_exclusive_group(required=True)
    period.add_argument("--period", nargs="+", type=positive_float, metavar="S",
                        help="gait periods in s")
    period.add_argument("--frequency", nargs="+", type=positive_float, metavar="HZ",
                        help="drive frequencies in Hz")
    period.add_argument("--period-lambda", nargs="+", type=positive_float, metavar="K",
                        help="periods as multiples of the fluid's lambda (Carreau-Yasuda "
                             "fluids only)")
    add_ratio_arguments(parser, lists=True)
    parser.add_argument("--rtol", type=positive_float, default=None,
                        help="target relative error of each orbit's net displacement "
                             "(default: periodic_orbit's, 1e-9)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer_in(1), metavar="N",
                       help="run on a Dask LocalCluster of N worker processes (1 thread each, "
                            "loopback only); default: in this process")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://HOST:8786 (started "
                            "with `dask scheduler` and `dask worker`)")
    parser.add_argument("--connect-timeout", type=positive_float, default=10.0, metavar="S",
                        help="give up on --scheduler after S seconds (default 10)")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted sweep from FILE.parts/ (same arguments)")
    parser.add_argument("--chunk-seconds", type=positive_float, default=1.0, metavar="S",
                        help="target compute time of one task (default 1 s; at least 0.1 s)")
    parser.add_argument("--chunk-size", type=integer_in(1), metavar="ORBITS",
                        help="orbits per task instead (rounded up to whole blocks of 16)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _masses(args):
    if args.m1 is not None:
        if args.n_max is not None or args.n_step is not None:
            fail("argument --n-max/--n-step: not allowed with --m1")
        return args.m1
    lo = -20.0 if args.n_min is None else args.n_min
    hi = 4.0 if args.n_max is None else args.n_max
    step = 1.0 if args.n_step is None else args.n_step
    if hi < lo:
        fail(f"argument --n-max: empty mass axis: must be >= --n-min ({lo:g}), got {hi:g}")
    count = math.floor((hi - lo) / step + 1e-9) + 1
    if count > 100_000:
        fail(f"argument --n-step: {count} masses is too many (at most 100000)")
    return 2.0 ** (lo + step * np.arange(count))


def grid_from_args(args):
    """The :class:`~swimmer_sim.sweeps.grid.Grid` the arguments describe (or fail())."""
    from ..sweeps.grid import Grid, GridError

    try:
        return Grid.make(args.fluid, beta=args.beta, m1=_masses(args),
                         mass_ratio=args.mass_ratio, drag_ratio=args.drag_ratio, mu1=args.mu1,
                         amplitude=args.amplitude, contraction_ratio=args.contraction_ratio,
                         period=args.period, frequency=args.frequency,
                         period_lambda=args.period_lambda)
    except GridError as exc:
        option = _OPTIONS.get(exc.axis)
        fail(f"argument {option}: {exc.message}" if option else str(exc))


def run(args) -> int:
    grid = grid_from_args(args)
    if args.rtol is not None and not 0 < args.rtol < 1e-3:
        fail(f"argument --rtol: must be in (0, 1e-3), got {args.rtol:g}")
    from ..physics.steady import DEFAULT_RTOL
    from ..sweeps import run as sweeps_run

    if args.rtol is None:
        args.rtol = DEFAULT_RTOL

    try:
        plan = sweeps_run.prepare(grid, args.out, rtol=args.rtol, resume=args.resume)
        backend = sweeps_run.open_backend(workers=args.workers, scheduler=args.scheduler,
                                          connect_timeout=args.connect_timeout)
    except sweeps_run.SweepError as exc:
        fail(str(exc))
    argv = getattr(args, "_argv", None)
    command_line = shlex.join(["swimmer-sim", *(argv if argv is not None else sys.argv[1:])])
    print(f"sweep: {grid.describe()}, {backend.description}", flush=True)
    if plan.resumed:
        print(f"resuming: {plan.done_orbits} of {grid.size} orbits already done", flush=True)
    elif args.resume:
        print(f"resume: no unfinished sweep in {plan.parts}; starting it", flush=True)
    try:
        summary = sweeps_run.execute(plan, backend, command_line=command_line,
                                     progress=not args.no_progress,
                                     chunk_seconds=args.chunk_seconds,
                                     chunk_orbits=args.chunk_size)
    except sweeps_run.SweepError as exc:
        fail(str(exc))
    except (sweeps_run.SweepRunError, OSError) as exc:
        print(f"swimmer-sim: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"swimmer-sim: interrupted; finished chunks are kept in {plan.parts}: "
              "rerun with --resume to continue", file=sys.stderr)
        raise
    finally:
        backend.close()
    rate = summary.orbits_per_second
    print(f"{summary.computed} orbits in {summary.seconds:.1f} s ({rate:.3g} orbits/s) in "
          f"{summary.chunks} chunks; {summary.failed} of {summary.rows} failed", flush=True)
    print(f"wrote {summary.out}")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run", "grid_from_args"]
