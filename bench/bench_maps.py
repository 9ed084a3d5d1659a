"""Benchmark: the 64-frequency direction map of the synovial swimmer against the paper's method.

For m1 = 2^-8, 2^-4 and 1 kg: ``direction_map`` over 64 log-spaced frequencies 0.01..10 Hz,
flips and fastest frequencies refined, against the paper's method for the same 64 orbits
(10 cycles from rest with scipy's RK45 at its default tolerances, no refinement). Beside each
time: the map's error against the frozen tight reference (net displacements in units of the
accuracy claim 1e-9 |net| + 1e-11 A; flips relative to the reference flips, refined there to a
1e-10 bracket at rtol 1e-13). Targets: >= 100x at 2^-8 kg, >= 10x at 2^-4 kg and 1 kg.
The cost of a fresh process (imports, loading the compiled kernels from their cache, the
first orbit) is measured separately.

    NUMBA_NUM_THREADS=1 .venv/bin/python bench/bench_maps.py
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from bench_orbit import paper_method

from swimmer_sim.physics import Inchworm, ReciprocalGait, preset
from swimmer_sim.physics.atlas import direction_map

REFERENCE = json.loads((Path(__file__).resolve().parents[1] / "test" / "data"
                        / "orbit_reference.json").read_text())
TARGETS = {2.0**-8: 100.0, 2.0**-4: 10.0, 1.0: 10.0}


def start_up_seconds() -> float:
    """Wall time of a fresh process that imports the physics and computes one orbit."""
    code = ("import time; t = time.perf_counter(); "
            "from swimmer_sim.physics import Inchworm, ReciprocalGait, periodic_orbit, preset; "
            "periodic_orbit(Inchworm(preset('synovial')), ReciprocalGait(1.0)); "
            "print(time.perf_counter() - t)")
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)  # warm cache
    done = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                          text=True)
    return float(done.stdout.strip())


def main():
    print(f"fresh process: imports, kernels from cache and one orbit: {start_up_seconds():.2f} s "
          "(not counted below)")
    model = Inchworm(preset("synovial"), m1=2.0**-8)
    direction_map(model, None, np.geomspace(0.01, 10.0, 4))      # compile/load first
    for case in REFERENCE["maps"]:
        m1 = case["m1"]
        freqs = np.array(case["frequencies"])
        model = Inchworm(preset("synovial"), m1=m1)
        start = time.perf_counter()
        dmap = direction_map(model, None, freqs)
        ours = time.perf_counter() - start
        start = time.perf_counter()
        for f in freqs:
            paper_method(model, ReciprocalGait(1.0 / f))
        paper = time.perf_counter() - start
        ref = np.array([row["net_displacement_per_cycle"] for row in case["rows"]])
        bound = 1e-9 * np.abs(ref) + 1e-11 + 2 * np.array([r["reference_spread"]
                                                          for r in case["rows"]])
        err = np.max(np.abs(dmap.net_displacement_per_cycle - ref) / bound)
        flips = np.asarray(case["flips"])
        flip_err = (np.max(np.abs(dmap.flips - flips) / flips)
                    if dmap.flips.size == flips.size else np.inf)
        ratio = paper / ours
        print(f"synovial m1=2^{np.log2(m1):+.0f} kg: direction_map {ours * 1e3:7.1f} ms "
              f"(64 orbits + refinement) vs paper {paper * 1e3:8.1f} ms (64 orbits): "
              f"ratio {ratio:5.0f}x (target {TARGETS[m1]:.0f}x: "
              f"{'met' if ratio >= TARGETS[m1] else 'NOT met'}); nets err/claim {err:.2f}, "
              f"flips {', '.join(f'{f:.10g}' for f in dmap.flips)} Hz, relative error "
              f"{flip_err:.1e} (target 1e-7)", flush=True)


if __name__ == "__main__":
    main()
