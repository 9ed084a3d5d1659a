"""The ``swimmer-sim orbit`` contract: JSON keys, zero-Re mode, one-line errors with status 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from swimmer_sim.physics import Inchworm, ReciprocalGait, periodic_orbit, preset

EXE = [sys.executable, "-m", "swimmer_sim.cli"]


PAIR_FLEET = Path(__file__).resolve().parents[1] / "config" / "fleets" / "pair.yaml"


def run(*args):
    return subprocess.run([*EXE, *args], capture_output=True, text=True, timeout=120)


def test_orbit_json_matches_the_library():
    out = run("orbit", "--fluid", "synovial", "--m1", "0.00390625", "--period", "5.395",
              "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("net_displacement_per_cycle", "v0", "reynolds", "period"):
        assert key in result
    orbit = periodic_orbit(Inchworm(preset("synovial"), m1=2.0**-8), ReciprocalGait(5.395))
    assert result["net_displacement_per_cycle"] == float(orbit.net_displacement_per_cycle)
    assert result["period"] == 5.395
    assert result["reynolds"] > 0


def test_orbit_zero_re_has_null_v0():
    out = run("orbit", "--fluid", "power", "--beta", "0.5", "--zero-re", "--period", "1",
              "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result["v0"] is None
    assert abs(result["net_displacement_per_cycle"]) < 1e-12  # the scallop theorem


def test_orbit_human_readable_output():
    out = run("orbit", "--fluid", "newtonian", "--m1", "1", "--period", "1")
    assert out.returncode == 0
    assert "net displacement per cycle" in out.stdout


@pytest.mark.parametrize("args,named", [
    (["orbit", "--fluid", "honey", "--m1", "1", "--period", "1"], "--fluid"),
    (["orbit", "--fluid", "power", "--m1", "1", "--period", "1"], "--beta"),
    (["orbit", "--fluid", "power", "--beta", "0", "--m1", "1", "--period", "1"], "--beta"),
    (["orbit", "--fluid", "synovial", "--m1", "-1", "--period", "1"], "--m1"),
    (["orbit", "--fluid", "synovial", "--m1", "nan", "--period", "1"], "--m1"),
    (["orbit", "--fluid", "synovial", "--m1", "1", "--period", "inf"], "--period"),
    (["orbit", "--fluid", "synovial", "--period", "1"], "--m1"),
    (["orbit", "--fluid", "synovial", "--m1", "1", "--zero-re", "--period", "1"], "--zero-re"),
    (["orbit", "--fluid", "newtonian", "--beta", "2", "--m1", "1", "--period", "1"], "--beta"),
    (["atlas", "--fluid", "synovial", "--m1", "1", "--num", "1"], "--num: must be >= 2"),
    (["atlas", "--fluid", "synovial", "--m1", "1", "--num", "2.5"], "--num: not an integer"),
    (["fleet-check", str(PAIR_FLEET), "--samples", "1001"], "--samples: must be <= 1000"),
    (["sweep", "--fluid", "synovial", "--m1", "1", "--frequency", "1", "--workers", "0",
      "--out", "never.csv"], "--workers: must be >= 1"),
])
def test_bad_arguments_give_one_line_and_status_2(args, named):
    out = run(*args)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1, out.stderr
    assert named in lines[0]
    assert "Traceback" not in out.stderr


def test_comma_list_takes_separate_and_comma_values():
    import argparse

    from swimmer_sim.commands._common import comma_list, positive_float

    assert comma_list(["0.5", "-0.5,0.2", " , 1e-3 "]) == [0.5, -0.5, 0.2, 1e-3]
    assert comma_list([]) == [] and comma_list(None) == []
    with pytest.raises(argparse.ArgumentTypeError, match="no goal given"):
        comma_list([","], required="goal")
    with pytest.raises(argparse.ArgumentTypeError, match="must be > 0, got '-1'"):
        comma_list(["0.1,-1"], positive_float)


@pytest.mark.parametrize("module, args, named", [
    ("swimmer_sim.scripts.send_goals", ["0.5,x"], "argument X: not a number: 'x'"),
    ("swimmer_sim.scripts.send_goals", [","], "argument X: no goal given"),
    ("swimmer_sim.scripts.sweep_frequencies", ["0.1,-1"], "argument F: must be > 0, got '-1'"),
    ("swimmer_sim.demo", ["--goal", "0.5,inf"], "argument --goal: must be finite, got 'inf'"),
    ("swimmer_sim.demo", ["--goal", ","], "argument --goal: no goal given"),
    ("swimmer_sim.demo", ["--fleet", "pair", "--goal", " "], "argument --goal: no goal given"),
])
def test_list_arguments_refused_before_anything_starts(module, args, named):
    done = subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2
    assert named in done.stderr.strip().splitlines()[-1]
