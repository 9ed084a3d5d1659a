"""Benchmark: design-space sweep throughput in-process and on Dask LocalClusters of 1 and 2 workers.

The same grid (power law beta = 0.5 and 2, synovial; m1 = 2^-8 .. 2^2 kg; five frequencies
0.1 .. 10 Hz) runs three times in this one process: in-process, with ``--workers 1`` and with
``--workers 2``. The grid is sized from a quick in-process timing so that the in-process run
takes about ``--seconds`` (default 10 s) whatever the solver's speed, and has at least 32 blocks
of 16 orbits, so that chunks balance over two workers. Prints orbits/s for each
run, the speed-up of 2 workers over 1 (target >= 1.7x on 2 cores; the fastest of ``--repeat``
alternating runs each) and the load average beside it (other work on the machine lowers the
speed-up). Times are the computation after start-up;
the cluster's start-up time is printed separately.

    .venv/bin/python bench/bench_sweep.py [--seconds 10] [--rtol 1e-9]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from swimmer_sim.sweeps import run as sweeps_run
from swimmer_sim.sweeps.grid import Grid
from swimmer_sim.sweeps.table import read_table

FREQUENCIES = (0.1, 0.3, 1.0, 3.0, 10.0)


def make_grid(n_masses: int) -> Grid:
    return Grid.make(["power", "synovial"], beta=[0.5, 2.0],
                     m1=np.geomspace(2.0**-8, 2.0**2, n_masses), frequency=FREQUENCIES)


def load() -> str:
    return "load average {:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def timed_sweep(grid: Grid, out: Path, rtol: float, workers: int | None):
    start = time.monotonic()
    backend = sweeps_run.open_backend(workers=workers)
    startup = time.monotonic() - start
    try:
        plan = sweeps_run.prepare(grid, out, rtol=rtol)
        summary = sweeps_run.execute(plan, backend, progress=False)
    finally:
        backend.close()
    return summary, startup


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0,
                        help="target in-process compute time (sizes the grid; default 10)")
    parser.add_argument("--rtol", type=float, default=1e-9,
                        help="target relative error of each orbit (default 1e-9, periodic_orbit's)")
    parser.add_argument("--repeat", type=int, default=2,
                        help="runs of --workers 1 and 2 each, alternating; the fastest counts "
                             "(other work on the machine varies; default 2)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        probe = make_grid(8)
        summary, _ = timed_sweep(probe, tmp / "probe.parquet", args.rtol, None)
        per_orbit = summary.seconds / summary.computed
        n_masses = max(8, round(args.seconds / per_orbit / (probe.size / 8)))
        while make_grid(n_masses).n_blocks < 32:
            n_masses += 1
        grid = make_grid(n_masses)
        print(f"grid: {grid.describe()} (probe: {per_orbit * 1e3:.2f} ms per orbit), "
              f"rtol {args.rtol:g}, {os.cpu_count()} cores")
        results = {}
        tables = {}
        runs = [("in-process", None)] + [("--workers 1", 1), ("--workers 2", 2)] * args.repeat
        for label, workers in runs:
            before = load()
            summary, startup = timed_sweep(grid, tmp / f"{workers}.parquet", args.rtol, workers)
            if label not in results or summary.seconds < results[label].seconds:
                results[label] = summary
            tables[label] = read_table(tmp / f"{workers}.parquet")[0]
            print(f"{label:12s} {summary.computed} orbits in {summary.seconds:6.2f} s: "
                  f"{summary.orbits_per_second:8.1f} orbits/s in {summary.chunks:3d} chunks "
                  f"(start-up {startup:4.1f} s; before: {before}; after: {load()})",
                  flush=True)
        one, two = results["--workers 1"], results["--workers 2"]
        speedup = one.seconds / two.seconds
        print(f"speed-up of --workers 2 over --workers 1 (fastest of {args.repeat} each, "
              f"alternating): {speedup:.2f}x "
              f"(target >= 1.7x: {'met' if speedup >= 1.7 else 'NOT met'}; {load()})")
        print(f"--workers 1 over in-process: {results['in-process'].seconds / one.seconds:.2f}x "
              "(below 1: the cost of going through Dask)")
        same = all(t.equals(tables["in-process"]) for t in tables.values())
        print(f"the three tables are identical: {'yes' if same else 'NO'}")
        return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
