"""Stiff, kink-safe integration of the COM equation (eq. dynamics_com), batch and incremental.

The state of one swimmer is its COM velocity v = x' and position x; with the shape r(t)
prescribed, ``M v' = F(t, v)`` with F decreasing in v. :func:`integrate_segment` integrates a
:class:`Segment` (part of a gait cycle, or a hold at r = 0) for one swimmer or a whole batch
(every parameter may be an array; each swimmer gets its own adaptive steps). The method and its
error control are described in :mod:`._kernels`; in short, an L-stable SDIRK of order 4 whose
stage equations are bracketed scalar roots, so it is stiff-capable at small mass and converges
at the infinite-slope kink of power laws with beta < 1.

Error control: the unknowns are the departures of v and x from a reference motion (the zero-Re
motion where the effective Reynolds number Re < 1, the uniform motion at the start velocity
otherwise), and their local errors are held below ``rtol`` times their own size plus a floor
(:func:`error_floors`) that shrinks with the size of the departure, which is O(Re) at small Re
and O(1/Re) at large Re. The relative accuracy of the net displacement per cycle is shown by
the convergence tests in ``test/test_steady.py``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from ._batch import flatten_batch
from .gait import ReciprocalGait
from .inchworm import Inchworm
from .motility import zero_re_net_displacement
from .reynolds import effective_reynolds

__all__ = ["Segment", "SegmentSolution", "integrate_segment", "cycle_segment", "hold_segment",
           "hermite_interpolate", "error_floors", "error_floor_factor"]


_NO_GRID = np.empty(0)


@dataclass(frozen=True)
class Segment:
    """A stretch of prescribed shape motion, phases [p0, p1] of a gait cycle, or a hold.

    Attributes
    ----------
    gait : ReciprocalGait or None
        The cycle's gait; None for a hold at r = r' = 0 (drive frequency 0).
    duration : float or array
        Physical length of phase 0 -> 1 in s: the period for a gait, the hold time for a hold.
    p0, p1 : float
        Phase interval, 0 <= p0 < p1 <= 1.
    """

    gait: ReciprocalGait | None
    duration: np.ndarray | float
    p0: float = 0.0
    p1: float = 1.0

    def __post_init__(self):
        if not 0.0 <= self.p0 < self.p1 <= 1.0:
            raise ValueError(f"need 0 <= p0 < p1 <= 1, got p0={self.p0}, p1={self.p1}")
        duration = np.asarray(self.duration, dtype=float)
        if not np.all(np.isfinite(duration)) or np.any(duration <= 0):
            raise ValueError(f"duration must be finite and > 0, got {self.duration!r}")


def cycle_segment(gait: ReciprocalGait, p0: float = 0.0, p1: float = 1.0) -> Segment:
    """Phases [p0, p1] of one gait cycle (the whole cycle by default)."""
    return Segment(gait, gait.period, p0, p1)


def hold_segment(duration) -> Segment:
    """Shape held at r = 0 for ``duration`` s (drive frequency 0): the swimmer coasts."""
    return Segment(None, duration)


@dataclass
class SegmentSolution:
    """Result of :func:`integrate_segment`; arrays shaped like the batch.

    ``dense`` (when asked for) holds, per swimmer, a table of rows (phase, v, x, v') at every
    accepted step, for :func:`hermite_interpolate`; for a single swimmer it is the table itself.
    """

    com_velocity: np.ndarray
    com_displacement: np.ndarray
    velocity_sensitivity: np.ndarray | None
    displacement_sensitivity: np.ndarray | None
    n_steps: np.ndarray
    n_rejected: np.ndarray
    dense: object = None


def error_floor_factor(reynolds):
    """max(1e-6, min(1, Re, 1/Re)): the relative size of the departures from the reference motion.

    Below 1e-6 the departure's contribution to the position is itself below 1e-6 A and needs no
    finer absolute resolution than 1e-6 rtol A.
    """
    reynolds = np.asarray(reynolds, dtype=float)
    with np.errstate(divide="ignore"):
        return np.maximum(1e-6, np.minimum(1.0, np.minimum(reynolds, 1.0 / reynolds)))


def error_floors(model: Inchworm, gait: ReciprocalGait):
    """Absolute error floors (m/s, m) for the velocity and position departures of a cycle.

    The velocity floor is ``error_floor_factor(Re) A / T``. The position floor is
    ``error_floor_factor(Re) A``; where Re < 1 it is raised to the zero-Re net displacement per
    cycle when that is larger (a Carreau-Yasuda fluid): the departure from the zero-Re motion
    then only has to be resolved relative to the net displacement it corrects, not relative to
    its own O(Re) size, and the velocity floor to that over the period.
    """
    reynolds = effective_reynolds(model, gait)
    factor = error_floor_factor(reynolds)
    vfloor = factor * gait.amplitude / gait.period
    xfloor = factor * gait.amplitude
    if not model.drag.homogeneous and np.any(reynolds < 1):
        zero_re_net = np.abs(zero_re_net_displacement(model, gait, rtol=1e-6))
        xfloor = np.where(reynolds < 1, np.maximum(xfloor, np.minimum(gait.amplitude, zero_re_net)),
                          xfloor)
        # A velocity error e shifts the position by at most e T over a cycle.
        vfloor = np.maximum(vfloor, xfloor / gait.period)
    return vfloor, xfloor


def integrate_segment(model: Inchworm, segment: Segment, v0=0.0, x0=0.0, *, rtol=1e-10,
                      sensitivity=False, dense=False) -> SegmentSolution:
    """Integrate eq. dynamics_com over a :class:`Segment`, for one swimmer or a batch.

    Parameters
    ----------
    model : Inchworm
    segment : Segment
    v0, x0 : array_like
        COM velocity (m/s) and position (m) at the segment start.
    rtol : float
        Local error tolerance (see the module docstring).
    sensitivity : bool
        Also return dv/dv0 and dx/dv0 at the end (the cycle map's derivative).
    dense : bool
        Keep every accepted step for interpolation.
    """
    if not 0 < rtol < 1:
        raise ValueError(f"rtol must be in (0, 1), got {rtol}")
    gait = segment.gait
    if gait is not None:
        reynolds = effective_reynolds(model, gait)
        vfloor, xfloor = error_floors(model, gait)
    else:
        reynolds, vfloor, xfloor = np.inf, 1.0, 1.0
    shape, dp, flat = flatten_batch(model, gait, segment.duration, v0, x0, vfloor, xfloor,
                                    reynolds)
    m1, mass_ratio, mu1, drag_ratio, _, amp, ratio, duration, v0f, x0f, vff, xff, ref = flat
    mode = _kernels.MODE_GAIT if gait is not None else _kernels.MODE_HOLD
    n = v0f.size
    out = np.empty((6, n))
    tables = []
    for i in range(n):
        v, x, dv, dx, ns, nr, table = _kernels.integrate(
            model.drag.kind, dp[i], mu1[i], drag_ratio[i] * mu1[i], m1[i],
            mass_ratio[i] * m1[i], mode, duration[i], amp[i], ratio[i], segment.p0, segment.p1,
            v0f[i], x0f[i], rtol, vff[i], xff[i], amp[i], bool(ref[i] < 1.0), sensitivity,
            dense, _NO_GRID)
        out[:, i] = v, x, dv, dx, ns, nr
        tables.append(table)
    out = out.reshape(6, *shape)
    dense_out = None
    if dense:
        dense_out = tables[0] if shape == () else np.array(tables, dtype=object).reshape(shape)
    return SegmentSolution(
        com_velocity=out[0], com_displacement=out[1],
        velocity_sensitivity=out[2] if sensitivity else None,
        displacement_sensitivity=out[3] if sensitivity else None,
        n_steps=out[4].astype(int), n_rejected=out[5].astype(int), dense=dense_out)


def hermite_interpolate(table: np.ndarray, duration: float, phase):
    """COM velocity and position at ``phase`` from a dense table of one swimmer.

    Velocity: cubic Hermite on (v, v'); position: quintic Hermite on (x, v, v'). Between steps
    of size h the errors are O(h^4) and O(h^6).
    """
    phase = np.asarray(phase, dtype=float)
    p, v, x, a = table.T
    idx = np.clip(np.searchsorted(p, phase, side="right") - 1, 0, len(p) - 2)
    h = (p[idx + 1] - p[idx]) * duration
    s = (phase - p[idx]) * duration / h
    v0, v1, a0, a1 = v[idx], v[idx + 1], a[idx] * h, a[idx + 1] * h
    x0, x1 = x[idx], x[idx + 1]
    s2, s3 = s * s, s * s * s
    vel = ((2 * s3 - 3 * s2 + 1) * v0 + (s3 - 2 * s2 + s) * a0 + (-2 * s3 + 3 * s2) * v1
           + (s3 - s2) * a1)
    # Quintic Hermite basis for x with x' = v (scaled by h) and x'' = v' (scaled by h^2).
    s4, s5 = s3 * s, s3 * s2
    h00 = 1 - 10 * s3 + 15 * s4 - 6 * s5
    h10 = s - 6 * s3 + 8 * s4 - 3 * s5
    h20 = 0.5 * (s2 - 3 * s3 + 3 * s4 - s5)
    h01 = 10 * s3 - 15 * s4 + 6 * s5
    h11 = -4 * s3 + 7 * s4 - 3 * s5
    h21 = 0.5 * (s3 - 2 * s4 + s5)
    pos = (h00 * x0 + h10 * v0 * h + h20 * a0 * h + h01 * x1 + h11 * v1 * h + h21 * a1 * h)
    return vel, pos
