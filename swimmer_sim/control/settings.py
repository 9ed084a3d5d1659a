"""Named settings of the steering library: the planner, the maps it plans with, the verdicts.

Every tuning number of :mod:`swimmer_sim.control` lives here, with its unit and what it does;
the modules take a settings object instead of inline constants. Lengths in m, times in s
(simulation time), speeds in m/s, frequencies in Hz; "decade" is a factor of 10 in frequency
(distances between frequencies are measured in log f).

* :class:`PlannerSettings` - :class:`~swimmer_sim.control.planner.FleetPlanner` (and steer_node,
  its one-swimmer case).
* :class:`MapSettings` - :func:`~swimmer_sim.control.maps.build_fleet_maps` (the direction maps
  and step tables of the swimmers, from periodic orbits).
* :class:`ControllabilitySettings` - :mod:`~swimmer_sim.control.controllability` (the margin
  and the cone tests of ``swimmer-sim fleet-check``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

__all__ = ["PlannerSettings", "MapSettings", "ControllabilitySettings"]


def _check_positive(obj, names, strict=True):
    for name in names:
        value = getattr(obj, name)
        ok = math.isfinite(value) and (value > 0 if strict else value >= 0)
        if not ok:
            raise ValueError(f"{name} must be finite and {'>' if strict else '>='} 0, "
                             f"got {value!r}")


@dataclass(frozen=True)
class PlannerSettings:
    """Tuning of the fleet planner (lengths in m, times in s, speeds in m/s).

    Goals and rest
    --------------
    tolerance : float, m (0.03)
        A goal is reached when the swimmer is at rest within this distance of it; a fleet when
        every swimmer with a goal is.
    hysteresis : float, m (0.02)
        While holding, resume only when a swimmer is beyond ``tolerance + hysteresis``.
    rest_speed : float, m/s (1e-3)
        At rest = |COM velocity| <= rest_speed ...
    rest_time : float, s (0.1)
        ... for rest_time (simulation time), and at least two odom samples.
    from_rest_factor : float (10)
        A reported cycle started from rest when its start velocity is at most this times
        ``rest_speed``.

    Plans
    -----
    aim_fraction : float (0.5)
        Plans aim to bring every rest position within ``aim_fraction * tolerance`` of its goal.
    landing_fraction : float (0.8)
        A measured one-cycle move that lands within ``landing_fraction * tolerance`` will do;
        and, until a measured cycle has moved a swimmer the other way, no plan puts its rest
        position beyond its goal by more than that (an overshoot could strand it).
    keep_gain_fraction, keep_gain_periods : float (0.02, 0.05)
        The frequency in force is kept unless another saves more than
        ``max(keep_gain_fraction * cost, keep_gain_periods * T)`` (no dithering).
    glide_periods : float (2)
        A cycle from rest followed by the glide to rest, then a new plan, is costed as the
        cycle plus this many of its periods.
    rest_to_rest_periods : float (3)
        A one-cycle move from rest to rest (where no steady cycle moves the fleet that way)
        takes about this many periods: its mean velocity is its displacement over that time.
    max_cycle_map_slope : float (0.5)
        Frequencies whose model cycle-map slope dv(T)/dv(0) exceeds this are not used
        (transients last several cycles there; the per-cycle description does not hold).
    min_step : float or None, m (None: tolerance / 50)
        Steps per cycle smaller than this count as no motion.
    candidates_per_decade : int (48)
        Log-spaced frequencies considered per decade (plus the maps' flips and fastest
        frequencies); the only frequencies ever commanded.
    perpendicular_fraction : float (1)
        Where the usable steps span a subspace only (a degenerate fleet), a remainder off that
        subspace by at most ``perpendicular_fraction * aim`` is costed as if on it.

    Learning
    --------
    mismatch_rel, mismatch_abs : float (0.25), float or None (None: tolerance / 2)
        A measurement disagrees with the model when it differs by more than both
        ``mismatch_rel * |model|`` and ``mismatch_abs`` (m); then the model is distrusted.
    reanchor_distance : float, m (0.01)
        Positions summed over contiguous cycles are re-anchored on odom when they differ by
        more than this.
    late_period_factor : float (2)
        A cycle reported at another frequency than commanded (a late command) restricts the
        planner to cycles at least this many times as long as that one.
    odom_gap_samples, odom_gap_fraction : float (3, 0.1)
        Odom samples bracket a time reliably when they are at most ``odom_gap_samples``
        typical spacings and ``odom_gap_fraction`` of the cycle period apart.

    Exploring (once the model is distrusted)
    ----------------------------------------
    max_probes : int (8)
        At most this many probes per needed direction of travel.
    cruise_steps : float (3)
        "Far": more than this many steps (or one-cycle moves) to go; a far probe runs two
        cycles at the fastest candidate, a far move at an unmeasured step runs on to measure it.
    scout_moves : int (3)
        While fewer one-cycle moves than this are measured in the needed direction and there
        is room, moves from rest go to untried frequencies near the measured ones (scouting).
    near_decades : float (0.3)
        Estimates from the measured trend are trusted within this distance of a measured
        frequency.
    deeper_decades : float (0.15)
        After a failed probe of the model's band, the next lies this much deeper in the band
        (farther from the model's flip).
    failed_decades : float (0.1)
        No probe within this distance of a frequency that failed.
    probe_fraction : float (0.5)
        A near probe aims at this fraction of the distance (its estimate may be off by 2).
    """

    tolerance: float = 0.03
    hysteresis: float = 0.02
    rest_speed: float = 1e-3
    rest_time: float = 0.1
    from_rest_factor: float = 10.0
    aim_fraction: float = 0.5
    landing_fraction: float = 0.8
    keep_gain_fraction: float = 0.02
    keep_gain_periods: float = 0.05
    glide_periods: float = 2.0
    rest_to_rest_periods: float = 3.0
    max_cycle_map_slope: float = 0.5
    min_step: float | None = None
    candidates_per_decade: int = 48
    perpendicular_fraction: float = 1.0
    mismatch_rel: float = 0.25
    mismatch_abs: float | None = None
    reanchor_distance: float = 0.01
    late_period_factor: float = 2.0
    odom_gap_samples: float = 3.0
    odom_gap_fraction: float = 0.1
    max_probes: int = 8
    cruise_steps: float = 3.0
    scout_moves: int = 3
    near_decades: float = 0.3
    deeper_decades: float = 0.15
    failed_decades: float = 0.1
    probe_fraction: float = 0.5

    def __post_init__(self):
        _check_positive(self, ("tolerance", "rest_speed", "from_rest_factor", "glide_periods",
                               "rest_to_rest_periods", "late_period_factor",
                               "odom_gap_samples", "odom_gap_fraction", "cruise_steps",
                               "near_decades", "probe_fraction"))
        _check_positive(self, ("hysteresis", "rest_time", "mismatch_rel", "keep_gain_fraction",
                               "keep_gain_periods", "reanchor_distance", "deeper_decades",
                               "failed_decades", "perpendicular_fraction"), strict=False)
        if not 0 < self.aim_fraction <= 1:
            raise ValueError(f"aim_fraction must be in (0, 1], got {self.aim_fraction!r}")
        if not 0 < self.landing_fraction <= 1:
            raise ValueError(f"landing_fraction must be in (0, 1], got "
                             f"{self.landing_fraction!r}")
        if not self.max_cycle_map_slope > 0:
            raise ValueError("max_cycle_map_slope must be > 0")
        if self.candidates_per_decade < 2:
            raise ValueError("candidates_per_decade must be >= 2")
        if self.max_probes < 0 or self.scout_moves < 0:
            raise ValueError("max_probes and scout_moves must be >= 0")

    @property
    def aim(self) -> float:
        """m: plans aim to bring every rest position this close to its goal."""
        return self.aim_fraction * self.tolerance

    @property
    def landing(self) -> float:
        """m: a measured one-cycle move landing this close will do (``landing_fraction``)."""
        return self.landing_fraction * self.tolerance

    @property
    def mismatch_threshold(self) -> float:
        return self.tolerance / 2 if self.mismatch_abs is None else float(self.mismatch_abs)

    @property
    def motion_threshold(self) -> float:
        return self.tolerance / 50 if self.min_step is None else float(self.min_step)

    def replace(self, **changes) -> PlannerSettings:
        """A copy with ``changes`` (checked again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values.update(changes)
        return PlannerSettings(**values)


@dataclass(frozen=True)
class MapSettings:
    """How the direction maps and step tables are built from periodic orbits.

    Attributes
    ----------
    min_frequency : float, Hz (0.01)
        Lowest drive frequency of the maps (the highest is the caller's ``max_frequency``).
    samples : int (24)
        Log-spaced frequencies sampled before refinement.
    rtol : float (1e-8)
        Target relative error of each orbit's net displacement (``periodic_orbit``).
    transient_rtol : float (1e-7)
        Local tolerance of the SDIRK integrations of the transients: the first cycle from
        rest, the sensitivity dx(T)/dv(0) and the glide after a stop (planning quantities: the
        planner's tolerance is centimetres, and it learns the real ones from the cycles).
    zero_tol : float (1e-9)
        Net displacements per cycle up to ``zero_tol * amplitude`` are no motion.
    flip_xtol : float (1e-4)
        Flips (sign changes of a swimmer's step) are refined to this relative tolerance.
    best_xtol : float (1e-3)
        The fastest frequency each way is refined to this relative tolerance.
    flip_offsets : tuple of float, decades ((0.001, 0.003, 0.01, 0.03))
        Frequencies this far either side of every flip are sampled too: a fleet's direction
        vectors sweep fastest near a swimmer's flip, where its component changes sign.
    max_iterations : int (60)
        Bound on the refinement iterations (each one batched call over all swimmers).
    glide_rounds : int (40)
        Bound on the doubling hold integrations that measure the glide to rest.
    rest_velocity : float (1e-12)
        The glide ends when |v| <= rest_velocity * amplitude * max_frequency.
    """

    min_frequency: float = 0.01
    samples: int = 24
    rtol: float = 1e-8
    transient_rtol: float = 1e-7
    zero_tol: float = 1e-9
    flip_xtol: float = 1e-4
    best_xtol: float = 1e-3
    flip_offsets: tuple[float, ...] = (0.001, 0.003, 0.01, 0.03)
    max_iterations: int = 60
    glide_rounds: int = 40
    rest_velocity: float = 1e-12

    def __post_init__(self):
        _check_positive(self, ("min_frequency", "rtol", "flip_xtol", "best_xtol",
                               "rest_velocity"))
        _check_positive(self, ("zero_tol",), strict=False)
        if int(self.samples) < 2:
            raise ValueError(f"samples must be >= 2, got {self.samples!r}")
        if any(not (math.isfinite(o) and o > 0) for o in self.flip_offsets):
            raise ValueError("flip_offsets must be finite and > 0")


@dataclass(frozen=True)
class ControllabilitySettings:
    """Thresholds of the controllability verdicts.

    Attributes
    ----------
    margin_threshold : float (1e-6)
        ``controllable`` only when the margin exceeds this: a degenerate fleet (e.g. a mirrored
        pair, d_2 = -d_1) has margin 0 up to the solver's noise, ~1e-9.
    rank_rtol : float (1e-6)
        Unit directions span a subspace of the dimension of their singular values above
        ``rank_rtol`` times the largest.
    cone_rtol : float (1e-6)
        A goal vector g is in the positive cone when the non-negative least-squares residual
        is at most ``cone_rtol * |g|`` (plus ``cone_atol``).
    cone_atol : float, m (1e-9)
    """

    margin_threshold: float = 1e-6
    rank_rtol: float = 1e-6
    cone_rtol: float = 1e-6
    cone_atol: float = 1e-9

    def __post_init__(self):
        _check_positive(self, ("rank_rtol", "cone_rtol"))
        _check_positive(self, ("margin_threshold", "cone_atol"), strict=False)
