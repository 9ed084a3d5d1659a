"""``swimmer-sim sweep``: net displacement per cycle over a mass x period grid, as CSV and JSON.

Without ``--fluid`` it computes the data set behind Fig. 5 (power laws beta = 0.25, 0.5, 0.75,
1.5, 2, 3 at T = 1 s, and the synovial Carreau-Yasuda preset at 0.1, 1, 10 lambda, over
m1 = 2^-20 .. 2^4 kg). Otherwise it sweeps the fluids given (``--beta`` lists the power-law
indices) over the masses (``--m1`` or ``--n-min/--n-max/--n-step`` for m1 = 2^n kg) and periods
(``--period``, ``--frequency`` or, for Carreau-Yasuda presets, ``--period-lambda``).

Writes ``PREFIX.csv`` (one row per orbit) and ``PREFIX.json`` (``meta`` and the same ``rows``).
Columns: fluid, frequency_hz, period_s, m1_kg, log2_m1, m2_kg, net_displacement_per_cycle_m,
mean_speed_m_per_s, direction (+1 forward, -1 backward, 0 none), reynolds, cycle_map_slope,
zero_re_net_displacement_m.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from ..physics import BIOFLUID_PRESETS, FLUID_NAMES, Inchworm, make_drag
from ._common import add_ratio_arguments, fail, finite_float, positive_float

NAME = "sweep"
HELP = "net displacement per cycle over a mass x period grid (CSV + JSON)"


def _figure5():
    """Betas, power-law period, Carreau-Yasuda fluid and period multiples of Fig. 5."""
    from ..analysis.claims import FULL, Setup

    setup = Setup()
    return FULL["power_betas"], setup.power_period, setup.fluid, setup.period_multiples


def add_arguments(parser):
    parser.add_argument("--out", required=True, metavar="PREFIX",
                        help="output prefix: writes PREFIX.csv and PREFIX.json")
    parser.add_argument("--fluid", nargs="+", choices=FLUID_NAMES, metavar="NAME",
                        help="fluids to sweep: newtonian, power (needs --beta) or a Table 1 "
                             "preset; default: the Fig. 5 data set")
    parser.add_argument("--beta", nargs="+", type=positive_float, metavar="B",
                        help="power-law flow indices (> 0), one sweep each")
    mass = parser.add_mutually_exclusive_group()
    mass.add_argument("--m1", nargs="+", type=positive_float, metavar="KG",
                      help="masses of body 1 in kg")
    mass.add_argument("--n-min", type=finite_float, help="m1 = 2^n kg from n = N_MIN (-20)")
    parser.add_argument("--n-max", type=finite_float, help="... to n = N_MAX (4)")
    parser.add_argument("--n-step", type=positive_float, help="... in steps of N_STEP (1)")
    period = parser.add_mutually_exclusive_group()
    period.add_argument("--period", nargs="+", type=positive_float, metavar="S",
                        help="gait periods in s")
    period.add_argument("--frequency", nargs="+", type=positive_float, metavar="HZ",
                        help="drive frequencies in Hz")
    period.add_argument("--period-lambda", nargs="+", type=positive_float, metavar="K",
                        help="periods as multiples of the Carreau-Yasuda lambda")
    add_ratio_arguments(parser)
    parser.add_argument("--rtol", type=positive_float, default=1e-11,
                        help="integration tolerance (default 1e-11)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def _masses(args) -> np.ndarray:
    if args.m1 is not None:
        if args.n_max is not None or args.n_step is not None:
            fail("argument --n-max/--n-step: not allowed with --m1")
        return np.asarray(sorted(set(args.m1)), dtype=float)
    lo = -20.0 if args.n_min is None else args.n_min
    hi = 4.0 if args.n_max is None else args.n_max
    step = 1.0 if args.n_step is None else args.n_step
    if hi < lo:
        fail(f"argument --n-max: must be >= --n-min ({lo:g}), got {hi:g}")
    count = int(np.floor((hi - lo) / step + 1e-9)) + 1
    if count > 10_000:
        fail(f"argument --n-step: {count} masses is too many (at most 10000)")
    return 2.0 ** (lo + step * np.arange(count))


def _cases(args):
    """[(label, drag, frequencies)]."""
    if args.fluid is None:
        if args.beta is not None:
            fail("argument --beta: needs --fluid power")
        if args.period or args.frequency or args.period_lambda:
            fail("argument --period/--frequency/--period-lambda: needs --fluid "
                                "(without --fluid the Fig. 5 set uses its own periods)")
        betas, period, fluid, multiples = _figure5()
        cases = [(f"power beta={b:g}", make_drag("power", b), np.array([1.0 / period]))
                 for b in betas]
        drag = make_drag(fluid)
        cases.append((fluid, drag, 1.0 / (np.asarray(multiples) * float(drag.lam))))
        return cases
    fluids = list(dict.fromkeys(args.fluid))
    if "power" in fluids and not args.beta:
        fail("argument --beta: required with --fluid power")
    if "power" not in fluids and args.beta:
        fail("argument --beta: only applies to --fluid power")
    if not (args.period or args.frequency or args.period_lambda):
        fail("argument --period: one of --period, --frequency, --period-lambda "
                            "is required with --fluid")
    if args.period_lambda:
        bad = [f for f in fluids if f not in BIOFLUID_PRESETS]
        if bad:
            fail(f"argument --period-lambda: {', '.join(bad)} has no lambda "
                                "(only Carreau-Yasuda presets)")
    cases = []
    for fluid in fluids:
        drags = ([(f"power beta={b:g}", make_drag("power", b)) for b in dict.fromkeys(args.beta)]
                 if fluid == "power" else [(fluid, make_drag(fluid))])
        for label, drag in drags:
            if args.period:
                freqs = 1.0 / np.asarray(args.period, dtype=float)
            elif args.frequency:
                freqs = np.asarray(args.frequency, dtype=float)
            else:
                freqs = 1.0 / (np.asarray(args.period_lambda, dtype=float) * float(drag.lam))
            cases.append((label, drag, np.unique(freqs)))
    return cases


def _prefix(out: str) -> str:
    for ext in (".csv", ".json"):
        if out.endswith(ext):
            return out[: -len(ext)]
    return out


def run(args) -> int:
    masses = _masses(args)
    cases = _cases(args)
    if not 0 < args.rtol < 1e-3:
        fail(f"argument --rtol: must be in (0, 1e-3), got {args.rtol:g}")
    prefix = _prefix(args.out)
    parent = os.path.dirname(os.path.abspath(prefix))
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as exc:
        message = f"argument --out: cannot create {parent!r}: {exc.strerror}"
    else:
        message = None
    if message:
        fail(message)

    from tqdm import tqdm

    from ..analysis.figures import write_sweep_tables
    from ..physics.atlas import sweep

    total = sum(f.size for _, _, f in cases) * masses.size
    gait_kwargs = dict(amplitude=args.amplitude, contraction_ratio=args.contraction_ratio)
    sweeps = []
    start = time.monotonic()
    with tqdm(total=total, unit="orbit", file=sys.stderr, desc="sweep",
              disable=True if args.no_progress else None) as bar:
        for label, drag, freqs in cases:
            bar.set_postfix_str(label)
            model = Inchworm(drag, m1=1.0, mass_ratio=args.mass_ratio, mu1=args.mu1,
                             drag_ratio=args.drag_ratio)
            sweeps.append(sweep(model, freqs, masses, gait_kwargs, label=label, rtol=args.rtol,
                                progress=bar.update, chunk=4))
    meta = dict(command="swimmer-sim sweep", figure5=args.fluid is None,
                mass_ratio=args.mass_ratio, drag_ratio=args.drag_ratio, mu1=args.mu1,
                amplitude_m=args.amplitude, contraction_ratio=args.contraction_ratio,
                rtol=args.rtol, sign_convention="positive = towards body 1 (+x)",
                fluids={s.label: s.drag for s in sweeps})
    write_sweep_tables(sweeps, prefix + ".csv", prefix + ".json", meta=meta)
    print(f"{total} orbits in {time.monotonic() - start:.1f} s")
    print(f"wrote {prefix}.csv")
    print(f"wrote {prefix}.json")
    return 0


__all__ = ["NAME", "HELP", "add_arguments", "run"]
