"""The fleet bag analysis, ROS-free (swimmer_sim.analysis.fleet_analysis): exact positions at
cycle ends, the frequency in force, the runs of the figure. Its use on a recorded fleet bag is
in test_fleet_demo.py."""

from __future__ import annotations

import numpy as np
import pytest

from swimmer_sim.analysis.fleet_analysis import (
    CycleEnds,
    _runs,
    cycle_end_positions,
    frequency_in_force,
)
from swimmer_sim.recording.tables import CYCLE_DTYPE, TRAJECTORY_DTYPE


def cycle_table(rows):
    out = np.zeros(len(rows), dtype=CYCLE_DTYPE)
    for k, (start, period, net) in enumerate(rows):
        out[k]["start"], out[k]["period"], out[k]["displacement"] = start, period, net
        out[k]["frequency"] = 1.0 / period
    return out


def trajectory(t, x):
    out = np.zeros(len(t), dtype=TRAJECTORY_DTYPE)
    out["t"], out["x"] = t, x
    return out


def test_cycle_ends_are_exact_and_wait_for_every_swimmer():
    ends = CycleEnds(2)
    for k in range(30):
        # mid-stroke samples far from the boundary positions: only the start sample counts
        ends.on_odom(0, k / 10, 0.2 if k <= 10 else 5.0)
        ends.on_odom(1, k / 10, -0.1 if k <= 10 else -5.0)
    ends.on_cycle(0, 1.0, 0.5, 0.05)
    assert ends.rows() == []                          # swimmer 1 has not reported it yet
    ends.on_cycle(1, 1.0, 0.5, -0.04)
    ends.on_cycle(0, 1.5, 0.5, 0.01)                  # follows: starts at the last end
    ((t, period, xs),) = ends.rows()
    assert (t, period) == (1.5, 0.5) and xs == pytest.approx([0.25, -0.14])
    ends.on_cycle(1, 1.5, 0.5, 0.02)
    ((t, _, xs),) = ends.rows()
    assert t == 2.0 and xs == pytest.approx([0.26, -0.12])
    # from a hold later on: the sample at its start, once it has arrived
    ends.on_cycle(0, 4.0, 1.0, 0.1)
    ends.on_cycle(1, 4.0, 1.0, 0.1)
    assert ends.rows() == []
    ends.on_odom(0, 4.0, 1.0)
    ends.on_odom(1, 4.0, 2.0)
    ((t, _, xs),) = ends.rows()
    assert t == 5.0 and xs == pytest.approx([1.1, 2.1])


def test_cycle_end_positions_and_runs():
    traj = trajectory(np.arange(0, 10, 0.5), np.r_[np.zeros(4), np.full(16, 9.9)])
    cycles = cycle_table([(1.5, 1.0, 0.1), (2.5, 1.0, 0.2), (6.0, 2.0, -0.5)])
    traj["x"][12] = 0.7                               # the sample at t = 6.0
    ends = cycle_end_positions(traj, cycles)
    assert ends["start"].tolist() == [1.5, 2.5, 6.0]
    assert ends["x_start"].tolist() == pytest.approx([0.0, 0.1, 0.7])
    assert ends["t"].tolist() == [2.5, 3.5, 8.0]
    assert ends["x"].tolist() == pytest.approx([0.1, 0.3, 0.2])
    runs = _runs(ends)
    assert [r[0].tolist() for r in runs] == [[1.5, 2.5, 3.5], [6.0, 8.0]]
    assert runs[1][1].tolist() == pytest.approx([0.7, 0.2])
    assert cycle_end_positions(traj, cycles[:0]).size == 0


def test_frequency_in_force_from_the_cycles():
    cycles = cycle_table([(1.0, 2.0, 0.0), (3.0, 4.0, 0.0), (7.5, 0.5, 0.0)])
    got = frequency_in_force(cycles, t_end=10.0)
    assert got.tolist() == [(1.0, 0.5), (3.0, 0.25), (7.0, 0.0), (7.5, 2.0), (8.0, 0.0),
                            (10.0, 0.0)]
    assert frequency_in_force(cycles[:0]).size == 0
