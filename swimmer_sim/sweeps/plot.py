"""The direction phase diagram of a sweep table (``swimmer-sim sweep-plot``).

One panel per fluid case (a fluid, or the power law at one beta): the net displacement per
cycle over (m1, drive frequency) as a heat map whose colour gives its sign (blue forward, +x;
red backward) and size (a symmetric log scale shared by all panels), and the flip curve, where
the direction reverses (the zero contour between points of opposite sign; |net| below
``zero_tol`` times the stroke amplitude counts as no motion). Points missing from the grid or
failed are grey.

The other axes (``mass_ratio``, ``drag_ratio``, ``mu1``, ``amplitude``, ``contraction_ratio``)
must have one value each in what is plotted: fix one with ``select={axis: value}``, or spread
one over rows of facets with ``facet=axis``.
"""

from __future__ import annotations

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import SymLogNorm

from ..physics.atlas import DEFAULT_ZERO_TOL
from .grid import RATIO_AXES

matplotlib.use("Agg")

__all__ = ["FACET_AXES", "PlotError", "phase_diagram"]

#: Axes that may be selected or faceted.
FACET_AXES = RATIO_AXES
#: Panels per row without facets.
WRAP = 3


class PlotError(ValueError):
    """The table cannot be drawn as asked; ``option`` names the option at fault."""

    def __init__(self, option: str, message: str):
        super().__init__(f"argument {option}: {message}")
        self.option = option


def _close(a, b) -> bool:
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b))


def _values(column) -> list[float]:
    return sorted(set(float(v) for v in column))


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around sorted positive values, geometric midpoints (one value: x/2, 2x)."""
    if values.size == 1:
        return np.array([values[0] / 2 ** 0.5, values[0] * 2 ** 0.5])
    logs = np.log(values)
    mid = (logs[1:] + logs[:-1]) / 2
    return np.exp(np.concatenate([[2 * logs[0] - mid[0]], mid, [2 * logs[-1] - mid[-1]]]))


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def phase_diagram(table, path, *, facet: str | None = None, select: dict | None = None,
                  fluids=None, zero_tol: float = DEFAULT_ZERO_TOL, title: str = "") -> dict:
    """Draw the phase diagram of a sweep table (a pyarrow Table of the sweep columns).

    Parameters
    ----------
    table : pyarrow.Table
    path : output image (``.png``, ``.pdf``, ``.svg``).
    facet : one of :data:`FACET_AXES`: one row of panels per value.
    select : {axis: value}: keep only the rows with that value (one of the table's).
    fluids : case labels (``synovial``, ``power beta=0.5``) or fluid names to draw; default all.

    Returns
    -------
    dict with ``cases`` (panel columns), ``facets`` (row values or [None]) and ``flips`` (the
    number of panels with a flip curve).
    """
    cols = {name: table.column(name).to_pylist() for name in table.column_names}
    n = table.num_rows
    if n == 0:
        raise PlotError("FILE", "the table has no rows")
    keep = np.ones(n, dtype=bool)
    for axis, value in (select or {}).items():
        if axis not in FACET_AXES:
            raise PlotError("--select", f"{axis!r} is not one of {', '.join(FACET_AXES)}")
        present = _values(cols[axis])
        match = [v for v in present if _close(v, float(value))]
        if not match:
            raise PlotError("--select", f"{axis} = {float(value):g} is not in the table "
                                        f"(it has {', '.join(map(_fmt, present))})")
        keep &= np.array([_close(v, match[0]) for v in cols[axis]])
    if facet is not None and facet not in FACET_AXES:
        raise PlotError("--facet", f"{facet!r} is not one of {', '.join(FACET_AXES)}")
    for axis in FACET_AXES:
        present = _values(np.asarray(cols[axis])[keep])
        if axis != facet and len(present) > 1:
            raise PlotError("--facet", f"the table has {len(present)} values of {axis} "
                                       f"({', '.join(map(_fmt, present))}): draw them as facets "
                                       f"with --facet {axis}, or pick one with --select "
                                       f"{axis}=VALUE")

    labels = [f if b is None else f"{f} beta={b:g}" for f, b in zip(cols["fluid"], cols["beta"],
                                                                      strict=True)]
    cases = list(dict.fromkeys(lb for lb, k in zip(labels, keep, strict=True) if k))
    if fluids:
        wanted = set(fluids)
        cases = [c for c in cases if c in wanted or c.split(" beta=")[0] in wanted]
        if not cases:
            raise PlotError("--fluid", f"none of {', '.join(fluids)} is in the table")
    facets = _values(np.asarray(cols[facet])[keep]) if facet else [None]

    net = np.array([np.nan if v is None else v for v in cols["net_displacement_per_cycle"]])
    amplitude = np.asarray(cols["amplitude"], dtype=float)
    m1 = np.asarray(cols["m1"], dtype=float)
    freq = np.asarray(cols["frequency"], dtype=float)
    labels = np.asarray(labels, dtype=object)
    finite = np.isfinite(net) & keep
    vmax = float(np.nanmax(np.abs(net[finite]))) if finite.any() else 1.0
    vmax = vmax if vmax > 0 else 1.0
    linthresh = max(vmax * 1e-6, float(np.min(zero_tol * amplitude)))
    norm = SymLogNorm(linthresh=linthresh, vmin=-vmax, vmax=vmax, base=10)
    cmap = plt.get_cmap("RdBu").with_extremes(bad="0.75")

    if facet:  # one row per facet value, one column per case
        panels = [(r, c, case, fv) for r, fv in enumerate(facets) for c, case in enumerate(cases)]
        nrow, ncol = len(facets), len(cases)
    else:  # the cases in rows of at most WRAP panels
        ncol = min(len(cases), WRAP)
        nrow = -(-len(cases) // ncol)
        panels = [(i // ncol, i % ncol, case, None) for i, case in enumerate(cases)]
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol + 1.4, 3.1 * nrow + 0.9),
                             squeeze=False, constrained_layout=True)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    flips = 0
    mesh = None
    for r, c, case, fv in panels:
        ax = axes[r][c]
        sel = keep & (labels == case)
        if facet:
            sel &= np.array([_close(v, fv) for v in cols[facet]])
        xs, ys = np.unique(m1[sel]), np.unique(freq[sel])
        grid = np.full((ys.size, xs.size), np.nan)
        tol = np.full((ys.size, xs.size), np.nan)
        if sel.any():
            grid[np.searchsorted(ys, freq[sel]), np.searchsorted(xs, m1[sel])] = net[sel]
            tol[np.searchsorted(ys, freq[sel]), np.searchsorted(xs, m1[sel])] = \
                zero_tol * amplitude[sel]
            mesh = ax.pcolormesh(_edges(xs), _edges(ys), np.ma.masked_invalid(grid),
                                 cmap=cmap, norm=norm, shading="flat")
            moving = np.ma.masked_where(~(np.abs(grid) > tol), grid)
            signs = np.sign(moving.compressed())
            if xs.size > 1 and ys.size > 1 and signs.size and signs.min() < 0 < signs.max():
                ax.contour(xs, ys, moving, levels=[0.0], colors="k", linewidths=1.6)
                flips += 1
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
        head = case if fv is None else f"{case}\n{facet} = {_fmt(fv)}"
        ax.set_title(head, fontsize=9)
        if r == nrow - 1 or (r + 1) * ncol + c >= len(panels):
            ax.set_xlabel("m1 (kg)")
        if c == 0:
            ax.set_ylabel("drive frequency (Hz)")
    if mesh is not None:
        bar = fig.colorbar(mesh, ax=axes, shrink=0.9)
        bar.set_label("net displacement per cycle (m)\n> 0 forward (+x, blue), < 0 backward (red)")
    fig.suptitle(title or "Direction phase diagram: black line = flip curve (net = 0); "
                          "grey = no point or failed", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return dict(cases=cases, facets=facets, flips=flips)
