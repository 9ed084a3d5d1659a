"""Benchmark: periodic orbits against the paper's method and against this project's old solver.

The paper's method: 10 cycles from rest with scipy's ``solve_ivp`` (RK45 at its default
tolerances), reading the net displacement of the last cycle. Errors are against the frozen
tight reference ``test/data/orbit_reference.json`` (Newton shooting at rtol 1e-13), in units of
the accuracy claim 1e-9 |net| + 1e-11 A (``err/claim``; below 1 meets it).

1. Single orbits over m1 = 2^-12 .. 2^4 kg for power 0.5, power 2 (T = 1 s) and synovial fluid
   (T = lambda): the time per orbit within a batch call (the point solved 8 times in one call),
   and per single call, each against the paper's method for that point: ``ratio``. Both sides
   are the best of 5 runs, interleaved (the paper's where a run takes under 0.3 s).
2. Throughput on 200 random designs (every fluid, mass, period, ratio): orbits per second on
   one core, batched by fluid, against the Newton-shooting SDIRK solver this project used
   before (its rtol 1e-11 default; it remains the fallback for any orbit collocation does not
   resolve).

Run on one core: ``NUMBA_NUM_THREADS=1 .venv/bin/python bench/bench_orbit.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from swimmer_sim.physics import Inchworm, ReciprocalGait, _kernels, make_drag, periodic_orbit
from swimmer_sim.physics._batch import flatten_batch
from swimmer_sim.physics.integrator import error_floors

REFERENCE = json.loads((Path(__file__).resolve().parents[1] / "test" / "data"
                        / "orbit_reference.json").read_text())


def paper_method(model: Inchworm, gait: ReciprocalGait, n_cycles=10):
    """10 cycles from rest with solve_ivp's defaults (RK45, rtol 1e-3, atol 1e-6)."""
    period = float(gait.period)

    def rhs(t, y):
        return [float(model.com_acceleration(y[0], gait.shape(t)[1])), y[0]]

    sol = solve_ivp(rhs, (0.0, n_cycles * period), [0.0, 0.0], dense_output=True)
    x_start, x_end = sol.sol((n_cycles - 1) * period)[1], sol.y[1, -1]
    return x_end - x_start


def old_solver(model: Inchworm, gait: ReciprocalGait, rtol=1e-11):
    """Newton shooting on the SDIRK cycle map, as periodic_orbit did before (per orbit)."""
    from swimmer_sim.physics.reynolds import effective_reynolds

    vfloor, xfloor = error_floors(model, gait)
    reynolds = effective_reynolds(model, gait)
    shape, dp, flat = flatten_batch(model, gait, vfloor, xfloor, reynolds)
    m1, mass_ratio, mu1, drag_ratio, period, amp, ratio, vf, xf, re = flat
    for i in range(m1.size):
        _kernels.periodic(model.drag.kind, dp[i], mu1[i], drag_ratio[i] * mu1[i], m1[i],
                          mass_ratio[i] * m1[i], period[i], amp[i], ratio[i], rtol,
                          bool(re[i] < 1.0), vf[i], xf[i], 0.0, 100)


def model_of(row, m1=None):
    return Inchworm(make_drag(row["fluid"], row["beta"]), m1=row["m1"] if m1 is None else m1,
                    mass_ratio=row["mass_ratio"], mu1=row["mu1"], drag_ratio=row["drag_ratio"])


def gait_of(row):
    return ReciprocalGait(row["period"], row["amplitude"], row["contraction_ratio"])


def claim(row):
    return 1e-9 * abs(row["net_displacement_per_cycle"]) + 1e-11 * row["amplitude"]


def best_of(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def single_orbits(quick: bool):
    rows = REFERENCE["bench"][::4] if quick else REFERENCE["bench"]
    for row in rows[:2]:                       # compile and load the kernels first
        periodic_orbit(model_of(row), gait_of(row))
    print("single orbits: per orbit in a batch call (8 copies) and per single call, against "
          "10 cycles from rest with RK45")
    ratios, worst = [], 0.0
    for row in rows:
        model, gait = model_of(row), gait_of(row)
        copies = model_of(row, m1=np.full(8, row["m1"]))
        net = float(periodic_orbit(model, gait).net_displacement_per_cycle)
        # Interleaved, best of 5 on each side: this machine's speed was seen to change by 1.6x
        # for seconds at a time, which timing one side after the other turned into ratios
        # 1.7x apart at neighbouring points. (The paper's side where a run takes over 0.3 s is
        # timed once: its ratio is in the thousands.)
        in_batch = single = paper_time = np.inf
        for attempt in range(5):
            in_batch = min(in_batch, best_of(lambda c=copies, g=gait: periodic_orbit(c, g), 1) / 8)
            single = min(single, best_of(lambda m=model, g=gait: periodic_orbit(m, g), 1))
            if attempt == 0 or paper_time < 0.3:
                start = time.perf_counter()
                paper = paper_method(model, gait)
                paper_time = min(paper_time, time.perf_counter() - start)
        ref = row["net_displacement_per_cycle"]
        err, paper_err = abs(net - ref) / claim(row), abs(paper - ref) / claim(row)
        ratio = paper_time / in_batch
        ratios.append(ratio)
        worst = max(worst, err)
        label = f"{row['fluid']}{'' if row['beta'] is None else ' ' + str(row['beta'])}"
        print(f"  {label:12s} m1=2^{np.log2(row['m1']):+3.0f}: paper {paper_time * 1e3:8.2f} ms "
              f"err/claim {paper_err:8.1e} | in batch {in_batch * 1e3:7.3f} ms, single call "
              f"{single * 1e3:7.3f} ms (overhead {(single - in_batch) * 1e6:4.0f} us) "
              f"err/claim {err:7.1e} | ratio {ratio:7.0f}x", flush=True)
    ratios = np.array(ratios)
    print(f"single orbits: ratio {np.median(ratios):.0f}x median, {ratios.min():.0f}x at worst "
          f"(target >= 100x at every point: met at {int((ratios >= 100).sum())} of "
          f"{ratios.size}); worst err/claim {worst:.2f}")


def throughput():
    rows = [row for row in REFERENCE["mixed"]]
    groups = {}
    for row in rows:
        groups.setdefault((row["fluid"], row["beta"]), []).append(row)

    def batched(group):
        first = group[0]
        column = {k: np.array([r[k] for r in group]) for k in first if k != "fluid"}
        model = Inchworm(make_drag(first["fluid"], first["beta"]), m1=column["m1"],
                         mass_ratio=column["mass_ratio"], mu1=column["mu1"],
                         drag_ratio=column["drag_ratio"])
        return model, ReciprocalGait(column["period"], column["amplitude"],
                                     column["contraction_ratio"])

    batches = [(batched(group), group) for group in groups.values()]
    for (model, gait), _ in batches:             # compile first
        periodic_orbit(model.map_parameters(lambda a: np.ravel(a)[:1]),
                       gait.map_parameters(lambda a: np.ravel(a)[:1]))
    worst = 0.0
    for (model, gait), group in batches:
        nets = periodic_orbit(model, gait).net_displacement_per_cycle
        for net, row in zip(nets, group, strict=True):
            if row["reynolds"] <= 1e5:
                worst = max(worst, abs(net - row["net_displacement_per_cycle"])
                            / (claim(row) + 2 * row["reference_spread"]))

    def all_batches():
        for (model, gait), _ in batches:
            periodic_orbit(model, gait)

    # (a pass takes ~0.1 s, where one pass varied by 1.5x between runs; the old solver's
    # single pass takes ~30 s)
    new_time = best_of(all_batches, 5)
    start = time.perf_counter()
    for (model, gait), _ in batches:
        old_solver(model, gait)
    old_time = time.perf_counter() - start
    n = len(rows)
    print(f"throughput on {n} random designs (one core, best of 5): {n / new_time:.0f} orbits/s "
          f"(err/claim {worst:.2f} at worst, reference spread allowed), old Newton-shooting "
          f"solver {n / old_time:.1f} orbits/s: ratio {old_time / new_time:.0f}x")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="every fourth mass only")
    args = parser.parse_args(argv)
    single_orbits(args.quick)
    throughput()


if __name__ == "__main__":
    main()
