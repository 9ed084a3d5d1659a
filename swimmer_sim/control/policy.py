"""Choosing the next drive frequency for the fleet's vector of remaining displacements.

N swimmers share one frequency, so a decision moves the whole vector of rest positions. At a
cycle boundary the planner knows (predicts) the state at the end of the cycle in progress and
chooses the frequency of the cycle after it (:func:`choose`): a two-cycle look-ahead over all
candidate frequencies that minimises the estimated time until every rest position is within
``aim`` of its goal, with

* the believed cycle model of each swimmer (first cycle from rest, steady step, the blend in
  between, the glide after a stop: :class:`~.tables.CycleModel`);
* what remains after the two cycles costed by :class:`TimeToGo`: the least time to cover a
  remainder vector e with steady cycles, min sum_f t_f subject to sum_f t_f u_f = e, t_f >= 0
  (u_f = d(f) f, the mean velocity vectors): a linear program whose value is the gauge of the
  convex hull of {0} and the u_f, i.e. max over the hull's facets of n . e / b, infinite outside
  the positive cone (plus half the period of the frequencies of that facet). For N = 1 it is
  |e| over the fastest mean speed that way, plus half its period.

Besides the plan: a cycle must make progress (a lower time to go, or a shorter remainder), a
plan may not put a swimmer's rest position beyond its goal by more than the landing band until
a measured cycle has moved that swimmer back (:func:`choose`'s ``guard``), and the frequency in
force is kept unless another is clearly better (no dithering).

When the model is distrusted and no measured frequency helps, :func:`next_probe` picks a
frequency to try, :func:`scout` picks one-cycle moves that measure step sizes for the final
approach while there is room. Both work on the projection of the problem on a direction (the
part of the remaining vector that the measured moves cannot produce): there every swimmer's
steps become one scalar map p(f) = u . d(f), and the one-swimmer rules apply to it (for N = 1,
u is the sign of the distance and p is the direction map itself).

ROS-free; lengths in m, times in s, frequencies in Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .learning import trend
from .settings import PlannerSettings

__all__ = ["BIG", "Choice", "TimeToGo", "choose", "next_probe", "scout", "deeper_in_band",
           "projected_flips"]

#: Cost of "cannot get there", s.
BIG = 1e12
# Rows per block in TimeToGo's facet products.
_CHUNK = 256
# Velocity vectors span the dimensions of their singular values above this times the largest
# (solver noise, ~1e-12 relative, does not make a mirrored pair two-dimensional).
_RANK_RTOL = 1e-6


@dataclass(frozen=True)
class Choice:
    """A chosen candidate: its index, the predicted time (s) to bring every rest position
    within aim, and whether the two-cycle plan itself lands there (no estimate needed)."""

    index: int
    cost: float
    lands: bool


class TimeToGo:
    """Least time (s) to move the fleet by a vector e with steady cycles (a linear program).

    Parameters
    ----------
    velocities : array_like, shape (K, N)
        Mean velocity vectors u_k (m/s) of the usable cycles (a step over its duration).
    periods : array_like, shape (K,)
        The duration of each (s), for the "half a period" added to an estimate.
    perpendicular : float
        When the u_k span a subspace only, a remainder off it by at most this (m, each
        component) is costed by its projection; a larger one is unreachable (infinite).

    ``ttg(e)`` for e of shape (N, ...) returns (time, period) of shape (...): the least time
    (inf outside the positive cone of the u_k) and the mean period of the cycles of the best
    mixture (the vertices of the hull facet the remainder points through).
    """

    def __init__(self, velocities, periods, perpendicular: float = 0.0):
        u = np.asarray(velocities, dtype=float)
        if u.ndim != 2:
            raise ValueError(f"velocities must have shape (K, N), got {u.shape}")
        self.n = u.shape[1]
        self.periods = np.asarray(periods, dtype=float).reshape(-1)
        self.perpendicular = float(perpendicular)
        self._mode = "none"
        if u.shape[0] == 0:
            return
        _, sv, vt = np.linalg.svd(u, full_matrices=False)
        rank = (int(np.count_nonzero(sv > _RANK_RTOL * sv[0])) if sv.size and sv[0] > 0
                else 0)
        if rank == 0:
            return
        self._basis = vt[:rank].T                        # (N, r)
        y = u @ self._basis                              # (K, r)
        if rank == 1:
            y = y[:, 0]
            self._mode = "line"
            up, down = y > 0, y < 0
            self._hi = self._lo = None
            if np.any(up):
                k = int(np.flatnonzero(up)[np.argmax(y[up])])
                self._hi = (float(y[k]), float(self.periods[k]))
            if np.any(down):
                k = int(np.flatnonzero(down)[np.argmin(y[down])])
                self._lo = (float(y[k]), float(self.periods[k]))
            return
        points = np.vstack([np.zeros(rank), y])
        try:
            hull = ConvexHull(points)
        except QhullError:
            hull = ConvexHull(points, qhull_options="QJ")
        eq = hull.equations
        normals, offsets = eq[:, :-1], -eq[:, -1]
        scale = float(np.max(np.linalg.norm(y, axis=1)))
        through = offsets <= 1e-9 * scale
        self._mode = "hull"
        self._cone_normals = normals[through]            # facets through the origin
        self._normals = normals[~through]
        self._offsets = offsets[~through]
        self._scaled_normals_t = np.ascontiguousarray((self._normals
                                                       / self._offsets[:, None]).T)
        periods_k = np.concatenate([[np.nan], self.periods])
        with np.errstate(invalid="ignore"):
            simplex_periods = periods_k[hull.simplices[~through]]
        self._facet_period = np.nanmean(np.where(np.isfinite(simplex_periods),
                                                 simplex_periods, np.nan), axis=1)

    def _facet_max(self, y):
        """max over facets of n . y / b, and the facet, for every column of y (r, E); in
        chunks of rows that stay in the cache (several times faster than one big product)."""
        yt = np.ascontiguousarray(y.T)
        count = yt.shape[0]
        best = np.empty(count)
        which = np.empty(count, dtype=np.intp)
        for a in range(0, count, _CHUNK):
            ratio = yt[a:a + _CHUNK] @ self._scaled_normals_t
            k = ratio.argmax(axis=1)
            which[a:a + _CHUNK] = k
            best[a:a + _CHUNK] = ratio[np.arange(k.size), k]
        return best, which

    def __call__(self, e):
        e = np.asarray(e, dtype=float)
        shape = e.shape[1:]
        flat = e.reshape(self.n, -1)
        time = np.full(flat.shape[1], np.inf)
        period = np.zeros(flat.shape[1])
        zero = np.all(flat == 0, axis=0)
        if self._mode == "none":
            time[zero] = 0.0
            return time.reshape(shape), period.reshape(shape)
        y = self._basis.T @ flat                          # (r, E)
        if self._basis.shape[1] < self.n:
            off = np.max(np.abs(flat - self._basis @ y), axis=0)
            ok = off <= self.perpendicular
        else:
            ok = np.ones(flat.shape[1], dtype=bool)
        if self._mode == "line":
            y = y[0]
            if self._hi is not None:
                sel = ok & (y > 0)
                time[sel] = y[sel] / self._hi[0]
                period[sel] = self._hi[1]
            if self._lo is not None:
                sel = ok & (y < 0)
                time[sel] = y[sel] / self._lo[0]
                period[sel] = self._lo[1]
            sel = ok & (y == 0)
            time[sel] = 0.0
        else:
            norm = np.linalg.norm(y, axis=0)
            inside = ok.copy()
            if self._cone_normals.size:
                inside &= np.all(self._cone_normals @ y <= 1e-12 * norm, axis=0)
            if self._normals.size:
                best, k = self._facet_max(y)
                time = np.where(inside, np.maximum(best, 0.0), np.inf)
                period = np.where(inside, self._facet_period[k], 0.0)
            time = np.where(norm == 0, 0.0, time)
        time[zero] = 0.0
        return time.reshape(shape), period.reshape(shape)


def _any_past(e, shift, sign0, guard, within):
    """Per plan: is some guarded swimmer's rest position beyond its goal by more than
    ``within``? ``e`` (M, ...) are the remainders to the adjusted goals (goal + shift)."""
    expand = (slice(None),) + (None,) * (np.ndim(e) - 1)
    past = guard[expand] & (sign0[expand] * (e - shift[expand]) < -within)
    return np.any(past, axis=0)


def choose(model, x0, v0, goal, *, usable, periods, from_rest: bool, current: int | None,
           trusted: bool, quanta, guard, ttg: TimeToGo, settings: PlannerSettings
           ) -> Choice | None:
    """Best next cycle for the swimmers with goals, from positions x0 (M,) and velocities v0.

    Parameters
    ----------
    model : CycleModel of the M swimmers with goals (rows of the believed model)
    x0, v0 : ndarray (M,)
        Positions (m) and velocities (m/s) at the start of the cycle to choose.
    goal : ndarray (M,), m
    usable : ndarray (F,) of bool
    periods : ndarray (F,), s
    from_rest : bool
        The cycle starts from rest (a measured one-cycle move repeats exactly then).
    current : int or None
        The candidate in force (kept unless another is clearly better).
    trusted : bool
        On a distrusted model, plans aim for the near half of the tolerance band (a longer
        move than believed then still lands in it) and measured one-cycle moves count from
        rest.
    quanta : ndarray (M, F)
        Measured one-cycle moves from rest to rest (NaN: not measured).
    guard : ndarray (M,) of bool
        Swimmers whose way back is not known (no overshoot beyond the landing band).
    ttg : TimeToGo
        The estimate of what remains after the look-ahead.
    settings : PlannerSettings

    Minimises T(f1) + V where V is 0 when every rest position after f1 is within aim of its
    goal, else the best T(f2) + (0 if within aim after f2, else the time to go + half its
    period); from rest also T(f1) + the glide to rest + the time to go. A cycle must make
    progress (a lower time to go, or a shorter remainder). Returns None when none helps.
    """
    st = settings
    aim = st.aim
    T = np.asarray(periods, dtype=float)
    x0, v0 = np.asarray(x0, dtype=float), np.asarray(v0, dtype=float)
    goal = np.asarray(goal, dtype=float)
    rest0 = model.rest(x0, v0)
    sign0 = np.sign(goal - rest0)
    g = goal.copy()
    if not trusted:
        g = goal - sign0 * 0.5 * aim
    shift = g - goal
    first_known = np.all(np.isfinite(model.first), axis=0)
    known = first_known & np.all(np.isfinite(model.step), axis=0)
    ok1 = usable & (first_known if from_rest else known)
    quantum_known = np.all(np.isfinite(quanta), axis=0)
    measured_move = from_rest and not trusted
    if measured_move:
        ok1 = ok1 | quantum_known
    okS = usable & known
    idx1 = np.flatnonzero(ok1)
    if idx1.size == 0:
        return None
    e0 = g - rest0
    x1 = x0[:, None] + model.disp(idx1, v0)
    v1 = model.v_end(idx1, v0)
    e1 = g[:, None] - model.rest(x1, v1)
    if measured_move:
        e1 = np.where(quantum_known[idx1][None, :], g[:, None] - (x0[:, None] + quanta[:, idx1]),
                      e1)
    within = st.landing

    def value(e):
        time, period = ttg(e)
        return np.where(np.all(np.abs(e) <= aim, axis=0), 0.0, time + 0.5 * period)

    land1 = np.all(np.abs(e1) <= aim, axis=0)
    if measured_move:
        land1 |= quantum_known[idx1] & np.all(np.abs(e1 - shift[:, None]) <= within, axis=0)
    rest_cost = np.where(land1, 0.0, BIG)
    lands = land1.copy()
    idxS = np.flatnonzero(okS)
    if idxS.size:
        x2 = x1[:, :, None] + model.disp(idxS[None, :], v1[:, :, None])
        v2 = model.v_end(idxS[None, :], v1[:, :, None])
        e2 = g[:, None, None] - model.rest(x2, v2)
        land2 = np.all(np.abs(e2) <= aim, axis=0)
        c2 = T[idxS][None, :] + value(e2)
        c2 = np.where(np.isfinite(c2) & ~_any_past(e2, shift, sign0, guard, within), c2, BIG)
        lands |= np.any(land2, axis=1)
        rest_cost = np.minimum(rest_cost, c2.min(axis=1))
    if from_rest:           # or one cycle, the glide to rest, and a new plan from there
        stop = st.glide_periods * T[idx1] + value(e1)
        rest_cost = np.minimum(rest_cost, np.where(np.isfinite(stop), stop, BIG))
    cost = T[idx1] + rest_cost
    v_e0 = float(value(e0[:, None])[0])
    progress = (value(e1) < v_e0) | (np.linalg.norm(e1, axis=0) < np.linalg.norm(e0))
    cost = np.where(np.all(np.isfinite(e1), axis=0) & progress
                    & ~_any_past(e1, shift, sign0, guard, within), cost, BIG)
    if current is not None:     # change frequency only for a clear gain (no dithering)
        keep = np.flatnonzero(idx1 == current)
        if keep.size and cost[keep[0]] < BIG / 2:
            cost[keep[0]] -= max(st.keep_gain_fraction * cost[keep[0]],
                                 st.keep_gain_periods * T[current])
    k = int(np.argmin(cost))
    if cost[k] >= BIG / 2:
        return None
    return Choice(int(idx1[k]), float(cost[k]), bool(lands[k]))


def projected_flips(logf, projected, threshold) -> np.ndarray:
    """Where the scalar map ``projected`` (F,) changes sign, in log f (midpoints of samples
    moving more than ``threshold``)."""
    sign = np.sign(np.where(np.abs(projected) > threshold, projected, 0.0))
    moving = np.flatnonzero(sign != 0)
    changes = np.flatnonzero(np.diff(sign[moving]) != 0)
    return 0.5 * (logf[moving][changes] + logf[moving][changes + 1])


def deeper_in_band(frequencies, projected, candidates, failed, settings: PlannerSettings
                   ) -> int | None:
    """The candidate of the model's band (``projected`` > min_step) next beyond the failed ones.

    Depth is the distance in log f to the nearest flip of the projected model map; the next
    probe is the shallowest untried one at least ``deeper_decades`` deeper than every failure.
    """
    thr = settings.motion_threshold
    logf = np.log(frequencies)
    flips = projected_flips(logf, projected, thr)
    if flips.size == 0:
        return None
    depth = np.min(np.abs(logf[:, None] - flips[None, :]), axis=1)
    need = max(depth[j] for j in failed) + settings.deeper_decades * math.log(10.0)
    ok = [i for i in candidates if projected[i] > thr and depth[i] >= need - 1e-12]
    return int(min(ok, key=lambda i: depth[i])) if ok else None


def next_probe(direction, distance: float, *, frequencies, model_step, model_first,
               model_r2r, meas, quanta, usable, probed, settings: PlannerSettings
               ) -> tuple[int, int] | None:
    """(candidate, cycles) to probe for moving the fleet by ``distance`` m along the unit
    vector ``direction`` (M,), or None.

    The model's steps projected on the direction, p(f) = u . d(f), scaled by the median ratio
    measured / model of the projected steps measured that way, rank the candidates not yet
    tried: for a distance of ``cruise_steps`` of its steps or more, the fastest (two cycles:
    the second measures the step per cycle); otherwise the one whose one-cycle move from rest
    to rest best fits ``probe_fraction`` of the distance (one cycle), estimated from the trend
    of the measured one-cycle moves. The model's band that way comes first. Once a frequency of
    that band has failed (moved the fleet the wrong way or not at all), the real band is taken
    to lie farther from the model's flip (another fluid or mass shifts it): the next probe is
    :func:`deeper_in_band`; once the band is exhausted, the untried frequency farthest (in
    log f) from every frequency tried, at least ``failed_decades`` from a failed one.

    ``model_step``, ``model_first``, ``model_r2r``, ``quanta`` are (M, F); ``meas`` maps a
    kind to (M, F).
    """
    u = np.asarray(direction, dtype=float)
    f = np.asarray(frequencies, dtype=float)
    logf = np.log(f)
    thr = settings.motion_threshold
    p_model = u @ model_step
    known = np.all(np.isfinite(meas["step"]) | np.isfinite(meas["first"]), axis=0)

    def moved(i):           # how far that frequency took the fleet the needed way
        for kind in ("d1", "step", "first"):
            col = meas[kind][:, i]
            if np.all(np.isfinite(col)):
                return float(u @ col)
        return 0.0

    tried = [i for i in range(f.size) if known[i] or i in probed]
    failed = [i for i in tried if p_model[i] > thr and moved(i) <= thr]
    exclusion = settings.failed_decades * math.log(10.0)
    cand = np.array([i for i in np.flatnonzero(usable & ~known) if i not in probed
                     and all(abs(logf[i] - logf[j]) > exclusion for j in failed)], dtype=int)
    if cand.size == 0:
        return None
    if failed:
        deeper = deeper_in_band(f, p_model, cand, failed, settings)
        if deeper is not None:
            return deeper, 1
        far = max(cand, key=lambda i: min(abs(logf[i] - logf[j]) for j in tried))
        return int(far), 1
    ratios = []
    for kind, model in (("step", p_model), ("first", u @ model_first)):
        col = meas[kind]
        ok = np.all(np.isfinite(col), axis=0)
        projected = u @ np.where(ok[None, :], col, 0.0)
        sel = ok & (projected > 0) & (model > 0)
        ratios += list(projected[sel] / model[sel])
    k = float(np.median(ratios)) if ratios else 1.0
    band = cand[p_model[cand] > thr]
    pool = band if band.size else cand
    step = k * p_model[pool]
    r2r = k * (u @ model_r2r)[pool]
    fastest = int(np.argmax(step * f[pool]))
    if band.size and abs(distance) > settings.cruise_steps * abs(step[fastest]):
        return int(pool[fastest]), 2
    if band.size:
        est, near = trend(f, u @ quanta, pool, r2r, settings.near_decades)
        if near.any():
            pool, est = pool[near], est[near]
        return int(pool[int(np.argmin(np.abs(est - settings.probe_fraction * distance)))]), 1
    if not tried:
        return int(pool[pool.size // 2]), 1
    far = max(pool, key=lambda i: min(abs(logf[i] - logf[j]) for j in tried))
    return int(far), 1


def scout(direction, distance: float, *, frequencies, model_step, model_r2r, meas, quanta,
          probed, settings: PlannerSettings) -> int | None:
    """A one-cycle move that measures another step size while there is room for it.

    The final approach needs the trend of the one-cycle moves over frequency, so while fewer
    than ``scout_moves`` are measured along ``direction`` (M,) and the fleet is far from its
    goals, moves from rest go to untried frequencies within ``near_decades`` of the measured
    ones: the one with the smallest estimated move that is still safe, twice its estimate (and
    twice the largest measured move) fitting in the distance less the tolerance.
    """
    u = np.asarray(direction, dtype=float)
    thr = settings.motion_threshold
    with np.errstate(invalid="ignore"):
        q = u @ quanta
        mine = np.flatnonzero(q > thr)
    if mine.size == 0 or mine.size >= settings.scout_moves:
        return None
    room = abs(distance) - settings.tolerance
    if 2.0 * float(np.max(np.abs(q[mine]))) > room:
        return None
    p_model = u @ model_step
    r2r_model = u @ model_r2r
    tried = np.all(np.isfinite(meas["first"]) | np.isfinite(meas["step"]), axis=0)
    cand = np.array([i for i in np.flatnonzero(~tried) if i not in probed
                     and p_model[i] > thr], dtype=int)
    if cand.size == 0:
        return None
    ratio = q[mine] / r2r_model[mine]
    good = np.isfinite(ratio) & (ratio > 0)
    k = float(np.median(ratio[good])) if np.any(good) else 1.0
    est, near = trend(frequencies, q, cand, k * r2r_model[cand], settings.near_decades)
    ok = near & (est > thr) & (2.0 * est <= room)
    if not np.any(ok):
        return None
    return int(cand[ok][np.argmin(est[ok])])
