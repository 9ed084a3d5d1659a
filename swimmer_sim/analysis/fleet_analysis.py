"""A recorded fleet run (fleet_sim_node + fleet_steer_node bag) as arrays, a summary and a figure.

ROS-free: everything is read with :mod:`swimmer_sim.recording`. The swimmers are the
namespaces of the bag (``/<name>/odom``), in the order of the ``fleet.names`` custom_data entry
when the bag has one (the fleet demo writes it), else sorted. Per swimmer the COM trajectory
and cycle table (:func:`~swimmer_sim.recording.tables.com_trajectory` and
:func:`~swimmer_sim.recording.tables.cycle_table` with its namespace); for the fleet the shared
frequency commands (the one recorded ``.../drive_frequency`` topic, ``/field/drive_frequency``
for a fleet) and fleet_steer_node's ``fleet_status`` (mode, goals, tolerance), all in
simulation time (log times through ``/clock``).

:func:`analyze_fleet_bag` reads it, :func:`format_fleet_summary` tabulates the end of the run,
:func:`plot_fleet` draws x(t) per swimmer with its goal (dashed) and the shared frequency.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..recording.reader import Bag, open_bag, resolve_topic
from ..recording.tables import com_trajectory, cycle_table, frequency_timeline, sim_time

__all__ = ["GOAL_DTYPE", "END_DTYPE", "IN_FORCE_DTYPE", "CycleEnds", "cycle_end_positions",
           "frequency_in_force", "FleetBagAnalysis",
           "fleet_names", "status_timeline", "analyze_fleet_bag", "format_fleet_summary",
           "plot_fleet"]

GOAL_DTYPE = np.dtype([("t", "f8"), ("goal", "f8")])
END_DTYPE = np.dtype([("start", "f8"), ("x_start", "f8"), ("t", "f8"), ("x", "f8")])
IN_FORCE_DTYPE = np.dtype([("t", "f8"), ("frequency", "f8")])
_SAME_STAMP = 1e-9        # s: stamps are integer nanoseconds
STATUS_TOPIC = "fleet_status"


def _bag(bag) -> tuple[Bag, bool]:
    if isinstance(bag, Bag):
        return bag, False
    return open_bag(bag), True


class CycleEnds:
    """Every swimmer's exact position at the end of each cycle, from odom samples and cycle
    summaries as they come (a fleet's swimmers switch in lockstep, so their cycles end
    together).

    Feed :meth:`on_odom` (stamp, x) and :meth:`on_cycle` (stamp = start, period, net
    displacement); :meth:`rows` returns ``(t_end, period, [x_end per swimmer])`` for the
    cycles every swimmer has reported, oldest first. The position is exact: a cycle that
    follows another starts where that one ended (its end plus its net displacement), any other
    starts on the simulation's sample grid (from rest or a hold), where the odom sample with
    that stamp gives its start. Interpolating odom samples at the end instead would blur it by
    the stroke, which moves the COM by a large part of the amplitude within a cycle.
    """

    def __init__(self, n: int, history: int = 4096):
        self.n = int(n)
        self._odom = [deque(maxlen=history) for _ in range(self.n)]       # (t, x)
        self._end: list[tuple[float, float] | None] = [None] * self.n    # last (t_end, x_end)
        self._cycles = [deque() for _ in range(self.n)]    # (start, period, net) unresolved
        self._rows: dict[int, dict] = {}                  # start ns -> row being completed

    def on_odom(self, i: int, t: float, x: float) -> None:
        self._odom[i].append((float(t), float(x)))

    def on_cycle(self, i: int, start: float, period: float, net: float) -> None:
        self._cycles[i].append((float(start), float(period), float(net)))

    def _start_position(self, i: int, start: float) -> float | None:
        end = self._end[i]
        if end is not None and abs(end[0] - start) <= _SAME_STAMP:
            return end[1]
        odom = self._odom[i]
        later = False
        for t, x in reversed(odom):
            if abs(t - start) <= _SAME_STAMP:
                return x
            if t < start:                # no sample at the start: the one before it, once
                return x if later else None      # a later one shows it will not come
            later = True
        if odom and len(odom) == odom.maxlen:    # history too short: the earliest sample kept
            return odom[0][1]
        return None                      # its sample has not arrived yet

    def rows(self) -> list[tuple[float, float, list[float]]]:
        for i in range(self.n):
            cycles = self._cycles[i]
            while cycles:
                start, period, net = cycles[0]
                x0 = self._start_position(i, start)
                if x0 is None:
                    break
                cycles.popleft()
                self._end[i] = (start + period, x0 + net)
                row = self._rows.setdefault(round(start * 1e9),
                                            {"start": start, "period": period, "x": {}})
                row["x"][i] = x0 + net
        out = []
        for key in sorted(self._rows):
            row = self._rows[key]
            if len(row["x"]) < self.n:
                break
            del self._rows[key]
            out.append((row["start"] + row["period"], row["period"],
                        [row["x"][i] for i in range(self.n)]))
        return out


def cycle_end_positions(trajectory: np.ndarray, cycles: np.ndarray) -> np.ndarray:
    """One swimmer's exact positions at its cycle starts and ends (:class:`CycleEnds`):
    fields ``start``, ``x_start``, ``t`` (the end), ``x`` (s, m), from its recorded trajectory
    and cycle table."""
    ends = CycleEnds(1, history=max(1, trajectory.size))
    for t, x in zip(trajectory["t"], trajectory["x"], strict=True):
        ends.on_odom(0, t, x)
    for row in cycles:
        ends.on_cycle(0, row["start"], row["period"], row["displacement"])
    rows = [(t - period, xs[0] - net, t, xs[0])
            for (t, period, xs), net in zip(ends.rows(), cycles["displacement"], strict=True)]
    return np.array(rows, dtype=END_DTYPE) if rows else np.empty(0, END_DTYPE)


def frequency_in_force(cycles: np.ndarray, t_end: float | None = None) -> np.ndarray:
    """The drive frequency the swimmer actually ran at, as a step function (fields ``t``,
    ``frequency``: from ``t`` on, until the next row): 1 / period during each cycle of the
    cycle table, 0 between cycles that do not follow each other (a hold) and after the last
    (from its end, or ``t_end`` if later). Exact in simulation time (the cycles' stamps),
    unlike command log times mapped through ``/clock``."""
    rows = []
    for k, row in enumerate(cycles):
        start, period = float(row["start"]), float(row["period"])
        rows.append((start, 1.0 / period))
        end = start + period
        follows = k + 1 < cycles.size and abs(float(cycles["start"][k + 1]) - end) <= \
            _SAME_STAMP
        if not follows:
            rows.append((end, 0.0))
    if rows and t_end is not None and t_end > rows[-1][0]:
        rows.append((float(t_end), rows[-1][1]))
    return np.array(rows, dtype=IN_FORCE_DTYPE) if rows else np.empty(0, IN_FORCE_DTYPE)


def fleet_names(bag) -> tuple[str, ...]:
    """The swimmers of a fleet bag: ``fleet.names`` custom_data (comma list), else the sorted
    namespaces ``<name>`` of its ``/<name>/odom`` topics."""
    bag, owned = _bag(bag)
    try:
        listed = bag.metadata.custom_data.get("fleet.names", "")
        names = [n.strip() for n in listed.split(",") if n.strip()]
        if names:
            return tuple(names)
        return tuple(sorted(t[1:-len("/odom")] for t in bag.topics
                            if t.endswith("/odom") and t.count("/") == 2))
    finally:
        if owned:
            bag.close()


def _number(text: str) -> float:
    try:
        return float(text) if text != "" else math.nan
    except ValueError:
        return math.nan


def status_timeline(bag, topic: str = STATUS_TOPIC) -> list[tuple[float, str, dict[str, str]]]:
    """``(t, mode, values)`` for every recorded fleet status (DiagnosticStatus: mode as
    ``message``, key/values), ``t`` in simulation time; empty if none was recorded."""
    bag, owned = _bag(bag)
    try:
        name = resolve_topic(bag, topic)
        if name is None:
            return []
        rows = [(m.log_time_ns * 1e-9, m.message.message,
                 {kv.key: kv.value for kv in m.message.values}) for m in bag.messages(name)]
        if not rows:
            return []
        times = sim_time(bag, [r[0] for r in rows])
        return [(float(t), mode, values) for t, (_, mode, values) in zip(times, rows,
                                                                          strict=True)]
    finally:
        if owned:
            bag.close()


@dataclass
class FleetBagAnalysis:
    """What :func:`analyze_fleet_bag` found (arrays as in :mod:`swimmer_sim.recording.tables`).

    ``ends[name]``: the exact positions at the swimmer's cycle ends (:func:`cycle_end_positions`).
    ``goals[name]``: fields ``t``, ``goal`` (m; NaN = none), one row per change in
    fleet_status. ``tolerance``: fleet_steer_node's (m, NaN if unknown). ``final_mode``: the
    last status's mode (None without statuses). ``source``: the fleet file, if recorded.
    """

    names: tuple[str, ...]
    trajectories: dict[str, np.ndarray]
    cycles: dict[str, np.ndarray]
    ends: dict[str, np.ndarray]
    timeline: np.ndarray
    goals: dict[str, np.ndarray]
    tolerance: float = math.nan
    final_mode: str | None = None
    source: str = ""
    status_count: int = 0
    marker_count: int = 0
    custom: dict[str, str] = field(default_factory=dict)

    def final_goal(self, name: str) -> float:
        goals = self.goals.get(name)
        return float(goals["goal"][-1]) if goals is not None and goals.size else math.nan

    def final_state(self, name: str) -> tuple[float, float]:
        """(x, v) of the swimmer's last recorded odom sample (NaN, NaN without one)."""
        traj = self.trajectories[name]
        if not traj.size:
            return math.nan, math.nan
        return float(traj["x"][-1]), float(traj["v"][-1])

    def reached(self, name: str, rest_speed: float = 1e-2) -> bool:
        """The swimmer ends at rest within the tolerance of its final goal."""
        x, v = self.final_state(name)
        goal, tol = self.final_goal(name), self.tolerance
        return bool(math.isfinite(goal) and math.isfinite(tol) and abs(x - goal) <= tol
                    and abs(v) < rest_speed)


def analyze_fleet_bag(bag, names=None) -> FleetBagAnalysis:
    """Read a fleet bag (a path or an open :class:`~swimmer_sim.recording.reader.Bag`)."""
    bag, owned = _bag(bag)
    try:
        names = tuple(names) if names is not None else fleet_names(bag)
        custom = dict(bag.metadata.custom_data)
        trajectories = {n: com_trajectory(bag, namespace=n) for n in names}
        cycles = {n: cycle_table(bag, namespace=n) for n in names}
        timeline = frequency_timeline(bag)
        statuses = status_timeline(bag)
        goals = {}
        for n in names:
            rows, last = [], None
            for t, _, values in statuses:
                goal = _number(values.get(f"{n}.goal", ""))
                if last is None or not (goal == last or (math.isnan(goal) and math.isnan(last))):
                    rows.append((t, goal))
                    last = goal
            if not rows:                      # no status: the goal the steering node was given
                goal = _number(custom.get(f"fleet_steer_node.{n}.goal", ""))
                if math.isfinite(goal):
                    rows.append((0.0, goal))
            goals[n] = np.array(rows, dtype=GOAL_DTYPE) if rows else np.empty(0, GOAL_DTYPE)
        tolerance = math.nan
        for _, _, values in reversed(statuses):
            tolerance = _number(values.get("tolerance", ""))
            if math.isfinite(tolerance):
                break
        if not math.isfinite(tolerance):
            tolerance = _number(custom.get("fleet_steer_node.tolerance", ""))
        marker_topic = resolve_topic(bag, "fleet_markers")
        return FleetBagAnalysis(
            names=names, trajectories=trajectories, cycles=cycles,
            ends={n: cycle_end_positions(trajectories[n], cycles[n]) for n in names},
            timeline=timeline,
            goals=goals, tolerance=tolerance,
            final_mode=statuses[-1][1] if statuses else None,
            source=custom.get("fleet.file", custom.get("fleet_sim_node.fleet_file", "")),
            status_count=len(statuses),
            marker_count=bag.topics[marker_topic].message_count if marker_topic else 0,
            custom=custom)
    finally:
        if owned:
            bag.close()


def format_fleet_summary(analysis: FleetBagAnalysis) -> str:
    """The end of the run, one line per swimmer: final position and velocity, goal, distance,
    cycles; then the commands and the final mode."""
    lines = [f"{'swimmer':>8} {'x end [m]':>10} {'v end [m/s]':>12} {'goal [m]':>9} "
             f"{'to go [m]':>10} {'cycles':>6}  reached"]
    for n in analysis.names:
        x, v = analysis.final_state(n)
        goal = analysis.final_goal(n)
        to_go = goal - x if math.isfinite(goal) else math.nan
        lines.append(f"{n:>8} {x:+10.4f} {v:+12.2e} {goal:+9.3f} {to_go:+10.4f} "
                     f"{analysis.cycles[n].size:6d}  {'yes' if analysis.reached(n) else 'no'}")
    freqs = analysis.timeline
    shown = ", ".join(f"{f:g}" for f in freqs["frequency"][:12])
    more = f", ... ({freqs.size} in all)" if freqs.size > 12 else ""
    lines.append(f"tolerance {analysis.tolerance:g} m; {freqs.size} frequency commands "
                 f"[Hz]: {shown or 'none'}{more}; final mode {analysis.final_mode or '?'}; "
                 f"{analysis.marker_count} marker arrays")
    return "\n".join(lines)


def _runs(ends: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """(t, x) polylines through the cycle starts and ends, one per run of cycles that follow
    each other."""
    runs, t, x = [], [], []
    for row in ends:
        if not t or abs(t[-1] - row["start"]) > _SAME_STAMP:
            if t:
                runs.append((np.array(t), np.array(x)))
            t, x = [float(row["start"])], [float(row["x_start"])]
        t.append(float(row["t"]))
        x.append(float(row["x"]))
    if t:
        runs.append((np.array(t), np.array(x)))
    return runs


def plot_fleet(analysis: FleetBagAnalysis, path, *, title: str | None = None):
    """Save the figure: x(t) of every swimmer (thin: every sample; bold: the exact positions
    at its cycle boundaries) with its goal (dashed, same colour) and tolerance band; below, the
    shared drive frequency in force (from the cycles) and the commands as logged."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_x, ax_f) = plt.subplots(2, 1, figsize=(9, 7.5), sharex=True,
                                     gridspec_kw={"height_ratios": [3, 2]})
    t_end = 0.0
    for n in analysis.names:
        traj = analysis.trajectories[n]
        if traj.size:
            t_end = max(t_end, float(traj["t"][-1]))
    tol = analysis.tolerance
    for i, n in enumerate(analysis.names):
        colour = f"C{i % 10}"              # the same tab10 colours as the fleet's markers
        traj = analysis.trajectories[n]
        if traj.size:
            ax_x.plot(traj["t"], traj["x"], color=colour, lw=0.7, alpha=0.45,
                      label=f"{n}: x(t)")
        for k, (t, x) in enumerate(_runs(analysis.ends[n])):
            ax_x.plot(t, x, ".-", color=colour, lw=1.5, ms=4,
                      label=f"{n}: x at cycle boundaries" if k == 0 else None)
        goals = analysis.goals[n]
        if goals.size:
            t = np.append(goals["t"], max(t_end, float(goals["t"][-1])))
            g = np.append(goals["goal"], goals["goal"][-1])
            ax_x.step(t, g, where="post", ls="--", color=colour, lw=1.2, label=f"{n}: goal")
            if math.isfinite(tol):
                ax_x.fill_between(t, g - tol, g + tol, step="post", color=colour, alpha=0.12,
                                  lw=0)
    ax_x.set_ylabel("COM position x [m]")
    ax_x.grid(alpha=0.3)
    ax_x.legend(loc="best", fontsize="small", ncol=2)
    if analysis.names:
        cycles = analysis.cycles[analysis.names[0]]        # in lockstep: the same for all
        in_force = frequency_in_force(cycles, t_end)
        if in_force.size:
            ax_f.step(in_force["t"], in_force["frequency"], where="post", color="k", lw=1.3,
                      label="in force (the cycles: 1 / period, 0 = hold)")
    timeline = analysis.timeline
    if timeline.size:
        ax_f.plot(timeline["t"], timeline["frequency"], "x", color="C3", ms=7, mew=1.5,
                  label="commands on /field/drive_frequency (log time via /clock)")
    ax_f.set_ylabel("shared drive\nfrequency [Hz]")
    ax_f.set_xlabel("simulation time [s]")
    ax_f.grid(alpha=0.3)
    if ax_f.lines:
        ax_f.legend(loc="best", fontsize="small")
    source = Path(analysis.source).name if analysis.source else "fleet"
    fig.suptitle(title or f"{source}: {', '.join(analysis.names)} steered by one frequency; "
                 f"final mode {analysis.final_mode or '?'}", fontsize="medium")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
