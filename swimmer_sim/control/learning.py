"""What measured cycles teach: per-swimmer measurements at the candidate frequencies.

Every cycle summary is a measurement (:class:`Measurements`, arrays of shape (N, F), NaN where
nothing was measured):

* ``step``: a cycle that followed one at the same frequency (the step per cycle on the orbit),
  and ``v0``, its end velocity;
* ``first``: the first cycle of a move from rest, and ``v1``, its end velocity;
* ``coast``: the glide from the end of the last cycle to rest after a stop, and the pair
  (end velocity, glide) as a sample of the glide C(v) (a function of the velocity only);
* ``d1``: the whole rest-to-rest displacement of a move of one cycle from rest (it repeats
  exactly: the physics does not depend on x).

:func:`disagrees` says when a measurement contradicts the model (then the planner distrusts
it); :func:`believe` is the cycle model the planner plans with: the model with measured values
in their place, or, once the model is distrusted, the measured values only;
:meth:`Measurements.rest_to_rest` are the measured one-cycle moves; :func:`trend` estimates
one-cycle moves at untried frequencies from the measured ones (piecewise linear in log f).

Units: m, m/s, Hz. ROS-free.
"""

from __future__ import annotations

import math

import numpy as np

from .settings import PlannerSettings
from .tables import CoastFunction, CycleModel

__all__ = ["KINDS", "Measurements", "disagrees", "believe", "trend"]

#: Measured quantities (arrays of shape (N, F) in :class:`Measurements`).
KINDS = ("step", "first", "coast", "v0", "v1", "d1")

# A glide sample replaces one whose velocity is within this fraction of its own.
_SAME_VELOCITY = 1e-3

#: Words for a log line about a disagreeing measurement.
WHAT = {"step": "net displacement per cycle", "first": "first cycle from rest",
        "coast": "glide after stopping"}


class Measurements:
    """Measured values of N swimmers at F candidate frequencies (NaN = not measured).

    Parameters
    ----------
    swimmers, candidates : int
    """

    def __init__(self, swimmers: int, candidates: int):
        self.values = {k: np.full((swimmers, candidates), np.nan) for k in KINDS}
        self.glides: list[list[tuple[float, float]]] = [[] for _ in range(swimmers)]

    def __getitem__(self, kind: str) -> np.ndarray:
        return self.values[kind]

    def record(self, kind: str, swimmer: int, index: int, value: float):
        self.values[kind][swimmer, index] = float(value)

    def add_glide(self, swimmer: int, velocity: float, glide: float):
        """A sample (velocity m/s, glide m) of the swimmer's glide C(v); replaces one at
        (almost) the same velocity."""
        pairs = [p for p in self.glides[swimmer]
                 if abs(p[0] - velocity) > _SAME_VELOCITY * abs(velocity)]
        pairs.append((float(velocity), float(glide)))
        self.glides[swimmer] = pairs

    def known(self) -> np.ndarray:
        """Shape (F,): frequencies where a step or a first cycle was measured for everyone."""
        v = self.values
        return np.all(np.isfinite(v["step"]) | np.isfinite(v["first"]), axis=0)

    def coast_functions(self, model_coasts) -> list:
        """Each swimmer's glide C(v) from its measured glides (the model's where none)."""
        out = []
        for pairs, model in zip(self.glides, model_coasts, strict=True):
            if pairs:
                vs, cs = zip(*pairs, strict=True)
                out.append(CoastFunction(vs, cs))
            else:
                out.append(model)
        return out

    def rest_to_rest(self, coasts) -> np.ndarray:
        """Measured one-cycle moves from rest to rest, shape (N, F), m (NaN: not known).

        A move of one cycle from rest where one was made (``d1``); else the first cycle
        measured plus the glide ``coasts[i]`` from its measured end velocity, where glides were
        measured from velocities at least that large on that side (the glide depends on v
        only, but extrapolated it can be off by its own size).
        """
        v = self.values
        out = np.full(v["d1"].shape, np.nan)
        for i, coast in enumerate(coasts):
            pairs = np.array(self.glides[i], dtype=float).reshape(-1, 2)
            reach_hi = max(pairs[pairs[:, 0] > 0, 0], default=0.0)
            reach_lo = min(pairs[pairs[:, 0] < 0, 0], default=0.0)
            v1 = v["v1"][i]
            inside = (np.isfinite(v1) & (v1 <= reach_hi) & (v1 >= reach_lo)
                      & bool(pairs.size))
            with np.errstate(invalid="ignore"):
                glided = np.where(inside, v["first"][i] + coast(np.where(inside, v1, 0.0)),
                                  np.nan)
            out[i] = np.where(np.isfinite(v["d1"][i]), v["d1"][i], glided)
        return out

    def by_frequency(self, kind: str, frequencies, swimmer: int = 0) -> dict[float, float]:
        """Measured values of one swimmer by frequency (Hz)."""
        arr = self.values[kind][swimmer]
        return {float(frequencies[i]): float(arr[i]) for i in np.flatnonzero(np.isfinite(arr))}

    def count(self) -> int:
        """Frequencies with a measured step or first cycle (for anyone)."""
        v = self.values
        return int(np.count_nonzero(np.any(np.isfinite(v["step"]) | np.isfinite(v["first"]),
                                           axis=0)))


def disagrees(value: float, model: float, settings: PlannerSettings) -> bool:
    """True when a measured value contradicts the model's (by more than both thresholds)."""
    diff = abs(value - model)
    return diff > settings.mismatch_threshold and diff > settings.mismatch_rel * abs(model)


def believe(model, meas: Measurements, trusted: bool, model_coasts, usable_base, periods,
            min_period: float, settings: PlannerSettings):
    """The believed cycle model and the usable candidates.

    Parameters
    ----------
    model : :class:`~.tables.TableStack` (the model on the candidate grid)
    meas : Measurements
    trusted : bool
        With a trusted model, measured values replace the model's at their frequencies; with a
        distrusted one only measured values count (NaN elsewhere) and a first cycle is
        estimated as the orbit's step less its glide (exact for linear drag).
    model_coasts : sequence of CoastFunction (the model's glides)
    usable_base : ndarray of bool, shape (F,) (the model's usable candidates)
    periods : ndarray, shape (F,), s
    min_period : float, s (cycles shorter than this are not used: commands landed late)

    Returns
    -------
    (CycleModel, usable)
        ``usable`` (F,): candidates whose cycle-map slope (model or measured, every swimmer)
        is at most ``settings.max_cycle_map_slope`` and whose period is >= ``min_period``.
    """
    v = meas.values
    slope = model.slope.copy()
    with np.errstate(invalid="ignore", divide="ignore"):
        from_v1 = v["v1"] / (1.0 - slope)
        both = np.isfinite(v["v0"]) & np.isfinite(v["v1"]) & (v["v0"] != 0)
        slope = np.where(both, np.clip(1.0 - v["v1"] / v["v0"], 0.0, 0.99), slope)
    v0 = np.where(np.isfinite(v["v0"]), v["v0"],
                  np.where(np.isfinite(v["v1"]), from_v1, model.start_velocity))
    if trusted:
        step = np.where(np.isfinite(v["step"]), v["step"], model.step)
        first = np.where(np.isfinite(v["first"]), v["first"], model.first_step)
        sens = np.where(np.isfinite(v["step"]) | np.isfinite(v["first"]), np.nan,
                        model.sensitivity)
        coasts = list(model_coasts)
    else:
        step, first = v["step"].copy(), v["first"].copy()
        sens = np.full(step.shape, np.nan)
        coasts = meas.coast_functions(model_coasts)
        glide = np.array([c(row) for c, row in zip(coasts, v0, strict=True)])
        first = np.where(np.isnan(first) & np.isfinite(step), step - glide, first)
    usable = (usable_base & np.all(slope <= settings.max_cycle_map_slope, axis=0)
              & (periods >= min_period))
    scale = 3.0 * model.amplitude[:, None] * model.frequency[None, :]
    return CycleModel(step, first, v0, sens, slope, coasts, scale), usable


def trend(frequencies, measured, candidates, scaled, near_decades: float):
    """One-cycle moves (m) at ``candidates`` estimated from the measured ones (``measured``,
    shape (F,), NaN where not measured; a projection on a direction for a fleet).

    Where two or more are measured: piecewise linear in log f through them, extrapolated with
    the slope of the nearest two (the measured trend, which holds where the model's shape does
    not: another fluid moves the flip, and the small steps near it, anywhere); an extrapolation
    past zero is "smaller than measured" (0), not a reversal. With fewer, ``scaled`` (the model
    scaled by what was measured). Returns the estimates and a mask of the candidates within
    ``near_decades`` of a measured frequency, where the estimate is trusted most.
    """
    measured = np.asarray(measured, dtype=float)
    have = np.flatnonzero(np.isfinite(measured))
    logf = np.log(np.asarray(frequencies, dtype=float))
    candidates = np.asarray(candidates, dtype=int)
    if have.size == 0:
        return np.asarray(scaled, dtype=float), np.zeros(candidates.size, dtype=bool)
    dist = np.min(np.abs(logf[candidates][:, None] - logf[have][None, :]), axis=1)
    near = dist <= near_decades * math.log(10.0)
    if have.size < 2:
        return np.asarray(scaled, dtype=float), near
    x, y = logf[have], measured[have]
    xq = logf[candidates]
    est = np.interp(xq, x, y)
    lo_slope = (y[1] - y[0]) / (x[1] - x[0])
    hi_slope = (y[-1] - y[-2]) / (x[-1] - x[-2])
    est = np.where(xq < x[0], y[0] + lo_slope * (xq - x[0]),
                   np.where(xq > x[-1], y[-1] + hi_slope * (xq - x[-1]), est))
    est = np.where(np.sign(est) != np.sign(np.interp(xq, x, y)), 0.0, est)
    return est, near
