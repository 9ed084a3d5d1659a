"""Direction maps and step tables of N swimmers at once, from periodic orbits.

:func:`build_fleet_maps` computes, for every swimmer of a fleet, its direction map (net
displacement per cycle over drive frequency, with refined flips and fastest frequencies) and
the :class:`~.tables.FrequencyTable` the planner steers with (first cycle from rest, glide
after a stop, orbit velocity, cycle-map slope and sensitivity), all on one shared frequency
grid: the log-spaced samples, every swimmer's flips, frequencies just either side of each
flip (the fleet's direction vectors sweep fastest there) and every swimmer's fastest
frequencies. Every stage is one batched physics call over swimmers x frequencies: the orbits
of the grid, each refinement iteration (all flips and all best frequencies of all swimmers
together), the first cycles, the sensitivities, the glides. :func:`build_direction_map` is the
one-swimmer case (steer_node).

ROS-free; frequencies in Hz, displacements in m, velocities in m/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..physics.atlas import Band, DirectionMap, direction_map_from_function
from ..physics.gait import ReciprocalGait
from ..physics.inchworm import Inchworm
from ..physics.integrator import cycle_segment, hold_segment, integrate_segment
from ..physics.steady import periodic_orbit
from .settings import MapSettings
from .tables import FrequencyTable

__all__ = ["FleetMaps", "OrbitBatch", "build_fleet_maps", "build_direction_map"]

_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
# How a fleet's labels name the design parameters in which its swimmers differ.
_DESIGN_WORDS = (("m1", "m1"), ("mass_ratio", "m2/m1"), ("mu1", "mu1"),
                 ("drag_ratio", "mu2/mu1"), ("amplitude", "amplitude"),
                 ("contraction_ratio", "contraction/expansion"))


@dataclass(frozen=True)
class FleetMaps:
    """The maps of a fleet on one frequency grid.

    Attributes
    ----------
    names : tuple of str
        The swimmers, in order.
    configs : tuple of :class:`~swimmer_sim.config.SwimmerConfig`
    frequencies : ndarray, shape (F,)
        The shared grid, Hz, increasing.
    direction_maps : tuple of DirectionMap
        Per swimmer, on the shared grid; flips and fastest frequencies refined.
    tables : tuple of FrequencyTable
        Per swimmer, on the shared grid.
    dropped : tuple of float
        Grid frequencies left out because an orbit did not converge there, Hz.
    """

    names: tuple[str, ...]
    configs: tuple
    frequencies: np.ndarray
    direction_maps: tuple[DirectionMap, ...]
    tables: tuple[FrequencyTable, ...]
    dropped: tuple[float, ...] = ()

    @property
    def net_displacement_per_cycle(self) -> np.ndarray:
        """Shape (N, F): each swimmer's net displacement per cycle on the grid, m."""
        return np.array([t.step for t in self.tables])

    @property
    def atol(self) -> np.ndarray:
        """Shape (N,): each swimmer's no-motion threshold, m."""
        return np.array([t.atol for t in self.tables])

    def __len__(self) -> int:
        return len(self.names)


class OrbitBatch:
    """Periodic orbits of several swimmers, computed in batches and cached by (swimmer, f).

    Parameters
    ----------
    configs : sequence of SwimmerConfig
    rtol : float
        Integration tolerance of each orbit.

    :meth:`evaluate` computes every missing (swimmer, frequency) pair of its request in one
    :func:`~swimmer_sim.physics.steady.periodic_orbit` call per fluid (swimmers of one fluid,
    the fleet case, share one call). :attr:`calls` counts the physics calls, :attr:`orbits`
    the orbits computed.
    """

    def __init__(self, configs: Sequence, rtol: float):
        self.configs = tuple(configs)
        self.rtol = float(rtol)
        self._cache: dict[tuple[int, float], tuple[float, float, float]] = {}
        self.calls = 0
        self.orbits = 0
        groups: dict[tuple, list[int]] = {}
        for i, c in enumerate(self.configs):
            key = (c.fluid, c.beta, tuple(sorted(c.overrides.items())))
            groups.setdefault(key, []).append(i)
        self._group_of = {i: tuple(members) for members in groups.values() for i in members}

    def evaluate(self, swimmers, frequencies) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Net displacement per cycle, orbit velocity v0 and cycle-map slope at each pair.

        ``swimmers`` (int) and ``frequencies`` (Hz) are equal-length 1-D sequences; NaN where
        the orbit did not converge.
        """
        swimmers = np.asarray(swimmers, dtype=int).reshape(-1)
        freqs = np.asarray(frequencies, dtype=float).reshape(-1)
        todo: dict[tuple, list[tuple[int, float]]] = {}
        for i, f in zip(swimmers.tolist(), freqs.tolist(), strict=True):
            if (i, f) not in self._cache:
                todo.setdefault(self._group_of[i], [])
                if (i, f) not in todo[self._group_of[i]]:
                    todo[self._group_of[i]].append((i, f))
        for pairs in todo.values():
            self._compute(pairs)
        out = np.array([self._cache[(i, f)] for i, f in zip(swimmers.tolist(), freqs.tolist(),
                                                            strict=True)]).reshape(-1, 3)
        return out[:, 0], out[:, 1], out[:, 2]

    def model_and_gait(self, swimmers, frequencies):
        """A batched Inchworm and ReciprocalGait, one element per (swimmer, frequency) pair
        (the swimmers must share a fluid)."""
        cfg = [self.configs[i] for i in swimmers]
        model = Inchworm(cfg[0].drag(), m1=np.array([c.m1 for c in cfg]),
                         mass_ratio=np.array([c.mass_ratio for c in cfg]),
                         mu1=np.array([c.mu1 for c in cfg]),
                         drag_ratio=np.array([c.drag_ratio for c in cfg]))
        gait = ReciprocalGait(1.0 / np.asarray(frequencies, dtype=float),
                              np.array([c.amplitude for c in cfg]),
                              np.array([c.contraction_ratio for c in cfg]))
        return model, gait

    def _compute(self, pairs):
        idx = [i for i, _ in pairs]
        fs = np.array([f for _, f in pairs])
        model, gait = self.model_and_gait(idx, fs)
        orbit = periodic_orbit(model, gait, rtol=self.rtol, on_failure="nan")
        self.calls += 1
        self.orbits += len(pairs)
        for (i, f), net, v0, slope in zip(pairs, np.atleast_1d(orbit.net_displacement_per_cycle),
                                          np.atleast_1d(orbit.v0),
                                          np.atleast_1d(orbit.cycle_map_slope), strict=True):
            self._cache[(i, f)] = (float(net), float(v0), float(slope))


def _sign(net, atol):
    return np.where(net > atol, 1, np.where(net < -atol, -1, 0))


def _refine_flips(batch: OrbitBatch, grid, nets, atols, settings: MapSettings):
    """Every swimmer's flips on ``grid``, refined together (Illinois false position in log f).

    ``nets`` is (N, G) on the grid. Returns a list of N sorted lists of flip frequencies.
    """
    brackets = []          # [swimmer, log a, log b, fa, fb, side]
    for i, net in enumerate(nets):
        d = _sign(net, atols[i])
        for k in np.flatnonzero(d[:-1] * d[1:] < 0):
            brackets.append([i, math.log(grid[k]), math.log(grid[k + 1]), float(net[k]),
                             float(net[k + 1]), 0])
    live = list(range(len(brackets)))
    for _ in range(settings.max_iterations):
        live = [b for b in live if brackets[b][2] - brackets[b][1] > settings.flip_xtol]
        if not live:
            break
        points = []
        for b in live:
            i, la, lb, fa, fb, _ = brackets[b]
            u = lb - fb * (lb - la) / (fb - fa)
            # keep the new point inside the bracket, away from its ends
            margin = 0.01 * (lb - la)
            points.append(min(max(u, la + margin), lb - margin))
        values, _, _ = batch.evaluate([brackets[b][0] for b in live], np.exp(points))
        for b, u, fu in zip(live, points, values.tolist(), strict=True):
            br = brackets[b]
            if not math.isfinite(fu) or fu == 0.0:
                br[1] = br[2] = u
                continue
            if np.sign(fu) == np.sign(br[3]):
                br[1], br[3] = u, fu
                if br[5] == -1:
                    br[4] *= 0.5          # Illinois: halve the stale end's value
                br[5] = -1
            else:
                br[2], br[4] = u, fu
                if br[5] == 1:
                    br[3] *= 0.5
                br[5] = 1
    flips: list[list[float]] = [[] for _ in nets]
    for br in brackets:
        fa, fb = abs(br[3]), abs(br[4])
        u = br[1] if br[1] == br[2] else (br[1] * fb + br[2] * fa) / (fa + fb)
        flips[br[0]].append(math.exp(u))
    return [sorted(f) for f in flips]


def _refine_best(batch: OrbitBatch, grid, nets, atols, settings: MapSettings):
    """Each swimmer's fastest frequency each way (largest mean speed), refined together by
    golden-section search in log f between the neighbours of the best sample.

    Returns a list of N dicts {+1: frequency or None, -1: ...}.
    """
    searches = []          # [swimmer, sign, lo, x1, x2, hi, g1, g2]
    best = [{1: None, -1: None} for _ in nets]
    logf = np.log(grid)
    for i, net in enumerate(nets):
        d = _sign(net, atols[i])
        mean = net * grid
        for sign in (1, -1):
            moving = np.flatnonzero(d == sign)
            if moving.size == 0:
                continue
            k = int(moving[np.argmax(sign * mean[moving])])
            best[i][sign] = (float(grid[k]), float(sign * mean[k]))
            if 0 < k < grid.size - 1:
                lo, hi = logf[k - 1], logf[k + 1]
                searches.append([i, sign, lo, hi - _GOLDEN * (hi - lo),
                                 lo + _GOLDEN * (hi - lo), hi, None, None])

    def objective(items, which):
        pts = [s[which] for s in items]
        values, _, _ = batch.evaluate([s[0] for s in items], np.exp(pts))
        return [s[1] * v * math.exp(u) for s, v, u in zip(items, values.tolist(), pts,
                                                           strict=True)]

    if searches:
        for s, g in zip(searches, objective(searches, 3), strict=True):
            s[6] = g
        for s, g in zip(searches, objective(searches, 4), strict=True):
            s[7] = g
    for _ in range(settings.max_iterations):
        live = [s for s in searches if s[5] - s[2] > settings.best_xtol]
        if not live:
            break
        left, right = [], []
        for s in live:
            if not (s[6] >= s[7]) and math.isfinite(s[7]):   # maximum in [x1, hi]
                s[2], s[3], s[6] = s[3], s[4], s[7]
                s[4] = s[2] + _GOLDEN * (s[5] - s[2])
                right.append(s)
            else:                                            # maximum in [lo, x2]
                s[5], s[4], s[7] = s[4], s[3], s[6]
                s[3] = s[5] - _GOLDEN * (s[5] - s[2])
                left.append(s)
        if right:
            for s, g in zip(right, objective(right, 4), strict=True):
                s[7] = g
        if left:
            for s, g in zip(left, objective(left, 3), strict=True):
                s[6] = g
    for s in searches:
        i, sign = s[0], s[1]
        for u, g in ((s[3], s[6]), (s[4], s[7])):
            if g is not None and math.isfinite(g) and g > best[i][sign][1]:
                best[i][sign] = (math.exp(u), g)
    return [{sign: (None if b[sign] is None else b[sign][0]) for sign in (1, -1)} for b in best]


def _direction_map(freqs, net, atol, flips) -> DirectionMap:
    """The DirectionMap of samples (freqs, net) with the refined flips (the refined fastest
    frequencies are among the samples)."""
    table = dict(zip(freqs.tolist(), net.tolist(), strict=True))
    refined = np.array(sorted(flips), dtype=float)
    # a sample at a refined flip has no direction (|net| <= atol): it would split the bands
    samples = freqs[~(np.isin(freqs, refined) & (np.abs(net) <= atol))]
    dmap = direction_map_from_function(
        lambda f: np.array([table[float(x)] for x in np.atleast_1d(f)]), samples,
        refine=False, atol=atol)
    # the secant flips of the samples, replaced by the refined ones in the same intervals
    by_secant = {}
    for flip in dmap.flips:
        if refined.size:
            by_secant[float(flip)] = float(refined[np.argmin(np.abs(np.log(refined / flip)))])
    bands = tuple(Band(by_secant.get(b.low, b.low), by_secant.get(b.high, b.high), b.direction)
                  for b in dmap.bands)

    return replace(dmap, flips=np.array([by_secant.get(float(f), float(f)) for f in dmap.flips]),
                   bands=bands)


def build_fleet_maps(configs: Sequence, max_frequency: float, *, names: Sequence[str] | None = None,
                     settings: MapSettings | None = None, **overrides) -> FleetMaps:
    """Direction maps and planner tables of every swimmer, on one frequency grid (ROS-free).

    Parameters
    ----------
    configs : sequence of :class:`~swimmer_sim.config.SwimmerConfig`
    max_frequency : float
        Highest drive frequency, Hz.
    names : sequence of str, optional
        The swimmers' names (default s1, s2, ...).
    settings : MapSettings, optional
        ``overrides`` (e.g. ``min_frequency=0.05, samples=12``) replace its fields.

    Returns
    -------
    FleetMaps
    """
    settings = replace(settings or MapSettings(), **overrides)
    configs = tuple(configs)
    if not configs:
        raise ValueError("build_fleet_maps: no swimmers")
    names = tuple(names) if names is not None else tuple(f"s{i + 1}" for i in range(len(configs)))
    if len(names) != len(configs):
        raise ValueError("build_fleet_maps: one name per swimmer")
    fmin, fmax = float(settings.min_frequency), float(max_frequency)
    if not (math.isfinite(fmax) and fmax > fmin > 0):
        raise ValueError(f"need 0 < min_frequency < max_frequency, got {fmin!r}, {fmax!r}")
    n = len(configs)
    batch = OrbitBatch(configs, settings.rtol)
    atols = np.array([settings.zero_tol * c.amplitude for c in configs])

    def evaluate_all(freqs):
        freqs = np.asarray(freqs, dtype=float)
        sw = np.repeat(np.arange(n), freqs.size)
        net, v0, slope = batch.evaluate(sw, np.tile(freqs, n))
        return net.reshape(n, -1), v0.reshape(n, -1), slope.reshape(n, -1)

    grid = np.geomspace(fmin, fmax, int(settings.samples))
    nets, _, _ = evaluate_all(grid)
    ok = np.all(np.isfinite(nets), axis=0)
    dropped = list(grid[~ok])
    grid, nets = grid[ok], nets[:, ok]
    flips = _refine_flips(batch, grid, nets, atols, settings)
    best = _refine_best(batch, grid, nets, atols, settings)
    extra = []
    for i in range(n):
        for flip in flips[i]:
            extra.append(flip)
            for offset in settings.flip_offsets:
                extra += [flip * 10.0**offset, flip * 10.0**-offset]
        extra += [f for f in best[i].values() if f is not None]
    freqs = np.unique(np.concatenate([grid, np.clip(extra, fmin, fmax)]))
    keep = np.concatenate([[True], np.diff(np.log(freqs)) > 1e-9])
    freqs = freqs[keep]
    net, v0, slope = evaluate_all(freqs)
    ok = np.all(np.isfinite(net) & np.isfinite(v0) & np.isfinite(slope), axis=0)
    dropped += list(freqs[~ok])
    freqs, net, v0, slope = freqs[ok], net[:, ok], v0[:, ok], slope[:, ok]
    slope = np.clip(slope, 0.0, 1.0)

    # the transients, batched over swimmers x frequencies (swimmers of one fluid per call)
    first = np.empty_like(net)
    sens = np.empty_like(net)
    coast = np.zeros_like(net)
    groups = {}
    for i in range(n):
        groups.setdefault(batch._group_of[i], []).append(i)
    for members in groups.values():
        rows = np.array(members)
        sw = np.repeat(rows, freqs.size)
        fq = np.tile(freqs, rows.size)
        model, gait = batch.model_and_gait(sw, fq)
        segment = cycle_segment(gait)
        v_orbit = v0[rows].reshape(-1)
        first[rows] = np.asarray(integrate_segment(model, segment, 0.0, 0.0,
                                                   rtol=settings.transient_rtol)
                                 .com_displacement,
                                 dtype=float).reshape(rows.size, -1)
        sens[rows] = np.asarray(integrate_segment(model, segment, v_orbit, 0.0,
                                                  rtol=settings.transient_rtol,
                                                  sensitivity=True)
                                .displacement_sensitivity, dtype=float).reshape(rows.size, -1)
        glide = np.zeros(v_orbit.shape)
        v = v_orbit.copy()
        amp = np.repeat([configs[i].amplitude for i in members], freqs.size)
        length = 1.0
        for _ in range(settings.glide_rounds):       # the drive stopped: glide until at rest
            sol = integrate_segment(model, hold_segment(np.full(v.shape, length)), v, 0.0,
                                    rtol=settings.transient_rtol)
            glide += np.asarray(sol.com_displacement, dtype=float)
            v = np.asarray(sol.com_velocity, dtype=float)
            if np.all(np.abs(v) <= settings.rest_velocity * amp * fmax):
                break
            length *= 2.0
        coast[rows] = glide.reshape(rows.size, -1)

    maps, tables = [], []
    differing = [(key, text) for key, text in _DESIGN_WORDS
                 if len({getattr(c, key) for c in configs}) > 1]
    for i, config in enumerate(configs):
        inside = [f for f in flips[i] if freqs[0] <= f <= freqs[-1]]
        dmap = _direction_map(freqs, net[i], float(atols[i]), inside)
        maps.append(dmap)
        label = f"{config.fluid}, m1 = {config.m1:g} kg"
        if n > 1:
            label = f"{names[i]}: " + ", ".join(
                [label] + [f"{text} = {getattr(config, key):g}" for key, text in differing
                           if key != "m1"])
        tables.append(FrequencyTable(
            freqs, net[i], first[i], coast[i], slope[i], v0[i], sens[i], atol=float(atols[i]),
            amplitude=config.amplitude,
            best_forward=None if dmap.best_forward is None else dmap.best_forward.frequency,
            best_backward=None if dmap.best_backward is None else dmap.best_backward.frequency,
            flips=tuple(dmap.flips), label=label))
    return FleetMaps(names=names, configs=configs, frequencies=freqs,
                     direction_maps=tuple(maps), tables=tuple(tables),
                     dropped=tuple(float(f) for f in dropped))


def build_direction_map(config, max_frequency: float, *, min_frequency: float = 0.01,
                        samples: int = 24, rtol: float = 1e-8):
    """Direction map and planner table of one swimmer (:func:`build_fleet_maps` for N = 1).

    Parameters
    ----------
    config : :class:`~swimmer_sim.config.SwimmerConfig`
    max_frequency, min_frequency : range of drive frequencies, Hz.
    samples : log-spaced frequencies sampled before refinement.
    rtol : integration tolerance of each orbit (1e-8 gives net displacements to ~1e-8 m).

    Returns
    -------
    (DirectionMap, FrequencyTable)
    """
    maps = build_fleet_maps([config], max_frequency, min_frequency=min_frequency,
                            samples=int(samples), rtol=rtol)
    return maps.direction_maps[0], maps.tables[0]
