"""Periodic steady state of the inchworm and its net displacement per cycle.

The COM velocity obeys a scalar ODE whose right-hand side decreases in v, so the cycle map
P: v(0) -> v(T) is increasing with slope P' = exp(int dF/dv / M dt) in (0, 1): a contraction
with a unique fixed point, the periodic orbit (the paper, "The solution to eq. dynamics_com is
periodic"). It is found by Newton's method on P(v0) - v0 = 0 with P' from the variational
equation; each iteration costs one cycle. (Running cycles from rest instead converges like
P'^k, which at large mass is hundreds of cycles.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels
from .gait import ReciprocalGait
from .inchworm import Inchworm
from .integrator import (
    SegmentSolution,
    cycle_segment,
    error_floors,
    flatten_batch,
    integrate_segment,
)
from .reynolds import effective_reynolds

__all__ = ["integrate_cycles", "PeriodicOrbit", "periodic_orbit", "STATUS_OK"]

#: :attr:`PeriodicOrbit.status` of a converged orbit.
STATUS_OK = 0
_STATUS_TEXT = {1: "Newton shooting did not converge"}


def integrate_cycles(model: Inchworm, gait: ReciprocalGait, n_cycles: int, v0=0.0, *,
                     rtol=1e-10, dense=False) -> list[SegmentSolution]:
    """Integrate ``n_cycles`` whole cycles from COM velocity ``v0`` (from rest by default).

    Each cycle's displacement is measured from its own start, so the per-cycle net
    displacements are ``[s.com_displacement for s in result]``.
    """
    segment = cycle_segment(gait)
    out, v = [], v0
    for _ in range(int(n_cycles)):
        sol = integrate_segment(model, segment, v, 0.0, rtol=rtol, dense=dense)
        out.append(sol)
        v = sol.com_velocity
    return out


@dataclass
class PeriodicOrbit:
    """The periodic steady state (arrays shaped like the batch).

    Attributes
    ----------
    v0 : COM velocity at the cycle start (r = r' = 0), m/s.
    net_displacement_per_cycle : x(T) - x(0) on the orbit, m.
    mean_speed : net displacement per cycle times the drive frequency, m/s.
    period : s.
    reynolds : effective Reynolds number (:func:`effective_reynolds`).
    cycle_map_slope : P'(v0) in (0, 1); close to 1 means transients decay slowly.
    iterations : Newton iterations used (the largest over the batch).
    status : int array, :data:`STATUS_OK` (0) where the orbit converged; elsewhere the
        results are NaN and :meth:`messages` says why.
    """

    v0: np.ndarray
    net_displacement_per_cycle: np.ndarray
    mean_speed: np.ndarray
    period: np.ndarray
    reynolds: np.ndarray
    cycle_map_slope: np.ndarray
    iterations: int
    status: np.ndarray

    @property
    def converged(self) -> np.ndarray:
        """True where the orbit converged."""
        return np.asarray(self.status) == STATUS_OK

    def messages(self) -> np.ndarray:
        """Per point: None where converged, else why not (an object array like the batch)."""
        status = np.asarray(self.status)
        out = np.empty(status.shape, dtype=object)
        for index, code in np.ndenumerate(status):
            text = _STATUS_TEXT.get(int(code), f"status {code}")
            out[index] = None if code == STATUS_OK else text
        return out


def periodic_orbit(model: Inchworm, gait: ReciprocalGait, *, rtol=1e-11, v0_guess=0.0,
                   max_iter=50, on_failure: str = "raise") -> PeriodicOrbit:
    """Periodic steady state by Newton shooting on the cycle map.

    Parameters
    ----------
    model, gait : the swimmer and its gait; parameters may be arrays (one orbit per element).
    rtol : local error tolerance of each cycle's integration. The fixed point is iterated until
        the Newton correction is below ``1e-3 * rtol`` of the velocity error floor, or, after
        the first Newton step, until the residual v(T) - v(0) is at the integration's noise
        level (10 rtol times that floor); the first-order effect of the last correction is
        added to the reported displacement.
    v0_guess : starting COM velocity; 0 is the zero-Re value at the cycle start (r' = 0).
    on_failure : ``"raise"`` (a RuntimeError naming the first point that did not converge) or
        ``"nan"`` (NaN results there, with :attr:`PeriodicOrbit.status` saying so; one bad
        point of a sweep loses nothing else).

    Returns
    -------
    PeriodicOrbit
    """
    if not 0 < rtol < 1:
        raise ValueError(f"rtol must be in (0, 1), got {rtol}")
    if on_failure not in ("raise", "nan"):
        raise ValueError(f"on_failure must be 'raise' or 'nan', got {on_failure!r}")
    reynolds = effective_reynolds(model, gait)
    vfloor, xfloor = error_floors(model, gait)
    shape, dp, flat = flatten_batch(model, gait, v0_guess, reynolds, vfloor, xfloor)
    m1, mass_ratio, mu1, drag_ratio, period, amp, ratio, guess, ref, vff, xff = flat
    out = np.empty((4, m1.size))
    status = np.zeros(m1.size, dtype=int)
    worst = 0
    for i in range(m1.size):
        v0, net, slope, iterations, ok = _kernels.periodic(
            model.drag.kind, dp[i], mu1[i], drag_ratio[i] * mu1[i], m1[i],
            mass_ratio[i] * m1[i], period[i], amp[i], ratio[i], rtol, bool(ref[i] < 1.0),
            vff[i], xff[i], guess[i], max_iter)
        if not ok:
            if on_failure == "raise":
                raise RuntimeError(f"periodic_orbit: no convergence in {max_iter} Newton "
                                   f"iterations (m1 = {m1[i]} kg, period = {period[i]} s)")
            v0 = net = slope = np.nan
            status[i] = 1
        out[:, i] = v0, net, slope, iterations
        worst = max(worst, int(iterations))
    v0, net, slope, _ = out.reshape(4, *shape)
    period_b = np.broadcast_to(gait.period, shape).astype(float)
    return PeriodicOrbit(v0=v0, net_displacement_per_cycle=net, mean_speed=net / period_b,
                         period=period_b, reynolds=np.broadcast_to(reynolds, shape).copy(),
                         cycle_map_slope=slope, iterations=worst,
                         status=status.reshape(shape))
