"""Per-swimmer step tables over drive frequency, and the cycle model built on them.

:class:`FrequencyTable` is what a swimmer's physics predicts at each drive frequency (the
direction map and the transients around it), computed by :mod:`.maps`. :class:`CoastFunction`
is the glide C(v) with the drive stopped, a function of the velocity only. :class:`CycleModel`
is what the planner believes about N swimmers at its candidate frequencies (arrays of shape
(N, F)), the model's values with measured ones in their place (:mod:`.learning`): how far a
cycle at frequency f moves swimmer i when it starts with COM velocity v, and with which
velocity it ends.

Units: frequencies in Hz, displacements in m, velocities in m/s, sensitivities dx/dv in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["FrequencyTable", "CoastFunction", "CycleModel", "TableStack", "log_interp"]


def log_interp(x, y, xq):
    """Shape-preserving (PCHIP) interpolation of y(x) in log x; constant beyond the ends."""
    from scipy.interpolate import PchipInterpolator

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    lx, lq = np.log(x), np.log(np.clip(xq, x[0], x[-1]))
    if x.size == 1:
        return np.full(np.shape(xq), float(y[0]))
    if x.size == 2:
        return np.interp(lq, lx, y)
    return PchipInterpolator(lx, y, extrapolate=False)(lq)


@dataclass(frozen=True)
class FrequencyTable:
    """What one swimmer's model predicts at each drive frequency (arrays over frequency).

    Attributes
    ----------
    frequency : ndarray, shape (F,)
        Drive frequencies, Hz, strictly increasing, > 0.
    step : ndarray, shape (F,)
        Net displacement per cycle on the periodic orbit, m (the direction map).
    first_step : ndarray, shape (F,)
        Displacement of the first cycle started from rest, m (default: ``step``).
    coast : ndarray, shape (F,)
        Displacement from the end of a cycle on the orbit until the swimmer is at rest with the
        drive stopped, m (default: 0). With ``start_velocity`` it samples the coast function
        C(v), which depends on the velocity only.
    slope : ndarray, shape (F,)
        Cycle-map slope dv(T)/dv(0) on the orbit, in [0, 1) (default: 0).
    start_velocity : ndarray, shape (F,)
        COM velocity at the cycle boundaries of the orbit, m/s (default: 0, unknown).
    sensitivity : ndarray, shape (F,)
        dx(T)/dv(0) on the orbit, s (default: NaN, unknown).
    atol : float
        Net displacements per cycle up to this are no motion, m.
    amplitude : float
        Stroke length of the gait, m (sets the stroke speed scale amplitude * frequency).
    best_forward, best_backward : float or None
        The direction map's fastest forward / backward frequency (largest mean speed), Hz.
    flips : tuple of float
        Frequencies where the step changes sign, Hz (refined).
    label : str
        What the table describes (fluid, mass), for the log.
    """

    frequency: np.ndarray
    step: np.ndarray
    first_step: np.ndarray | None = None
    coast: np.ndarray | None = None
    slope: np.ndarray | None = None
    start_velocity: np.ndarray | None = None
    sensitivity: np.ndarray | None = None
    atol: float = 0.0
    amplitude: float = 1.0
    best_forward: float | None = None
    best_backward: float | None = None
    flips: tuple[float, ...] = ()
    label: str = ""

    def __post_init__(self):
        f = np.asarray(self.frequency, dtype=float).reshape(-1)
        if f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ValueError("frequency must be a non-empty array of finite frequencies > 0 Hz")
        if np.any(np.diff(f) <= 0):
            raise ValueError("frequency must be strictly increasing")
        object.__setattr__(self, "frequency", f)

        def column(value, default, finite=True):
            arr = np.broadcast_to(np.asarray(default if value is None else value, dtype=float),
                                  f.shape).copy()
            if finite and not np.all(np.isfinite(arr)):
                raise ValueError("table values must be finite")
            return arr

        step = column(self.step, 0.0)
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "first_step", column(self.first_step, step))
        object.__setattr__(self, "coast", column(self.coast, 0.0))
        object.__setattr__(self, "slope", column(self.slope, 0.0))
        object.__setattr__(self, "start_velocity", column(self.start_velocity, 0.0))
        object.__setattr__(self, "sensitivity", column(self.sensitivity, np.nan, finite=False))
        object.__setattr__(self, "flips", tuple(float(x) for x in self.flips))
        if not (math.isfinite(self.atol) and self.atol >= 0):
            raise ValueError(f"atol must be finite and >= 0, got {self.atol!r}")
        if not (math.isfinite(self.amplitude) and self.amplitude > 0):
            raise ValueError(f"amplitude must be finite and > 0, got {self.amplitude!r}")

    @classmethod
    def from_direction_map(cls, dmap, *, label: str = "", amplitude: float = 1.0,
                           **columns) -> FrequencyTable:
        """The table of a :class:`~swimmer_sim.physics.atlas.DirectionMap` (its samples).

        ``columns`` (first_step, coast, slope, start_velocity, sensitivity), when given, are
        per sample of the map.
        """
        best_f = dmap.best_forward.frequency if dmap.best_forward is not None else None
        best_b = dmap.best_backward.frequency if dmap.best_backward is not None else None
        return cls(dmap.frequencies, dmap.net_displacement_per_cycle, atol=float(dmap.atol),
                   amplitude=amplitude, best_forward=best_f, best_backward=best_b,
                   flips=tuple(dmap.flips), label=label, **columns)

    @property
    def mean_speed(self) -> np.ndarray:
        """Net displacement per cycle times frequency, m/s."""
        return self.step * self.frequency

    @property
    def rest_to_rest(self) -> np.ndarray:
        """One cycle from rest, then the glide to rest, m per frequency.

        The first cycle, plus the glide from its end velocity v0 (1 - slope) (the cycle map
        linearised at the orbit; exact for linear drag).
        """
        coast = CoastFunction(self.start_velocity, self.coast)
        return self.first_step + coast(self.start_velocity * (1.0 - self.slope))

    def interpolate(self, frequencies) -> FrequencyTable:
        """The table at other frequencies (PCHIP in log f; constant beyond the ends)."""
        fq = np.asarray(frequencies, dtype=float).reshape(-1)
        f = self.frequency
        sens = self.sensitivity
        sens_q = (log_interp(f, sens, fq) if np.all(np.isfinite(sens))
                  else np.full(fq.shape, np.nan))
        return FrequencyTable(
            fq, log_interp(f, self.step, fq), log_interp(f, self.first_step, fq),
            log_interp(f, self.coast, fq), np.interp(np.log(fq), np.log(f), self.slope),
            log_interp(f, self.start_velocity, fq), sens_q, atol=self.atol,
            amplitude=self.amplitude, best_forward=self.best_forward,
            best_backward=self.best_backward, flips=self.flips, label=self.label)


class CoastFunction:
    """C(v): the glide distance (m) from velocity v (m/s) with the drive stopped, from samples.

    Piecewise linear through (0, 0) and the samples; beyond the outermost sample on each side it
    stays proportional to v (the ratio of that sample). Non-finite and zero-velocity samples are
    ignored; of samples at equal velocities the first counts.
    """

    def __init__(self, velocities, coasts):
        v = np.asarray(velocities, dtype=float).reshape(-1)
        c = np.asarray(coasts, dtype=float).reshape(-1)
        ok = np.isfinite(v) & np.isfinite(c) & (v != 0)
        v, c = v[ok], c[ok]
        order = np.argsort(v, kind="stable")
        v, c = v[order], c[order]
        keep = np.concatenate([[True], np.diff(v) > 0]) if v.size else np.zeros(0, bool)
        v, c = np.concatenate([v[keep], [0.0]]), np.concatenate([c[keep], [0.0]])
        order = np.argsort(v, kind="stable")
        self._v, self._c = v[order], c[order]
        self._lo = self._c[0] / self._v[0] if self._v[0] < 0 else 0.0
        self._hi = self._c[-1] / self._v[-1] if self._v[-1] > 0 else 0.0

    def __call__(self, q):
        q = np.asarray(q, dtype=float)
        inner = np.interp(q, self._v, self._c)
        return np.where(q > self._v[-1], self._hi * q,
                        np.where(q < self._v[0], self._lo * q, inner))


class CycleModel:
    """Believed per-cycle model of N swimmers at F candidate frequencies (NaN = unknown).

    Parameters
    ----------
    step, first, v0, sens, slope : array_like, shape (N, F)
        Net displacement per cycle on the orbit (m), first cycle from rest (m), the orbit's
        boundary velocity (m/s), its dx(T)/dv(0) (s) and its cycle-map slope dv(T)/dv(0).
    coasts : sequence of N :class:`CoastFunction`
        Each swimmer's glide C(v).
    speed_scale : array_like, shape (N, F)
        The stroke speed scale 3 A f, m/s.

    Velocities passed to :meth:`disp`, :meth:`v_end` and :meth:`coast` have the swimmer axis
    first: shape (N, ...), broadcasting with the candidate indices' shape.
    """

    def __init__(self, step, first, v0, sens, slope, coasts: Sequence[CoastFunction],
                 speed_scale):
        self.step = np.atleast_2d(np.asarray(step, dtype=float))
        self.first = np.atleast_2d(np.asarray(first, dtype=float))
        self.v0 = np.atleast_2d(np.asarray(v0, dtype=float))
        self.sens = np.atleast_2d(np.asarray(sens, dtype=float))
        self.slope = np.atleast_2d(np.asarray(slope, dtype=float))
        self.coasts = tuple(coasts)
        self.speed_scale = np.atleast_2d(np.asarray(speed_scale, dtype=float))
        if len(self.coasts) != self.step.shape[0]:
            raise ValueError("one coast function per swimmer")

    @property
    def swimmers(self) -> int:
        return self.step.shape[0]

    def rows(self, swimmers) -> CycleModel:
        """The model of some of the swimmers (indices, in order)."""
        rows = np.asarray(swimmers, dtype=int).reshape(-1)
        return CycleModel(self.step[rows], self.first[rows], self.v0[rows], self.sens[rows],
                          self.slope[rows], [self.coasts[i] for i in rows],
                          self.speed_scale[rows])

    def _columns(self, j):
        j = np.asarray(j)
        return tuple(a[:, j] for a in (self.first, self.step, self.v0, self.sens, self.slope,
                                       self.speed_scale))

    @staticmethod
    def _velocity(v, shape):
        """``v`` (N, ...) broadcast against the column shape (N,) + index shape."""
        v = np.asarray(v, dtype=float)
        while v.ndim < len(shape):
            v = v[..., None]
        return v

    def coast(self, v) -> np.ndarray:
        """Each swimmer's glide from velocity v (shape (N, ...)), m."""
        v = np.asarray(v, dtype=float)
        out = np.empty(v.shape)
        for i, fn in enumerate(self.coasts):
            out[i] = fn(v[i])
        return out

    def rest(self, x, v) -> np.ndarray:
        """Rest positions x + C(v) (shape (N, ...)), m."""
        return np.asarray(x, dtype=float) + self.coast(v)

    def v_end(self, j, v) -> np.ndarray:
        """COM velocity at the end of a cycle at candidates j started with v (the cycle map,
        linearised at the orbit), m/s; shape (N,) + broadcast(j, v[0])."""
        v0, slope = self.v0[:, np.asarray(j)], self.slope[:, np.asarray(j)]
        v = self._velocity(v, v0.shape)
        return v0 + slope * (v - v0)

    def disp(self, j, v) -> np.ndarray:
        """Displacement (m) of a cycle at candidate(s) j started with COM velocity v (m/s).

        Between rest (v = 0: ``first``) and the orbit's boundary velocity v0 (``step``): the
        quadratic through both with the orbit's dx/dv0 (linear when that is unknown). Beyond
        v0 the excess velocity either glides off within the cycle, s + C(v) - C(v_end), which
        holds when it is large compared with the stroke speeds (slow strokes), or adds
        dx/dv0 (v - v0), which holds when it is small; the two are blended by
        rho^2 / (1 + rho^2), rho = |v - v0| / (3 A f). A start velocity against v0 glides:
        first + C(v). Shape (N,) + broadcast(j, v[0]).
        """
        r, s, v0, d, _, scale = self._columns(j)
        v = self._velocity(v, r.shape)
        shape = np.broadcast_shapes(r.shape, v.shape)
        r, s, v0, d, scale = (np.broadcast_to(a, shape) for a in (r, s, v0, d, scale))
        v = np.broadcast_to(v, shape)
        zero = v0 == 0
        safe = np.where(zero, 1.0, v0)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            u = np.where(zero, np.where(v == 0, 0.0, np.inf), v / safe)
            lin = r + (s - r) * np.clip(u, 0.0, 1.0)
            a = (r - s + d * v0) / safe**2
            quad = s + d * (v - v0) + a * (v - v0) ** 2
            mid = np.where(np.isfinite(d), quad, lin)
            cv = self.coast(v)
            low = r + cv
            glide = s + cv - self.coast(self.v_end(j, v))
            rho2 = ((v - v0) / scale) ** 2
            w = rho2 / (1.0 + rho2)
            high = np.where(np.isfinite(d), w * glide + (1.0 - w) * (s + d * (v - v0)), glide)
            return np.where(u <= 0, low, np.where(u >= 1, high, mid))


@dataclass(frozen=True)
class TableStack:
    """The tables of N swimmers resampled onto one grid of candidate frequencies.

    Attributes
    ----------
    frequency : ndarray, shape (F,)
        Candidate frequencies, Hz.
    step, first_step, coast, slope, start_velocity, sensitivity : ndarray, shape (N, F)
        The :class:`FrequencyTable` columns of each swimmer at the candidates.
    rest_to_rest : ndarray, shape (N, F)
        The model's one-cycle moves from rest to rest, m.
    amplitude : ndarray, shape (N,)
        Stroke lengths, m.
    coasts : tuple of CoastFunction
        Each swimmer's glide C(v), from its table's samples.
    tables : tuple of FrequencyTable
        The tables resampled (labels, flips, best frequencies).
    """

    frequency: np.ndarray
    step: np.ndarray
    first_step: np.ndarray
    coast: np.ndarray
    slope: np.ndarray
    start_velocity: np.ndarray
    sensitivity: np.ndarray
    rest_to_rest: np.ndarray
    amplitude: np.ndarray
    coasts: tuple
    tables: tuple

    @classmethod
    def from_tables(cls, tables: Sequence[FrequencyTable], frequencies) -> TableStack:
        """Each table interpolated at ``frequencies`` (see :meth:`FrequencyTable.interpolate`)."""
        at = [t.interpolate(frequencies) for t in tables]

        def stack(name):
            return np.array([getattr(t, name) for t in at])

        return cls(np.asarray(at[0].frequency), stack("step"), stack("first_step"),
                   stack("coast"), stack("slope"), stack("start_velocity"),
                   stack("sensitivity"),
                   np.array([t.first_step + CoastFunction(s.start_velocity, s.coast)(
                       t.start_velocity * (1.0 - t.slope)) for t, s in zip(at, tables,
                                                                            strict=True)]),
                   np.array([t.amplitude for t in tables]),
                   tuple(CoastFunction(t.start_velocity, t.coast) for t in tables), tuple(at))

    @property
    def swimmers(self) -> int:
        return self.step.shape[0]

    def cycle_model(self) -> CycleModel:
        """The model's own cycle model (nothing measured)."""
        return CycleModel(self.step, self.first_step, self.start_velocity, self.sensitivity,
                          self.slope, self.coasts,
                          3.0 * self.amplitude[:, None] * self.frequency[None, :])
