"""Controllability of a fleet by one frequency: the margin against closed forms and brute force,
degenerate fleets, cone membership, sign patterns, the maps of the shipped fleet files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fleet_support import design_maps, fleet_maps

from swimmer_sim.control.controllability import (
    analyse,
    check_goal,
    cone_split,
    in_cone,
    margin,
    margin_by_angle_gap,
    sign_patterns,
    unit_directions,
)

M1 = 2.0**-8


def brute_force_margin(s, samples=200_000, seed=0):
    """min over random unit u of max_k u . s_k (an upper bound that converges from above)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(samples, s.shape[1]))
    u /= np.linalg.norm(u, axis=1)[:, None]
    return float(np.min(np.max(u @ s.T, axis=1)))


def test_one_dimension_is_one_iff_both_signs():
    assert margin([[1.0], [-1.0], [1.0]]).value == 1.0
    m = margin([[1.0], [1.0]])
    assert m.value == -1.0 and m.direction[0] == -1.0      # backward cannot be reached
    m = margin(np.zeros((0, 1)))
    assert m.value == -1.0


@pytest.mark.parametrize("seed", range(6))
def test_two_dimensions_match_the_largest_angular_gap(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 12))
    spread = rng.uniform(0.5, 2.0 * math.pi)          # some inside a half-plane, some not
    angles = rng.uniform(0.0, spread, size=k)
    s = np.column_stack([np.cos(angles), np.sin(angles)])
    m = margin(s)
    assert m.value == pytest.approx(margin_by_angle_gap(s), abs=1e-9)
    assert np.max(s @ m.direction) == pytest.approx(m.value, abs=1e-9)
    assert np.linalg.norm(m.direction) == pytest.approx(1.0)


@pytest.mark.parametrize("seed", range(4))
def test_three_dimensions_agree_with_brute_force(seed):
    rng = np.random.default_rng(10 + seed)
    s = rng.normal(size=(int(rng.integers(4, 15)), 3))
    if seed % 2:
        s[:, 2] = np.abs(s[:, 2])                     # all in a half-space: negative margin
    s /= np.linalg.norm(s, axis=1)[:, None]
    m = margin(s)
    brute = brute_force_margin(s)
    assert brute >= m.value - 1e-9
    assert brute == pytest.approx(m.value, abs=0.02)
    assert np.max(s @ m.direction) == pytest.approx(m.value, abs=1e-9)
    assert (m.value < 0) == bool(seed % 2)


def test_degenerate_directions_have_margin_zero_up_to_noise():
    rng = np.random.default_rng(5)
    a = rng.uniform(0.1, 1.0, size=20) * rng.choice([-1.0, 1.0], size=20)
    d = np.vstack([a, -a + 1e-13 * rng.normal(size=20)])          # a mirrored pair
    s, keep = unit_directions(d, 1e-9)
    m = margin(s)
    assert keep.all() and m.rank == 1 and abs(m.value) < 1e-9
    assert abs(abs(m.direction @ np.array([1.0, 1.0]) / math.sqrt(2)) - 1.0) < 1e-6
    verdict = analyse(np.arange(1.0, 21.0), d, 1e-9)
    assert not verdict.controllable and verdict.unreachable_direction is not None
    # noise-level columns are dropped before anything else
    s, keep = unit_directions(np.array([[1e-12, 0.5], [1e-12, -0.5]]), 1e-9)
    assert keep.tolist() == [False, True] and s.shape == (1, 2)


def test_cone_membership_and_the_split():
    d = np.array([[1.0, 0.0, -1.0], [0.0, 1.0, -1.0]])     # +x, +y and -(x + y)
    assert in_cone(d, [0.3, -0.2]) and in_cone(d, [-1.0, -1.0])
    n, r = cone_split(d, [0.3, -0.2])
    assert np.all(n >= 0) and np.allclose(d @ n, [0.3, -0.2])
    half = d[:, :2]                                        # only the positive quadrant
    assert not in_cone(half, [-0.1, 0.2])
    _, r = cone_split(half, [-0.1, 0.2])
    assert np.all(r @ half <= 1e-12)                       # the residual cannot be reached
    # a near-mirrored pair does not "reach" off its line with 1e9 cycles
    a = np.array([0.04037618, -0.04508757, 0.3])
    mirrored = np.vstack([a, -a * (1 + 1e-15)])
    assert not in_cone(mirrored, [0.2, 0.2]) and in_cone(mirrored, [0.2, -0.2])
    goal = check_goal([1.0, 2.0, 4.0], d, [0.3, -0.2])
    # least time: n3 = 0.2 cycles of -(x + y) at 4 Hz, then 0.5 of +x at 1 Hz, none of +y
    assert goal.reachable and goal.time == pytest.approx(0.55)
    assert sum(n / f for f, n in goal.plan) == pytest.approx(goal.time)
    assert not check_goal([1.0, 2.0], half, [-0.1, 0.2]).reachable


def test_sign_patterns_with_their_bands():
    f = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    d = np.array([[1, 1, 1e-12, -1, -1, 1], [1, 1, 1, 1, -1, -1]], dtype=float)
    patterns = {p.pattern: p.bands for p in sign_patterns(f, d, 1e-9)}
    assert patterns == {"++": ((0.1, 0.2),), "-+": ((0.4, 0.4),), "--": ((0.5, 0.5),),
                        "+-": ((0.6, 0.6),)}        # the lone "0+" sample (a flip) is left out


def test_the_shipped_fleets():
    """pair.yaml and trio.yaml are controllable, mirrored_pair.yaml is not; for the pair the
    margin is the closed form of the largest angular gap; their goals are in the cone."""
    results = {}
    for name in ("pair", "trio", "mirrored_pair"):
        fleet, maps = fleet_maps(name)
        verdict = analyse(maps.frequencies, maps.net_displacement_per_cycle, maps.atol)
        goal = check_goal(maps.frequencies, maps.net_displacement_per_cycle, fleet.goals)
        results[name] = (verdict, goal, maps)
    pair, trio, mirrored = results["pair"], results["trio"], results["mirrored_pair"]
    assert pair[0].controllable and pair[0].margin > 0.2 and pair[0].rank == 2
    s, _ = unit_directions(pair[2].net_displacement_per_cycle, pair[2].atol)
    assert pair[0].margin == pytest.approx(margin_by_angle_gap(s), abs=1e-9)
    assert {p.pattern for p in pair[0].patterns} == {"++", "+-", "--"}
    assert trio[0].controllable and trio[0].margin > 0.1 and trio[0].rank == 3
    assert not mirrored[0].controllable and abs(mirrored[0].margin) < 1e-6
    assert mirrored[0].rank == 1
    assert all(r[1].reachable for r in results.values())     # mirrored: its goals are on the line


def test_swimmers_that_differ_only_in_mass_span_weakly():
    """2^-8 and 2^-7 kg, synovial: the heavier one's flip is lower (0.27 Hz), so a band moves
    them oppositely; they span the plane, but with a small margin (~0.01)."""
    maps = design_maps(((("fluid", "synovial"), ("m1", M1)),
                        (("fluid", "synovial"), ("m1", 2 * M1))))
    verdict = analyse(maps.frequencies, maps.net_displacement_per_cycle, maps.atol)
    assert verdict.rank == 2 and 0 < verdict.margin < 0.05
