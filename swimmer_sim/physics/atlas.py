"""Sweeps of the net displacement per cycle, and the direction map over drive frequency.

The paper's inchworm swims forward (towards body 1, positive x) or backward depending on the
fluid, the mass and, in a Carreau-Yasuda fluid, the drive frequency (paper, sec. "Inchworm in a
Carreau-Yasuda Fluid": "the direction of motion can be switched by changing speeds"). This
module tabulates that dependence:

* :func:`net_displacement`: net displacement per cycle at given drive frequencies.
* :func:`sweep`: the grid frequency x mass for one fluid as a :class:`Sweep` (grids over every
  parameter, on Dask: :mod:`swimmer_sim.sweeps`).
* :func:`direction_map`: for one swimmer, the frequency bands that move it forward and backward,
  the flip frequencies between them (refined by root-finding on the sign change) and the fastest
  frequency in each direction (largest mean speed, net displacement per cycle times frequency),
  as a :class:`DirectionMap`. :func:`direction_map_from_function` does the same for any
  function net(f), e.g. an interpolated table.
* :func:`sign_changes` and :func:`refine_sign_change`: sign reversals along any sampled axis
  (e.g. the mass axis of the paper's Fig. disp).

Conventions: frequencies in Hz (period T = 1/f), masses in kg, displacements in m, speeds in
m/s. A positive net displacement moves the swimmer in +x, from body 2 towards body 1 (the
paper's sign convention). A net displacement whose magnitude is at most ``zero_tol`` times the
stroke amplitude counts as no motion (direction 0): integration noise of a scallop-theorem case
(linear drag, or a symmetric gait) is ~1e-12 of the amplitude, and must not show up as bands.

Pure numerics: no I/O, no ROS.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize

from .gait import ReciprocalGait
from .inchworm import Inchworm
from .motility import zero_re_net_displacement
from .steady import DEFAULT_RTOL, PeriodicOrbit, periodic_orbit

__all__ = [
    "DEFAULT_ZERO_TOL",
    "Band",
    "BestFrequency",
    "DirectionMap",
    "Sweep",
    "net_displacement",
    "sweep",
    "direction_map",
    "direction_map_from_function",
    "direction_of",
    "sign_changes",
    "refine_sign_change",
]

#: Net displacements per cycle up to this fraction of the stroke amplitude count as no motion.
DEFAULT_ZERO_TOL = 1e-9

def _gait(frequencies, gait_kwargs: Mapping | None) -> ReciprocalGait:
    kwargs = dict(gait_kwargs or {})
    if "period" in kwargs or "frequency" in kwargs:
        raise ValueError("gait_kwargs must not set the period: the frequencies give it")
    return ReciprocalGait(1.0 / np.asarray(frequencies, dtype=float), **kwargs)


def _check_frequencies(frequencies) -> np.ndarray:
    f = np.asarray(frequencies, dtype=float)
    if f.ndim == 0:
        f = f[None]
    if f.ndim != 1 or f.size == 0:
        raise ValueError("frequencies must be a non-empty 1-D sequence of Hz")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError(f"frequencies must be finite and > 0 Hz, got {frequencies!r}")
    return f


def net_displacement(model: Inchworm, frequencies, gait_kwargs: Mapping | None = None, *,
                     rtol: float = DEFAULT_RTOL, zero_re: bool = False) -> np.ndarray:
    """Net COM displacement per cycle (m) on the periodic orbit at each drive frequency.

    Parameters
    ----------
    model : Inchworm
        Its parameters broadcast with ``frequencies``.
    frequencies : array_like
        Drive frequencies in Hz (> 0).
    gait_kwargs : mapping, optional
        Other :class:`ReciprocalGait` arguments (``amplitude``, ``contraction_ratio``).
    rtol : float
        Target relative error of each orbit's net displacement (:func:`periodic_orbit`).
    zero_re : bool
        Use the zero-Reynolds limit (the motility map) instead of the orbit at the model's mass.
    """
    gait = _gait(frequencies, gait_kwargs)
    if zero_re:
        return np.asarray(zero_re_net_displacement(model, gait), dtype=float)
    return np.asarray(periodic_orbit(model, gait, rtol=rtol).net_displacement_per_cycle)


# --------------------------------------------------------------------------------------------
# Sweeps


@dataclass(frozen=True)
class Sweep:
    """Net displacement per cycle on a frequency x mass grid, for one fluid.

    Attributes
    ----------
    label : str
        Name of the fluid/case (e.g. ``"power beta=0.5"``, ``"synovial"``).
    drag : str
        Description of the drag law.
    frequencies : ndarray, shape (F,)
        Drive frequencies, Hz.
    m1 : ndarray, shape (N,)
        Masses of body 1, kg.
    net_displacement_per_cycle, mean_speed, reynolds, cycle_map_slope : ndarray, shape (F, N)
        Orbit results: m, m/s, the effective Reynolds number and the cycle map's slope.
    zero_re_net_displacement : ndarray, shape (F,)
        The zero-Re (m1 -> 0) limit of the net displacement per cycle, m.
    mass_ratio, drag_ratio, mu1, amplitude, contraction_ratio : float
        The rest of the set-up.
    v0 : ndarray, shape (F, N), or None
        COM velocity at the cycle start on each orbit, m/s.
    """

    label: str
    drag: str
    frequencies: np.ndarray
    m1: np.ndarray
    net_displacement_per_cycle: np.ndarray
    mean_speed: np.ndarray
    reynolds: np.ndarray
    cycle_map_slope: np.ndarray
    zero_re_net_displacement: np.ndarray
    mass_ratio: float
    drag_ratio: float
    mu1: float
    amplitude: float
    contraction_ratio: float
    v0: np.ndarray | None = None

    @property
    def periods(self) -> np.ndarray:
        """Gait periods 1/f, s."""
        return 1.0 / self.frequencies

    def records(self) -> list[dict]:
        """One flat dict per grid point (for CSV/JSON tables)."""
        rows = []
        for i, f in enumerate(self.frequencies):
            for j, m in enumerate(self.m1):
                net = float(self.net_displacement_per_cycle[i, j])
                rows.append(dict(
                    fluid=self.label, frequency_hz=float(f), period_s=float(1.0 / f),
                    m1_kg=float(m), log2_m1=float(np.log2(m)), m2_kg=float(m * self.mass_ratio),
                    net_displacement_per_cycle_m=net,
                    mean_speed_m_per_s=float(self.mean_speed[i, j]),
                    direction=direction_of(net, DEFAULT_ZERO_TOL * self.amplitude),
                    reynolds=float(self.reynolds[i, j]),
                    cycle_map_slope=float(self.cycle_map_slope[i, j]),
                    zero_re_net_displacement_m=float(self.zero_re_net_displacement[i]),
                ))
        return rows


def sweep(model: Inchworm, frequencies, m1, gait_kwargs: Mapping | None = None, *,
          label: str = "", rtol: float = DEFAULT_RTOL,
          progress: Callable[[int], None] | None = None, chunk: int | None = None) -> Sweep:
    """Periodic orbits over the grid frequencies x masses for one fluid.

    Parameters
    ----------
    model : Inchworm
        Scalar parameters; its ``m1`` is replaced by the grid's.
    frequencies : array_like, shape (F,)
        Drive frequencies, Hz.
    m1 : array_like, shape (N,)
        Masses of body 1, kg (m2 = mass_ratio m1).
    gait_kwargs : mapping, optional
        ``amplitude``, ``contraction_ratio`` for :class:`ReciprocalGait`.
    label : str
        Name stored in the result.
    rtol : float
        Target relative error of each orbit's net displacement (:func:`periodic_orbit`).
    progress : callable, optional
        Called with the number of orbits just finished, once per batch, e.g. ``tqdm.update``.
    chunk : int, optional
        Solve at most this many masses per batch (finer progress); default: a whole frequency
        row per batch.

    Returns
    -------
    Sweep
    """
    f = _check_frequencies(frequencies)
    masses = np.atleast_1d(np.asarray(m1, dtype=float))
    if masses.ndim != 1:
        raise ValueError("m1 must be a 1-D sequence of masses")
    if chunk is not None and chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    step = masses.size if chunk is None else int(chunk)
    rows = []
    for fi in f:
        gait = _gait(fi, gait_kwargs)
        parts = []
        for start in range(0, masses.size, step):
            part = masses[start:start + step]
            parts.append(periodic_orbit(replace(model, m1=part), gait, rtol=rtol))
            if progress is not None:
                progress(part.size)
        rows.append(_concat_orbits(parts))
    gait = _gait(f, gait_kwargs)
    scalar = replace(model, m1=1.0)  # the zero-Re limit depends on masses only via m2/m1
    zero = np.atleast_1d(zero_re_net_displacement(scalar, gait))

    def stack(name):
        return np.stack([np.asarray(getattr(o, name), dtype=float) for o in rows])

    return Sweep(
        label=label or model.drag.describe(), drag=model.drag.describe(), frequencies=f,
        m1=masses, net_displacement_per_cycle=stack("net_displacement_per_cycle"),
        mean_speed=stack("mean_speed"), reynolds=stack("reynolds"),
        cycle_map_slope=stack("cycle_map_slope"), zero_re_net_displacement=zero,
        mass_ratio=float(model.mass_ratio), drag_ratio=float(model.drag_ratio),
        mu1=float(model.mu1), amplitude=float(np.asarray(gait.amplitude).ravel()[0]),
        contraction_ratio=float(np.asarray(gait.contraction_ratio).ravel()[0]),
        v0=stack("v0"),
    )


def _concat_orbits(parts: list[PeriodicOrbit]) -> PeriodicOrbit:
    if len(parts) == 1:
        return parts[0]

    def cat(name):
        return np.concatenate([np.atleast_1d(getattr(p, name)) for p in parts])

    return PeriodicOrbit(v0=cat("v0"), net_displacement_per_cycle=cat("net_displacement_per_cycle"),
                         mean_speed=cat("mean_speed"), period=cat("period"),
                         reynolds=cat("reynolds"), cycle_map_slope=cat("cycle_map_slope"),
                         iterations=max(p.iterations for p in parts), status=cat("status"))


# --------------------------------------------------------------------------------------------
# Sign changes


def direction_of(net, atol: float = 0.0):
    """+1 (forward), -1 (backward) or 0 (|net| <= atol) for a net displacement or an array."""
    net = np.asarray(net, dtype=float)
    out = np.where(net > atol, 1, np.where(net < -atol, -1, 0))
    return int(out) if out.ndim == 0 else out


def sign_changes(y, atol: float = 0.0) -> np.ndarray:
    """Indices i with y[i] and y[i + 1] of strictly opposite sign (|y| <= atol counts as 0)."""
    d = direction_of(np.asarray(y, dtype=float), atol)
    d = np.atleast_1d(d)
    return np.flatnonzero(d[:-1] * d[1:] < 0)


def refine_sign_change(fn: Callable[[float], float], a: float, b: float, *, log: bool = True,
                       xtol: float = 1e-9, fa: float | None = None,
                       fb: float | None = None) -> float:
    """The zero of ``fn`` between ``a`` and ``b`` (where its sign differs), by Brent's method.

    Parameters
    ----------
    fn : callable
        Scalar function of a positive abscissa (a frequency, a mass).
    a, b : float
        Bracket; ``fn(a)`` and ``fn(b)`` must have opposite signs.
    log : bool
        Search in log(x) (abscissae spanning decades); then ``xtol`` is relative.
    xtol : float
        Tolerance on x (absolute), or on log x (i.e. relative) when ``log``.
    fa, fb : float, optional
        Known values at the ends (saves two evaluations).
    """
    if log:
        if a <= 0 or b <= 0:
            raise ValueError("refine_sign_change: log search needs a, b > 0")

        def g(u):
            return float(fn(math.exp(u)))

        lo, hi = math.log(a), math.log(b)
    else:

        def g(u):
            return float(fn(u))

        lo, hi = float(a), float(b)
    ga = g(lo) if fa is None else float(fa)
    gb = g(hi) if fb is None else float(fb)
    if ga == 0.0:
        return a
    if gb == 0.0:
        return b
    if ga * gb > 0:
        raise ValueError("refine_sign_change: fn(a) and fn(b) have the same sign")
    cache = {lo: ga, hi: gb}

    def cached(u):
        if u not in cache:
            cache[u] = g(u)
        return cache[u]

    root = optimize.brentq(cached, lo, hi, xtol=xtol, rtol=4 * np.finfo(float).eps)
    return math.exp(root) if log else root


# --------------------------------------------------------------------------------------------
# Direction map


@dataclass(frozen=True)
class Band:
    """Frequencies [low, high] (Hz) that move the swimmer one way (+1 forward, -1 backward).

    An edge next to a flip is the refined flip frequency; otherwise it is the outermost
    sampled frequency of the band (the end of the range, or the last frequency before one with
    no motion).
    """

    low: float
    high: float
    direction: int

    def __contains__(self, frequency) -> bool:
        return self.low <= frequency <= self.high


@dataclass(frozen=True)
class BestFrequency:
    """The fastest frequency in one direction: Hz, net displacement per cycle (m), m/s."""

    frequency: float
    net_displacement_per_cycle: float
    mean_speed: float

    def to_dict(self) -> dict:
        return dict(frequency=self.frequency,
                    net_displacement_per_cycle=self.net_displacement_per_cycle,
                    mean_speed=self.mean_speed)


@dataclass(frozen=True)
class DirectionMap:
    """Which way each drive frequency moves the swimmer, and how fast.

    Attributes
    ----------
    frequencies : ndarray, shape (F,)
        Sampled drive frequencies, Hz, increasing.
    net_displacement_per_cycle : ndarray, shape (F,)
        m per cycle at each frequency.
    mean_speed : ndarray, shape (F,)
        Net displacement per cycle times frequency, m/s.
    direction : ndarray of int, shape (F,)
        +1 forward, -1 backward, 0 no motion (|net| <= atol).
    flips : ndarray
        Frequencies (Hz) where the direction reverses, between samples of opposite direction;
        refined by root-finding when the map was built with ``refine``.
    bands : tuple of Band
        Maximal runs of samples moving the same way, in increasing frequency.
    best_forward, best_backward : BestFrequency or None
        Largest mean speed forward / backward (None if no frequency in range moves that way);
        refined between the neighbouring samples when the map was built with ``refine``.
    atol : float
        The no-motion threshold used, m.
    """

    frequencies: np.ndarray
    net_displacement_per_cycle: np.ndarray
    mean_speed: np.ndarray
    direction: np.ndarray
    flips: np.ndarray
    bands: tuple[Band, ...]
    best_forward: BestFrequency | None
    best_backward: BestFrequency | None
    atol: float

    @property
    def forward_bands(self) -> list[tuple[float, float]]:
        """(low, high) in Hz of every forward band."""
        return [(b.low, b.high) for b in self.bands if b.direction > 0]

    @property
    def backward_bands(self) -> list[tuple[float, float]]:
        """(low, high) in Hz of every backward band."""
        return [(b.low, b.high) for b in self.bands if b.direction < 0]

    def direction_at(self, frequency: float) -> int:
        """+1, -1 or 0: the band containing ``frequency`` (0 outside every band)."""
        for band in self.bands:
            if frequency in band:
                return band.direction
        return 0

    def best(self, direction: int) -> BestFrequency | None:
        """:attr:`best_forward` for direction > 0, :attr:`best_backward` for direction < 0."""
        if direction == 0:
            raise ValueError("direction must be +1 or -1")
        return self.best_forward if direction > 0 else self.best_backward

    def to_dict(self) -> dict:
        """JSON-friendly dict; ``best_forward``/``best_backward`` are frequencies or None."""

        def best(b, key):
            return None if b is None else getattr(b, key)

        return dict(
            frequencies=self.frequencies.tolist(),
            net_displacement_per_cycle=self.net_displacement_per_cycle.tolist(),
            mean_speed=self.mean_speed.tolist(),
            direction=[int(d) for d in self.direction],
            forward_bands=[list(b) for b in self.forward_bands],
            backward_bands=[list(b) for b in self.backward_bands],
            flip_frequencies=self.flips.tolist(),
            best_forward=best(self.best_forward, "frequency"),
            best_forward_mean_speed=best(self.best_forward, "mean_speed"),
            best_forward_net_displacement_per_cycle=best(self.best_forward,
                                                         "net_displacement_per_cycle"),
            best_backward=best(self.best_backward, "frequency"),
            best_backward_mean_speed=best(self.best_backward, "mean_speed"),
            best_backward_net_displacement_per_cycle=best(self.best_backward,
                                                          "net_displacement_per_cycle"),
            zero_tolerance=self.atol,
        )


def _secant_log(f0, f1, y0, y1):
    """Zero of the straight line through (log f0, y0), (log f1, y1)."""
    u0, u1 = math.log(f0), math.log(f1)
    return math.exp(u0 - y0 * (u1 - u0) / (y1 - y0))


def _refine_best(net_fn, f, mean, index, direction, xtol):
    """Maximise direction * mean speed in log f between the samples around ``index``.

    A best sample at an end of the range is kept as it is (the range bounds the answer).
    """
    best_f, best_v = float(f[index]), float(mean[index])
    if index == 0 or index == f.size - 1:
        return best_f, best_v
    lo, hi = f[index - 1], f[index + 1]
    cache = {}

    def objective(u):
        freq = math.exp(u)
        if u not in cache:
            cache[u] = float(net_fn(np.array([freq]))[0]) * freq
        return -direction * cache[u]

    res = optimize.minimize_scalar(objective, bounds=(math.log(lo), math.log(hi)),
                                   method="bounded", options=dict(xatol=xtol))
    candidate = -direction * float(res.fun)
    if direction * candidate > direction * best_v:
        return math.exp(float(res.x)), candidate
    return best_f, best_v


def direction_map_from_function(net_fn: Callable[[np.ndarray], np.ndarray], frequencies, *,
                                refine: bool = True, atol: float = 0.0,
                                xtol: float = 1e-9, best_xtol: float = 1e-3) -> DirectionMap:
    """Direction map of any net-displacement function of the drive frequency.

    Parameters
    ----------
    net_fn : callable
        Maps an array of frequencies (Hz) to net displacements per cycle (m), elementwise.
    frequencies : array_like
        Frequencies to sample, Hz (> 0); sorted and de-duplicated here.
    refine : bool
        Refine flips by Brent's method on the sign change (in log f, relative tolerance
        ``xtol``) and the best frequencies by bounded Brent maximisation of the mean speed
        between the neighbouring samples (in log f, tolerance ``best_xtol``; a best sample at
        an end of the range stays there, the answer being bounded by the range). Without it,
        flips are the zero of the straight line in log f between the samples, and the best
        frequencies are the best samples.
    atol : float
        |net| <= atol counts as no motion, m.

    Returns
    -------
    DirectionMap
    """
    f = np.unique(_check_frequencies(frequencies))
    net = np.asarray(net_fn(f), dtype=float).reshape(f.shape)
    if not np.all(np.isfinite(net)):
        raise ValueError("net displacement is not finite at some frequency")
    mean = net * f
    direction = np.atleast_1d(direction_of(net, atol))

    def scalar(freq):
        return float(np.asarray(net_fn(np.array([freq])), dtype=float).ravel()[0])

    changes = sign_changes(net, atol)
    flips = []
    for i in changes:
        if refine:
            flips.append(refine_sign_change(scalar, f[i], f[i + 1], log=True, xtol=xtol,
                                            fa=net[i], fb=net[i + 1]))
        else:
            flips.append(_secant_log(f[i], f[i + 1], net[i], net[i + 1]))
    flip_after = {int(i): flip for i, flip in zip(changes, flips, strict=True)}

    bands = []
    i = 0
    while i < f.size:
        if direction[i] == 0:
            i += 1
            continue
        j = i
        while j + 1 < f.size and direction[j + 1] == direction[i]:
            j += 1
        low = flip_after.get(i - 1, f[i])
        high = flip_after.get(j, f[j])
        bands.append(Band(float(low), float(high), int(direction[i])))
        i = j + 1

    best = {}
    for sign in (1, -1):
        moving = np.flatnonzero(direction == sign)
        if moving.size == 0:
            best[sign] = None
            continue
        index = int(moving[np.argmax(sign * mean[moving])])
        freq, speed = float(f[index]), float(mean[index])
        if refine:
            freq, speed = _refine_best(net_fn, f, mean, index, sign, best_xtol)
        best[sign] = BestFrequency(frequency=freq, net_displacement_per_cycle=speed / freq,
                                   mean_speed=speed)

    return DirectionMap(frequencies=f, net_displacement_per_cycle=net, mean_speed=mean,
                        direction=direction, flips=np.asarray(flips, dtype=float),
                        bands=tuple(bands), best_forward=best[1], best_backward=best[-1],
                        atol=float(atol))


def direction_map(model: Inchworm, gait_kwargs: Mapping | None, frequencies, *,
                  refine: bool = True, zero_tol: float = DEFAULT_ZERO_TOL,
                  rtol: float = DEFAULT_RTOL, zero_re: bool = False) -> DirectionMap:
    """Direction map of one swimmer over drive frequency (periodic orbits).

    Parameters
    ----------
    model : Inchworm
        Scalar parameters.
    gait_kwargs : mapping or None
        ``amplitude`` (m) and ``contraction_ratio`` of the :class:`ReciprocalGait`; None for the
        defaults (1 m, 1/5).
    frequencies : sequence of float
        Drive frequencies to sample, Hz.
    refine : bool
        Refine flips and best frequencies with extra orbits (see
        :func:`direction_map_from_function`).
    zero_tol : float
        |net| <= zero_tol * amplitude counts as no motion.
    rtol : float
        Target relative error of each orbit's net displacement (:func:`periodic_orbit`).
    zero_re : bool
        Map the zero-Reynolds limit (m1 -> 0, the motility map) instead.

    Returns
    -------
    DirectionMap

    Examples
    --------
    >>> from swimmer_sim.physics import Inchworm, preset
    >>> dmap = direction_map(Inchworm(preset("synovial"), m1=2.0**-8), None,
    ...                      np.geomspace(0.05, 5, 9))            # doctest: +SKIP
    >>> dmap.best_backward.frequency                                # doctest: +SKIP
    """
    amplitude = float((gait_kwargs or {}).get("amplitude", 1.0))

    def net_fn(freqs):
        return net_displacement(model, freqs, gait_kwargs, rtol=rtol, zero_re=zero_re)

    return direction_map_from_function(net_fn, frequencies, refine=refine,
                                       atol=zero_tol * amplitude)

