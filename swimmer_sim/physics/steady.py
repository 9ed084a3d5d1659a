"""Periodic steady state of the inchworm and its net displacement per cycle.

The COM velocity obeys a scalar ODE whose right-hand side decreases in v, so the cycle map
P: v(0) -> v(T) is increasing with slope P' = exp(int dF/dv / M dt) in (0, 1): a contraction
with a unique fixed point, the periodic orbit (the paper, "The solution to eq. dynamics_com is
periodic"). :func:`periodic_orbit` solves for it as one periodic boundary-value problem,
collocated over the whole cycle (:mod:`._collocation`): about a thousand drag evaluations for
an orbit, where running cycles from rest converges like P'^k (hundreds of cycles at large
mass) and shooting integrates a cycle per Newton step. :func:`integrate_cycles` runs cycles
from a given start (transients).
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import numpy as np

from . import _collocation
from ._batch import flatten_batch
from .gait import ReciprocalGait
from .inchworm import Inchworm
from .integrator import SegmentSolution, cycle_segment, error_floors, integrate_segment

__all__ = ["integrate_cycles", "PeriodicOrbit", "periodic_orbit", "STATUS_OK"]

#: :attr:`PeriodicOrbit.status` of a converged orbit.
STATUS_OK = _collocation.STATUS_OK
_STATUS_TEXT = _collocation.STATUS_TEXT
#: Default target relative error of the net displacement per cycle.
DEFAULT_RTOL = 1e-9
#: Power laws with beta < 0.5 below this Re are collocated ``kinked`` (see
#: :func:`periodic_orbit`): with breakpoints at the body-velocity zeros, collocation Newton
#: converges there only linearly (measured: beta = 0.25 at Re 0.17 and 0.29 does not converge
#: in 50 iterations).
KINK_REYNOLDS = 0.5
#: The same for 0.5 <= beta < 1, whose kink is milder: with breakpoints collocation converges in
#: 10 to 20 iterations down to Re 0.13 and keeps the accuracy claim there (measured on 70 random
#: designs, beta 0.5 .. 0.9, Re 0.13 .. 0.5, against shooting at rtol 1e-13: 0.47 of it at
#: worst); at Re 0.09 (beta 0.5) it does not converge. Below both, ``kinked`` collocation
#: converges everywhere measured (2026-12-22: the 19 frozen orbits there within 0.021 of the
#: claim plus the reference's spread, 70 random designs, beta 0.25 .. 0.95, within 0.0076 of
#: it against shooting at rtol 1e-13).
KINK_REYNOLDS_MILD = 0.15
#: Tolerance of the shooting fallback, for an orbit collocation does not resolve (its own,
#: SDIRK local-error scale), per unit of ``rtol``: 1e-12 at the default rtol. Measured with the
#: shooting forced on every frozen orbit with Re <= 1e5 (the accuracy grid, the benchmark grid,
#: 200 random designs; 2026-12-22): within 0.64 of the accuracy claim; a hundredth of rtol
#: missed it by 5.8x (synovial_ha, Re 62, where |net| is 0.1 % of v0 T), a tenth by 4.1x.
SHOOTING_RTOL_PER_RTOL = 1e-3
#: ... and its floor, the tolerance of the frozen reference (below it SDIRK cycles cost
#: thousands of steps for nothing rounding lets through).
SHOOTING_RTOL_FLOOR = 1e-13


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
    iterations : Newton iterations used (the largest over the batch; collocation counts one
        per correction of the whole cycle).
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


def periodic_orbit(model: Inchworm, gait: ReciprocalGait, *, rtol=DEFAULT_RTOL,
                   v0_guess=None, on_failure: str = "raise") -> PeriodicOrbit:
    """Periodic steady state by collocation of the whole cycle (:mod:`._collocation`).

    Parameters
    ----------
    model, gait : the swimmer and its gait; parameters may be arrays (one orbit per element,
        each solved on its own: a batch gives the same numbers as single calls).
    rtol : target relative error of the net displacement per cycle, with a floor of
        ``1e-3 rtol`` times the amplitude: the mesh is refined until every piece's error
        estimate is within that. At the default, 1e-9, the net displacement agrees with the
        tight reference of ``test/data/orbit_reference.json`` to ``1e-9 |net| + 1e-11 A`` and
        changes by less than that when rtol is tightened 100x (``test/test_steady.py``).
    v0_guess : COM velocity (m/s) to start the collocation's Newton method from (a uniform
        motion); None starts from the zero-Re motion where Re < 1, else from rest (power laws
        with beta < 1: from the uniform motion whose cycle-mean drag vanishes). The result
        does not depend on it beyond 1e-12 relative. Shooting (see Notes) always starts from
        rest: its adaptive steps, and so its orbit to within the integration error, would
        depend on where it started.
    on_failure : ``"raise"`` (a RuntimeError naming the first point that did not converge) or
        ``"nan"`` (NaN results there, with :attr:`PeriodicOrbit.status` saying so; one bad
        point of a sweep loses nothing else).

    Returns
    -------
    PeriodicOrbit

    Notes
    -----
    Power laws with beta < 0.5 at Re < 0.5 and with 0.5 <= beta < 1 at Re < 0.15 cross a
    body's zero velocity, where the drag's slope is infinite, with the orbit nearly at rest
    there; they are collocated without breakpoints at those zeros, and where the drag is stiff
    Newton's step moves the drag, not the velocity (:func:`._collocation.solve_orbit`,
    ``kinked``); where one treatment does not converge, the other is tried. An orbit the
    collocation does not resolve is found by Newton shooting on the SDIRK cycle map instead
    (each stage a bracketed scalar root; tens of ms an orbit).
    """
    if not 0 < rtol < 1:
        raise ValueError(f"rtol must be in (0, 1), got {rtol}")
    if on_failure not in ("raise", "nan"):
        raise ValueError(f"on_failure must be 'raise' or 'nan', got {on_failure!r}")
    guess = 0.0 if v0_guess is None else v0_guess
    shape, dp, flat = flatten_batch(model, gait, guess)
    m1, mass_ratio, mu1, drag_ratio, period, amp, ratio, guess = flat
    kind = model.drag.kind
    setup = np.empty((m1.size, len(_collocation.SETUP_COLUMNS)))
    setup[:, 0], setup[:, 1] = mu1, drag_ratio * mu1
    setup[:, 2], setup[:, 3] = m1, mass_ratio * m1
    setup[:, 4], setup[:, 5], setup[:, 6], setup[:, 7] = period, amp, ratio, guess
    setup[:, 8:10] = _kink_treatment(kind, dp)
    out = np.empty((m1.size, len(_collocation.OUT_COLUMNS)))
    _collocation.solve_orbits(kind, dp, setup, v0_guess is not None, rtol, KINK_REYNOLDS,
                              KINK_REYNOLDS_MILD, 4, 50, 24, *_workspace(), out)
    rest = np.flatnonzero(out[:, 3] != STATUS_OK)
    if rest.size:
        # shooting, for the points collocation could not resolve
        def pick(value):
            return np.broadcast_to(value, shape).reshape(-1)[rest]

        vfloor, sfloor = error_floors(model.map_parameters(pick), gait.map_parameters(pick))
        part = np.empty((rest.size, 5))
        _collocation.shoot_orbits(
            kind, dp[rest], setup[rest, 0], setup[rest, 1], setup[rest, 2], setup[rest, 3],
            period[rest], amp[rest], ratio[rest], out[rest, 5] < 1.0,
            max(SHOOTING_RTOL_PER_RTOL * rtol, SHOOTING_RTOL_FLOOR),
            np.broadcast_to(vfloor, rest.shape).astype(float),
            np.broadcast_to(sfloor, rest.shape).astype(float), part)
        out[rest, :5] = part
    status = out[:, 3].astype(int)
    failed = status != STATUS_OK
    if failed.any():
        if on_failure == "raise":
            i = int(np.flatnonzero(failed)[0])
            raise RuntimeError(f"periodic_orbit: {_STATUS_TEXT[status[i]]} (m1 = {m1[i]} kg, "
                               f"period = {period[i]} s)")
        out[failed, :3] = np.nan
    v0, net, slope = (out[:, j].reshape(shape) for j in range(3))
    period_b = period.reshape(shape)
    return PeriodicOrbit(v0=v0, net_displacement_per_cycle=net, mean_speed=net / period_b,
                         period=period_b, reynolds=out[:, 5].reshape(shape),
                         cycle_map_slope=np.minimum(np.maximum(slope, 0.0), 1.0),
                         iterations=int(out[:, 4].max()), status=status.reshape(shape))


_SCRATCH = threading.local()


def _workspace():
    """This thread's collocation scratch arrays (allocated on first use)."""
    if not hasattr(_SCRATCH, "arrays"):
        _SCRATCH.arrays = _collocation.workspace()
    return _SCRATCH.arrays


def _kink_treatment(kind: int, dp: np.ndarray) -> np.ndarray:
    """:func:`._collocation.kink_substitution` per point (n x 2), once per distinct law."""
    if dp.shape[0] == 1 or (dp == dp[0]).all():
        return np.broadcast_to(_kink_of_law(kind, tuple(dp[0].tolist())), (dp.shape[0], 2))
    laws, inverse = np.unique(dp, axis=0, return_inverse=True)
    table = np.array([_kink_of_law(kind, tuple(law.tolist())) for law in laws]).reshape(-1, 2)
    return table[np.asarray(inverse).reshape(-1)]


@functools.lru_cache(maxsize=256)
def _kink_of_law(kind: int, law: tuple) -> tuple[float, float]:
    return _collocation.kink_substitution(kind, law)
