"""Controllability of a fleet by one shared frequency: margin, sign patterns, cone membership.

N swimmers driven at one frequency f move by the vector d(f) = (d_1(f), ..., d_N(f)) per cycle.
A sequence of frequencies moves the fleet by non-negative combinations of these vectors, so
every goal vector is reachable iff the vectors over the usable frequencies *positively span*
R^N, and otherwise only goals inside their positive cone are.

The margin measures how well they span: with the unit vectors s_f = d(f) / |d(f)| (frequencies
whose every component is at noise level dropped),

    m = min over unit u of max over f of u . s_f,   in [-1, 1].

When 0 is inside the convex hull of {s_f}, m is the distance from 0 to the hull's boundary (the
smallest facet offset); when 0 lies outside the hull, m = -dist(0, hull) < 0; a hull that is
lower-dimensional (all s_f in a subspace, e.g. a mirrored pair with d_2 = -d_1) has m = 0 up to
noise. The fleet is ``controllable`` when m exceeds a stated threshold
(:class:`~.settings.ControllabilitySettings`). N = 1: m = 1 iff both signs occur (else -1);
N = 2: m = cos(G / 2), G the largest angular gap between the directions
(:func:`margin_by_angle_gap`, the closed form the tests check :func:`margin` against).

An *unreachable direction* is a unit u with max_f u . s_f <= 0: no frequency moves the fleet
along u at all (the facet normal or the separating direction where m <= 0). A goal vector g is
in the positive cone iff non-negative least squares D n = g (n cycles per frequency) leaves a
~zero residual (:func:`cone_split`); the residual of an unreachable g points along an
unreachable direction (the optimality conditions of the least squares: r . d_f <= 0 for all f).

ROS-free; displacements in m, frequencies in Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog, nnls
from scipy.spatial import ConvexHull, QhullError

from .settings import ControllabilitySettings

__all__ = ["Controllability", "Margin", "SignPattern", "GoalCheck", "unit_directions",
           "margin", "margin_by_angle_gap", "cone_split", "in_cone", "fastest_split",
           "sign_patterns", "analyse", "check_goal"]

#: Weight of the "weights sum to 1" row in the nearest-point least squares (see _nearest).
_SUM_WEIGHT = 1e4


@dataclass(frozen=True)
class Margin:
    """The controllability margin of a set of unit directions.

    Attributes
    ----------
    value : float
        min over unit u of max over the directions of u . s, in [-1, 1].
    direction : ndarray or None
        The u attaining it (the least reachable direction); None when there are no directions
        and N = 0.
    rank : int
        Dimension spanned by the directions.
    """

    value: float
    direction: np.ndarray | None
    rank: int


@dataclass(frozen=True)
class SignPattern:
    """Which way each swimmer moves over some frequency bands: ``pattern`` has one of + - 0 per
    swimmer (0: no motion at noise level); ``bands`` are [low, high] Hz of consecutive samples
    with that pattern."""

    pattern: str
    bands: tuple[tuple[float, float], ...]

    def to_dict(self) -> dict:
        return {"pattern": self.pattern, "bands": [list(b) for b in self.bands]}


@dataclass(frozen=True)
class GoalCheck:
    """Whether a goal vector lies in the fleet's positive cone, and the fastest steady plan.

    ``reachable``: in the cone (NNLS residual ~0); ``residual``: the NNLS residual vector (m);
    ``plan``: (frequency Hz, cycles) of the least-time non-negative split of the vector into
    steady cycles (a linear program), empty when unreachable; ``time``: its total, s.
    """

    goal: np.ndarray
    reachable: bool
    residual: np.ndarray
    plan: tuple[tuple[float, float], ...] = ()
    time: float = math.nan


@dataclass(frozen=True)
class Controllability:
    """The verdict on a fleet (see the module docstring).

    Attributes
    ----------
    margin : float
    controllable : bool
        ``margin > threshold``.
    threshold : float
    unreachable_direction : ndarray or None
        A unit u that no frequency moves the fleet along (None when controllable).
    rank : int
        Dimension spanned by the directions of motion.
    frequencies_used : int
        Frequencies with motion above noise level.
    patterns : tuple of SignPattern
    """

    margin: float
    controllable: bool
    threshold: float
    unreachable_direction: np.ndarray | None
    rank: int
    frequencies_used: int
    patterns: tuple[SignPattern, ...] = field(default=())


def unit_directions(steps, atol) -> tuple[np.ndarray, np.ndarray]:
    """The unit vectors s_f of the step vectors, shape (K, N), and the mask (F,) of the
    frequencies kept: those where some component exceeds its noise level ``atol`` (m, scalar
    or one per swimmer).

    ``steps`` has shape (N, F): swimmer i's net displacement per cycle at frequency f.
    """
    d = np.atleast_2d(np.asarray(steps, dtype=float))
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (d.shape[0],))
    keep = np.any(np.abs(d) > atol[:, None], axis=0) & np.all(np.isfinite(d), axis=0)
    cols = d[:, keep].T
    norms = np.linalg.norm(cols, axis=1)
    return cols / norms[:, None], keep


def _nearest(points: np.ndarray) -> np.ndarray:
    """The point of the convex hull of ``points`` (K, N) nearest to the origin."""
    k, n = points.shape
    a = np.vstack([points.T, np.full((1, k), _SUM_WEIGHT)])
    b = np.concatenate([np.zeros(n), [_SUM_WEIGHT]])
    w, _ = nnls(a, b, maxiter=50 * (k + n))
    total = float(np.sum(w))
    return points.T @ (w / total) if total > 0 else points[0]


def margin(directions, settings: ControllabilitySettings | None = None) -> Margin:
    """The margin of unit ``directions`` (K, N): see the module docstring.

    0 outside the hull: -dist(0, hull) and the direction away from it; a hull of lower
    dimension (rank < N): the largest u . s along the normal of the span (noise level), and
    that normal; otherwise the smallest facet offset and its outward normal (N = 1: the two
    ends of [min s, max s]).
    """
    settings = settings or ControllabilitySettings()
    s = np.atleast_2d(np.asarray(directions, dtype=float))
    k, n = s.shape
    if k == 0:
        u = np.zeros(n)
        if n:
            u[0] = 1.0
        return Margin(-1.0, u if n else None, 0)
    sv = np.linalg.svd(s, compute_uv=False)
    rank = int(np.count_nonzero(sv > settings.rank_rtol * sv[0]))
    p = _nearest(s)
    dist = float(np.linalg.norm(p))
    if dist > settings.cone_atol:
        return Margin(-dist, -p / dist, rank)
    if rank < n:
        _, _, vt = np.linalg.svd(s)
        u = vt[-1]
        hi, lo = float(np.max(s @ u)), float(np.max(-(s @ u)))
        return Margin(min(hi, lo), u if hi <= lo else -u, rank)
    if n == 1:
        hi, lo = float(np.max(s[:, 0])), float(-np.min(s[:, 0]))
        return Margin(min(hi, lo), np.array([1.0 if hi <= lo else -1.0]), rank)
    try:
        hull = ConvexHull(s)
    except QhullError:
        _, _, vt = np.linalg.svd(s)
        u = vt[-1]
        return Margin(float(min(np.max(s @ u), np.max(-(s @ u)))), u, rank)
    offsets = -hull.equations[:, -1]
    j = int(np.argmin(offsets))
    return Margin(float(offsets[j]), np.array(hull.equations[j, :-1]), rank)


def margin_by_angle_gap(directions) -> float:
    """N = 2 closed form: cos(G / 2), G the largest angular gap between the unit directions
    (K, 2) around the circle (-1 without directions)."""
    s = np.atleast_2d(np.asarray(directions, dtype=float))
    if s.shape[0] == 0:
        return -1.0
    angles = np.sort(np.arctan2(s[:, 1], s[:, 0]))
    gaps = np.diff(np.concatenate([angles, [angles[0] + 2.0 * math.pi]]))
    return float(math.cos(float(np.max(gaps)) / 2.0))


def cone_split(steps, goal, rank_rtol: float = ControllabilitySettings.rank_rtol
               ) -> tuple[np.ndarray, np.ndarray]:
    """Non-negative least squares ``steps @ n ~ goal``: cycles per frequency n (F,) and the
    residual goal - steps @ n (N,), m.

    Solved in the span of the steps' singular directions above ``rank_rtol`` times the largest:
    a fleet whose steps lie in a subspace up to solver noise (a mirrored pair, d_2 = -d_1 to
    1e-12) would otherwise "reach" any goal with ~1e9 cycles of nearly opposite steps.
    """
    d = np.atleast_2d(np.asarray(steps, dtype=float))
    g = np.asarray(goal, dtype=float).reshape(-1)
    if d.shape[1] == 0 or not np.any(d):
        return np.zeros(d.shape[1]), g.copy()
    u, sv, _ = np.linalg.svd(d, full_matrices=False)
    basis = u[:, sv > rank_rtol * sv[0]]
    n, _ = nnls(basis.T @ d, basis.T @ g, maxiter=50 * (d.shape[1] + d.shape[0]))
    return n, g - d @ n


def in_cone(steps, goal, settings: ControllabilitySettings | None = None) -> bool:
    """True when ``goal`` (N,) is a non-negative combination of the columns of ``steps``
    (N, F), to ``cone_rtol * |goal| + cone_atol``."""
    settings = settings or ControllabilitySettings()
    _, r = cone_split(steps, goal, settings.rank_rtol)
    g = float(np.linalg.norm(goal))
    return float(np.linalg.norm(r)) <= settings.cone_rtol * g + settings.cone_atol


def fastest_split(frequencies, steps, goal) -> tuple[np.ndarray, float]:
    """The least-time split of ``goal`` into steady cycles: cycles per frequency n >= 0 with
    steps @ n = goal minimising sum n / f (a linear program). Returns (n, time s); (None,
    inf) when infeasible."""
    f = np.asarray(frequencies, dtype=float)
    d = np.atleast_2d(np.asarray(steps, dtype=float))
    g = np.asarray(goal, dtype=float).reshape(-1)
    if not np.any(g):
        return np.zeros(f.size), 0.0
    if f.size == 0 or not np.all(np.isfinite(d)) or not np.all(np.isfinite(g)):
        return None, math.inf
    res = linprog(1.0 / f, A_eq=d, b_eq=g, bounds=(0, None), method="highs")
    if res.status != 0:
        return None, math.inf
    return np.asarray(res.x), float(res.fun)


def sign_patterns(frequencies, steps, atol) -> tuple[SignPattern, ...]:
    """The sign patterns the frequencies give (one of + - 0 per swimmer) with their bands.

    Runs of consecutive samples with one pattern form a band; a lone sample with a 0 (a refined
    flip, where that swimmer's step is at noise level) is left out.
    """
    f = np.asarray(frequencies, dtype=float)
    d = np.atleast_2d(np.asarray(steps, dtype=float))
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (d.shape[0],))
    chars = np.where(d > atol[:, None], "+", np.where(d < -atol[:, None], "-", "0"))
    labels = ["".join(chars[:, j]) for j in range(f.size)]
    runs = []
    j = 0
    while j < f.size:
        k = j
        while k + 1 < f.size and labels[k + 1] == labels[j]:
            k += 1
        if not (k == j and "0" in labels[j]):
            runs.append((labels[j], float(f[j]), float(f[k])))
        j = k + 1
    out: dict[str, list] = {}
    for label, lo, hi in runs:
        out.setdefault(label, []).append((lo, hi))
    return tuple(SignPattern(p, tuple(b)) for p, b in out.items())


def analyse(frequencies, steps, atol, settings: ControllabilitySettings | None = None
            ) -> Controllability:
    """The controllability of a fleet from its step vectors ``steps`` (N, F) at
    ``frequencies`` (F,), with noise levels ``atol`` (m, scalar or per swimmer)."""
    settings = settings or ControllabilitySettings()
    s, keep = unit_directions(steps, atol)
    m = margin(s, settings)
    controllable = m.value > settings.margin_threshold
    return Controllability(
        margin=float(m.value), controllable=bool(controllable),
        threshold=settings.margin_threshold,
        unreachable_direction=None if controllable else m.direction, rank=m.rank,
        frequencies_used=int(np.count_nonzero(keep)),
        patterns=sign_patterns(frequencies, steps, atol))


def check_goal(frequencies, steps, goal, settings: ControllabilitySettings | None = None
               ) -> GoalCheck:
    """Whether ``goal`` (N,) is in the positive cone of ``steps`` (N, F), and the least-time
    steady plan when it is (see :class:`GoalCheck`)."""
    settings = settings or ControllabilitySettings()
    g = np.asarray(goal, dtype=float).reshape(-1)
    _, r = cone_split(steps, g, settings.rank_rtol)
    ok = float(np.linalg.norm(r)) <= settings.cone_rtol * float(np.linalg.norm(g)) + (
        settings.cone_atol)
    if not ok:
        return GoalCheck(g, False, r)
    n, time = fastest_split(frequencies, steps, g)
    if n is None:
        return GoalCheck(g, True, r)
    f = np.asarray(frequencies, dtype=float)
    plan = tuple((float(f[j]), float(n[j])) for j in np.flatnonzero(n > 1e-9))
    return GoalCheck(g, True, r, plan, time)
