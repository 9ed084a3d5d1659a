"""Benchmark: what users wait for that is made of orbits: steer_node's start-up map and
``make figures``.

- steer_node's start-up: the direction map and planner table of ``config/steer_synovial.yaml``
  (``swimmer_sim.control.maps.build_direction_map``: the map's orbits with its flips and fastest
  frequencies refined, and the first cycles from rest, sensitivities and glides), best of 3,
  after the kernels are loaded. Target < 1 s.
- ``make figures``: every figure, the Fig. 5 data, claims.json and RESULTS.md into a temporary
  directory (``swimmer-sim figures``), in a fresh process. Target < 60 s.

    NUMBA_NUM_THREADS=1 .venv/bin/python bench/bench_products.py
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from swimmer_sim.config import swimmer_config
from swimmer_sim.control.maps import build_direction_map

ROOT = Path(__file__).resolve().parents[1]


def steer_start_up() -> None:
    values = yaml.safe_load((ROOT / "config" / "steer_synovial.yaml").read_text())
    params = values["/**"]["ros__parameters"]
    config = swimmer_config(params)
    kwargs = dict(min_frequency=float(params["min_frequency"]),
                  samples=int(params["map_samples"]))
    build_direction_map(config, float(params["max_frequency"]), **kwargs)     # load kernels
    best = min(_timed(lambda: build_direction_map(config, float(params["max_frequency"]),
                                                  **kwargs)) for _ in range(3))
    dmap, table = build_direction_map(config, float(params["max_frequency"]), **kwargs)
    print(f"steer_node start-up map (steer_synovial.yaml, {table.frequency.size} frequencies, "
          f"flips {', '.join(f'{f:.6g}' for f in dmap.flips)} Hz): {best:.3f} s "
          f"(target < 1 s: {'met' if best < 1.0 else 'NOT met'})", flush=True)


def figures() -> None:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "swimmer_sim.cli", "figures", "--out", out,
                        "--results", str(Path(out) / "RESULTS.md"), "--no-progress"],
                       check=True, capture_output=True)
        seconds = time.perf_counter() - start
    print(f"make figures (fresh process, every figure, data and RESULTS.md): {seconds:.1f} s "
          f"(target < 60 s: {'met' if seconds < 60.0 else 'NOT met'})", flush=True)


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


if __name__ == "__main__":
    steer_start_up()
    figures()
