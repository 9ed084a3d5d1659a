"""Sweep grids: axes -> cases and points with a stable grid index, blocks, validation."""

from __future__ import annotations

import numpy as np
import pytest

from swimmer_sim.physics import BIOFLUID_PRESETS
from swimmer_sim.sweeps.grid import CASE_AXES, Grid, GridError


def test_cases_are_each_fluid_times_each_beta_for_power():
    grid = Grid.make(["synovial", "power", "newtonian"], beta=[2.0, 0.5, 2.0],
                     m1=[1.0, 0.25], period=[1.0])
    assert [c.label for c in grid.cases] == ["synovial", "power beta=0.5", "power beta=2",
                                            "newtonian"]
    assert grid.beta == (0.5, 2.0)  # sorted, duplicates dropped
    assert grid.m1 == (0.25, 1.0)
    assert grid.size == 4 * 2 and grid.case_size == 2


def test_points_are_the_row_major_product_period_fastest():
    grid = Grid.make("newtonian", m1=[1.0, 2.0], mass_ratio=[5.0, 10.0], drag_ratio=0.1,
                     amplitude=[0.5, 1.0, 2.0], period=[1.0, 3.0])
    assert grid.shape == (2, 2, 1, 1, 3, 1, 2) and grid.size == 24
    _, pts = grid.points(0, grid.size)
    expected = [(m, q, a, p) for m in (1.0, 2.0) for q in (5.0, 10.0) for a in (0.5, 1.0, 2.0)
                for p in (1.0, 3.0)]
    got = list(zip(pts["m1"], pts["mass_ratio"], pts["amplitude"], pts["period"], strict=True))
    assert got == expected
    assert np.allclose(pts["frequency"], 1.0 / pts["period"], rtol=0, atol=0)
    assert set(pts) == {*CASE_AXES, "frequency"}


def test_the_grid_index_does_not_depend_on_the_order_values_are_given():
    a = Grid.make(["power", "synovial"], beta=[0.5, 2], m1=[1, 0.5, 2], period=[2, 1])
    b = Grid.make(["power", "synovial"], beta=[2, 0.5, 0.5], m1=[2, 1, 0.5, 1], period=[1, 2])
    assert a == b and a.digest() == b.digest()
    assert Grid(**a.to_dict()) == a
    assert a.digest() != Grid.make(["power", "synovial"], beta=[0.5, 2], m1=[1, 0.5, 2],
                                   period=[2, 1.5]).digest()


def test_timing_by_frequency_and_by_lambda():
    g = Grid.make("newtonian", m1=1.0, frequency=[0.5, 2.0])
    assert list(g.cases[0].frequencies) == [0.5, 2.0]
    assert list(g.cases[0].periods) == [2.0, 0.5]
    g = Grid.make(["synovial", "blood_tapered"], m1=1.0, period_lambda=[0.1, 1.0])
    for case in g.cases:
        lam = BIOFLUID_PRESETS[case.fluid]["lam"]
        assert np.allclose(case.periods, [0.1 * lam, lam], rtol=1e-15)


def test_blocks_cut_each_case_and_cover_the_grid_once():
    grid = Grid.make(["power", "newtonian"], beta=[0.5], m1=np.arange(1, 8), period=[1, 2, 3],
                     block_size=4)
    assert grid.case_size == 21 and grid.blocks_per_case == 6 and grid.n_blocks == 12
    ranges = [grid.block_range(b) for b in range(grid.n_blocks)]
    assert ranges[5] == (20, 21) and ranges[6] == (21, 25)  # no block spans two cases
    covered = np.concatenate([np.arange(a, b) for a, b in ranges])
    assert np.array_equal(covered, np.arange(grid.size))
    assert grid.blocks_orbits(4, 8) == 29 - 16  # blocks (16, 20), (20, 21), (21, 25), (25, 29)
    with pytest.raises(IndexError):
        grid.points(20, 22)


@pytest.mark.parametrize("kwargs, axis", [
    (dict(fluids=["water"], m1=1, period=1), "fluid"),
    (dict(fluids=[], m1=1, period=1), "fluid"),
    (dict(fluids=["power"], m1=1, period=1), "beta"),
    (dict(fluids=["newtonian"], beta=[2], m1=1, period=1), "beta"),
    (dict(fluids=["newtonian"], m1=[1, 0], period=1), "m1"),
    (dict(fluids=["newtonian"], m1=[-1], period=1), "m1"),
    (dict(fluids=["newtonian"], m1=[], period=1), "m1"),
    (dict(fluids=["newtonian"], m1=[np.nan], period=1), "m1"),
    (dict(fluids=["newtonian"], m1=1, mass_ratio=[], period=1), "mass_ratio"),
    (dict(fluids=["newtonian"], m1=1, period=[]), "period"),
    (dict(fluids=["newtonian"], m1=1), "period"),
    (dict(fluids=["newtonian"], m1=1, period=1, frequency=1), "period"),
    (dict(fluids=["synovial", "power"], beta=1, m1=1, period_lambda=1), "period_lambda"),
    (dict(fluids=["newtonian"], m1=np.ones(10**5) + np.arange(10**5), period=np.arange(1, 2000)),
     "grid"),
])
def test_bad_axes_name_the_axis(kwargs, axis):
    fluids = kwargs.pop("fluids")
    with pytest.raises(GridError) as info:
        Grid.make(fluids, **kwargs)
    assert info.value.axis == axis
