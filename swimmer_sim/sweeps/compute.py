"""A chunk of a sweep -> rows: the periodic orbits of a run of whole blocks.

:func:`compute_blocks` is what a Dask worker (or the in-process backend) runs. Each block is
solved by one :func:`~swimmer_sim.physics.periodic_orbit` call with array parameters and
``on_failure="nan"``; a point that does not converge gets its message in ``error`` and null
results, and the others keep theirs. Should the batch call raise, the block's points are solved
one by one, so that only the point that raises is lost. A block is always solved the same way,
whatever chunk it is part of.

Pure numerics: no I/O.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from ..physics import Inchworm, ReciprocalGait, periodic_orbit
from .grid import CASE_AXES, Grid

__all__ = ["RESULT_COLUMNS", "compute_blocks", "solve_block", "warm_up"]

#: The orbit's numbers, in table order.
RESULT_COLUMNS = ("net_displacement_per_cycle", "mean_speed", "v0", "reynolds",
                  "cycle_map_slope")


def _solve(case, points, rtol):
    model = Inchworm(case.drag, m1=points["m1"], mass_ratio=points["mass_ratio"],
                     mu1=points["mu1"], drag_ratio=points["drag_ratio"])
    gait = ReciprocalGait(points["period"], points["amplitude"], points["contraction_ratio"])
    orbit = periodic_orbit(model, gait, rtol=rtol, on_failure="nan")
    n = points["m1"].size
    results = {name: np.broadcast_to(np.asarray(getattr(orbit, name), dtype=float), (n,)).copy()
               for name in RESULT_COLUMNS}
    messages = np.broadcast_to(np.asarray(orbit.messages(), dtype=object), (n,))
    return results, [None if m is None else str(m) for m in messages]


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def solve_block(grid: Grid, block: int, rtol: float) -> dict:
    """Rows of one block: ``grid_index``, the axes, the results and ``error`` (as arrays)."""
    start, stop = grid.block_range(block)
    case, points = grid.points(start, stop)
    n = stop - start
    try:
        results, errors = _solve(case, points, rtol)
    except Exception:  # one bad point must not lose the block
        results = {name: np.full(n, np.nan) for name in RESULT_COLUMNS}
        errors = [None] * n
        for i in range(n):
            one = {k: v[i:i + 1] for k, v in points.items()}
            try:
                res, err = _solve(case, one, rtol)
            except Exception as exc:
                errors[i] = _describe(exc)
                continue
            for name in RESULT_COLUMNS:
                results[name][i] = res[name][0]
            errors[i] = err[0]
    failed = np.array([e is not None for e in errors])
    for name in RESULT_COLUMNS:
        results[name][failed] = np.nan
    rows = dict(grid_index=np.arange(start, stop, dtype=np.int64),
                fluid=[case.fluid] * n,
                beta=np.full(n, np.nan if case.beta is None else case.beta))
    for name in (*CASE_AXES, "frequency"):
        rows[name] = np.asarray(points[name], dtype=float)
    rows.update(results)
    rows["error"] = errors
    return rows


def compute_blocks(grid: Grid, first: int, stop: int, rtol: float) -> dict:
    """Rows of blocks [first, stop) and the compute time.

    Returns ``dict(first=, stop=, rows=, seconds=)``; ``rows`` maps each column (and
    ``grid_index``) to an array or list in grid order.
    """
    if not 0 <= first < stop <= grid.n_blocks:
        raise IndexError(f"blocks [{first}, {stop}) out of range (0..{grid.n_blocks})")
    t0 = time.perf_counter()
    parts = [solve_block(grid, b, rtol) for b in range(first, stop)]
    rows = {}
    for name, value in parts[0].items():
        if isinstance(value, list):
            rows[name] = [v for p in parts for v in p[name]]
        else:
            rows[name] = np.concatenate([p[name] for p in parts])
    return dict(first=first, stop=stop, rows=rows, seconds=time.perf_counter() - t0)


def warm_up(grid: Grid) -> None:
    """Load (or compile) the solver's kernels for the grid's drag laws: one cheap orbit each."""
    seen = set()
    for case in grid.cases:
        kind = case.drag.kind
        if kind in seen:
            continue
        seen.add(kind)
        with contextlib.suppress(Exception):  # a warm-up only: the sweep reports failures
            periodic_orbit(Inchworm(case.drag, m1=1.0), ReciprocalGait(1.0), rtol=1e-6,
                           on_failure="nan")
