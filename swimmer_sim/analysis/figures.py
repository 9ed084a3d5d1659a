"""The paper's figures (and one beyond it), regenerated from the model with matplotlib (Agg).

:func:`make_figures` writes every PNG, the numbers behind Fig. 5 (CSV and JSON), the numbers
behind the claims (``claims.json``) and, if asked, the Results document. The single plots are
public too (:func:`plot_gait`, :func:`plot_drag_pair`, :func:`plot_carreau`,
:func:`plot_displacement_vs_mass`, :func:`plot_direction_maps`, :func:`plot_direction_map`), so
the CLI (e.g. ``swimmer-sim atlas --plot``) can reuse them.

Set-up: the paper's (:class:`~swimmer_sim.analysis.claims.Setup`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from ..physics import (
    DragLaw,
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    hermite_interpolate,
    integrate_cycles,
    preset,
    zero_re_net_displacement,
    zero_re_velocity,
)
from ..physics.atlas import DirectionMap, Sweep, direction_map, sign_changes
from . import claims as cl
from .results_report import results_markdown

matplotlib.use("Agg")

__all__ = [
    "DPI", "FIGURE_NAMES", "trajectory_from_rest", "plot_gait", "plot_drag_pair",
    "plot_carreau", "plot_displacement_vs_mass", "plot_direction_maps", "plot_direction_map",
    "direction_maps", "write_sweep_tables", "setup_meta", "figure_orbit_count", "make_figures",
]

DPI = 120
FIGURE_NAMES = ("fig1_gait.png", "fig2_linear.png", "fig3_power_0.5.png", "fig3_power_2.png",
                "fig4_carreau.png", "fig5_displacement_vs_mass.png", "fig6_direction_map.png")

Progress = Callable[[int], None] | None


def _save(fig, path) -> str:
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return str(path)


def _colors(n):
    cmap = plt.get_cmap("viridis")
    return [cmap(x) for x in np.linspace(0.0, 0.85, max(n, 1))]


def trajectory_from_rest(model: Inchworm, gait: ReciprocalGait, n_cycles: int = 10, *,
                         samples_per_cycle: int = 120, rtol: float = 1e-10) -> dict:
    """Positions over ``n_cycles`` cycles from rest (x = x' = 0 at r = 0).

    Returns arrays ``t`` (s), ``x`` (COM), ``x1``, ``x2`` (m) and ``net`` (per-cycle net
    displacements, m).
    """
    sols = integrate_cycles(model, gait, n_cycles, rtol=rtol, dense=True)
    period = float(gait.period)
    phase = np.linspace(0.0, 1.0, samples_per_cycle + 1)[:-1]
    r = gait.shape_at_phase(phase)[0]
    ts, xs, rs, offset = [], [], [], 0.0
    for k, sol in enumerate(sols):
        _, x = hermite_interpolate(sol.dense, period, phase)
        ts.append((k + phase) * period)
        xs.append(offset + x)
        rs.append(r)
        offset += float(sol.com_displacement)
    ts.append(np.array([n_cycles * period]))
    xs.append(np.array([offset]))
    rs.append(np.array([0.0]))
    t, x, r = np.concatenate(ts), np.concatenate(xs), np.concatenate(rs)
    x1, x2 = model.body_positions(x, r)
    return dict(t=t, x=x, x1=x1, x2=x2,
                net=np.array([float(s.com_displacement) for s in sols]))


def plot_gait(setup: cl.Setup, path) -> str:
    """Fig. shape: r*(t) and r'(t) over two cycles (contraction 1/5 of expansion)."""
    gait = setup.gait(setup.power_period)
    t = np.linspace(0.0, 2 * setup.power_period, 801)
    r, rdot, _ = gait.shape(t)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 4.8), sharex=True)
    ax1.plot(t, r, color="k")
    ax1.set_ylabel("shape r* = x1 - x2 (m)")
    ax1.set_title(f"Reciprocal gait: two quintic Hermite strokes per cycle, T = "
                  f"{setup.power_period:g} s,\ncontraction time = {setup.contraction_ratio:g} "
                  f"x expansion time (C2 at the joins)", fontsize=10)
    for k in range(3):
        ax1.axvline(k * setup.power_period, color="0.8", lw=0.8, zorder=0)
    ax2.plot(t, rdot, color="tab:blue")
    ax2.axhline(0, color="0.6", lw=0.8)
    ax2.set_ylabel("shape rate r' (m/s)")
    ax2.set_xlabel("time t (s)")
    fig.tight_layout()
    return _save(fig, path)


def plot_drag_pair(setup: cl.Setup, drag: DragLaw, title: str, path, *,
                   trajectory_exponents: Sequence[float] = (-8, -4, 0, 4),
                   loop_exponents: Sequence[float] = (-12, -8, -4, 0, 4),
                   n_cycles: int = 10) -> str:
    """Figs. n=1 / n=0.5 / n=2: (a) x1, x2, COM from rest over ``n_cycles`` for several m1,
    (b) x' against r' on the periodic orbit at several Re, with the zero-Re map in grey."""
    gait = setup.gait(setup.power_period)
    fig = plt.figure(figsize=(12.0, 6.8))
    grid = fig.add_gridspec(len(trajectory_exponents), 2, width_ratios=(1.25, 1.0))
    colors = _colors(len(trajectory_exponents))
    axes = []
    for row, n in enumerate(trajectory_exponents):
        ax = fig.add_subplot(grid[row, 0], sharex=axes[0] if axes else None)
        axes.append(ax)
        tr = trajectory_from_rest(setup.model(drag, 2.0**n), gait, n_cycles)
        c = colors[row]
        ax.plot(tr["t"], tr["x1"], ":", color=c, lw=1.2, label="x1")
        ax.plot(tr["t"], tr["x2"], "--", color=c, lw=1.0, label="x2")
        ax.plot(tr["t"], tr["x"], "-", color=c, lw=1.6, label="COM x")
        ax.set_ylabel("position (m)", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.text(0.01, 0.95, f"m1 = 2^{n:g} kg, cycle {n_cycles}: {tr['net'][-1]:+.3g} m",
                transform=ax.transAxes, va="top", fontsize=8,
                bbox=dict(facecolor="white", alpha=0.7, lw=0))
        if row == 0:
            ax.set_title(f"(a) positions from rest over {n_cycles} cycles "
                         "(x1 dotted, x2 dashed, COM solid)", fontsize=9)
            ax.legend(loc="lower right", fontsize=7, ncol=3)
        if row < len(trajectory_exponents) - 1:
            ax.tick_params(labelbottom=False)
    axes[-1].set_xlabel("time t (s)")
    ax = fig.add_subplot(grid[:, 1])
    loop_colors = _colors(len(loop_exponents))
    rdot_all = []
    for c, n in zip(loop_colors, loop_exponents, strict=True):
        loop = cl.orbit_loop(setup.model(drag, 2.0**n), gait, samples=500, rtol=setup.rtol)
        ax.plot(loop["rdot"], loop["v"], color=c, lw=1.4,
                label=f"m1 = 2^{n:g} kg, Re = {loop['reynolds']:.2g}")
        rdot_all.append(loop["rdot"])
    rd = np.linspace(min(map(np.min, rdot_all)), max(map(np.max, rdot_all)), 200)
    ax.plot(rd, zero_re_velocity(setup.model(drag, 1.0), rd), color="0.55", lw=4, alpha=0.6,
            zorder=0, label="Re = 0 (motility map)")
    ax.axhline(0, color="0.85", lw=0.8, zorder=0)
    ax.axvline(0, color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("shape velocity r' (m/s)")
    ax.set_ylabel("COM velocity x' (m/s)")
    ax.set_title("(b) x' against r' on the periodic orbit", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{title}: m2 = {setup.mass_ratio:g} m1, mu2 = mu1/{1 / setup.drag_ratio:g}, "
                 f"T = {setup.power_period:g} s", fontsize=11)
    fig.tight_layout()
    return _save(fig, path)


def plot_carreau(setup: cl.Setup, path, *, exponents: Sequence[float] = (-16, -8, 0),
                 n_cycles: int = 10) -> str:
    """Fig. n=-1: the Carreau-Yasuda preset at periods 0.1, 1, 10 lambda, several masses."""
    drag = preset(setup.fluid)
    periods = setup.carreau_periods
    fig, axes = plt.subplots(len(exponents), len(periods), figsize=(13.0, 2.3 * len(exponents)
                                                                     + 1.0), squeeze=False)
    colors = _colors(len(exponents))
    for col, (k, period) in enumerate(zip(setup.period_multiples, periods, strict=True)):
        gait = setup.gait(period)
        for row, n in enumerate(exponents):
            ax = axes[row, col]
            tr = trajectory_from_rest(setup.model(drag, 2.0**n), gait, n_cycles)
            c = colors[row]
            ax.plot(tr["t"], tr["x1"], ":", color=c, lw=1.2, label="x1")
            ax.plot(tr["t"], tr["x2"], "--", color=c, lw=1.0, label="x2")
            ax.plot(tr["t"], tr["x"], "-", color=c, lw=1.6, label="COM x")
            ax.tick_params(labelsize=8)
            ax.text(0.01, 0.95, f"m1 = 2^{n:g} kg\ncycle {n_cycles}: {tr['net'][-1]:+.3g} m",
                    transform=ax.transAxes, va="top", fontsize=8,
                    bbox=dict(facecolor="white", alpha=0.7, lw=0))
            if row == 0:
                ax.set_title(f"T = {k:g} λ = {period:.3g} s", fontsize=10)
            if col == 0:
                ax.set_ylabel("position (m)", fontsize=9)
            if row == len(exponents) - 1:
                ax.set_xlabel("time t (s)")
    axes[0, -1].legend(fontsize=7, loc="lower right", ncol=3)
    fig.suptitle(f"Carreau-Yasuda ({setup.fluid}, λ = {setup.lam:g} s): positions from rest"
                 f" (x1 dotted, x2 dashed, COM solid); m2 = {setup.mass_ratio:g} m1, "
                 f"mu2 = mu1/{1 / setup.drag_ratio:g}", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def _signed_markers(ax, m1, net, color, marker, label, zero_tol):
    absnet = np.abs(net)
    ax.plot(m1, absnet, "-", color=color, lw=1.2, label=label)
    fwd, bwd = net > zero_tol, net < -zero_tol
    ax.plot(m1[fwd], absnet[fwd], marker, color=color, ms=5, ls="none")
    ax.plot(m1[bwd], absnet[bwd], marker, color=color, ms=5, ls="none", mfc="white")


def plot_displacement_vs_mass(data: cl.ReproductionData, path) -> str:
    """Fig. disp: |net displacement per cycle| against m1 (log-log), signs marked.

    (a) power laws with a straight-line fit over the small-mass window (slope in the legend);
    (b) Carreau-Yasuda at the three periods with their zero-Re limits and reversal masses.
    Filled markers: forward (+x); open markers: backward (-x).
    """
    s = data.setup
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13.0, 5.4))
    colors = plt.get_cmap("tab10").colors
    lo, hi = data.slope_window
    for k, (b, sw) in enumerate(sorted(data.power.items())):
        net = sw.net_displacement_per_cycle[0]
        n = np.log2(sw.m1)
        sel = (n >= lo) & (n <= hi)
        slope, icpt = np.polyfit(np.log(sw.m1[sel]), np.log(np.abs(net[sel])), 1)
        _signed_markers(ax1, sw.m1, net, colors[k], "s", f"beta = {b:g}", s.zero_tol)
        mfit = np.geomspace(sw.m1[0], 2.0 ** (hi + 4), 20)
        ax1.plot(mfit, np.exp(icpt) * mfit**slope, "--", color=colors[k], lw=1,
                 label=f"  fit 2^{lo:g}..2^{hi:g} kg: slope {slope:.2f}")
    ax1.axvspan(2.0**lo, 2.0**hi, color="0.93", zorder=0)
    ax1.set_xscale("log", base=2)
    ax1.set_yscale("log")
    ax1.set_xlabel("m1 (kg)")
    ax1.set_ylabel("|net displacement per cycle| (m)")
    ax1.set_title(f"(a) power laws, T = {s.power_period:g} s\nfilled: forward (+x), "
                  "open: backward (-x); grey band: fit window", fontsize=10)
    ax1.legend(fontsize=7, ncol=2, loc="lower right")
    cy = data.carreau
    markers = "^v<>"
    for i, k in enumerate(s.period_multiples):
        net = cy.net_displacement_per_cycle[i]
        c = colors[i]
        _signed_markers(ax2, cy.m1, net, c, markers[i % 4], f"T = {k:g} λ", s.zero_tol)
        ax2.axhline(abs(cy.zero_re_net_displacement[i]), color=c, ls=":", lw=1)
        for j in sign_changes(net, s.zero_tol):
            u0, u1 = np.log(cy.m1[j]), np.log(cy.m1[j + 1])
            root = np.exp(u0 - net[j] * (u1 - u0) / (net[j + 1] - net[j]))
            ax2.axvline(root, color=c, ls="--", lw=0.8)
    ax2.set_xscale("log", base=2)
    ax2.set_yscale("log")
    ax2.set_xlabel("m1 (kg)")
    ax2.set_ylabel("|net displacement per cycle| (m)")
    ax2.set_title(f"(b) Carreau-Yasuda ({s.fluid}, λ = {s.lam:g} s)\nfilled: forward, open:"
                  " backward; dotted: zero-Re limit; dashed: reversal", fontsize=10)
    ax2.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    return _save(fig, path)


def direction_maps(setup: cl.Setup, exponents: Sequence[float], frequencies, *,
                   refine: bool = True, progress: Progress = None) -> dict[float, DirectionMap]:
    """Direction maps of the Carreau-Yasuda swimmer over ``frequencies`` at m1 = 2^exponents."""
    out = {}
    drag = preset(setup.fluid)
    for n in exponents:
        out[float(n)] = direction_map(setup.model(drag, 2.0**n), setup.gait_kwargs,
                                      frequencies, refine=refine, rtol=setup.rtol)
        if progress is not None:
            progress(len(frequencies))
    return out


def plot_direction_maps(setup: cl.Setup, maps: dict[float, DirectionMap], path) -> str:
    """Beyond the paper: net displacement per cycle and mean speed against drive frequency."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9.0, 8.0), sharex=True)
    colors = _colors(len(maps))
    f_all = np.concatenate([m.frequencies for m in maps.values()])
    f_dense = np.geomspace(f_all.min(), f_all.max(), 200)
    zero = zero_re_net_displacement(setup.model(preset(setup.fluid)),
                                    ReciprocalGait(1.0 / f_dense, setup.amplitude,
                                                   setup.contraction_ratio))
    ax1.plot(f_dense, zero, "k--", lw=1, label="m1 -> 0 (zero-Re limit)")
    ax2.plot(f_dense, zero * f_dense, "k--", lw=1)
    for c, (n, m) in zip(colors, sorted(maps.items()), strict=True):
        ax1.plot(m.frequencies, m.net_displacement_per_cycle, "o-", color=c, ms=3,
                 label=f"m1 = 2^{n:g} kg")
        ax2.plot(m.frequencies, m.mean_speed, "o-", color=c, ms=3)
        ax1.plot(m.flips, np.zeros_like(m.flips), "X", color=c, ms=9, mec="k", mew=0.6)
        for best in (m.best_forward, m.best_backward):
            if best is not None:
                ax2.plot(best.frequency, best.mean_speed, "*", color=c, ms=12, mec="k",
                         mew=0.6)
    for k in setup.period_multiples:
        for ax in (ax1, ax2):
            ax.axvline(1.0 / (k * setup.lam), color="0.8", lw=0.8, zorder=0)
        ax1.text(1.0 / (k * setup.lam), 0.98, f" T = {k:g} λ", rotation=90, va="top",
                 fontsize=7, color="0.4", transform=ax1.get_xaxis_transform())
    for ax in (ax1, ax2):
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("symlog", linthresh=1e-3)
    ax1.set_ylabel("net displacement per cycle (m)")
    ax2.set_ylabel("mean speed = net x f (m/s)")
    ax2.set_xlabel("drive frequency f = 1/T (Hz)")
    ax1.set_title(f"Direction map, Carreau-Yasuda ({setup.fluid}): > 0 forward (+x), < 0 "
                  "backward;\nX: direction flips (refined), *: fastest frequency each way",
                  fontsize=10)
    ax1.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return _save(fig, path)


def plot_direction_map(dmap: DirectionMap, path, *, title: str = "") -> str:
    """One swimmer's direction map (the ``atlas --plot`` figure)."""
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8.0, 6.4), sharex=True)
    f = dmap.frequencies
    ax1.plot(f, dmap.net_displacement_per_cycle, "o-", ms=3)
    ax2.plot(f, dmap.mean_speed, "o-", ms=3)
    for band in dmap.bands:
        color = "tab:green" if band.direction > 0 else "tab:red"
        for ax in (ax1, ax2):
            ax.axvspan(band.low, band.high, color=color, alpha=0.12, lw=0)
    ax1.plot(dmap.flips, np.zeros_like(dmap.flips), "X", color="k", ms=8)
    for best in (dmap.best_forward, dmap.best_backward):
        if best is not None:
            ax2.plot(best.frequency, best.mean_speed, "*", color="k", ms=12)
    for ax in (ax1, ax2):
        ax.axhline(0, color="0.5", lw=0.8)
        ax.set_xscale("log" if f.min() > 0 and f.max() / f.min() > 10 else "linear")
    ax1.set_ylabel("net displacement per cycle (m)")
    ax2.set_ylabel("mean speed (m/s)")
    ax2.set_xlabel("drive frequency (Hz)")
    ax1.set_title((title + "\n" if title else "")
                  + "green: forward (+x), red: backward; X: flips, *: fastest", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def write_sweep_tables(cases: Sequence[tuple[str, float | None, Sweep]], csv_path, json_path,
                       *, meta: dict) -> None:
    """The sweeps' grid points as a CSV table and a JSON document (``metadata`` + ``rows``).

    ``cases`` are (fluid, beta or None, Sweep); the columns are the sweep table's
    (:mod:`swimmer_sim.sweeps.table`).
    """
    from ..sweeps.table import table_from_atlas, write_table

    tables = [table_from_atlas(s, fluid, beta) for fluid, beta, s in cases]
    if not sum(t.num_rows for t in tables):
        raise ValueError("no rows to write")
    write_table(csv_path, tables)
    write_table(json_path, tables, metadata=meta)


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, set):
        return sorted(x)
    return x


def setup_meta(setup: cl.Setup) -> dict:
    return dict(mass_ratio=setup.mass_ratio, drag_ratio=setup.drag_ratio, mu1=setup.mu1,
                amplitude_m=setup.amplitude, contraction_ratio=setup.contraction_ratio,
                power_period_s=setup.power_period, carreau_fluid=setup.fluid,
                carreau_lambda_s=setup.lam,
                carreau_period_multiples=list(setup.period_multiples), rtol=setup.rtol,
                sign_convention="positive = towards body 1 (+x)")


def _direction_grid(fast: bool):
    if fast:
        return np.geomspace(0.02, 5.0, 5), (-8,)
    return np.geomspace(0.01, 10.0, 37), (-16, -10, -8, -6, -4)


def figure_orbit_count(fast: bool = False) -> int:
    """Progress units :func:`make_figures` reports (sweeps and direction-map samples)."""
    freqs, masses = _direction_grid(fast)
    return cl.count_orbits(fast) + len(freqs) * len(masses)


def make_figures(out_dir, *, fast: bool = False, results_path=None,
                 command: str = "swimmer-sim figures", progress: Progress = None,
                 setup: cl.Setup | None = None) -> dict:
    """Compute everything and write the figures, the data tables and the claims.

    Parameters
    ----------
    out_dir : path
        Directory for the PNGs, ``figure5_sweep.csv/json`` and ``claims.json``.
    fast : bool
        Coarse grids and fewer masses (for tests; not the published figures).
    results_path : path, optional
        Also write the Results document (Markdown, figure links relative to ``out_dir``'s
        parent, i.e. ``figures/...`` for ``docs/RESULTS.md`` beside ``docs/figures``).
    command : str
        The command line recorded in the Results document.
    progress : callable, optional
        Called with numbers of orbits as they finish.

    Returns
    -------
    dict with ``paths`` (written files) and ``claims`` (list of Claim).
    """
    setup = setup or cl.Setup()
    os.makedirs(out_dir, exist_ok=True)
    paths = []

    def out(name):
        return os.path.join(out_dir, name)

    data = cl.compute_data(setup, fast=fast, progress=progress)
    paths.append(plot_gait(setup, out("fig1_gait.png")))
    traj = (-8, 0) if fast else (-8, -4, 0, 4)
    loops = (-8, 0) if fast else (-12, -8, -4, 0, 4)
    cycles = 3 if fast else 10
    for drag, title, name in ((Linear(), "Linear drag (beta = 1)", "fig2_linear.png"),
                              (PowerLaw(0.5), "Power law beta = 0.5", "fig3_power_0.5.png"),
                              (PowerLaw(2.0), "Power law beta = 2", "fig3_power_2.png")):
        paths.append(plot_drag_pair(setup, drag, title, out(name), trajectory_exponents=traj,
                                    loop_exponents=loops, n_cycles=cycles))
    paths.append(plot_carreau(setup, out("fig4_carreau.png"),
                              exponents=(-8, 0) if fast else (-16, -8, 0), n_cycles=cycles))
    paths.append(plot_displacement_vs_mass(data, out("fig5_displacement_vs_mass.png")))
    freqs, masses = _direction_grid(fast)
    maps = direction_maps(setup, masses, freqs, refine=not fast, progress=progress)
    paths.append(plot_direction_maps(setup, maps, out("fig6_direction_map.png")))

    csv_path, json_path = out("figure5_sweep.csv"), out("figure5_sweep.json")
    cases = [("power", beta, s) for beta, s in data.power.items()]
    write_sweep_tables([*cases, (setup.fluid, None, data.carreau)], csv_path, json_path,
                       meta=dict(setup_meta(setup), fast=fast, figure="fig5"))
    paths += [csv_path, json_path]

    claims = cl.build_claims(data)
    claims_json = dict(
        meta=dict(setup_meta(setup), fast=fast, command=command),
        claims=[dict(key=c.key, paper=c.paper, status=c.status, numbers=c.numbers,
                     figure=c.figure, data=_jsonable(c.data)) for c in claims],
        direction_maps={f"2^{n:g}": _jsonable(m.to_dict()) for n, m in maps.items()},
    )
    with open(out("claims.json"), "w") as fh:
        json.dump(claims_json, fh, indent=1)
        fh.write("\n")
    paths.append(out("claims.json"))
    if results_path is not None:
        text = results_markdown(data, claims, command=command)
        with open(results_path, "w") as fh:
            fh.write(text)
        paths.append(str(results_path))
    return dict(paths=paths, claims=claims, data=data, direction_maps=maps)

