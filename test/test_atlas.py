"""Direction maps, sweeps and the ``atlas`` command (``sweep``: test_sweep_*.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from swimmer_sim.cli import main
from swimmer_sim.physics import (
    Inchworm,
    Linear,
    PowerLaw,
    ReciprocalGait,
    periodic_orbit,
    preset,
    zero_re_net_displacement,
)
from swimmer_sim.physics.atlas import (
    direction_map,
    direction_map_from_function,
    net_displacement,
    refine_sign_change,
    sign_changes,
    sweep,
)

# --- direction maps with known answers -------------------------------------------------------


def quadratic(f):
    """net(f) = (f - 1)(f - 3): forward below 1 Hz and above 3 Hz, backward in between."""
    return (np.asarray(f) - 1.0) * (np.asarray(f) - 3.0)


def test_direction_map_of_a_known_function():
    dmap = direction_map_from_function(quadratic, np.linspace(0.1, 5.0, 11))
    assert dmap.flips == pytest.approx([1.0, 3.0], rel=1e-6)
    assert dmap.forward_bands == [(0.1, pytest.approx(1.0, rel=1e-6)),
                                  (pytest.approx(3.0, rel=1e-6), 5.0)]
    assert dmap.backward_bands == [(pytest.approx(1.0, rel=1e-6), pytest.approx(3.0, rel=1e-6))]
    # mean speed f (f - 1)(f - 3): forward maximum on [0.1, 5] at the end f = 5 (40 m/s) ...
    assert dmap.best_forward.frequency == 5.0
    assert dmap.best_forward.mean_speed == pytest.approx(40.0)
    # ... backward maximum where 3 f^2 - 8 f + 3 = 0 inside (1, 3): f = (4 + sqrt 7) / 3.
    f_star = (4.0 + math.sqrt(7.0)) / 3.0
    assert dmap.best_backward.frequency == pytest.approx(f_star, rel=1e-3)
    assert dmap.best_backward.mean_speed == pytest.approx(float(f_star * quadratic(f_star)),
                                                          rel=1e-6)
    assert dmap.best_backward.net_displacement_per_cycle == pytest.approx(
        float(quadratic(dmap.best_backward.frequency)))
    assert dmap.direction_at(0.5) == 1 and dmap.direction_at(2.0) == -1
    assert dmap.direction_at(4.0) == 1 and dmap.direction_at(9.0) == 0
    assert list(dmap.direction) == [1, 1, -1, -1, -1, -1, 1, 1, 1, 1, 1]  # 0.1 + 0.49 k Hz


def test_direction_map_without_refinement_uses_the_samples():
    f = np.linspace(0.1, 5.0, 11)
    dmap = direction_map_from_function(quadratic, f, refine=False)
    assert len(dmap.flips) == 2
    assert f[1] < dmap.flips[0] < f[2] and f[5] < dmap.flips[1] < f[6]
    mean = f * quadratic(f)
    assert dmap.best_backward.frequency in f
    assert dmap.best_backward.mean_speed == pytest.approx(mean.min())


def test_no_motion_gives_no_bands_and_no_best():
    dmap = direction_map_from_function(lambda f: 1e-12 * np.sin(f), np.geomspace(0.1, 10, 9),
                                       atol=1e-9)
    assert dmap.bands == () and len(dmap.flips) == 0
    assert dmap.best_forward is None and dmap.best_backward is None
    d = dmap.to_dict()
    assert d["best_forward"] is None and d["best_backward"] is None


def test_band_next_to_a_no_motion_region_ends_at_its_last_sample():
    f = np.linspace(0.0, 4.0, 9)[1:]  # 0.5 .. 4
    dmap = direction_map_from_function(lambda x: np.where(x < 2.2, 0.0, x - 2.2), f, atol=1e-12)
    assert len(dmap.flips) == 0
    assert dmap.forward_bands == [(2.5, 4.0)] and dmap.backward_bands == []
    assert dmap.best_backward is None and dmap.best_forward.frequency == 4.0


def test_sign_changes_and_refinement():
    y = np.array([1.0, 0.5, -0.1, -2.0, 0.0, 3.0, 1e-12, -1.0])
    assert list(sign_changes(y, atol=1e-9)) == [1]
    root = refine_sign_change(lambda x: math.log(x / 7.0), 1.0, 50.0, xtol=1e-10)
    assert root == pytest.approx(7.0, rel=1e-9)
    with pytest.raises(ValueError):
        refine_sign_change(lambda x: x, 1.0, 2.0)


def test_frequencies_are_validated():
    with pytest.raises(ValueError):
        direction_map_from_function(quadratic, [1.0, -2.0])
    with pytest.raises(ValueError):
        direction_map_from_function(quadratic, [])


# --- direction maps of the swimmer -----------------------------------------------------------


def test_scallop_cases_have_empty_direction_maps():
    """Linear drag at any mass, and any odd drag law with a symmetric gait, never move."""
    freqs = np.geomspace(0.05, 5.0, 5)
    lin = direction_map(Inchworm(Linear(), m1=2.0**-2), None, freqs)
    sym = direction_map(Inchworm(preset("synovial"), m1=2.0**-6), {"contraction_ratio": 1.0},
                        freqs)
    for dmap in (lin, sym):
        assert dmap.bands == () and dmap.best_forward is None and dmap.best_backward is None
        assert np.all(dmap.direction == 0)


def test_synovial_direction_map_switches_with_frequency():
    """Paper: at intermediate mass the Carreau-Yasuda swimmer reverses with drive frequency."""
    lam = float(preset("synovial").lam)
    model = Inchworm(preset("synovial"), m1=2.0**-8)
    freqs = np.geomspace(0.1 / lam, 10.0 / lam, 7)
    dmap = direction_map(model, None, freqs)
    assert dmap.forward_bands and dmap.backward_bands and len(dmap.flips) >= 1
    # At a flip the orbit's net displacement is ~0 compared with the sampled ones.
    at_flip = net_displacement(model, dmap.flips[:1])[0]
    assert abs(at_flip) < 1e-4 * np.max(np.abs(dmap.net_displacement_per_cycle))
    # The refined best frequencies are at least as fast as every sample.
    fwd = dmap.mean_speed[dmap.direction > 0]
    bwd = dmap.mean_speed[dmap.direction < 0]
    assert dmap.best_forward.mean_speed >= fwd.max() > 0
    assert dmap.best_backward.mean_speed <= bwd.min() < 0
    # The best forward frequency really moves forward at that speed.
    check = net_displacement(model, [dmap.best_forward.frequency])[0]
    assert check * dmap.best_forward.frequency == pytest.approx(dmap.best_forward.mean_speed,
                                                                rel=1e-6)


def test_zero_re_direction_map_uses_the_motility_map():
    model = Inchworm(preset("synovial"), m1=1.0)
    freqs = np.array([0.05, 0.2, 1.0])
    dmap = direction_map(model, None, freqs, zero_re=True, refine=False)
    expected = zero_re_net_displacement(model, ReciprocalGait(1.0 / freqs))
    assert np.allclose(dmap.net_displacement_per_cycle, expected, rtol=1e-12)


# --- batched sweeps ---------------------------------------------------------------------------


def test_sweep_grid_matches_single_orbits():
    model = Inchworm(PowerLaw(0.5))
    m1 = 2.0 ** np.array([-6.0, -2.0, 2.0])
    freqs = [0.5, 2.0]
    done = []
    sw = sweep(model, freqs, m1, {"contraction_ratio": 0.2}, label="p", progress=done.append,
               chunk=2)
    assert sw.net_displacement_per_cycle.shape == (2, 3)
    assert sum(done) == 6
    for i, f in enumerate(freqs):
        for j, m in enumerate(m1):
            single = periodic_orbit(Inchworm(PowerLaw(0.5), m1=m), ReciprocalGait(1.0 / f))
            assert sw.net_displacement_per_cycle[i, j] == pytest.approx(
                float(single.net_displacement_per_cycle), rel=1e-9)
    assert np.allclose(sw.mean_speed, sw.net_displacement_per_cycle * np.array(freqs)[:, None])
    rows = sw.records()
    assert len(rows) == 6 and {r["direction"] for r in rows} == {-1}
    whole = sweep(model, freqs, m1, {"contraction_ratio": 0.2})
    assert np.array_equal(whole.net_displacement_per_cycle, sw.net_displacement_per_cycle)
    assert np.array_equal(whole.reynolds, sw.reynolds)


# --- command line -----------------------------------------------------------------------------


def test_atlas_json(capsys):
    rc = main(["atlas", "--fluid", "power", "--beta", "0.5", "--m1", "0.25", "--fmin", "0.5",
               "--fmax", "2", "--num", "3", "--json"])
    assert rc == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("frequencies", "net_displacement_per_cycle", "mean_speed", "best_forward",
                "best_backward"):
        assert key in data
    assert len(data["frequencies"]) == len(data["net_displacement_per_cycle"]) == 3
    assert data["best_forward"] is None  # beta < 1 swims backward at every frequency
    assert data["best_backward"] is not None and 0.5 <= data["best_backward"] <= 2.0
    assert data["forward_bands"] == [] and len(data["backward_bands"]) == 1
    speeds = np.array(data["mean_speed"])
    assert np.allclose(speeds, np.array(data["net_displacement_per_cycle"])
                       * np.array(data["frequencies"]))


def test_atlas_text(capsys):
    rc = main(["atlas", "--fluid", "newtonian", "--m1", "1", "--fmin", "0.5", "--fmax", "2",
               "--num", "2"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "forward bands (+x):  none" in out
    assert "fastest forward: none in range" in out


@pytest.mark.parametrize("argv, name", [
    (["atlas", "--fluid", "synovial"], "--m1"),
    (["atlas", "--fluid", "power", "--m1", "1"], "--beta"),
    (["atlas", "--fluid", "synovial", "--m1", "1", "--fmin", "2", "--fmax", "1"], "--fmax"),
    (["atlas", "--fluid", "synovial", "--m1", "1", "--num", "1"], "--num"),
    (["atlas", "--fluid", "synovial", "--m1", "-1"], "--m1"),
    (["atlas", "--fluid", "synovial", "--m1", "1", "--fmin", "nan"], "--fmin"),
])
def test_bad_arguments_exit_2_with_one_line(argv, name, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and name in err


def test_bad_argument_under_python_m(tmp_path):
    """``python -m swimmer_sim.cli`` (how `make figures` runs it) also gives one line, exit 2."""
    proc = subprocess.run([sys.executable, "-m", "swimmer_sim.cli", "atlas", "--fluid", "power",
                           "--m1", "1"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and "--beta" in proc.stderr
