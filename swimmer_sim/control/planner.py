"""Steering N swimmers to their goals with one shared drive frequency: the event-driven planner.

In a Carreau-Yasuda fluid the sign of a swimmer's net displacement per cycle depends on the
drive frequency (paper, sec. "Inchworm in a Carreau-Yasuda Fluid"), and swimmers of different
designs have different direction maps d_i(f), so one frequency sequence can steer a whole
fleet (magnetic microrobots share one field). :class:`FleetPlanner` is the decision logic of
``fleet_steer_node`` and, with one swimmer, of ``steer_node``: pure Python/numpy, no ROS,
driven by events, each returning the frequency commands (Hz, in order) to publish:

* :meth:`FleetPlanner.set_goal` / :meth:`FleetPlanner.set_goals` (target COM positions, m;
  None or NaN: no goal for that swimmer, who then moves freely),
* :meth:`FleetPlanner.on_odom` (a state sample of one swimmer: simulation time s, COM position
  m and velocity m/s),
* :meth:`FleetPlanner.on_cycle` (a completed cycle of one swimmer: start time s, net
  displacement m, period s and the COM velocity at its end m/s), as the simulation publishes
  them on each swimmer's ``cycle`` topic.

Units: frequencies in Hz, times in s (simulation time, from the message stamps), positions and
displacements in m, speeds in m/s. Every tuning number is a field of
:class:`~.settings.PlannerSettings`.

The model (what the planner believes)
-------------------------------------
Per swimmer a :class:`~.tables.FrequencyTable` (:mod:`.maps` computes them from periodic
orbits), resampled onto one grid of candidate frequencies (``candidates_per_decade``, plus every
swimmer's flips and fastest frequencies): the step per cycle on the orbit, the first cycle from
rest, the orbit's boundary velocity and cycle-map slope and sensitivity, the glide C(v) after a
stop. A cycle at f started with velocity v moves swimmer i by D_i(f, v) and ends at
v_end = v0 + slope (v - v0) (:class:`~.tables.CycleModel`). The planner reasons about *rest
positions*: where each swimmer would come to rest if the drive stopped after the cycle in
progress, x + C(v_end). Only frequencies whose cycle-map slope is at most
``max_cycle_map_slope`` for every swimmer are used.

Decisions at cycle boundaries
-----------------------------
The swimmers' cycles share their boundaries (one frequency, one simulation clock), so a
boundary is complete when every swimmer's summary of it has arrived; a command lands at the
next boundary (from rest it starts a cycle at once). At each boundary the planner predicts the
state at the end of the cycle in progress and chooses the frequency of the cycle after it
(:func:`.policy.choose`): a two-cycle look-ahead over the candidates minimising the time to
bring every rest position within ``aim_fraction * tolerance`` of its goal, what remains costed
by the least-time split of the remaining vector into steady cycles (:class:`.policy.TimeToGo`,
a linear program over the mean velocity vectors; for one swimmer |distance| over the fastest
mean speed that way), replanned at every boundary. Far from the goals this runs the fastest
mixture of frequencies; near them, the frequencies whose steps fit what remains. Once every
predicted rest position is within ``tolerance`` it commands 0 (finish the cycle, then hold),
waits until every swimmer is at rest (``|v| <= rest_speed`` for ``rest_time``) and checks:
all within ``tolerance``, it holds; otherwise it makes a correction move. While holding it
resumes when a swimmer is more than ``tolerance + hysteresis`` from its goal (pushed away, a
reset) or a goal changes; the frequency changes only at cycle boundaries and at rest, and only
for a clear gain. Positions at boundaries are the sums of the reported displacements from an
odom anchor, re-anchored on odom when they disagree. A cycle reported at another frequency than
commanded means the command landed late (the simulation ran ahead of the planner): from then on
cycles at least ``late_period_factor`` times that long are used - unless only shorter ones can
take the fleet where it must go; then all are used again.

Learning
--------
Every summary is a measurement of its swimmer (:mod:`.learning`): a cycle following one at the
same frequency measures ``step`` (and its end velocity v0), the first cycle of a move from rest
measures ``first_step`` (and v1), the rest position after a stop measures the glide C(v_end),
and a move of one cycle from rest measures its whole rest-to-rest displacement. Measured values
replace the model's at their frequency. When one disagrees with the model by more than
``mismatch_rel`` (relative) and ``mismatch_abs`` (m), the model is distrusted as a whole
(``model_source`` = measured): from then on only measured frequencies are planned with, aiming
at the near half of the tolerance band. A measured one-cycle move repeats exactly, so it is
used even where transients are long, and a landing within ``landing_fraction * tolerance``
will do. Until a measured cycle has moved a swimmer the other way, no plan puts its rest
position beyond its goal by more than that (in a fluid whose other band is weak an overshoot
would strand it). While far from the goals with fewer than ``scout_moves`` one-cycle moves
measured along the remaining vector, it *scouts* (:func:`.policy.scout`): moves from rest at
untried frequencies near the measured ones, so that the final approach has a trend of step
sizes to go by; with many moves to go at a frequency whose step per cycle is unknown, it runs
on at it to measure that. When no measured frequency takes the fleet the needed way the
planner *probes* (:func:`.policy.next_probe`) along the part of the remaining vector the
measured moves cannot produce: the model's band that way first, scaled by what was measured,
then deeper into the band, then the untried frequencies farthest from everything tried.

Unreachable
-----------
At rest, the remaining vector (goals minus positions, the swimmers with goals) must lie within
``tolerance`` of the positive cone of the usable steady steps (and, once the model is
distrusted, of the measured one-cycle moves; :func:`.controllability.cone_split`). When it does
not (and, with a distrusted model, probing finds nothing), the goals are unreachable: the
planner says so in its status, with the direction that cannot be reached, commands 0 if it
was driving, and does not command motion that cannot help. It re-evaluates when a goal or the
side of a goal a swimmer is on changes. For one swimmer this is "no frequency moves it the
needed way".

A simulation gone silent or restarted
-------------------------------------
The planner has no clock of its own; the nodes watch the arrival of the state messages
(:class:`~.liveness.StateLiveness`) and call :meth:`FleetPlanner.lose_contact` when the
simulation went silent (mode ``stale``: 0 Hz if it was driving, no decision until it is back)
and :meth:`FleetPlanner.restart` when it is back or a new one started (state forgotten, what
was learned kept, replanned from rest).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from . import policy
from .controllability import cone_split
from .learning import WHAT, Measurements, believe, disagrees
from .settings import PlannerSettings
from .tables import FrequencyTable, TableStack

__all__ = ["MODES", "FleetPlanner", "PlannerStatus", "SwimmerStatus", "LogEvent",
           "candidate_frequencies"]

#: Modes reported in :attr:`PlannerStatus.mode` (the DiagnosticStatus message of the nodes).
#: One swimmer drives "forward" or "backward", a fleet is "driving".
MODES = ("waiting", "idle", "driving", "driving_forward", "driving_backward", "settling",
         "holding", "probing", "unreachable", "stale")

_LEVEL_OK, _LEVEL_WARN, _LEVEL_ERROR, _LEVEL_STALE = 0, 1, 2, 3
_TIME_EPS = 1e-9           # s (relative to max(1, t)): equal boundary times
_HISTORY = 20000           # odom samples kept per swimmer
_SAME_FREQUENCY = 1e-6     # |log(f / candidate)| below this: that candidate
_DT_WEIGHT = 0.1           # weight of a new spacing in the odom spacing's moving average
_DT_JUMP = 10.0            # a gap is counted as at most this many typical spacings


def candidate_frequencies(tables: Sequence[FrequencyTable], per_decade: int) -> np.ndarray:
    """The planner's candidate frequencies: log-spaced between the tables' common range, plus
    every table's flips and fastest frequencies (inside it), Hz."""
    f0 = max(float(t.frequency[0]) for t in tables)
    f1 = min(float(t.frequency[-1]) for t in tables)
    if not f1 >= f0:
        raise ValueError("the swimmers' tables have no frequency range in common")
    n = max(2, int(round(per_decade * math.log10(f1 / f0))) + 1) if f1 > f0 else 1
    grid = np.geomspace(f0, f1, n) if f1 > f0 else np.array([f0])
    extra = [b for t in tables for b in (t.best_forward, t.best_backward, *t.flips)
             if b is not None]
    grid = np.unique(np.concatenate([grid, np.clip(extra, f0, f1)]))
    keep = np.concatenate([[True], np.diff(np.log(grid)) > 1e-9])
    return grid[keep]


# --------------------------------------------------------------------------------------------
# Status


def _text(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.9g}"
    return str(value)


@dataclass
class SwimmerStatus:
    """One swimmer in :class:`PlannerStatus` (NaN = not known): m, Hz, m/s."""

    name: str = ""
    goal: float = math.nan
    position: float = math.nan
    rest_position_estimate: float = math.nan
    distance_to_goal: float = math.nan
    best_forward_frequency: float = math.nan
    best_forward_speed: float = math.nan
    best_backward_frequency: float = math.nan
    best_backward_speed: float = math.nan
    predicted_step: float = math.nan
    measured_step: float = math.nan

    def key_values(self, prefix: str = "") -> list[tuple[str, str]]:
        return [(prefix + k, _text(v)) for k, v in self.__dict__.items() if k != "name"]


@dataclass
class PlannerStatus:
    """Snapshot of the planner for the nodes' DiagnosticStatus (NaN = not known).

    ``mode`` is one of :data:`MODES`; ``level`` 0 OK, 1 WARN, 2 ERROR, 3 STALE
    (DiagnosticStatus levels). Positions and steps in m, frequencies in Hz, speeds in m/s,
    times in s.
    ``plan``: the least-time steady split of the remaining vector, "f Hz x n" terms.
    ``swimmers``: one :class:`SwimmerStatus` each; with one swimmer its fields are also
    attributes of the status (``status.goal``, ``status.position``, ...).
    """

    mode: str = "waiting"
    level: int = _LEVEL_OK
    commanded_frequency: float = math.nan
    model_source: str = "model"
    predicted_time_to_goal: float = math.nan
    tolerance: float = math.nan
    cycles: int = 0
    moves: int = 0
    probes: int = 0
    measured_frequencies: int = 0
    plan: str = ""
    reason: str = ""
    swimmers: list[SwimmerStatus] = field(default_factory=list)

    def __getattr__(self, name):
        if name in SwimmerStatus.__dataclass_fields__ and name != "name":
            swimmers = self.__dict__.get("swimmers") or []
            if len(swimmers) == 1:
                return getattr(swimmers[0], name)
        raise AttributeError(name)

    def key_values(self, prefixed: bool | None = None) -> list[tuple[str, str]]:
        """(key, value) strings for diagnostic_msgs/KeyValue, in a fixed order.

        With one swimmer (unless ``prefixed``) its keys come first, unprefixed (goal, position,
        ...: what steer_node always published); a fleet's are ``<name>.<key>`` after the
        fleet's own keys.
        """
        prefixed = len(self.swimmers) != 1 if prefixed is None else prefixed
        own = [(k, _text(v)) for k, v in self.__dict__.items()
               if k not in ("mode", "level", "swimmers")]
        if not prefixed:
            return [kv for s in self.swimmers for kv in s.key_values()] + own
        return own + [kv for s in self.swimmers for kv in s.key_values(f"{s.name}.")]


@dataclass(frozen=True)
class LogEvent:
    """A message for the node's log: ``level`` is "info", "warning" or "error"."""

    level: str
    text: str


# --------------------------------------------------------------------------------------------
# Internal records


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
    x_start: float = math.nan        # m


@dataclass
class _InProgress:
    frequency: float
    index: int | None
    from_rest: bool


@dataclass
class _Move:
    start_x: np.ndarray           # (N,) m
    direction: np.ndarray         # unit vector over the swimmers with goals
    cycles: int = 0
    probe: int | None = None      # candidate being probed
    probe_cycles: int = 0         # cycles the probe runs: 1 (a fitted step) or 2 (to cruise)
    probe_done: bool = False


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


# --------------------------------------------------------------------------------------------
# The planner


class FleetPlanner:
    """Chooses one drive frequency sequence that brings N swimmers to their goals.

    Parameters
    ----------
    tables : sequence of FrequencyTable (or one table)
        Each swimmer's model, resampled onto the candidate frequencies
        (:func:`candidate_frequencies`), the only frequencies ever commanded.
    settings : PlannerSettings
    names : sequence of str, optional
        The swimmers' names, for the log and the status (default s1, s2, ...; with one
        swimmer "the swimmer").

    See the module docstring for the rules. With one table this is steer_node's planner.
    """

    def __init__(self, tables, settings: PlannerSettings | None = None,
                 names: Sequence[str] | None = None):
        if isinstance(tables, FrequencyTable):
            tables = [tables]
        tables = tuple(tables)
        if not tables:
            raise ValueError("FleetPlanner needs at least one table")
        self.settings = settings or PlannerSettings()
        self.tables = tables
        self.n = len(tables)
        self.names = (tuple(names) if names is not None
                      else tuple(f"s{i + 1}" for i in range(self.n)))
        if len(self.names) != self.n:
            raise ValueError("one name per table")
        grid = candidate_frequencies(tables, self.settings.candidates_per_decade)
        self.model = TableStack.from_tables(tables, grid)
        self.frequencies = self.model.frequency
        self.periods = 1.0 / self.frequencies
        size = self.frequencies.size
        self.meas = Measurements(self.n, size)
        self._model_usable = np.all(self.model.slope <= self.settings.max_cycle_map_slope,
                                    axis=0)
        self._min_period = 0.0               # raised when commands are seen to land late
        self._usable = self._model_usable.copy()
        self.model_trusted = True
        self._probed: set[int] = set()
        self._probes_by_dir: dict[tuple, int] = {}

        n = self.n
        self.goals = np.full(n, np.nan)
        self.phase = "init"          # init, idle, moving, stopping, holding, unreachable
        self.x = np.full(n, np.nan)
        self.v = np.full(n, np.nan)
        self.t = math.nan
        self._t = np.full(n, np.nan)
        self._odom = [deque(maxlen=_HISTORY) for _ in range(n)]
        self._dt = np.full(n, np.nan)        # typical odom sample spacing, s
        self._pending: float | None = None   # frequency the sim runs from the next boundary
        self._inprog: _InProgress | None = None
        self._last: list[_Report | None] = [None] * n
        self._boundary_end: float | None = None
        self._boundary: dict[int, _Report] = {}
        self._move: _Move | None = None
        self._x_next = np.full(n, np.nan)    # predicted positions after the cycle in progress
        self._v_next = np.full(n, np.nan)    # and velocities
        self._rest_prediction = np.full(n, np.nan)   # and the rest positions after it
        self._rest_since: list[float | None] = [None] * n
        self._rest_count = np.zeros(n, dtype=int)
        self._rest_flag = np.zeros(n, dtype=bool)
        self._learn_coast = False
        self._choice: policy.Choice | None = None
        self._cruise = np.zeros(n)
        self._reason = ""
        self._unreachable_logged: tuple | None = None
        self._plan_cache: tuple | None = None
        self._out: list[float] = []
        self._log: list[LogEvent] = []
        self.cycles_seen = 0
        self.moves = 0
        self.goal_reached_at: float | None = None

        self._info(self._describe_model())

    # ------------------------------------------------------------------ public API
    @property
    def goal(self) -> float | None:
        """The goal of a one-swimmer planner (m), None when it has none."""
        g = float(self.goals[0])
        return None if math.isnan(g) else g

    def set_goal(self, goal: float | None, swimmer: int = 0) -> list[float]:
        """New goal position (m) of one swimmer; None or NaN clears it. Returns the commands."""
        goals = self.goals.copy()
        goals[swimmer] = math.nan if goal is None else float(goal)
        return self.set_goals(goals)

    def set_goals(self, goals) -> list[float]:
        """New goal positions (m, one per swimmer; None or NaN: none). Returns the commands."""
        self._out = []
        new = np.array([math.nan if g is None else float(g) for g in goals], dtype=float)
        if new.shape != (self.n,):
            raise ValueError(f"one goal per swimmer ({self.n}), got {len(new)}")
        if np.any(np.isinf(new)):
            raise ValueError("goals must be finite (or None / NaN)")
        same = np.array_equal(np.isnan(new), np.isnan(self.goals)) and np.all(
            (new == self.goals) | np.isnan(new))
        if same:
            return self._flush()
        had = self._active.any()
        self.goals = new
        if self.phase == "stale":            # kept for when the simulation is back
            self._info(self._describe_goals() + " (kept: no state messages, not driving)"
                       if self._active.any() else "goal cleared" if self.n == 1
                       else "goals cleared")
            return self._flush()
        if not self._active.any():
            if had:
                self._info("goal cleared" if self.n == 1 else "goals cleared")
            if self.phase == "moving":
                self._send(0.0)
                self.phase = "stopping"
                self._begin_rest_wait(learn=True)
            elif self.phase != "init":
                self.phase = "idle"
            return self._flush()
        self.goal_reached_at = None
        self._unreachable_logged = None
        self._info(self._describe_goals())
        if self.phase == "moving":
            self._decide_next()
        elif self.phase in ("holding", "unreachable", "idle"):
            if self._inprog is not None:          # cycles running that we did not start
                self.phase = "moving"
                self._decide_next()
            elif np.all(np.abs(self.v) <= self.settings.rest_speed):
                self._evaluate_at_rest()
            else:
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        return self._flush()

    def on_odom(self, t: float, x: float, v: float, swimmer: int = 0) -> list[float]:
        """A state sample of one swimmer: simulation time t (s), COM position x (m),
        velocity v (m/s)."""
        self._out = []
        if self.phase == "stale":
            return []                  # nothing is decided until restart() (see lose_contact)
        i = int(swimmer)
        t, x, v = float(t), float(x), float(v)
        hist = self._odom[i]
        if hist and t < hist[-1][0]:
            hist.clear()                            # time went backwards: a new simulation
        if hist and t > hist[-1][0]:                # typical sample spacing (EMA)
            dt = t - hist[-1][0]
            old = self._dt[i]
            self._dt[i] = dt if math.isnan(old) else ((1.0 - _DT_WEIGHT) * old
                                                      + _DT_WEIGHT * min(dt, _DT_JUMP * old))
        hist.append((t, x, v))
        self._t[i], self.x[i], self.v[i] = t, x, v
        self.t = t if math.isnan(self.t) else max(self.t, t)
        last = self._last[i]
        if last is not None and not last.v_end_measured and t >= last.end:
            # the first sample after the boundary: position and velocity there, interpolated
            # (unless samples were lost around it: within a cycle the COM swings a lot)
            last.v_end_measured = True
            if self._reliable_at(i, last.end, last.end - last.start):
                x_odom = self._position_at(i, last.end)
                if abs(x_odom - last.x_end) > self.settings.reanchor_distance:
                    # positions are summed over contiguous cycles from an odom anchor;
                    # re-anchor when they disagree (a reset, a lost summary, a start before
                    # the history)
                    shift = x_odom - last.x_end
                    last.x_end = x_odom
                    if self.phase == "moving" and math.isfinite(self._x_next[i]):
                        self._x_next[i] += shift
                        self._rest_prediction[i] += shift
                if not last.v_end_known:
                    last.v_end = self._velocity_at(i, last.end)
                    last.v_end_known = True
                    self._store_end_velocity(i, last)
        return self._after_odom(i, t, x, v)

    def on_cycle(self, start_time: float, displacement: float, period: float,
                 end_velocity: float = math.nan, swimmer: int = 0) -> list[float]:
        """A completed cycle of one swimmer: start time (s), net displacement (m), period (s)
        and the COM velocity at its end (m/s; NaN when not reported: then read off odom, which
        is only as good as the odom sampling around the boundary)."""
        self._out = []
        if self.phase == "stale":
            return []
        i = int(swimmer)
        start, disp, period = float(start_time), float(displacement), float(period)
        end_velocity = float(end_velocity)
        if not (math.isfinite(period) and period > 0 and math.isfinite(disp)):
            return self._flush()
        freq = 1.0 / period
        idx = self._index_of(freq)
        last = self._last[i]
        contiguous = last is not None and abs(start - last.end) <= _TIME_EPS * max(1.0,
                                                                                   abs(start))
        if contiguous:
            x_start, v_start = last.x_end, last.v_end
        else:
            x_start, v_start = self._position_at(i, start), self._velocity_at(i, start)
        steady = contiguous and idx is not None and last.index == idx
        from_rest = (not contiguous) and abs(v_start) <= (self.settings.from_rest_factor
                                                          * self.settings.rest_speed)
        if idx is not None:
            if from_rest:
                self._learn("first", i, idx, disp, freq)
            elif steady:
                self._learn("step", i, idx, disp, freq)
        reported = math.isfinite(end_velocity)
        if reported:
            v_end = end_velocity
        else:
            v_end = math.nan
            if idx is not None:
                v_end = float(self._beliefs().v_end(idx, np.full(self.n, v_start))[i])
            if not math.isfinite(v_end):
                v_end = v_start
        report = _Report(start, start + period, x_start + disp, v_start, v_end, freq, idx,
                         steady, from_rest, v_end_known=reported, x_start=x_start)
        self._last[i] = report
        if reported:
            self._store_end_velocity(i, report)
        end = report.end
        if self._boundary_end is not None and end > self._boundary_end + _TIME_EPS * max(
                1.0, end):
            self._at_boundary()                      # a summary was lost: go on without it
        if self._boundary_end is None or abs(end - self._boundary_end) <= _TIME_EPS * max(
                1.0, end):
            self._boundary_end = end
            self._boundary[i] = report
            if len(self._boundary) == self.n:
                self._at_boundary()
        return self._flush()

    def lose_contact(self, reason: str) -> list[float]:
        """The simulation stopped sending state messages (``reason`` says since when): mode
        ``stale`` (level STALE), 0 Hz if it was driving (harmless to a dead simulation, and a
        restarted one that gets the command in force again holds until replanned), and no
        decision until :meth:`restart`. Goals may still change meanwhile. Returns the commands.
        """
        self._out = []
        if self.phase == "stale":
            return []
        self.phase = "stale"
        self._reason = reason
        self._choice = None
        stop = self._pending not in (None, 0.0)
        if stop:
            self._send(0.0)
        self._warn(reason + ("; commanding 0 Hz and waiting for the simulation" if stop else
                             "; waiting for the simulation"))
        return self._flush()

    def restart(self, reason: str) -> list[float]:
        """Forget the swimmers' state (a new simulation, or the old one back after
        :meth:`lose_contact`) and replan from the next odom samples, as at start-up.

        Kept: the goals, what was learned about each swimmer at each frequency (the
        measurements, the model's trust, the frequencies probed, the limit on short cycles
        after late commands) - a restarted simulation of the same swimmers moves the same way;
        the counters (cycles, moves). Forgotten: positions, velocities, the odom history, the
        cycle in progress, the move, the rest detection. 0 Hz if something else was in force,
        so the swimmer stops and the planner starts from rest. Returns the commands.
        """
        self._out = []
        n = self.n
        self.phase = "init"
        self.x = np.full(n, np.nan)
        self.v = np.full(n, np.nan)
        self.t = math.nan
        self._t = np.full(n, np.nan)
        for hist in self._odom:
            hist.clear()
        self._dt = np.full(n, np.nan)
        self._inprog = None
        self._last = [None] * n
        self._boundary_end = None
        self._boundary = {}
        self._move = None
        self._x_next = np.full(n, np.nan)
        self._v_next = np.full(n, np.nan)
        self._rest_prediction = np.full(n, np.nan)
        self._begin_rest_wait(learn=False)
        self._choice = None
        self._cruise = np.zeros(n)
        self._reason = ""
        self._unreachable_logged = None
        self._plan_cache = None
        self.goal_reached_at = None
        if self._pending not in (None, 0.0):
            self._send(0.0)
        self._info(reason + "; replanning from the new state")
        return self._flush()

    def status(self) -> PlannerStatus:
        """The current :class:`PlannerStatus`."""
        st = PlannerStatus(tolerance=self.settings.tolerance, cycles=self.cycles_seen,
                           moves=self.moves, probes=len(self._probed),
                           model_source="model" if self.model_trusted else "measured",
                           reason=self._reason)
        st.mode = self._mode()
        beliefs = self._beliefs()
        moving = self.phase == "moving" and np.all(np.isfinite(self._x_next))
        rest = beliefs.rest(self._x_next, self._v_next) if moving else self.x
        st.commanded_frequency = math.nan if self._pending is None else self._pending
        idx = self._index_of(self._pending) if self._pending else None
        for i, name in enumerate(self.names):
            s = SwimmerStatus(name=name, goal=float(self.goals[i]), position=float(self.x[i]),
                              rest_position_estimate=float(rest[i]))
            if math.isfinite(self.goals[i]) and not math.isnan(self.x[i]):
                s.distance_to_goal = float(self.goals[i] - self.x[i])
            for sign, prefix in ((1, "best_forward"), (-1, "best_backward")):
                best = self._best(sign, beliefs.step[i])
                if best is not None:
                    setattr(s, prefix + "_frequency", float(self.frequencies[best]))
                    setattr(s, prefix + "_speed",
                            float(beliefs.step[i, best] * self.frequencies[best]))
            if idx is not None:
                s.predicted_step = float(self.model.step[i, idx])
                s.measured_step = float(self.meas["step"][i, idx])
            st.swimmers.append(s)
        if self._choice is not None and self.phase == "moving":
            st.predicted_time_to_goal = self._choice.cost
        elif self.phase == "holding":
            st.predicted_time_to_goal = 0.0
        st.measured_frequencies = self.meas.count()
        st.plan = self._plan_text(rest)
        if st.mode == "stale":
            st.level = _LEVEL_STALE
        elif st.mode == "unreachable":
            st.level = _LEVEL_ERROR
        elif st.mode == "probing" or not self.model_trusted:
            st.level = _LEVEL_WARN
        return st

    def drain_log(self) -> list[LogEvent]:
        """Log messages since the last call (oldest first)."""
        out, self._log = self._log, []
        return out

    def measured(self, kind: str = "step", swimmer: int = 0) -> dict[float, float]:
        """Measured values of one swimmer by frequency (Hz): kind ``step`` (m per steady
        cycle), ``first`` (m, first cycle from rest), ``coast`` (m, glide after the last cycle
        at that frequency), ``v0`` (m/s, velocity at the boundary after a steady cycle), ``v1``
        (after a first cycle) or ``d1`` (m, a one-cycle move from rest to rest)."""
        return self.meas.by_frequency(kind, self.frequencies, swimmer)

    @property
    def mode(self) -> str:
        """The mode reported in the status (one of :data:`MODES`)."""
        return self._mode()

    @property
    def commanded(self) -> float | None:
        """The last frequency commanded (Hz), None before the first command."""
        return self._pending

    # ------------------------------------------------------------------ beliefs
    @property
    def _active(self) -> np.ndarray:
        return np.isfinite(self.goals)

    def _beliefs(self):
        beliefs, self._usable = believe(self.model, self.meas, self.model_trusted,
                                        self.model.coasts, self._model_usable, self.periods,
                                        self._min_period, self.settings)
        return beliefs

    def _best(self, sign, step):
        """Candidate with the largest believed mean speed of one swimmer's ``step`` in
        direction ``sign`` (or None)."""
        speed = sign * step * self.frequencies
        ok = self._usable & np.isfinite(speed) & (sign * step > self.settings.motion_threshold)
        if not np.any(ok):
            return None
        return int(np.flatnonzero(ok)[np.argmax(speed[ok])])

    def _quanta(self, beliefs=None) -> np.ndarray:
        """Measured one-cycle moves from rest to rest (N, F), m (NaN where not known)."""
        if self.model_trusted:
            coasts = self.model.coasts
        else:
            coasts = (beliefs or self._beliefs()).coasts
        return self.meas.rest_to_rest(coasts)

    def _way_back_known(self, i: int, direction: int, quanta) -> bool:
        """True when a measured cycle moved swimmer i ``direction`` by more than min_step."""
        thr = self.settings.motion_threshold
        with np.errstate(invalid="ignore"):
            moved = direction * np.concatenate([quanta[i], self.meas["step"][i]])
        return bool(np.any(moved > thr))

    def _index_of(self, freq: float | None) -> int | None:
        if freq is None or not (freq > 0 and math.isfinite(freq)):
            return None
        i = int(np.argmin(np.abs(np.log(self.frequencies / freq))))
        return i if abs(math.log(self.frequencies[i] / freq)) < _SAME_FREQUENCY else None

    # ------------------------------------------------------------------ learning
    def _learn(self, kind: str, i: int, idx: int, value: float, freq: float, model=None):
        self.meas.record(kind, i, idx, value)
        m = self.model
        if model is None:
            model = {"step": m.step, "first": m.first_step, "coast": m.coast}[kind][i, idx]
        if self.model_trusted and disagrees(value, model, self.settings):
            self.model_trusted = False
            who = "" if self.n == 1 else f" of {self.names[i]}"
            self._reason = (f"model disagrees with measurements: {WHAT[kind]}{who} at "
                            f"{freq:.4g} Hz measured {value:+.4g} m, model {model:+.4g} m")
            self._warn(self._reason + "; switching to measured values (probing other "
                       "frequencies when needed)")

    def _store_end_velocity(self, i: int, last: _Report):
        if last.index is not None and last.steady:
            self.meas.record("v0", i, last.index, last.v_end)
        elif last.index is not None and last.from_rest:
            self.meas.record("v1", i, last.index, last.v_end)

    # ------------------------------------------------------------------ odom history
    def _position_at(self, i: int, t: float) -> float:
        return self._interp_odom(i, t, 1)

    def _velocity_at(self, i: int, t: float) -> float:
        return self._interp_odom(i, t, 2)

    def _reliable_at(self, i: int, t: float, period: float) -> bool:
        """True when odom samples bracket t closely (no samples lost around it)."""
        hist = self._odom[i]
        dt = self._dt[i]
        if len(hist) < 2 or t < hist[0][0] or t > hist[-1][0] or math.isnan(dt):
            return False
        a, b = self._bracket(i, t)
        st = self.settings
        return (b[0] - a[0] <= max(st.odom_gap_samples * dt, 1e-9)
                and b[0] - a[0] <= st.odom_gap_fraction * period)

    def _bracket(self, i, t):
        hist = self._odom[i]
        lo, hi = 0, len(hist) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if hist[mid][0] <= t:
                lo = mid
            else:
                hi = mid
        return hist[lo], hist[hi]

    def _interp_odom(self, i, t, col):
        hist = self._odom[i]
        if not hist:
            return 0.0 if col == 2 or math.isnan(self.x[i]) else float(self.x[i])
        if t >= hist[-1][0]:
            tl, xl, vl = hist[-1]
            return xl + vl * (t - tl) if col == 1 else vl
        if t <= hist[0][0]:
            return hist[0][col]
        a, b = self._bracket(i, t)
        w = (t - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
        return a[col] + w * (b[col] - a[col])

    # ------------------------------------------------------------------ events
    def _after_odom(self, i, t, x, v) -> list[float]:
        s = self.settings
        if self.phase == "init":
            if np.all(np.isfinite(self.x)):           # every swimmer has been seen
                self.phase = "idle"
                if self._active.any():
                    self.phase = "stopping"
                    self._begin_rest_wait(learn=False)
            return self._flush()
        if not self._active.any():
            return self._flush()
        if self.phase == "stopping":
            last = self._last[i]
            if last is None or t > last.end:
                self._update_rest(i, t, v)
            if np.all(self._rest_flag):
                self._arrived_at_rest()
        elif self.phase == "holding":
            away = self._active & (np.abs(self.x - self.goals) > s.tolerance + s.hysteresis)
            if np.any(away):
                j = int(np.flatnonzero(away)[0])
                who = "swimmer" if self.n == 1 else self.names[j]
                self._info(f"{who} at {self.x[j]:.6g} m, {abs(self.x[j] - self.goals[j]):.3g} "
                           f"m from the goal {self.goals[j]:.6g} m (beyond tolerance + "
                           "hysteresis): resuming")
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        elif self.phase == "unreachable":
            a = self._active
            d = self.goals[a] - self.x[a]
            if np.all(np.abs(d) <= s.tolerance) or tuple(np.sign(d)) != self._unreachable_side():
                self.phase = "stopping"
                self._begin_rest_wait(learn=False)
        return self._flush()

    def _at_boundary(self):
        """Every swimmer's summary of the boundary is in (or one was lost): decide."""
        reports, self._boundary = self._boundary, {}
        self._boundary_end = None
        if not reports:
            return
        first = next(iter(reports.values()))
        freq, idx, period = first.frequency, first.index, 1.0 / first.frequency
        x_end, v_end = self._x_next.copy(), self._v_next.copy()
        for i in range(self.n):
            if i in reports:
                x_end[i], v_end[i] = reports[i].x_end, reports[i].v_end
            elif not math.isfinite(x_end[i]):
                x_end[i], v_end[i] = self.x[i], self.v[i]
        x_start = np.array([reports[i].x_start if i in reports else x_end[i]
                            for i in range(self.n)])
        self.cycles_seen += 1
        steady = all(r.steady for r in reports.values())
        move = self._move
        if move is not None:
            move.cycles += 1
            if move.probe is not None and move.probe == idx:
                self._probed.add(idx)
                if steady or move.probe_cycles == 1:
                    move.probe_done = True
        expected = self._inprog.frequency if self._inprog is not None else 0.0
        if self._active.any() and self._pending is not None and (
                self._index_of(expected) != idx or expected == 0.0):
            # commands take longer than a cycle at this frequency to land: from now on use
            # cycles at least late_period_factor times as long
            self._min_period = max(self._min_period,
                                   self.settings.late_period_factor * period)
            self._warn(f"the cycle that ended at t = {first.end:.6g} s ran at {freq:.4g} Hz, "
                       f"not {expected:.4g} Hz: a command arrived after the boundary (the "
                       f"simulation ran ahead of this node); not using frequencies above "
                       f"{1.0 / self._min_period:.4g} Hz from now on")
        # the cycle now in progress: what the sim was asked to run from this boundary
        following = self._pending if self._pending is not None else freq
        if following > 0:
            self._inprog = _InProgress(following, self._index_of(following), False)
            self._predict_in_progress(x_end, v_end, self._beliefs())
        else:
            self._inprog = None
        if not self._active.any():
            if self.phase != "init":
                self.phase = "idle"
            return
        if self._inprog is None:
            self.phase = "stopping"
            self._begin_rest_wait(learn=True)
            return
        if self.phase != "moving":
            self.phase = "moving"
            if self._move is None:
                a = self._active
                self._move = _Move(x_start, _unit(self.goals[a] - x_end[a]))
        self._decide_next()

    # ------------------------------------------------------------------ rest
    def _begin_rest_wait(self, learn: bool):
        self._rest_since = [None] * self.n
        self._rest_count[:] = 0
        self._rest_flag[:] = False
        self._learn_coast = learn

    def _update_rest(self, i, t, v):
        if abs(v) > self.settings.rest_speed:
            self._rest_since[i] = None
            self._rest_count[i] = 0
            self._rest_flag[i] = False
            return
        if self._rest_since[i] is None:
            self._rest_since[i] = t
        self._rest_count[i] += 1
        self._rest_flag[i] = (self._rest_count[i] >= 2
                              and t - self._rest_since[i] >= self.settings.rest_time)

    def _arrived_at_rest(self):
        move = self._move
        if self._learn_coast:
            for i in range(self.n):
                last = self._last[i]
                if last is None or last.index is None:
                    continue
                glide = float(self.x[i] - last.x_end)
                self._learn("coast", i, last.index, glide, last.frequency,
                            model=float(self.model.coasts[i](last.v_end)))
                if last.v_end != 0 and last.v_end_known:
                    self.meas.add_glide(i, last.v_end, glide)
                if move is not None and move.cycles == 1 and last.from_rest:
                    self.meas.record("d1", i, last.index, self.x[i] - move.start_x[i])
            if move is not None and np.all(np.isfinite(self._x_next)):
                self._info(f"at rest at {self._vec(self.x)} m (predicted "
                           f"{self._vec(self._rest_prediction)} m)")
        self._move = None
        self._x_next[:] = np.nan
        self._v_next[:] = np.nan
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
        """Positions and velocities at the end of the cycle in progress, and the rest
        positions."""
        x_start = np.asarray(x_start, dtype=float)
        v_start = np.asarray(v_start, dtype=float)
        idx = self._inprog.index
        if idx is None:
            self._x_next, self._v_next = x_start.copy(), v_start.copy()
        else:
            disp = beliefs.disp(idx, v_start)
            v_end = beliefs.v_end(idx, v_start)
            unknown = ~np.isfinite(disp)                # a probe: its first cycle
            if np.any(unknown):
                first = self.meas["first"][:, idx]
                v1 = self.meas["v1"][:, idx]
                disp = np.where(unknown, np.where(np.isfinite(first), first, 0.0), disp)
                v_end = np.where(unknown, np.where(np.isfinite(first) & np.isfinite(v1), v1,
                                                   0.0), v_end)
            self._x_next = x_start + disp
            self._v_next = np.where(np.isfinite(v_end), v_end, v_start)
        self._rest_prediction = beliefs.rest(self._x_next, self._v_next)

    def _evaluate_at_rest(self):
        """At rest with goals: hold, start a move, probe, or declare the goals unreachable."""
        s = self.settings
        a = np.flatnonzero(self._active)
        d = self.goals[a] - self.x[a]
        self._choice = None
        if np.all(np.abs(d) <= s.tolerance):
            if self.phase != "holding":
                self.goal_reached_at = self.t
                self._info(self._describe_reached())
            self.phase = "holding"
            self._send(0.0)
            return
        direction = _unit(d)
        beliefs = self._beliefs()
        quanta = self._quanta(beliefs)
        inside, residual = self._cone_check(beliefs, quanta, d)
        choice = None
        if inside:
            choice = self._choose(self.x, np.zeros(self.n), current=None, from_rest=True,
                                  beliefs=beliefs)
        if choice is not None:
            i = choice.index
            quantum = quanta[a, i]
            slow = (not self.model_trusted and not choice.lands
                    and np.any(np.isnan(self.meas["step"][:, i])))
            dist = float(np.linalg.norm(d))
            scout = self._scout(direction, dist, quanta) if slow else None
            if scout is not None:
                self._info(f"{dist:.3g} m to go: one cycle at {self.frequencies[scout]:.4g} Hz"
                           " to measure its move from rest (for the final approach)")
                self._start_move(scout, direction, probe=scout, probe_cycles=1)
                return
            along = float(direction @ quantum) if np.all(np.isfinite(quantum)) else math.nan
            if slow and along > 0 and dist > self.settings.cruise_steps * along:
                # many one-cycle moves to go: run on at that frequency instead, which measures
                # its step per cycle (the cycles after the first are not slowed by a start)
                self._info(f"{self.frequencies[i]:.4g} Hz moves the "
                           f"{'swimmer' if self.n == 1 else 'fleet'} {self._vec(quantum, '+')} "
                           f"m per move from rest, {dist:.3g} m to go: running on at it to "
                           "measure its step per cycle")
                self._start_move(i, direction, probe=i, probe_cycles=2)
                return
            self._start_move(i, direction, probe=None)
            return
        missing = _unit(residual) if np.linalg.norm(residual) > s.motion_threshold else direction
        if not self.model_trusted:
            probe = self._next_probe(missing, float(missing @ d), beliefs, quanta)
            if probe is not None:
                idx, cycles = probe
                key = self._direction_key(missing)
                self._probes_by_dir[key] = self._probes_by_dir.get(key, 0) + 1
                self._warn(f"no measured frequency takes the "
                           f"{'swimmer' if self.n == 1 else 'fleet'} {self._towards(missing, d)}"
                           f": probing {self.frequencies[idx]:.4g} Hz for {cycles} "
                           f"cycle{'s' if cycles > 1 else ''}")
                self._start_move(idx, missing, probe=idx, probe_cycles=cycles)
                return
        if self._min_period > 0:
            # the restriction to long cycles (commands landed late) is what leaves no way:
            # use every frequency again rather than give up (a late command costs a cycle)
            self._warn(f"no usable frequency below {1.0 / self._min_period:.4g} Hz takes the "
                       f"{'swimmer' if self.n == 1 else 'fleet'} {self._towards(direction, d)}"
                       ": using the higher frequencies again (commands may land late)")
            self._min_period = 0.0
            # the probes spent so far could only try the long cycles: a fresh budget for all
            self._probes_by_dir.clear()
            self._evaluate_at_rest()
            return
        self._declare_unreachable(d, missing, inside)

    def _cone_check(self, beliefs, quanta, d) -> tuple[bool, np.ndarray]:
        """Is the remaining vector d (the swimmers with goals) within tolerance of the positive
        cone of the usable steady steps (and of the measured one-cycle moves once the model is
        distrusted)? Returns (inside, the residual of the non-negative split)."""
        a = np.flatnonzero(self._active)
        thr = self.settings.motion_threshold
        step = beliefs.step[a]
        known = np.all(np.isfinite(step), axis=0) & self._usable
        cols = [step[:, known]]
        if not self.model_trusted:
            q = quanta[a]
            cols.append(q[:, np.all(np.isfinite(q), axis=0)])
        gen = np.concatenate(cols, axis=1)
        gen = gen[:, np.max(np.abs(gen), axis=0) > thr] if gen.size else gen
        _, residual = cone_split(gen, d)
        return bool(np.max(np.abs(residual)) <= self.settings.tolerance), residual

    def _start_move(self, idx: int, direction, probe: int | None, probe_cycles: int = 0):
        self.moves += 1
        self._move = _Move(self.x.copy(), np.asarray(direction, dtype=float), probe=probe,
                           probe_cycles=probe_cycles)
        self.phase = "moving"
        f = float(self.frequencies[idx])
        self._send(f)                       # from rest: starts a cycle at once
        self._inprog = _InProgress(f, idx, True)
        self._predict_in_progress(self.x, np.zeros(self.n), self._beliefs())
        self._decide_next()

    def _decide_next(self):
        """Choose the frequency of the cycle after the one in progress (0 = stop after it)."""
        s = self.settings
        a = self._active
        if not a.any() or self._inprog is None or not np.all(np.isfinite(self._x_next)):
            return                  # nothing known about the cycle running: wait for its end
        beliefs = self._beliefs()
        rest = beliefs.rest(self._x_next, self._v_next)
        self._rest_prediction = rest
        d = self.goals[a] - rest[a]
        move = self._move
        if move is not None and move.probe is not None and not move.probe_done:
            # a probe runs one cycle (a fitted step) or two at its frequency (to measure its
            # step per cycle), unless that would overshoot or its first cycle went the wrong way
            u = move.direction if move.direction.shape == d.shape else _unit(d)
            first = self.meas["first"][a, move.probe]
            if move.probe_cycles == 1:
                self._choice = None
                self._send(0.0)
                return
            if np.all(np.isfinite(first)) and float(u @ first) <= s.motion_threshold:
                move.probe_done = True
                self._warn(f"probe {self.frequencies[move.probe]:.4g} Hz moved the "
                           f"{'swimmer' if self.n == 1 else 'fleet'} {self._vec(first, '+')} m "
                           f"in its first cycle: not {self._towards(u)}")
                self._choice = None
                self._send(0.0)
                return
            guess = np.where(np.isfinite(first), first, 0.0)
            if float(u @ (d - guess)) >= 0.0:     # another cycle would not overshoot
                self._choice = policy.Choice(move.probe, math.nan, False)
                self._send(float(self.frequencies[move.probe]))
                return
        if np.all(np.abs(d) <= s.tolerance):
            self._choice = None
            self._send(0.0)
            return
        choice = self._choose(self._x_next, self._v_next, current=self._inprog.index,
                              from_rest=False, beliefs=beliefs)
        self._choice = choice
        if choice is None:
            self._send(0.0)
            return
        self._cruise = np.sign(beliefs.step[:, choice.index])
        self._send(float(self.frequencies[choice.index]))

    def _choose(self, x0, v0, current, from_rest, beliefs=None) -> policy.Choice | None:
        """:func:`.policy.choose` for the swimmers with goals."""
        beliefs = beliefs if beliefs is not None else self._beliefs()
        a = np.flatnonzero(self._active)
        bm = beliefs.rows(a)
        quanta_all = self._quanta(beliefs)
        quanta = quanta_all[a]
        x0, v0 = np.asarray(x0, dtype=float)[a], np.asarray(v0, dtype=float)[a]
        sign0 = np.sign(self.goals[a] - bm.rest(x0, v0))
        guard = np.array([s != 0 and not self._way_back_known(int(i), -int(s), quanta_all)
                          for i, s in zip(a, sign0, strict=True)], dtype=bool)
        return policy.choose(bm, x0, v0, self.goals[a], usable=self._usable,
                             periods=self.periods, from_rest=from_rest, current=current,
                             trusted=self.model_trusted, quanta=quanta, guard=guard,
                             ttg=self._time_to_go(bm), settings=self.settings)

    def _time_to_go(self, bm) -> policy.TimeToGo:
        """The estimate of what remains: mean velocity vectors of the usable steady cycles and
        of the one-cycle moves from rest to rest (``rest_to_rest_periods`` periods each)."""
        st = self.settings
        thr = st.motion_threshold
        T = self.periods
        known = self._usable & np.all(np.isfinite(bm.step) & np.isfinite(bm.first), axis=0)
        steady = known & (np.max(np.abs(np.where(np.isfinite(bm.step), bm.step, 0.0)),
                                 axis=0) > thr)
        vel = [bm.step[:, steady] / T[steady]]
        per = [T[steady]]
        sel = np.flatnonzero(self._usable & np.all(np.isfinite(bm.first), axis=0))
        if sel.size:
            r2r = bm.first[:, sel] + bm.coast(bm.v_end(sel, np.zeros(bm.swimmers)))
            ok = np.all(np.isfinite(r2r), axis=0) & (np.max(np.abs(np.nan_to_num(r2r)),
                                                            axis=0) > thr)
            span = st.rest_to_rest_periods * T[sel[ok]]
            vel.append(r2r[:, ok] / span)
            per.append(span)
        velocities = np.concatenate(vel, axis=1).T
        periods = np.concatenate(per)
        return policy.TimeToGo(velocities, periods, st.perpendicular_fraction * st.aim)

    def _next_probe(self, direction, distance, beliefs, quanta):
        if self._probes_by_dir.get(self._direction_key(direction), 0) >= (
                self.settings.max_probes):
            return None
        a = np.flatnonzero(self._active)
        return policy.next_probe(
            direction, distance, frequencies=self.frequencies, model_step=self.model.step[a],
            model_first=self.model.first_step[a], model_r2r=self.model.rest_to_rest[a],
            meas={k: self.meas[k][a] for k in ("step", "first", "d1")}, quanta=quanta[a],
            usable=self._usable, probed=self._probed, settings=self.settings)

    def _scout(self, direction, distance, quanta):
        a = np.flatnonzero(self._active)
        return policy.scout(direction, distance, frequencies=self.frequencies,
                            model_step=self.model.step[a], model_r2r=self.model.rest_to_rest[a],
                            meas={k: self.meas[k][a] for k in ("step", "first")},
                            quanta=quanta[a], probed=self._probed, settings=self.settings)

    @staticmethod
    def _direction_key(direction) -> tuple:
        return tuple(int(x) for x in np.sign(np.round(np.asarray(direction), 6)))

    def _declare_unreachable(self, d, missing, inside: bool):
        was_moving = self._pending not in (None, 0.0)
        self.phase = "unreachable"
        self._choice = None
        f0, f1 = self.frequencies[0], self.frequencies[-1]
        source = (f"model: {self._labels()}" if self.model_trusted and self._labels() else
                  "model" if self.model_trusted else "measurements and probes")
        a = np.flatnonzero(self._active)
        thr = self.settings.motion_threshold
        if a.size == 1:
            who = "the swimmer" if self.n == 1 else self.names[a[0]]
            self._reason = (f"goal {self.goals[a[0]]:.6g} m unreachable: no drive frequency in "
                            f"[{f0:.4g}, {f1:.4g}] Hz moves {who} {self._word(np.sign(d[0]))} "
                            f"(by at least {thr:.3g} m per cycle; {source}); not driving")
        elif inside:
            self._reason = (f"goals {self._describe_goal_values()} unreachable: no cycle brings "
                            f"the fleet closer within tolerance {self.settings.tolerance:g} m "
                            f"(steps too coarse; {source}); not driving")
        else:
            self._reason = (f"goals {self._describe_goal_values()} unreachable: the remaining "
                            f"displacement {self._vec(d, '+')} m is outside the positive cone "
                            f"of the fleet's steps over [{f0:.4g}, {f1:.4g}] Hz: no drive "
                            f"frequency moves it along {self._vec(missing, '+', 3)} ({source});"
                            " not driving")
        key = (tuple(self.goals), self._unreachable_side_of(d), self.model_trusted)
        if self._unreachable_logged != key:
            self._unreachable_logged = key
            self._error(self._reason)
        if was_moving:
            self._send(0.0)

    @staticmethod
    def _unreachable_side_of(d) -> tuple:
        return tuple(np.sign(d))

    def _unreachable_side(self) -> tuple:
        return () if self._unreachable_logged is None else self._unreachable_logged[1]

    # ------------------------------------------------------------------ reporting
    def _mode(self) -> str:
        if self.phase == "init":
            return "waiting"
        if self.phase == "stale":
            return "stale"
        if not self._active.any() or self.phase == "idle":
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
        a = np.flatnonzero(self._active)
        if a.size == 1:
            return "driving_forward" if self._cruise[a[0]] > 0 else "driving_backward"
        return "driving"

    def _plan_text(self, rest) -> str:
        """The least-time steady split of what remains (cached per boundary)."""
        a = np.flatnonzero(self._active)
        if a.size == 0 or not np.all(np.isfinite(rest[a])) or self.phase not in (
                "moving", "stopping"):
            return ""
        key = (self.cycles_seen, self.moves, self.phase, tuple(self.goals))
        if self._plan_cache is not None and self._plan_cache[0] == key:
            return self._plan_cache[1]
        from .controllability import fastest_split

        beliefs = self._beliefs()
        step = beliefs.step[a]
        ok = self._usable & np.all(np.isfinite(step), axis=0)
        n, _ = fastest_split(self.frequencies[ok], step[:, ok], self.goals[a] - rest[a])
        text = ""
        if n is not None:
            f = self.frequencies[ok]
            text = ", ".join(f"{f[j]:.4g} Hz x {n[j]:.3g}" for j in np.flatnonzero(n > 1e-3))
        self._plan_cache = (key, text)
        return text

    @staticmethod
    def _word(direction) -> str:
        return "forward" if direction > 0 else "backward"

    def _towards(self, u, d=None) -> str:
        """'forward' / 'backward' (one swimmer with a goal), else 'along (u)'."""
        u = np.asarray(u, dtype=float)
        if u.size == 1:
            dist = "" if d is None else f"{abs(float(d[0])):.3g} m "
            return dist + self._word(float(u[0]))
        return f"along {self._vec(u, '+', 3)}"

    def _vec(self, values, sign: str = "", digits: int = 6) -> str:
        values = np.asarray(values, dtype=float).reshape(-1)
        fmt = f"{{:{sign}.{digits}g}}"
        if values.size == 1:
            return fmt.format(float(values[0]))
        return "(" + ", ".join(fmt.format(float(v)) for v in values) + ")"

    def _labels(self) -> str:
        return "; ".join(t.label for t in self.tables if t.label)

    def _describe_goal_values(self) -> str:
        return ", ".join(f"{self.names[i]} {self.goals[i]:.6g} m"
                         for i in np.flatnonzero(self._active))

    def _describe_goals(self) -> str:
        if self.n == 1:
            g = float(self.goals[0])
            return f"goal {g:.6g} m" + ("" if math.isnan(self.x[0]) else
                                        f" (swimmer at {self.x[0]:.6g} m)")
        parts = []
        for i, name in enumerate(self.names):
            if math.isfinite(self.goals[i]):
                at = "" if math.isnan(self.x[i]) else f" (at {self.x[i]:.6g} m)"
                parts.append(f"{name} {self.goals[i]:.6g} m{at}")
            else:
                parts.append(f"{name} none")
        return "goals " + ", ".join(parts)

    def _describe_reached(self) -> str:
        tol = self.settings.tolerance
        if self.n == 1:
            g, x = float(self.goals[0]), float(self.x[0])
            return (f"goal {g:.6g} m reached: at rest at {x:.6g} m ({x - g:+.3g} m from it, "
                    f"tolerance {tol:g} m); holding")
        parts = [f"{self.names[i]} at {self.x[i]:.6g} m ({self.x[i] - self.goals[i]:+.3g} m)"
                 for i in np.flatnonzero(self._active)]
        return f"goals reached (tolerance {tol:g} m): " + ", ".join(parts) + "; holding"

    def _describe_model(self) -> str:
        lines = []
        step = self.model.step
        for i in range(self.n):
            parts = []
            for sign in (1, -1):
                best = self._best(sign, step[i])
                word = self._word(sign)
                if best is None:
                    parts.append(f"no frequency moves it {word}")
                else:
                    f = self.frequencies[best]
                    parts.append(f"fastest {word}: {f:.4g} Hz, {step[i, best]:+.4g} m per "
                                 f"cycle, predicted mean speed {step[i, best] * f:+.4g} m/s")
            label = self.tables[i].label
            lines.append((f"({label}) " if label else "") + "; ".join(parts))
        unusable = np.flatnonzero(~self._usable)
        note = ""
        if unusable.size:
            note = (f"; frequencies above {self.frequencies[unusable[0]]:.4g} Hz not used "
                    f"(cycle-map slope > {self.settings.max_cycle_map_slope:g}: long "
                    "transients)")
        return (f"planner model over {self.frequencies[0]:.4g}..{self.frequencies[-1]:.4g} Hz"
                f" ({self.frequencies.size} candidates): " + " | ".join(lines) + note)

    def _info(self, text):
        self._log.append(LogEvent("info", text))

    def _warn(self, text):
        self._log.append(LogEvent("warning", text))

    def _error(self, text):
        self._log.append(LogEvent("error", text))
