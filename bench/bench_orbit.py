"""Benchmark: the paper's method (10 cycles from rest with scipy's RK45) against periodic_orbit.

For m1 = 2^-12 .. 2^4 kg and three fluids (power law 0.5 and 2 at T = 1 s, synovial at
T = lambda) it prints, per mass, the wall time of both methods, ``ratio <N>x`` (how many times
cheaper per orbit this project's batched solver is), and both errors of the net displacement
per cycle against a tight-tolerance orbit (rtol 1e-13). Targets: >= 100x cheaper at >= 1000x
smaller error. Each mass is timed on its own; the time per orbit of one batched call over the
whole mass grid is printed too.

    .venv/bin/python bench/bench_orbit.py [--quick] [--rtol 1e-6]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from swimmer_sim.physics import (
    BIOFLUID_PRESETS,
    Inchworm,
    PowerLaw,
    ReciprocalGait,
    periodic_orbit,
    preset,
)


def paper_method(model: Inchworm, gait: ReciprocalGait, n_cycles=10):
    """10 cycles from rest with solve_ivp's defaults (RK45, rtol 1e-3, atol 1e-6)."""
    period = float(gait.period)

    def rhs(t, y):
        return [float(model.com_acceleration(y[0], gait.shape(t)[1])), y[0]]

    sol = solve_ivp(rhs, (0.0, n_cycles * period), [0.0, 0.0], dense_output=True)
    x_start, x_end = sol.sol((n_cycles - 1) * period)[1], sol.y[1, -1]
    return x_end - x_start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="every fourth mass only")
    parser.add_argument("--rtol", type=float, default=1e-6,
                        help="tolerance of periodic_orbit (default 1e-6: still >= 1000x more "
                             "accurate than the paper's method)")
    args = parser.parse_args(argv)
    exponents = np.arange(-12, 5, 4 if args.quick else 1)
    masses = 2.0 ** exponents
    fluids = [("power 0.5", PowerLaw(0.5), 1.0), ("power 2", PowerLaw(2.0), 1.0),
              ("synovial T=lambda", preset("synovial"), BIOFLUID_PRESETS["synovial"]["lam"])]
    # Compile the kernels before timing anything.
    periodic_orbit(Inchworm(PowerLaw(0.5), m1=1.0), ReciprocalGait(1.0))
    periodic_orbit(Inchworm(preset("synovial"), m1=1.0), ReciprocalGait(1.0))
    ratios, error_ratios = [], []
    for label, drag, period in fluids:
        gait = ReciprocalGait(period)
        batch = Inchworm(drag, m1=masses)
        reference = periodic_orbit(batch, gait, rtol=1e-13).net_displacement_per_cycle
        start = time.perf_counter()
        ours = periodic_orbit(batch, gait, rtol=args.rtol).net_displacement_per_cycle
        batch_per_orbit = (time.perf_counter() - start) / masses.size
        print(f"{label}: batched periodic_orbit over {masses.size} masses: "
              f"{batch_per_orbit * 1e3:.2f} ms per orbit")
        for i, exponent in enumerate(exponents):
            start = time.perf_counter()
            periodic_orbit(Inchworm(drag, m1=masses[i]), gait, rtol=args.rtol)
            ours_per_orbit = time.perf_counter() - start
            start = time.perf_counter()
            paper = paper_method(Inchworm(drag, m1=masses[i]), gait)
            paper_time = time.perf_counter() - start
            paper_err = abs(paper - reference[i])
            ours_err = abs(ours[i] - reference[i])
            ratio = paper_time / ours_per_orbit
            error_ratio = paper_err / max(ours_err, 1e-300)
            ratios.append(ratio)
            error_ratios.append(error_ratio)
            print(f"{label:18s} m1=2^{exponent:+d}: RK45x10 {paper_time:8.4f} s err {paper_err:.2e}"
                  f" | periodic_orbit {ours_per_orbit:8.5f} s err {ours_err:.2e}"
                  f" | ratio {ratio:.0f}x, error {error_ratio:.1e}x smaller", flush=True)
    ratios, error_ratios = np.array(ratios), np.array(error_ratios)
    print(f"summary: ratio {np.median(ratios):.0f}x median (min {ratios.min():.0f}x) cheaper per "
          f"orbit; error {np.median(error_ratios):.1e}x median (min {error_ratios.min():.1e}x) "
          f"smaller; targets 100x and 1000x")


if __name__ == "__main__":
    main()
