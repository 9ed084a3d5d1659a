"""``swimmer-sim fleet-check``: JSON keys and verdicts for the shipped fleets, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLEETS = ROOT / "config" / "fleets"
EXE = [sys.executable, "-m", "swimmer_sim.cli", "fleet-check"]


def run(*args):
    return subprocess.run([*EXE, *map(str, args)], capture_output=True, text=True, timeout=300)


def test_pair_json():
    out = run(FLEETS / "pair.yaml", "--json")
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    for key in ("controllable", "margin", "swimmers", "frequencies",
                "net_displacement_per_cycle", "unreachable_direction", "goals_reachable",
                "sign_patterns", "margin_threshold", "goal_plan"):
        assert key in result
    assert result["controllable"] is True and result["margin"] > 0.2
    assert result["margin"] > result["margin_threshold"] == 1e-6
    assert result["unreachable_direction"] is None and result["goals_reachable"] is True
    names = [s["name"] for s in result["swimmers"]]
    assert names == ["s1", "s2"]
    for name in names:
        assert len(result["net_displacement_per_cycle"][name]) == len(result["frequencies"])
    assert {p["pattern"] for p in result["sign_patterns"]} == {"++", "+-", "--"}
    assert result["goals"] == {"s1": 0.3, "s2": -0.2}
    assert result["swimmers"][1]["drag_ratio"] == 0.5 and result["swimmers"][0]["flip_frequencies"]


def test_mirrored_pair_text_says_not_controllable():
    out = run(FLEETS / "mirrored_pair.yaml", "--samples", "12")
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "NOT controllable" in text
    assert "unreachable direction: (" in text and "no frequency moves the fleet" in text
    margin = float(text.split("margin: ")[1].split()[0])
    assert abs(margin) < 1e-6
    assert "in the positive cone: reachable" in text          # its goals lie on the line


@pytest.mark.parametrize("content, field", [
    ("fluid: synovial\nswimmers:\n  - {name: s1, m1: -1.0}\n", "swimmers[0].m1"),
    ("fluid: syrup\nswimmers:\n  - {name: s1}\n", "fluid"),
    ("fluid: synovial\nswimmers:\n  - {name: s1}\n  - {name: s1}\n", "swimmers[1].name"),
    ("fluid: synovial\nswimmers: []\n", "swimmers"),
], ids=["negative mass", "unknown fluid", "name twice", "no swimmers"])
def test_bad_fleet_file_one_line_and_status_2(tmp_path, content, field):
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    out = run(path)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and f"{field}:" in lines[0] and "Traceback" not in out.stderr
    assert out.stdout == ""


def test_bad_arguments():
    out = run(FLEETS / "pair.yaml", "--fmin", "6")
    assert out.returncode == 2 and "--fmin" in out.stderr
    out = run(ROOT / "no_such_fleet.yaml")
    assert out.returncode == 2 and "cannot read it" in out.stderr
