"""Incremental, ROS-free simulation of one inchworm driven by frequency commands.

:class:`SwimmerStepper` is the physics behind ``sim_node``: it owns the swimmer's state (COM
velocity v and position x), the gait cycle in progress and the frequency requested for the
next one, and it answers "where is the swimmer at time t" for any increasing sequence of
times, with the accuracy of the offline solver (:func:`~.integrator.integrate_segment`).

Rules (DESIGN.md, "The model"):

- A whole gait cycle is fixed when it starts: its period is the requested frequency at that
  instant. A frequency requested during a cycle takes effect at the next cycle boundary
  (r = r' = r'' = 0), so r, r', r'' stay continuous across any sequence of periods.
- Frequency 0 finishes the cycle in progress, then holds r = 0: the swimmer coasts and its
  velocity decays. A positive frequency requested during a hold starts a cycle at once.
- Each cycle is integrated once, at its start, from x = 0 with dense output
  (rows phase, v, x, v'), and sampled by Hermite interpolation; positions are the cycle's start
  position plus the table's. A hold is integrated in chunks of ``hold_chunk`` s on a grid fixed
  by the hold's start time, and cut exactly (re-integrated from the chunk start) when a cycle
  starts inside a chunk.
- Everything depends on simulation time only: the same requests at the same simulation times
  give bit-identical states, whatever times the states are sampled at.

Cycle cache: in a steady state the cycle map v(0) -> v(T) is iterated on (almost) the same
start velocity again and again. A cycle whose start velocity is within ``rtol * vfloor`` of an
already integrated cycle of the same period (vfloor: the velocity error floor the integrator
itself uses for that cycle, :func:`~.integrator.error_floors`) reuses that cycle's table; its
end velocity and net displacement get the first-order correction from the cycle map's
sensitivities (dv(T)/dv(0), dx(T)/dv(0)), so a slowly converging transient (large mass,
cycle-map slope near 1) keeps converging. The difference is below the integrator's own local
error; ``cycle_cache=False`` turns it off.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from .gait import ReciprocalGait
from .inchworm import Inchworm
from .integrator import (
    cycle_segment,
    error_floors,
    hermite_interpolate,
    hold_segment,
    integrate_segment,
)

__all__ = ["SwimmerStepper", "CycleSummary", "StateSamples"]


@dataclass(frozen=True)
class CycleSummary:
    """One completed gait cycle.

    Attributes
    ----------
    index : cycles completed since the stepper was created or reset, starting at 0.
    start_time : simulation time of the cycle start, s.
    period : cycle period T, s (its frequency is 1 / T).
    displacement : net COM displacement x(start + T) - x(start), m.
    start_position : COM position at the start, m.
    start_velocity, end_velocity : COM velocity at the start and the end, m/s.
    """

    index: int
    start_time: float
    period: float
    displacement: float
    start_position: float
    start_velocity: float
    end_velocity: float

    @property
    def end_time(self) -> float:
        return self.start_time + self.period

    @property
    def frequency(self) -> float:
        return 1.0 / self.period

    @property
    def mean_speed(self) -> float:
        """Net displacement over period, m/s."""
        return self.displacement / self.period


@dataclass
class StateSamples:
    """States at a sequence of times (1-D arrays of equal length).

    time (s), position x and velocity v of the COM (m, m/s), shape r, r', r''
    (m, m/s, m/s^2), actuator force f (N, the plant-inversion force that makes the bodies follow
    the prescribed shape), cycle phase in [0, 1] (0 during a hold).
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    shape: np.ndarray
    shape_rate: np.ndarray
    shape_accel: np.ndarray
    force: np.ndarray
    phase: np.ndarray

    def __len__(self) -> int:
        return len(self.time)


@dataclass(frozen=True)
class _Setup:
    model: Inchworm
    amplitude: float
    contraction_ratio: float


@dataclass
class _CachedCycle:
    v0: float
    table: np.ndarray
    v_end: float
    displacement: float
    dv_dv0: float
    dx_dv0: float


class _Cycle:
    """A gait cycle in progress: fixed at its start."""

    __slots__ = ("start", "period", "end", "gait", "table", "x_start", "v_start", "v_end",
                 "displacement")

    def __init__(self, start, gait, table, x_start, v_start, v_end, displacement):
        self.start = start
        self.period = float(gait.period)
        self.end = start + self.period
        self.gait = gait
        self.table = table
        self.x_start = x_start
        self.v_start = v_start
        self.v_end = v_end
        self.displacement = displacement


class _Hold:
    """A hold at r = 0 from ``start``, integrated in chunks [start + k L, start + (k+1) L]."""

    __slots__ = ("start", "length", "index", "chunk_start", "x0", "v0", "table")

    def __init__(self, start, length, x0, v0):
        self.start = start
        self.length = length
        self.index = 0
        self.chunk_start = start
        self.x0 = x0
        self.v0 = v0
        self.table = None

    @property
    def chunk_end(self):
        return self.start + (self.index + 1) * self.length


def _checked_frequency(frequency) -> float:
    try:
        f = float(frequency)
    except (TypeError, ValueError):
        raise ValueError(f"frequency must be a number, got {frequency!r}") from None
    if not math.isfinite(f) or f < 0:
        raise ValueError(f"frequency must be finite and >= 0, got {frequency!r}")
    return f


class SwimmerStepper:
    """Live simulation of one swimmer; see the module docstring for the rules.

    Parameters
    ----------
    model : Inchworm (scalar parameters)
    amplitude : stroke length A, m.
    contraction_ratio : contraction time over expansion time.
    frequency : drive frequency at the start, Hz (0: hold at rest).
    rtol : local error tolerance of every integration; 1e-8 keeps each cycle's net displacement
        within ~1e-8 relative of the offline orbit at 1e-12 (measured for the presets), far
        inside the 1e-6 agreement sim_node promises, at 2-3x the speed of 1e-10.
    hold_chunk : length of the integration chunks of a hold, s.
    cycle_cache : reuse cycles that start (to within the integrator's error) at the velocity of
        an earlier cycle of the same period (see the module docstring).
    start_time : simulation time of the start, s.

    The swimmer starts at rest at x = 0, at cycle phase 0.
    """

    def __init__(self, model: Inchworm, amplitude: float = 1.0, contraction_ratio: float = 0.2,
                 frequency: float = 0.0, *, rtol: float = 1e-8, hold_chunk: float = 1.0,
                 cycle_cache: bool = True, cache_size: int = 8, start_time: float = 0.0):
        if not 0 < rtol < 1:
            raise ValueError(f"rtol must be in (0, 1), got {rtol}")
        if not (math.isfinite(hold_chunk) and hold_chunk > 0):
            raise ValueError(f"hold_chunk must be finite and > 0, got {hold_chunk}")
        self.rtol = float(rtol)
        self.hold_chunk = float(hold_chunk)
        self.cycle_cache = bool(cycle_cache)
        self._cache_size = int(cache_size)
        self._cache: OrderedDict = OrderedDict()
        self.cache_hits = 0
        self.cycles_integrated = 0
        self._setup = self._make_setup(model, amplitude, contraction_ratio)
        self._pending_setup: _Setup | None = None
        self._requested = _checked_frequency(frequency)
        self._time = float(start_time)
        self._cycle_index = 0
        self._segment: _Cycle | _Hold = self._begin(self._time, 0.0, 0.0)

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Current simulation time, s (the latest time advanced or sampled to)."""
        return self._time

    @property
    def model(self) -> Inchworm:
        """The swimmer of the segment in progress."""
        return self._setup.model

    @property
    def amplitude(self) -> float:
        return self._setup.amplitude

    @property
    def contraction_ratio(self) -> float:
        return self._setup.contraction_ratio

    @property
    def requested_frequency(self) -> float:
        """The frequency the next cycle will use, Hz (the last one requested)."""
        return self._requested

    @property
    def frequency(self) -> float:
        """Frequency of the cycle in progress, Hz; 0 during a hold."""
        seg = self._segment
        return 1.0 / seg.period if isinstance(seg, _Cycle) else 0.0

    @property
    def holding(self) -> bool:
        """True while the shape is held at r = 0 (no cycle in progress)."""
        return isinstance(self._segment, _Hold)

    @property
    def cycle_start_time(self) -> float | None:
        """Start time of the cycle in progress (None during a hold)."""
        seg = self._segment
        return seg.start if isinstance(seg, _Cycle) else None

    @property
    def next_boundary(self) -> float | None:
        """End time of the cycle in progress (None during a hold)."""
        seg = self._segment
        return seg.end if isinstance(seg, _Cycle) else None

    @property
    def phase(self) -> float:
        """Cycle phase at :attr:`time`, in [0, 1]; 0 during a hold."""
        seg = self._segment
        if isinstance(seg, _Cycle):
            return min(1.0, max(0.0, (self._time - seg.start) / seg.period))
        return 0.0

    @property
    def cycles_completed(self) -> int:
        """Cycles completed since the start or the last reset."""
        return self._cycle_index

    # ------------------------------------------------------------------ commands
    def request_frequency(self, frequency: float) -> None:
        """Ask for ``frequency`` Hz from the next cycle boundary on.

        0 finishes the cycle in progress and then holds r = 0. During a hold, a positive
        frequency starts a cycle at once (at :attr:`time`). Raises ValueError for a negative or
        non-finite value (nothing changes then).
        """
        f = _checked_frequency(frequency)
        self._requested = f
        if f > 0 and isinstance(self._segment, _Hold):
            x, v = self._cut_hold()
            self._segment = self._begin(self._time, x, v)

    def set_model(self, model: Inchworm, amplitude: float | None = None,
                  contraction_ratio: float | None = None) -> None:
        """Change the swimmer and/or gait shape from the next cycle boundary on.

        During a hold the change applies at once (the hold continues with the new swimmer).
        ``None`` keeps the current amplitude / contraction ratio.
        """
        setup = self._make_setup(
            model, self._setup.amplitude if amplitude is None else amplitude,
            self._setup.contraction_ratio if contraction_ratio is None else contraction_ratio)
        self._pending_setup = setup
        if isinstance(self._segment, _Hold):
            x, v = self._cut_hold()
            self._segment = self._begin(self._time, x, v)

    def reset(self) -> None:
        """Back to rest at x = 0 and cycle phase 0, at the current time.

        The cycle in progress is dropped without a summary; the requested frequency and any
        pending swimmer change apply at once; the cycle count and the cycle cache restart.
        """
        self._cache.clear()
        self._cycle_index = 0
        self._segment = self._begin(self._time, 0.0, 0.0)

    # ------------------------------------------------------------------ time
    def advance_to(self, t: float) -> list[CycleSummary]:
        """Advance to time ``t`` (>= :attr:`time`); the cycles completed on the way."""
        return self.advance(np.array([float(t)]))[1]

    def state(self) -> StateSamples:
        """The state at :attr:`time` (arrays of length 1)."""
        return self.advance(np.array([self._time]))[0]

    def advance(self, times) -> tuple[StateSamples, list[CycleSummary]]:
        """States at ``times`` (non-decreasing, >= :attr:`time`), advancing to the last one.

        Returns the samples and the summaries of the cycles that ended at or before the last
        time, in order. A sample exactly at a cycle boundary belongs to the ending cycle
        (phase 1); the next cycle (or hold) begins as soon as time reaches the boundary, so a
        request made from then on applies at the following boundary.
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        n = times.size
        if n and (times[0] < self._time or np.any(np.diff(times) < 0)):
            raise ValueError(f"times must be non-decreasing and >= the current time "
                             f"{self._time!r}")
        if n and not np.all(np.isfinite(times)):
            raise ValueError("times must be finite")
        out = StateSamples(*(np.empty(n) for _ in range(8)))
        out.time[:] = times
        cycles: list[CycleSummary] = []
        target = times[-1] if n else self._time
        i = 0
        while True:
            seg = self._segment
            if isinstance(seg, _Cycle):
                j = int(np.searchsorted(times, seg.end, side="right"))
                if j > i:
                    self._fill_cycle(seg, times[i:j], out, i)
                i = j
                if target >= seg.end:
                    cycles.append(CycleSummary(
                        self._cycle_index, seg.start, seg.period, seg.displacement, seg.x_start,
                        seg.v_start, seg.v_end))
                    self._cycle_index += 1
                    self._segment = self._begin(seg.end, seg.x_start + seg.displacement,
                                                seg.v_end)
                    continue
            else:
                end = seg.chunk_end
                j = int(np.searchsorted(times, end, side="right"))
                if j > i:
                    self._fill_hold(seg, times[i:j], out, i)
                i = j
                if i < n:
                    self._next_chunk(seg)
                    continue
            break
        self._time = max(self._time, float(target))
        return out, cycles

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _make_setup(model, amplitude, contraction_ratio) -> _Setup:
        if not isinstance(model, Inchworm):
            raise TypeError(f"model must be an Inchworm, got {type(model).__name__}")
        for name in ("m1", "mass_ratio", "mu1", "drag_ratio"):
            if np.ndim(getattr(model, name)) != 0:
                raise ValueError(f"the stepper simulates one swimmer: {name} must be a scalar")
        if model.drag.parameter_array().ndim != 1:
            raise ValueError("the stepper simulates one swimmer: scalar drag parameters only")
        ReciprocalGait(1.0, amplitude, contraction_ratio)  # validates both
        return _Setup(model, float(amplitude), float(contraction_ratio))

    def _begin(self, t, x, v):
        """Start the next segment at time ``t`` from state (x, v), applying pending changes."""
        if self._pending_setup is not None:
            self._setup = self._pending_setup
            self._pending_setup = None
            self._cache.clear()
        if self._requested > 0:
            return self._start_cycle(t, x, v, 1.0 / self._requested)
        return _Hold(t, self.hold_chunk, x, v)

    def _start_cycle(self, t, x, v, period):
        setup = self._setup
        gait = ReciprocalGait(period, setup.amplitude, setup.contraction_ratio)
        entry = self._cached(gait, v) if self.cycle_cache else None
        if entry is not None:
            dv0 = v - entry.v0
            self.cache_hits += 1
            return _Cycle(t, gait, entry.table, x, v, entry.v_end + entry.dv_dv0 * dv0,
                          entry.displacement + entry.dx_dv0 * dv0)
        sol = integrate_segment(setup.model, cycle_segment(gait), v, 0.0, rtol=self.rtol,
                                sensitivity=self.cycle_cache, dense=True)
        self.cycles_integrated += 1
        v_end, disp = float(sol.com_velocity), float(sol.com_displacement)
        if self.cycle_cache:
            self._store(gait, _CachedCycle(v, sol.dense, v_end, disp,
                                           float(sol.velocity_sensitivity),
                                           float(sol.displacement_sensitivity)))
        return _Cycle(t, gait, sol.dense, x, v, v_end, disp)

    def _tolerance(self, gait) -> float:
        vfloor, _ = error_floors(self._setup.model, gait)
        return self.rtol * float(vfloor)

    def _cached(self, gait, v):
        key = float(gait.period)
        entries = self._cache.get(key)
        if not entries:
            return None
        self._cache.move_to_end(key)
        tol = entries["tol"]
        if tol is None:
            # Computed when a period first repeats, not when it is stored: for a Carreau-Yasuda
            # fluid at Re < 1, error_floors integrates a zero-Re cycle, wasted on a period used
            # only once (a steering controller changes it every cycle).
            tol = entries["tol"] = self._tolerance(gait)
        best = min(entries["cycles"], key=lambda e: abs(e.v0 - v))
        return best if abs(best.v0 - v) <= tol else None

    def _store(self, gait, entry):
        key = float(gait.period)
        slot = self._cache.get(key)
        if slot is None:
            slot = self._cache[key] = {"tol": None, "cycles": []}
        slot["cycles"].append(entry)
        del slot["cycles"][:-2]  # the latest two start velocities per period
        self._cache.move_to_end(key)
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)

    def _fill_cycle(self, seg, t, out, i):
        j = i + t.size
        phase = np.clip((t - seg.start) / seg.period, 0.0, 1.0)
        phase[t >= seg.end] = 1.0      # exactly on the boundary despite rounding
        v, x = hermite_interpolate(seg.table, seg.period, phase)
        r, rd, rdd = seg.gait.shape_at_phase(phase)
        out.position[i:j] = seg.x_start + x
        out.velocity[i:j] = v
        out.shape[i:j] = r
        out.shape_rate[i:j] = rd
        out.shape_accel[i:j] = rdd
        out.force[i:j] = self._setup.model.actuator_force(v, rd, rdd)
        out.phase[i:j] = phase

    def _hold_table(self, seg):
        if seg.table is None:
            sol = integrate_segment(self._setup.model, hold_segment(seg.length), seg.v0, 0.0,
                                    rtol=self.rtol, dense=True)
            seg.table = sol.dense
        return seg.table

    def _fill_hold(self, seg, t, out, i):
        j = i + t.size
        table = self._hold_table(seg)
        phase = np.clip((t - seg.chunk_start) / seg.length, 0.0, 1.0)
        v, x = hermite_interpolate(table, seg.length, phase)
        out.position[i:j] = seg.x0 + x
        out.velocity[i:j] = v
        out.shape[i:j] = 0.0
        out.shape_rate[i:j] = 0.0
        out.shape_accel[i:j] = 0.0
        out.force[i:j] = self._setup.model.actuator_force(v, 0.0, 0.0)
        out.phase[i:j] = 0.0

    def _next_chunk(self, seg):
        table = self._hold_table(seg)
        seg.x0 = seg.x0 + float(table[-1, 2])
        seg.v0 = float(table[-1, 1])
        seg.index += 1
        seg.chunk_start = seg.start + seg.index * seg.length
        seg.table = None

    def _cut_hold(self):
        """State (x, v) of the hold in progress at :attr:`time`, integrated exactly."""
        seg = self._segment
        # The time may sit exactly on the end of the current chunk (sampled up to it).
        duration = self._time - seg.chunk_start
        if duration <= 0:
            return seg.x0, seg.v0
        if duration >= seg.length:
            table = self._hold_table(seg)
            return seg.x0 + float(table[-1, 2]), float(table[-1, 1])
        sol = integrate_segment(self._setup.model, hold_segment(duration), seg.v0, 0.0,
                                rtol=self.rtol)
        return seg.x0 + float(sol.com_displacement), float(sol.com_velocity)
