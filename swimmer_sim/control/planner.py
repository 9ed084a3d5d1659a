"""Steering by drive frequency: from a direction map and cycle summaries to frequency commands.

In a Carreau-Yasuda fluid the sign of the inchworm's net displacement per cycle depends on the
drive frequency (paper, sec. "Inchworm in a Carreau-Yasuda Fluid" and Discussion), so one
actuated degree of freedom can steer it. :class:`SteeringPlanner` is the decision logic of
``steer_node``: pure Python/numpy, no ROS, driven by three events, each returning the frequency
commands (Hz, in order) to publish on ``drive_frequency``:

* :meth:`SteeringPlanner.set_goal` (a target COM position, m, or None),
* :meth:`SteeringPlanner.on_odom` (a state sample: simulation time s, COM position m and
  velocity m/s),
* :meth:`SteeringPlanner.on_cycle` (a completed cycle: start time s, net displacement m,
  period s and the COM velocity at its end m/s), as sim_node publishes them on ``cycle``.

Units: frequencies in Hz, times in s (simulation time, from the message stamps), positions and
displacements in m, speeds in m/s.

The model (what the planner believes)
-------------------------------------
A :class:`FrequencyTable` gives, per drive frequency f (steer_node computes it from the periodic
orbits of its swimmer; a bare direction map gives only the first column):

* ``step``: the net displacement per cycle on the periodic orbit (the direction map);
* ``first_step``: the displacement of the first cycle started from rest (it differs from
  ``step`` by the transient: the swimmer has to pick up the orbit's velocity);
* ``start_velocity``: the orbit's COM velocity v0 at the cycle boundaries;
* ``coast``: how far the swimmer glides from v0 when the drive stops (samples of the glide
  C(v), a function of the velocity only);
* ``slope`` and ``sensitivity``: the cycle map's dv(T)/dv(0) and dx(T)/dv(0) on the orbit.

A cycle at f started with COM velocity v moves the swimmer D(f, v): ``first_step`` at v = 0,
``step`` at v = v0, in between the quadratic through both with slope dx/dv0; above v0 the
excess velocity glides off (step + C(v) - C(v_end)) when it is large against the stroke speeds
3 A f, and adds dx/dv0 (v - v0) when it is small (:meth:`_Beliefs.disp`). The cycle ends at
v_end = v0 + slope (v - v0). The planner reasons about the *rest position*: where the swimmer
would come to rest if the drive stopped after the cycle in progress, x + C(v_end). Only
frequencies whose cycle-map slope is at most ``max_cycle_map_slope`` are used: above it
transients last several cycles and the per-cycle description does not hold.

Decisions at cycle boundaries
-----------------------------
A command lands at the next cycle boundary (from rest it starts a cycle at once), and a cycle's
summary arrives when it has ended, i.e. when the next cycle is already running. So at each
summary the planner predicts the state at the end of the cycle in progress and chooses the
frequency of the cycle after it: a two-cycle look-ahead minimising the time to bring the rest
position within ``aim_fraction * tolerance`` of the goal (what remains beyond two cycles is
costed at the best mean speed in its direction). Far from the goal this is the fastest
frequency; near it the frequencies whose step fits the remaining distance (the direction map
has every step size between 0 and its extremes on each side of a flip). Once the predicted rest
position is within ``tolerance`` it commands 0 (finish the cycle, then hold), waits until the
swimmer is at rest (``|v| <= rest_speed`` for ``rest_time``) and checks: within
``tolerance`` it holds; otherwise it makes a correction move. While holding it resumes when
the swimmer is more than ``tolerance + hysteresis`` from the goal (pushed away, a reset) or
the goal changes; the frequency changes only at cycle boundaries and at rest, and only for a
clear gain, so the command does not chatter. Positions at boundaries are the sums of the
reported displacements from an odom anchor, re-anchored on odom when they disagree. A cycle
reported at another frequency than commanded means the command landed late (the simulation
ran ahead of the planner): from then on cycles at least twice that long are used.

Learning
--------
Every summary is a measurement: a cycle following one at the same frequency measures
``step`` (and its reported end velocity v0), the first cycle of a move from rest measures
``first_step`` (and v1), the rest position after a stop measures the glide C(v_end), and a move
of one cycle from rest measures its whole rest-to-rest displacement. Measured values always
replace the model's at their frequency. When one disagrees with the model by more than
``mismatch_rel`` (relative) and ``mismatch_abs`` (m), the model is distrusted as a whole
(``model_source`` = measured): from then on only measured frequencies are planned with, aiming
at the near half of the tolerance band. A measured one-cycle move repeats exactly (the physics
does not depend on x), so it is used even where transients are long, and a landing anywhere
within 0.8 tolerance will do. Until a measured cycle has moved the swimmer the other way, no
plan puts the rest position beyond the goal by more than that: in a fluid whose other band is
weak (blood in tapered arteries has < 2 mm per cycle forward) an overshoot would strand it.
While far from the goal with fewer than three such moves measured that way, it *scouts*
(:meth:`SteeringPlanner._scout`): moves from rest at untried frequencies near the measured ones,
so that the final approach has a trend of step sizes to go by; with many moves to go at a
frequency whose step per cycle is unknown, it runs on at it to measure that. When no measured
frequency takes the swimmer the needed way the planner *probes*
(:meth:`SteeringPlanner._next_probe`): the model's band in that direction first, scaled by what
was measured (two cycles at its fastest frequency when far; when near, one cycle at the
frequency whose estimated move is half the distance, estimated from the trend of the measured
one-cycle moves in log f rather than from the model's shape, which another fluid shifts); once
a frequency of that band moved the swimmer the wrong way, deeper into the band (away from the
model's flip: another mass or fluid moves the flip), then the untried frequencies farthest from
everything tried.

Unreachable
-----------
When no usable frequency moves the swimmer the needed way by at least ``min_step`` per cycle
(by the model, or, once the model is distrusted, after probing), the goal is unreachable: the
planner says so in its status and log, commands 0 if it was driving, and does not command
motion that cannot help. It re-evaluates when the goal or the swimmer's side of it changes.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["MODES", "FrequencyTable", "LogEvent", "PlannerSettings", "PlannerStatus",
           "SteeringPlanner"]

#: Modes reported in :attr:`PlannerStatus.mode` (the DiagnosticStatus message of steer_node).
MODES = ("waiting", "idle", "driving_forward", "driving_backward", "settling", "holding",
         "probing", "unreachable")

_BIG = 1e12                      # cost of "cannot get there", s
_LEVEL_OK, _LEVEL_WARN, _LEVEL_ERROR = 0, 1, 2


# --------------------------------------------------------------------------------------------
# The model table


def _log_interp(x, y, xq):
    """Shape-preserving (PCHIP) interpolation of y(x) in log x; constant beyond the ends."""
    from scipy.interpolate import PchipInterpolator

    lx, lq = np.log(x), np.log(np.clip(xq, x[0], x[-1]))
    if x.size == 1:
        return np.full(np.shape(xq), float(y[0]))
    if x.size == 2:
        return np.interp(lq, lx, y)
    return PchipInterpolator(lx, y, extrapolate=False)(lq)


@dataclass(frozen=True)
class FrequencyTable:
    """What the planner's model predicts at each drive frequency (arrays over frequency).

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
                   amplitude=amplitude, best_forward=best_f, best_backward=best_b, label=label,
                   **columns)

    @property
    def mean_speed(self) -> np.ndarray:
        """Net displacement per cycle times frequency, m/s."""
        return self.step * self.frequency

    def interpolate(self, frequencies) -> FrequencyTable:
        """The table at other frequencies (PCHIP in log f; constant beyond the ends)."""
        fq = np.asarray(frequencies, dtype=float).reshape(-1)
        f = self.frequency
        sens = self.sensitivity
        sens_q = (_log_interp(f, sens, fq) if np.all(np.isfinite(sens))
                  else np.full(fq.shape, np.nan))
        return FrequencyTable(
            fq, _log_interp(f, self.step, fq), _log_interp(f, self.first_step, fq),
            _log_interp(f, self.coast, fq), np.interp(np.log(fq), np.log(f), self.slope),
            _log_interp(f, self.start_velocity, fq), sens_q, atol=self.atol,
            amplitude=self.amplitude, best_forward=self.best_forward,
            best_backward=self.best_backward, label=self.label)


def _coast_function(velocities, coasts):
    """C(v): the glide distance from velocity v (m/s) with the drive stopped, from samples.

    Piecewise linear through (0, 0) and the samples; beyond the outermost sample on each side it
    stays proportional to v (the ratio of that sample).
    """
    v = np.asarray(velocities, dtype=float).reshape(-1)
    c = np.asarray(coasts, dtype=float).reshape(-1)
    ok = np.isfinite(v) & np.isfinite(c) & (v != 0)
    v, c = v[ok], c[ok]
    order = np.argsort(v)
    v, c = v[order], c[order]
    keep = np.concatenate([[True], np.diff(v) > 0]) if v.size else np.zeros(0, bool)
    v, c = np.concatenate([v[keep], [0.0]]), np.concatenate([c[keep], [0.0]])
    order = np.argsort(v)
    v, c = v[order], c[order]
    lo_ratio = c[0] / v[0] if v[0] < 0 else 0.0
    hi_ratio = c[-1] / v[-1] if v[-1] > 0 else 0.0
    vmin, vmax = v[0], v[-1]

    def coast(q):
        q = np.asarray(q, dtype=float)
        inner = np.interp(q, v, c)
        return np.where(q > vmax, hi_ratio * q, np.where(q < vmin, lo_ratio * q, inner))

    return coast


# --------------------------------------------------------------------------------------------
# Settings and status


@dataclass(frozen=True)
class PlannerSettings:
    """Tuning of :class:`SteeringPlanner` (lengths in m, times in s, speeds in m/s).

    Attributes
    ----------
    tolerance : a goal is reached when the swimmer is at rest within this distance of it.
    hysteresis : while holding, resume only beyond ``tolerance + hysteresis``.
    rest_speed, rest_time : at rest = |COM velocity| <= rest_speed for rest_time (sim time).
    max_cycle_map_slope : frequencies whose model cycle-map slope exceeds this are not used.
    mismatch_rel, mismatch_abs : a measurement disagrees with the model when it differs by more
        than both ``mismatch_rel * |model|`` and ``mismatch_abs`` (None: tolerance / 2).
    aim_fraction : plans aim to bring the rest position within aim_fraction * tolerance.
    min_step : steps per cycle smaller than this count as no motion (None: tolerance / 50).
    candidates_per_decade : frequencies considered per decade (log-spaced, plus the map's best).
    max_probes : at most this many probes per direction of travel once the model is distrusted.
    """

    tolerance: float = 0.03
    hysteresis: float = 0.02
    rest_speed: float = 1e-3
    rest_time: float = 0.1
    max_cycle_map_slope: float = 0.5
    mismatch_rel: float = 0.25
    mismatch_abs: float | None = None
    aim_fraction: float = 0.5
    min_step: float | None = None
    candidates_per_decade: int = 48
    max_probes: int = 8

    def __post_init__(self):
        for name in ("tolerance", "rest_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        for name in ("hysteresis", "rest_time", "mismatch_rel"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        if not 0 < self.aim_fraction <= 1:
            raise ValueError(f"aim_fraction must be in (0, 1], got {self.aim_fraction!r}")
        if not self.max_cycle_map_slope > 0:
            raise ValueError("max_cycle_map_slope must be > 0")
        if self.candidates_per_decade < 2:
            raise ValueError("candidates_per_decade must be >= 2")

    @property
    def mismatch_threshold(self) -> float:
        return self.tolerance / 2 if self.mismatch_abs is None else float(self.mismatch_abs)

    @property
    def motion_threshold(self) -> float:
        return self.tolerance / 50 if self.min_step is None else float(self.min_step)


@dataclass
class PlannerStatus:
    """Snapshot of the planner for ``steer_status`` (NaN = not known).

    ``mode`` is one of :data:`MODES`; ``level`` 0 OK, 1 WARN, 2 ERROR (DiagnosticStatus
    levels). Positions and steps in m, frequencies in Hz, speeds in m/s, times in s.
    """

    mode: str = "waiting"
    level: int = _LEVEL_OK
    goal: float = math.nan
    position: float = math.nan
    rest_position_estimate: float = math.nan
    distance_to_goal: float = math.nan
    commanded_frequency: float = math.nan
    best_forward_frequency: float = math.nan
    best_forward_speed: float = math.nan
    best_backward_frequency: float = math.nan
    best_backward_speed: float = math.nan
    predicted_step: float = math.nan
    measured_step: float = math.nan
    model_source: str = "model"
    predicted_time_to_goal: float = math.nan
    tolerance: float = math.nan
    cycles: int = 0
    moves: int = 0
    probes: int = 0
    measured_frequencies: int = 0
    reason: str = ""

    def key_values(self) -> list[tuple[str, str]]:
        """(key, value) strings for diagnostic_msgs/KeyValue, in a fixed order."""
        out = []
        for name, value in self.__dict__.items():
            if name in ("mode", "level"):
                continue
            if isinstance(value, float):
                text = "" if math.isnan(value) else f"{value:.9g}"
            else:
                text = str(value)
            out.append((name, text))
        return out


@dataclass(frozen=True)
class LogEvent:
    """A message for the node's log: ``level`` is "info", "warning" or "error"."""

    level: str
    text: str


@dataclass
class _Report:
    start: float          # s
    end: float            # s
    x_end: float          # m
    v_start: float        # m/s
    v_end: float          # m/s: reported, else predicted until an odom sample after the end
    frequency: float      # Hz
    index: int | None     # candidate index, None for a frequency not among the candidates
    steady: bool          # the previous cycle had the same frequency
    from_rest: bool       # started from rest
    v_end_measured: bool = False     # the odom sample after the end was looked at
    v_end_known: bool = False        # v_end was reported or read off odom reliably


@dataclass
class _InProgress:
    frequency: float
    index: int | None
    from_rest: bool


@dataclass
class _Move:
    start_x: float
    direction: int
    cycles: int = 0
    probe: int | None = None      # candidate being probed
    probe_cycles: int = 0         # cycles the probe runs: 1 (a fitted step) or 2 (to cruise)
    probe_done: bool = False


@dataclass
class _Choice:
    index: int
    cost: float           # predicted time to bring the rest position within aim, s
    lands: bool           # the two-cycle plan lands within aim (no heuristic needed)


class _Beliefs:
    """Believed per-candidate cycle model (NaN = unknown) and the coast function C(v)."""

    def __init__(self, step, first, v0, sens, slope, coast, speed_scale):
        self.step, self.first, self.v0, self.sens, self.slope = step, first, v0, sens, slope
        self.coast = coast
        self.speed_scale = speed_scale          # stroke speed scale 3 A f, m/s

    def disp(self, j, v):
        """Displacement (m) of a cycle at candidate(s) j started with COM velocity v (m/s).

        Between rest (v = 0: ``first``) and the orbit's boundary velocity v0 (``step``): the
        quadratic through both with the orbit's dx/dv0 (linear when that is unknown). Beyond
        v0 the excess velocity either glides off within the cycle, s + C(v) - C(v_end), which
        holds when it is large compared with the stroke speeds (slow strokes), or adds
        dx/dv0 (v - v0), which holds when it is small; the two are blended by
        rho^2 / (1 + rho^2), rho = |v - v0| / (3 A f). A start velocity against v0 glides:
        first + C(v).
        """
        r, s, v0, d = self.first[j], self.step[j], self.v0[j], self.sens[j]
        v = np.asarray(v, dtype=float)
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
            rho2 = ((v - v0) / self.speed_scale[j]) ** 2
            w = rho2 / (1.0 + rho2)
            high = np.where(np.isfinite(d), w * glide + (1.0 - w) * (s + d * (v - v0)), glide)
            return np.where(u <= 0, low, np.where(u >= 1, high, mid))

    def v_end(self, j, v):
        """COM velocity at the end of that cycle (the cycle map, linearised at the orbit)."""
        v0 = self.v0[j]
        return v0 + self.slope[j] * (np.asarray(v, dtype=float) - v0)


# --------------------------------------------------------------------------------------------
# The planner


class SteeringPlanner:
    """Chooses drive frequencies that bring the swimmer to a goal; see the module docstring.

    Parameters
    ----------
    table : FrequencyTable
        The model; resampled onto ``settings.candidates_per_decade`` log-spaced frequencies
        between its first and last frequency (plus its best frequencies), the only frequencies
        ever commanded.
    settings : PlannerSettings
    """

    def __init__(self, table: FrequencyTable, settings: PlannerSettings | None = None):
        self.settings = settings or PlannerSettings()
        self.table = table
        f0, f1 = float(table.frequency[0]), float(table.frequency[-1])
        n = max(2, int(round(self.settings.candidates_per_decade * math.log10(f1 / f0))) + 1)
        grid = np.geomspace(f0, f1, n) if f1 > f0 else np.array([f0])
        extra = [b for b in (table.best_forward, table.best_backward) if b is not None]
        grid = np.unique(np.concatenate([grid, np.clip(extra, f0, f1)]))
        keep = np.concatenate([[True], np.diff(np.log(grid)) > 1e-9])
        self.model = table.interpolate(grid[keep])
        self._model_coast = _coast_function(table.start_velocity, table.coast)
        m = self.model
        # one-cycle move from rest to rest: the first cycle, then the glide from its end
        # velocity v0 (1 - slope) (the cycle map linearised at the orbit; exact for linear drag)
        self._model_r2r = m.first_step + self._model_coast(m.start_velocity * (1.0 - m.slope))
        self.frequencies = self.model.frequency
        self.periods = 1.0 / self.frequencies
        size = self.frequencies.size
        self._meas = {k: np.full(size, np.nan) for k in ("step", "first", "coast", "v0",
                                                          "v1", "d1")}
        self._coast_pairs: list[tuple[float, float]] = []
        self._model_usable = self.model.slope <= self.settings.max_cycle_map_slope
        self._min_period = 0.0               # raised when commands are seen to land late
        self._usable = self._model_usable.copy()
        self.model_trusted = True
        self._probed: set[int] = set()
        self._probes_by_dir = {1: 0, -1: 0}

        self.goal: float | None = None
        self.phase = "init"          # init, idle, moving, stopping, holding, unreachable
        self.x = math.nan
        self.v = math.nan
        self.t = math.nan
        self._odom: deque = deque(maxlen=20000)
        self._dt = math.nan                   # typical odom sample spacing, s
        self._pending: float | None = None    # frequency the sim runs from the next boundary
        self._inprog: _InProgress | None = None
        self._last: _Report | None = None
        self._move: _Move | None = None
        self._x_next = math.nan              # predicted position after the cycle in progress
        self._v_next = math.nan              # and velocity
        self._rest_prediction = math.nan     # and the rest position after it
        self._rest_since: float | None = None
        self._rest_count = 0
        self._learn_coast = False
        self._choice: _Choice | None = None
        self._cruise_dir = 0
        self._reason = ""
        self._unreachable_logged: tuple | None = None
        self._out: list[float] = []
        self._log: list[LogEvent] = []
        self.cycles_seen = 0
        self.moves = 0
        self.goal_reached_at: float | None = None

        self._info(self._describe_model())

    # ------------------------------------------------------------------ public API
    def set_goal(self, goal: float | None) -> list[float]:
        """New goal position (m); None or NaN clears it. Returns the commands to publish."""
        self._out = []
        if goal is None or not math.isfinite(goal):
            if self.goal is not None:
                self._info("goal cleared")
            self.goal = None
            if self.phase == "moving":
                self._send(0.0)
                self.phase = "stopping"
                self._begin_rest_wait(learn=True)
            elif self.phase != "init":
                self.phase = "idle"
            return self._flush()
        goal = float(goal)
        if self.goal is not None and goal == self.goal:
            return self._flush()
        self.goal = goal
        self.goal_reached_at = None
        self._unreachable_logged = None
        self._info(f"goal {goal:.6g} m" + ("" if math.isnan(self.x) else
                                             f" (swimmer at {self.x:.6g} m)"))
        if self.phase == "moving":
            self._decide_next()
        elif self.phase in ("holding", "unreachable", "idle"):
            if self._inprog is not None:          # cycles running that we did not start
                self.phase = "moving"
                self._decide_next()
            elif abs(self.v) <= self.settings.rest_speed:
                self._evaluate_at_rest()
            else:
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        return self._flush()

    def on_odom(self, t: float, x: float, v: float) -> list[float]:
        """A state sample: simulation time t (s), COM position x (m), velocity v (m/s)."""
        self._out = []
        t, x, v = float(t), float(x), float(v)
        if self._odom and t < self._odom[-1][0]:
            self._odom.clear()                      # time went backwards: a new simulation
        if self._odom and t > self._odom[-1][0]:    # typical sample spacing (EMA)
            dt = t - self._odom[-1][0]
            self._dt = dt if math.isnan(self._dt) else 0.9 * self._dt + 0.1 * min(dt, 10 * self._dt)
        self._odom.append((t, x, v))
        self.t, self.x, self.v = t, x, v
        last = self._last
        if last is not None and not last.v_end_measured and t >= last.end:
            # the first sample after the boundary: position and velocity there, interpolated
            # (unless samples were lost around it: within a cycle the COM swings a lot)
            last.v_end_measured = True
            if not self._reliable_at(last.end, last.end - last.start):
                return self._after_odom(t, x, v, last)
            x_odom = self._position_at(last.end)
            if abs(x_odom - last.x_end) > 0.01:
                # positions are summed over contiguous cycles from an odom anchor; re-anchor
                # when they disagree (a reset, a lost summary, a start before the history)
                shift = x_odom - last.x_end
                last.x_end = x_odom
                if self.phase == "moving" and math.isfinite(self._x_next):
                    self._x_next += shift
                    self._rest_prediction += shift
            if not last.v_end_known:
                last.v_end = self._velocity_at(last.end)
                last.v_end_known = True
                self._store_end_velocity(last)
        return self._after_odom(t, x, v, last)

    def _store_end_velocity(self, last: _Report):
        if last.index is not None and last.steady:
            self._meas["v0"][last.index] = last.v_end
        elif last.index is not None and last.from_rest:
            self._meas["v1"][last.index] = last.v_end

    def _after_odom(self, t, x, v, last) -> list[float]:
        s = self.settings
        if self.phase == "init":
            self.phase = "idle"
            if self.goal is not None:
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        if self.goal is None:
            return self._flush()
        if self.phase == "stopping":
            after = last is None or t > last.end
            if after and self._at_rest(t, v):
                self._arrived_at_rest()
        elif self.phase == "holding":
            if abs(x - self.goal) > s.tolerance + s.hysteresis:
                self._info(f"swimmer at {x:.6g} m, {abs(x - self.goal):.3g} m from the goal "
                           f"{self.goal:.6g} m (beyond tolerance + hysteresis): resuming")
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        elif self.phase == "unreachable":
            d = self.goal - x
            if abs(d) <= s.tolerance or np.sign(d) != self._unreachable_dir():
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        return self._flush()

    def on_cycle(self, start_time: float, displacement: float, period: float,
                 end_velocity: float = math.nan) -> list[float]:
        """A completed cycle: start time (s), net displacement (m), period (s) and the COM
        velocity at its end (m/s; NaN when not reported: then read off odom, which is only as
        good as the odom sampling around the boundary)."""
        self._out = []
        start, disp, period = float(start_time), float(displacement), float(period)
        end_velocity = float(end_velocity)
        if not (math.isfinite(period) and period > 0 and math.isfinite(disp)):
            return self._flush()
        freq = 1.0 / period
        idx = self._index_of(freq)
        last = self._last
        contiguous = last is not None and abs(start - last.end) <= 1e-9 * max(1.0, abs(start))
        if contiguous:
            x_start, v_start = last.x_end, last.v_end
        else:
            x_start, v_start = self._position_at(start), self._velocity_at(start)
        x_end = x_start + disp
        self.cycles_seen += 1
        steady = contiguous and idx is not None and last.index == idx
        from_rest = (not contiguous) and abs(v_start) <= 10 * self.settings.rest_speed
        if idx is not None:
            if from_rest:
                self._learn("first", idx, disp, freq)
            elif steady:
                self._learn("step", idx, disp, freq)
        beliefs = self._beliefs()
        reported = math.isfinite(end_velocity)
        if reported:
            v_end = end_velocity
        else:
            v_end = float(beliefs.v_end(idx, v_start)) if idx is not None else v_start
            if not math.isfinite(v_end):
                v_end = v_start
        self._last = _Report(start, start + period, x_end, v_start, v_end, freq, idx, steady,
                             from_rest, v_end_known=reported)
        if reported:
            self._store_end_velocity(self._last)
            beliefs = self._beliefs()
        move = self._move
        if move is not None:
            move.cycles += 1
            if move.probe is not None and move.probe == idx:
                self._probed.add(idx)
                if steady or move.probe_cycles == 1:
                    move.probe_done = True
        expected = self._inprog.frequency if self._inprog is not None else 0.0
        if self.goal is not None and self._pending is not None and (
                self._index_of(expected) != idx or expected == 0.0):
            # commands take longer than a cycle at this frequency to land: from now on use
            # cycles at least twice as long
            self._min_period = max(self._min_period, 2.0 * period)
            self._warn(f"the cycle that ended at t = {start + period:.6g} s ran at {freq:.4g} Hz,"
                       f" not {expected:.4g} Hz: a command arrived after the boundary (the "
                       f"simulation ran ahead of this node); not using frequencies above "
                       f"{1.0 / self._min_period:.4g} Hz from now on")
        # the cycle now in progress: what the sim was asked to run from this boundary
        following = self._pending if self._pending is not None else freq
        if following > 0:
            self._inprog = _InProgress(following, self._index_of(following), False)
        else:
            self._inprog = None
        if self._inprog is not None:
            self._predict_in_progress(x_end, v_end, beliefs)
        if self.goal is None:
            if self.phase != "init":
                self.phase = "idle"
            return self._flush()
        if self._inprog is None:
            self.phase = "stopping"
            self._begin_rest_wait(learn=True)
            return self._flush()
        if self.phase != "moving":
            self.phase = "moving"
            if self._move is None:
                self._move = _Move(x_start, int(np.sign(self.goal - x_end)))
        self._decide_next()
        return self._flush()

    def status(self) -> PlannerStatus:
        """The current :class:`PlannerStatus`."""
        st = PlannerStatus(tolerance=self.settings.tolerance, cycles=self.cycles_seen,
                           moves=self.moves, probes=len(self._probed),
                           model_source="model" if self.model_trusted else "measured",
                           reason=self._reason)
        st.mode = self._mode()
        st.goal = math.nan if self.goal is None else self.goal
        st.position = self.x
        beliefs = self._beliefs()
        if self.phase == "moving" and math.isfinite(self._x_next):
            st.rest_position_estimate = float(self._x_next + beliefs.coast(self._v_next))
        elif not math.isnan(self.x):
            st.rest_position_estimate = self.x
        if self.goal is not None and not math.isnan(self.x):
            st.distance_to_goal = self.goal - self.x
        st.commanded_frequency = math.nan if self._pending is None else self._pending
        for sign, prefix in ((1, "best_forward"), (-1, "best_backward")):
            best = self._best(sign, beliefs.step)
            if best is not None:
                setattr(st, prefix + "_frequency", float(self.frequencies[best]))
                setattr(st, prefix + "_speed",
                        float(beliefs.step[best] * self.frequencies[best]))
        if self._pending:
            idx = self._index_of(self._pending)
            if idx is not None:
                st.predicted_step = float(self.model.step[idx])
                meas = self._meas["step"][idx]
                st.measured_step = float(meas)
        if self._choice is not None and self.phase == "moving":
            st.predicted_time_to_goal = self._choice.cost
        elif self.phase == "holding":
            st.predicted_time_to_goal = 0.0
        st.measured_frequencies = int(np.count_nonzero(np.isfinite(self._meas["step"])
                                                       | np.isfinite(self._meas["first"])))
        if st.mode == "unreachable":
            st.level = _LEVEL_ERROR
        elif st.mode == "probing" or not self.model_trusted:
            st.level = _LEVEL_WARN
        return st

    def drain_log(self) -> list[LogEvent]:
        """Log messages since the last call (oldest first)."""
        out, self._log = self._log, []
        return out

    def measured(self, kind: str = "step") -> dict[float, float]:
        """Measured values by frequency (Hz): kind ``step`` (m per steady cycle), ``first`` (m,
        first cycle from rest), ``coast`` (m, glide after the last cycle at that frequency)
        or ``v0`` (m/s, velocity at the boundary after a steady cycle)."""
        arr = self._meas[kind]
        return {float(self.frequencies[i]): float(arr[i])
                for i in np.flatnonzero(np.isfinite(arr))}

    @property
    def mode(self) -> str:
        """The mode reported in the status (one of :data:`MODES`)."""
        return self._mode()

    @property
    def commanded(self) -> float | None:
        """The last frequency commanded (Hz), None before the first command."""
        return self._pending

    # ------------------------------------------------------------------ beliefs
    def _beliefs(self) -> _Beliefs:
        m, meas = self.model, self._meas
        # boundary velocity of the orbit, and the cycle map's slope: v1 = v0 (1 - slope) after
        # a first cycle from rest
        slope = m.slope.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            from_v1 = meas["v1"] / (1.0 - slope)
            both = np.isfinite(meas["v0"]) & np.isfinite(meas["v1"]) & (meas["v0"] != 0)
            slope = np.where(both, np.clip(1.0 - meas["v1"] / meas["v0"], 0.0, 0.99), slope)
        v0 = np.where(np.isfinite(meas["v0"]), meas["v0"],
                      np.where(np.isfinite(meas["v1"]), from_v1, m.start_velocity))
        if self.model_trusted:
            step = np.where(np.isfinite(meas["step"]), meas["step"], m.step)
            first = np.where(np.isfinite(meas["first"]), meas["first"], m.first_step)
            sens = np.where(np.isfinite(meas["step"]) | np.isfinite(meas["first"]), np.nan,
                            m.sensitivity)
            coast = self._model_coast
        else:
            step, first = meas["step"].copy(), meas["first"].copy()
            sens = np.full(step.shape, np.nan)
            coast = self._model_coast
            if self._coast_pairs:
                vs, cs = zip(*self._coast_pairs, strict=True)
                coast = _coast_function(vs, cs)
            # a move from rest is the orbit less its glide (exact for linear drag)
            first = np.where(np.isnan(first) & np.isfinite(step), step - coast(v0), first)
        self._usable = (self._model_usable & (slope <= self.settings.max_cycle_map_slope)
                        & (self.periods >= self._min_period))
        return _Beliefs(step, first, v0, sens, slope, coast,
                        3.0 * m.amplitude * self.frequencies)

    def _best(self, sign, step):
        """Candidate with the largest believed mean speed in direction ``sign`` (or None)."""
        speed = sign * step * self.frequencies
        ok = self._usable & np.isfinite(speed) & (sign * step > self.settings.motion_threshold)
        if not np.any(ok):
            return None
        return int(np.flatnonzero(ok)[np.argmax(speed[ok])])

    def _quanta(self) -> np.ndarray:
        """Measured one-cycle moves from rest to rest (m; NaN where not known).

        A move of one cycle from rest where one was made (``d1``); else, the first cycle
        measured, plus the glide from its measured end velocity where glides were measured
        from velocities at least that large on that side (the glide C(v) depends on v only, but
        extrapolated it can be off by its own size).
        """
        meas = self._meas
        v1 = meas["v1"]
        pairs = np.array(self._coast_pairs, dtype=float).reshape(-1, 2)
        reach_hi = max(pairs[pairs[:, 0] > 0, 0], default=0.0)
        reach_lo = min(pairs[pairs[:, 0] < 0, 0], default=0.0)
        inside = np.isfinite(v1) & (v1 <= reach_hi) & (v1 >= reach_lo) & bool(pairs.size)
        coast = self._beliefs().coast if not self.model_trusted else self._model_coast
        with np.errstate(invalid="ignore"):
            glided = np.where(inside, meas["first"] + coast(np.where(inside, v1, 0.0)), np.nan)
        return np.where(np.isfinite(meas["d1"]), meas["d1"], glided)

    def _way_back_known(self, direction: int) -> bool:
        """True when a measured cycle moved the swimmer ``direction`` by more than min_step."""
        thr = self.settings.motion_threshold
        with np.errstate(invalid="ignore"):
            moved = direction * np.concatenate([self._quanta(), self._meas["step"]])
        return bool(np.any(moved > thr))

    def _index_of(self, freq: float) -> int | None:
        if not (freq > 0 and math.isfinite(freq)):
            return None
        i = int(np.argmin(np.abs(np.log(self.frequencies / freq))))
        return i if abs(math.log(self.frequencies[i] / freq)) < 1e-6 else None

    # ------------------------------------------------------------------ learning
    def _learn(self, kind: str, idx: int, value: float, freq: float, model=None):
        self._meas[kind][idx] = value
        m = self.model
        if model is None:
            model = {"step": m.step, "first": m.first_step, "coast": m.coast}[kind][idx]
        s = self.settings
        diff = abs(value - model)
        if self.model_trusted and diff > s.mismatch_threshold and diff > s.mismatch_rel * abs(
                model):
            self.model_trusted = False
            what = {"step": "net displacement per cycle", "first": "first cycle from rest",
                    "coast": "glide after stopping"}[kind]
            self._reason = (f"model disagrees with measurements: {what} at {freq:.4g} Hz "
                            f"measured {value:+.4g} m, model {model:+.4g} m")
            self._warn(self._reason + "; switching to measured values (probing other "
                       "frequencies when needed)")

    # ------------------------------------------------------------------ odom history
    def _position_at(self, t: float) -> float:
        return self._interp_odom(t, 1)

    def _velocity_at(self, t: float) -> float:
        return self._interp_odom(t, 2)

    def _reliable_at(self, t: float, period: float) -> bool:
        """True when odom samples bracket t closely (no samples lost around it)."""
        hist = self._odom
        if len(hist) < 2 or t < hist[0][0] or t > hist[-1][0] or math.isnan(self._dt):
            return False
        a, b = self._bracket(t)
        return b[0] - a[0] <= max(3.0 * self._dt, 1e-9) and b[0] - a[0] <= 0.1 * period

    def _bracket(self, t):
        hist = self._odom
        lo, hi = 0, len(hist) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if hist[mid][0] <= t:
                lo = mid
            else:
                hi = mid
        return hist[lo], hist[hi]

    def _interp_odom(self, t, col):
        hist = self._odom
        if not hist:
            return 0.0 if col == 2 or math.isnan(self.x) else self.x
        if t >= hist[-1][0]:
            tl, xl, vl = hist[-1]
            return xl + vl * (t - tl) if col == 1 else vl
        if t <= hist[0][0]:
            return hist[0][col]
        a, b = self._bracket(t)
        w = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
        return a[col] + w * (b[col] - a[col])

    # ------------------------------------------------------------------ rest
    def _begin_rest_wait(self, learn: bool):
        self._rest_since = None
        self._rest_count = 0
        self._learn_coast = learn

    def _at_rest(self, t, v) -> bool:
        if abs(v) > self.settings.rest_speed:
            self._rest_since = None
            self._rest_count = 0
            return False
        if self._rest_since is None:
            self._rest_since = t
        self._rest_count += 1
        return self._rest_count >= 2 and t - self._rest_since >= self.settings.rest_time

    def _arrived_at_rest(self):
        x = self.x
        last = self._last
        if self._learn_coast and last is not None and last.index is not None:
            glide = x - last.x_end
            self._learn("coast", last.index, glide, last.frequency,
                        model=float(self._model_coast(last.v_end)))
            if last.v_end != 0 and last.v_end_known:
                self._coast_pairs = [p for p in self._coast_pairs
                                     if abs(p[0] - last.v_end) > 1e-3 * abs(last.v_end)]
                self._coast_pairs.append((last.v_end, glide))
            move = self._move
            if move is not None and move.cycles == 1 and last.from_rest:
                self._meas["d1"][last.index] = x - move.start_x
            if move is not None and math.isfinite(self._x_next):
                self._info(f"at rest at {x:.6g} m (predicted {self._rest_prediction:.6g} m)")
        self._move = None
        self._x_next = self._v_next = math.nan
        self._evaluate_at_rest()

    # ------------------------------------------------------------------ decisions
    def _send(self, frequency: float):
        frequency = float(frequency)
        if self._pending is None or frequency != self._pending:
            self._out.append(frequency)
        self._pending = frequency

    def _flush(self) -> list[float]:
        out, self._out = self._out, []
        return out

    def _predict_in_progress(self, x_start, v_start, beliefs):
        """Position and velocity at the end of the cycle in progress, and the rest position."""
        idx = self._inprog.index
        if idx is None:
            self._x_next, self._v_next = x_start, v_start
        else:
            disp = float(beliefs.disp(idx, v_start))
            v_end = float(beliefs.v_end(idx, v_start))
            if not math.isfinite(disp):                # unknown (a probe): its first cycle
                first = self._meas["first"][idx]
                disp = first if math.isfinite(first) else 0.0
                v1 = self._meas["v1"][idx]
                v_end = v1 if math.isfinite(first) and math.isfinite(v1) else 0.0
            self._x_next = x_start + disp
            self._v_next = v_end if math.isfinite(v_end) else v_start
        self._rest_prediction = float(self._x_next + beliefs.coast(self._v_next))

    def _evaluate_at_rest(self):
        """At rest with a goal: hold, start a move, probe, or declare the goal unreachable."""
        s = self.settings
        d = self.goal - self.x
        self._choice = None
        if abs(d) <= s.tolerance:
            if self.phase != "holding":
                self.goal_reached_at = self.t
                self._info(f"goal {self.goal:.6g} m reached: at rest at {self.x:.6g} m "
                           f"({d:+.3g} m from it, tolerance {s.tolerance:g} m); holding")
            self.phase = "holding"
            self._send(0.0)
            return
        direction = int(np.sign(d))
        choice = self._choose(self.x, 0.0, current=None, from_rest=True)
        if choice is not None:
            i = choice.index
            quantum = self._quanta()[i]
            slow = (not self.model_trusted and not choice.lands
                    and math.isnan(self._meas["step"][i]))
            scout = self._scout(direction, d) if slow else None
            if scout is not None:
                self._info(f"{abs(d):.3g} m to go: one cycle at {self.frequencies[scout]:.4g} Hz"
                           " to measure its move from rest (for the final approach)")
                self._start_move(scout, direction, probe=scout, probe_cycles=1)
                return
            if slow and direction * quantum > 0 and abs(d) > 3.0 * abs(quantum):
                # many one-cycle moves to go: run on at that frequency instead, which measures
                # its step per cycle (the cycles after the first are not slowed by a start)
                self._info(f"{self.frequencies[i]:.4g} Hz moves the swimmer {quantum:+.3g} m "
                           f"per move from rest, {abs(d):.3g} m to go: running on at it to "
                           "measure its step per cycle")
                self._start_move(i, direction, probe=i, probe_cycles=2)
                return
            self._start_move(i, direction, probe=None)
            return
        if not self.model_trusted:
            probe = self._next_probe(direction, d)
            if probe is not None:
                idx, cycles = probe
                self._probes_by_dir[direction] += 1
                self._warn(f"no measured frequency takes the swimmer {abs(d):.3g} m "
                           f"{self._word(direction)}: probing {self.frequencies[idx]:.4g} Hz "
                           f"for {cycles} cycle{'s' if cycles > 1 else ''}")
                self._start_move(idx, direction, probe=idx, probe_cycles=cycles)
                return
        self._declare_unreachable(direction)

    def _start_move(self, idx: int, direction: int, probe: int | None, probe_cycles: int = 0):
        self.moves += 1
        self._move = _Move(self.x, direction, probe=probe, probe_cycles=probe_cycles)
        self.phase = "moving"
        f = float(self.frequencies[idx])
        self._send(f)                       # from rest: starts a cycle at once
        self._inprog = _InProgress(f, idx, True)
        self._predict_in_progress(self.x, 0.0, self._beliefs())
        self._decide_next()

    def _decide_next(self):
        """Choose the frequency of the cycle after the one in progress (0 = stop after it)."""
        s = self.settings
        if self.goal is None or self._inprog is None or not math.isfinite(self._x_next):
            return                  # nothing known about the cycle running: wait for its end
        beliefs = self._beliefs()
        rest = float(self._x_next + beliefs.coast(self._v_next))
        self._rest_prediction = rest
        d = self.goal - rest
        move = self._move
        if move is not None and move.probe is not None and not move.probe_done:
            # a probe runs one cycle (a fitted step) or two at its frequency (to measure its
            # step per cycle), unless that would overshoot or its first cycle went the wrong way
            first = self._meas["first"][move.probe]
            if move.probe_cycles == 1:
                self._choice = None
                self._send(0.0)
                return
            if math.isfinite(first) and move.direction * first <= s.motion_threshold:
                move.probe_done = True
                self._warn(f"probe {self.frequencies[move.probe]:.4g} Hz moved the swimmer "
                           f"{first:+.3g} m in its first cycle: not {self._word(move.direction)}")
                self._choice = None
                self._send(0.0)
                return
            guess = first if math.isfinite(first) else 0.0
            if move.direction * (d - guess) >= 0.0:      # another cycle would not overshoot
                self._choice = _Choice(move.probe, math.nan, False)
                self._send(float(self.frequencies[move.probe]))
                return
        if abs(d) <= s.tolerance:
            self._choice = None
            self._send(0.0)
            return
        choice = self._choose(self._x_next, self._v_next, current=self._inprog.index,
                              from_rest=False)
        self._choice = choice
        if choice is None:
            self._send(0.0)
            return
        self._cruise_dir = int(np.sign(beliefs.step[choice.index]))
        self._send(float(self.frequencies[choice.index]))

    def _choose(self, x0: float, v0: float, current: int | None,
                from_rest: bool) -> _Choice | None:
        """Best next cycle from position x0 (m) and velocity v0 (m/s); None if none helps.

        Minimises T(f1) + V where V is 0 when the rest position after f1 is within aim of the
        goal, else the best T(f2) + (0 if within aim after f2, else H(e2)); H(e) = |e| / v_best
        + T_best / 2 at the best believed mean speed in the direction of the remainder e
        (one-cycle moves from rest to rest, three periods each, where no steady cycle moves
        that way). A cycle must bring the rest position closer to the goal.
        """
        st = self.settings
        aim = st.aim_fraction * st.tolerance
        b = self._beliefs()
        T = self.periods
        goal = self.goal
        if not self.model_trusted:
            # on measured values, aim for the near half of the band: a longer move than
            # believed (a late command, an unmeasured transient) then still lands in it
            goal -= np.sign(goal - (x0 + float(b.coast(v0)))) * 0.5 * aim
        known = np.isfinite(b.first) & np.isfinite(b.step)
        ok1 = self._usable & (np.isfinite(b.first) if from_rest else known)
        quantum = self._quanta()
        if from_rest and not self.model_trusted:
            # a measured one-cycle move repeats exactly (the physics does not depend on x),
            # however long the transients at that frequency: usable as a single cycle
            ok1 = ok1 | np.isfinite(quantum)
        okS = self._usable & known
        idx1 = np.flatnonzero(ok1)
        if idx1.size == 0:
            return None
        e0 = goal - (x0 + float(b.coast(v0)))
        x1 = x0 + b.disp(idx1, v0)
        v1 = b.v_end(idx1, v0)
        e1 = goal - (x1 + b.coast(v1))
        if from_rest and not self.model_trusted:
            e1 = np.where(np.isfinite(quantum[idx1]), goal - (x0 + quantum[idx1]), e1)
        # overshooting is safe only when the way back is known; else no plan puts the rest
        # position beyond the goal by more than 0.8 tolerance (it would leave the band)
        sign0 = float(np.sign(self.goal - (x0 + float(b.coast(v0)))))
        guard = sign0 != 0 and not self._way_back_known(-int(sign0))
        within = 0.8 * st.tolerance

        def past(e):
            return guard & (sign0 * (e - (goal - self.goal)) < -within)

        thr = st.motion_threshold
        speeds = {}
        for sign in (1, -1):
            sel = okS & (sign * b.step > thr)
            if np.any(sel):
                sp = sign * b.step[sel] / T[sel]
                k = int(np.argmax(sp))
                speeds[sign] = (float(sp[k]), float(T[sel][k]))
            else:                   # one-cycle moves from rest to rest (a few periods each)
                sel = self._usable & np.isfinite(b.first)
                if np.any(sel):
                    r2r = sign * (b.first[sel] + b.coast(b.v_end(np.flatnonzero(sel), 0.0)))
                    sp = r2r / (3.0 * T[sel])
                    k = int(np.argmax(sp))
                    if r2r[k] > thr:
                        speeds[sign] = (float(sp[k]), float(3.0 * T[sel][k]))

        def heuristic(e):
            out = np.full(np.shape(e), _BIG)
            for sign, (speed, period) in speeds.items():
                out = np.where(np.sign(e) == sign, np.abs(e) / speed + 0.5 * period, out)
            return np.where(np.abs(e) <= aim, 0.0, out)

        land1 = np.abs(e1) <= aim
        if from_rest and not self.model_trusted:
            # a measured move repeats: landing anywhere well inside the tolerance will do
            land1 |= np.isfinite(quantum[idx1]) & (
                np.abs(e1 - (goal - self.goal)) <= within)
        rest_cost = np.where(land1, 0.0, _BIG)
        lands = land1.copy()
        idxS = np.flatnonzero(okS)
        if idxS.size:
            x2 = x1[:, None] + b.disp(idxS[None, :], v1[:, None])
            v2 = b.v_end(idxS[None, :], v1[:, None])
            e2 = goal - (x2 + b.coast(v2))
            land2 = np.abs(e2) <= aim
            c2 = T[idxS][None, :] + heuristic(e2)
            c2 = np.where(np.isfinite(c2) & ~past(e2), c2, _BIG)
            lands |= np.any(land2, axis=1)
            rest_cost = np.minimum(rest_cost, c2.min(axis=1))
        if from_rest:       # or one cycle, the glide to rest (about two periods), and replan
            stop = 2.0 * T[idx1] + heuristic(e1)
            rest_cost = np.minimum(rest_cost, np.where(np.isfinite(stop), stop, _BIG))
        cost = T[idx1] + rest_cost
        cost = np.where(np.isfinite(e1) & (np.abs(e1) < abs(e0)) & ~past(e1), cost, _BIG)
        if current is not None:     # change frequency only for a clear gain (no dithering)
            keep = np.flatnonzero(idx1 == current)
            if keep.size and cost[keep[0]] < _BIG / 2:
                cost[keep[0]] -= max(0.02 * cost[keep[0]], 0.05 * T[current])
        k = int(np.argmin(cost))
        if cost[k] >= _BIG / 2:
            return None
        return _Choice(int(idx1[k]), float(cost[k]), bool(lands[k]))

    def _next_probe(self, direction: int, distance: float) -> tuple[int, int] | None:
        """(candidate, cycles) to probe for moving the rest position by ``distance`` m.

        The model, scaled by the median ratio measured / model of the steps measured in that
        direction, ranks the candidates not yet tried: for a distance of a few of its steps or
        more, the fastest (two cycles: the second measures the step per cycle); otherwise the
        one whose one-cycle move from rest to rest best fits half the distance (one cycle). The
        model's own band in that direction comes first. Once a frequency of that band has failed
        (moved the swimmer the wrong way or not at all), the real band is taken to lie farther
        from the model's flip (another fluid or mass shifts the flip): the next probe is the
        untried frequency of the model's band 0.15 decade deeper than the deepest failure (one
        cycle); once the band is exhausted, the untried frequency farthest (in log f) from every
        frequency tried, at least 0.1 decade from a failed one.
        """
        if self._probes_by_dir[direction] >= self.settings.max_probes:
            return None
        meas, m = self._meas, self.model
        known = np.isfinite(meas["step"]) | np.isfinite(meas["first"])
        logf = np.log(self.frequencies)
        thr = self.settings.motion_threshold

        def moved(i):       # how far that frequency took the swimmer the needed way
            for kind in ("d1", "step", "first"):
                if math.isfinite(meas[kind][i]):
                    return direction * meas[kind][i]
            return 0.0

        tried = [i for i in range(self.frequencies.size) if known[i] or i in self._probed]
        # the model was wrong there: it predicted motion that way, the swimmer did not make it
        failed = [i for i in tried if direction * m.step[i] > thr and moved(i) <= thr]
        cand = np.array([i for i in np.flatnonzero(self._usable & ~known)
                         if i not in self._probed
                         and all(abs(logf[i] - logf[j]) > 0.1 * math.log(10) for j in failed)],
                        dtype=int)
        if cand.size == 0:
            return None
        if failed:
            deeper = self._deeper_in_band(direction, cand, failed)
            if deeper is not None:
                return deeper, 1
            # explore: as far (in log f) from everything tried as possible
            far = max(cand, key=lambda i: min(abs(logf[i] - logf[j]) for j in tried))
            return int(far), 1
        ratios = []
        for kind, model in (("step", m.step), ("first", m.first_step)):
            ok = (np.isfinite(meas[kind]) & (direction * meas[kind] > 0)
                  & (direction * model > 0))
            ratios += list(meas[kind][ok] / model[ok])
        k = float(np.median(ratios)) if ratios else 1.0
        band = cand[direction * m.step[cand] > thr]
        pool = band if band.size else cand
        step = k * m.step[pool]
        r2r = k * self._model_r2r[pool]
        fastest = int(np.argmax(direction * step * self.frequencies[pool]))
        if band.size and abs(distance) > 3.0 * abs(step[fastest]):
            return int(pool[fastest]), 2
        if band.size:       # half the distance: the estimate may well be off by 2
            est, near = self._estimate_quanta(pool, r2r)
            if near.any():
                pool, est = pool[near], est[near]
            return int(pool[int(np.argmin(np.abs(est - 0.5 * distance)))]), 1
        if not tried:
            return int(pool[pool.size // 2]), 1
        far = max(pool, key=lambda i: min(abs(logf[i] - logf[j]) for j in tried))
        return int(far), 1

    def _scout(self, direction: int, distance: float) -> int | None:
        """A one-cycle move that measures another step size while there is room for it.

        The final approach needs the trend of the one-cycle moves over frequency, so while fewer
        than three are measured in ``direction`` and the swimmer is far from the goal, moves
        from rest go to untried frequencies within 0.3 decade of the measured ones: the one with
        the smallest estimated move that is still safe, twice its estimate (and twice the
        largest measured move) fitting in the distance less the tolerance.
        """
        quanta = self._quanta()
        with np.errstate(invalid="ignore"):
            mine = np.flatnonzero(direction * quanta > self.settings.motion_threshold)
        if mine.size == 0 or mine.size >= 3:
            return None
        room = abs(distance) - self.settings.tolerance
        if 2.0 * float(np.max(np.abs(quanta[mine]))) > room:
            return None
        m = self.model
        tried = np.isfinite(self._meas["first"]) | np.isfinite(self._meas["step"])
        cand = np.array([i for i in np.flatnonzero(~tried) if i not in self._probed
                         and direction * m.step[i] > self.settings.motion_threshold], dtype=int)
        if cand.size == 0:
            return None
        ratio = quanta[mine] / self._model_r2r[mine]
        k = float(np.median(ratio[np.isfinite(ratio) & (ratio > 0)])) if np.any(
            np.isfinite(ratio) & (ratio > 0)) else 1.0
        est, near = self._estimate_quanta(cand, k * self._model_r2r[cand])
        size = direction * est
        ok = near & (size > self.settings.motion_threshold) & (2.0 * size <= room)
        if not np.any(ok):
            return None
        return int(cand[ok][np.argmin(size[ok])])

    def _deeper_in_band(self, direction: int, cand: np.ndarray, failed: list[int]) -> int | None:
        """The candidate of the model's band (``direction``) next beyond its failed frequencies.

        Depth is the distance in log f to the nearest flip of the model's direction map; the
        next probe is the shallowest untried one at least 0.15 decade deeper than every failure.
        """
        m, thr = self.model, self.settings.motion_threshold
        logf = np.log(self.frequencies)
        sign = np.sign(np.where(np.abs(m.step) > thr, m.step, 0.0))
        moving = np.flatnonzero(sign != 0)
        changes = np.flatnonzero(np.diff(sign[moving]) != 0)
        if changes.size == 0:
            return None
        flips = 0.5 * (logf[moving][changes] + logf[moving][changes + 1])
        depth = np.min(np.abs(logf[:, None] - flips[None, :]), axis=1)
        need = max(depth[j] for j in failed) + 0.15 * math.log(10.0)
        ok = [i for i in cand if direction * m.step[i] > thr and depth[i] >= need - 1e-12]
        return int(min(ok, key=lambda i: depth[i])) if ok else None

    def _estimate_quanta(self, cand: np.ndarray, scaled: np.ndarray):
        """One-cycle moves from rest to rest (m) at candidates ``cand``, from the measured ones.

        Where two or more are measured, piecewise linear in log f through them, extrapolated
        with the slope of the nearest two: the measured trend, which holds where the model's
        shape does not (another fluid moves the flip, and the small steps near it, anywhere).
        With fewer, ``scaled`` (the model scaled by what was measured). Returns the estimates
        and a mask of the candidates within 0.3 decade of a measured frequency, where the
        estimate is trusted most.
        """
        quanta = self._quanta()
        have = np.flatnonzero(np.isfinite(quanta))
        logf = np.log(self.frequencies)
        if have.size == 0:
            return scaled, np.zeros(cand.size, dtype=bool)
        dist = np.min(np.abs(logf[cand][:, None] - logf[have][None, :]), axis=1)
        near = dist <= 0.3 * math.log(10.0)
        if have.size < 2:
            return scaled, near
        x, y = logf[have], quanta[have]
        xq = logf[cand]
        est = np.interp(xq, x, y)
        lo_slope = (y[1] - y[0]) / (x[1] - x[0])
        hi_slope = (y[-1] - y[-2]) / (x[-1] - x[-2])
        est = np.where(xq < x[0], y[0] + lo_slope * (xq - x[0]),
                       np.where(xq > x[-1], y[-1] + hi_slope * (xq - x[-1]), est))
        # extrapolated past zero is "smaller than measured", not a reversal
        est = np.where(np.sign(est) != np.sign(np.interp(xq, x, y)), 0.0, est)
        return est, near

    def _declare_unreachable(self, direction: int):
        was_moving = self._pending not in (None, 0.0)
        self.phase = "unreachable"
        self._choice = None
        f0, f1 = self.frequencies[0], self.frequencies[-1]
        source = (f"model: {self.model.label}" if self.model_trusted and self.model.label else
                  "model" if self.model_trusted else "measurements and probes")
        self._reason = (f"goal {self.goal:.6g} m unreachable: no drive frequency in "
                        f"[{f0:.4g}, {f1:.4g}] Hz moves the swimmer {self._word(direction)} "
                        f"(by at least {self.settings.motion_threshold:.3g} m per cycle; "
                        f"{source}); not driving")
        key = (self.goal, direction, self.model_trusted)
        if self._unreachable_logged != key:
            self._unreachable_logged = key
            self._error(self._reason)
        if was_moving:
            self._send(0.0)

    def _unreachable_dir(self) -> int:
        return 0 if self._unreachable_logged is None else self._unreachable_logged[1]

    # ------------------------------------------------------------------ reporting
    def _mode(self) -> str:
        if self.phase == "init":
            return "waiting"
        if self.goal is None or self.phase == "idle":
            return "idle"
        if self.phase in ("holding", "unreachable"):
            return self.phase
        if self.phase == "stopping":
            return "settling"
        move = self._move
        if move is not None and move.probe is not None and not move.probe_done:
            return "probing"
        choice = self._choice
        if choice is None or choice.lands:
            return "settling"
        return "driving_forward" if self._cruise_dir > 0 else "driving_backward"

    @staticmethod
    def _word(direction: int) -> str:
        return "forward" if direction > 0 else "backward"

    def _describe_model(self) -> str:
        parts = []
        step = self.model.step
        for sign in (1, -1):
            best = self._best(sign, step)
            word = self._word(sign)
            if best is None:
                parts.append(f"no frequency moves it {word}")
            else:
                f = self.frequencies[best]
                parts.append(f"fastest {word}: {f:.4g} Hz, {step[best]:+.4g} m per cycle, "
                             f"predicted mean speed {step[best] * f:+.4g} m/s")
        unusable = np.flatnonzero(~self._usable)
        note = ""
        if unusable.size:
            note = (f"; frequencies above {self.frequencies[unusable[0]]:.4g} Hz not used "
                    f"(cycle-map slope > {self.settings.max_cycle_map_slope:g}: long transients)")
        label = f" ({self.model.label})" if self.model.label else ""
        return (f"planner model{label} over {self.frequencies[0]:.4g}.."
                f"{self.frequencies[-1]:.4g} Hz: " + "; ".join(parts) + note)

    def _info(self, text):
        self._log.append(LogEvent("info", text))

    def _warn(self, text):
        self._log.append(LogEvent("warning", text))

    def _error(self, text):
        self._log.append(LogEvent("error", text))
