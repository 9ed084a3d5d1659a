"""``swimmer-sim figures`` writes every figure, the Fig. 5 data and the claims (fast mode)."""

from __future__ import annotations

import csv
import json

import pytest

from swimmer_sim.analysis.figures import FIGURE_NAMES
from swimmer_sim.cli import main
from swimmer_sim.sweeps.table import COLUMNS

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def fast_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    results = out / "RESULTS.md"
    rc = main(["figures", "--out", str(out), "--fast", "--results", str(results),
               "--no-progress"])
    return rc, out, results


def test_figures_command_writes_every_png(fast_run):
    rc, out, _ = fast_run
    assert rc == 0
    for name in FIGURE_NAMES:
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert 10_000 < len(data) < 1_000_000, name  # a real plot, of modest size


def test_figures_command_writes_the_figure5_data(fast_run):
    _, out, _ = fast_run
    with open(out / "figure5_sweep.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["fluid"] for r in rows} == {"power", "synovial"}
    assert tuple(rows[0]) == COLUMNS  # the sweep table's columns (swimmer-sim sweep)
    assert {r["beta"] for r in rows if r["fluid"] == "synovial"} == {""}
    assert all(r["error"] == "" and float(r["v0"]) == float(r["v0"]) for r in rows)
    doc = json.loads((out / "figure5_sweep.json").read_text())
    assert len(doc["rows"]) == len(rows) and doc["metadata"]["fast"] is True


def test_figures_command_writes_claims_and_results(fast_run):
    _, out, results = fast_run
    doc = json.loads((out / "claims.json").read_text())
    keys = [c["key"] for c in doc["claims"]]
    for key in ("a", "b", "c", "d", "e", "f", "f'", "sym"):
        assert key in keys
    status = {c["key"]: c["status"] for c in doc["claims"]}
    # what test_claims shows from the numbers: linear drag and the symmetric gait give zero
    # net motion; no power law reverses along the mass axis
    assert status["a"] == status["sym"] == "reproduced"
    assert status["f'"] == "not reproduced"
    text = results.read_text()
    assert "| # | Paper's claim | Project's numbers | Status | Figure |" in text
    # the Results table says what claims.json says, row by row
    marks = {"**reproduced**": "reproduced", "**partly**": "partly reproduced",
             "**not reproduced**": "not reproduced"}
    table = {cells[0].removeprefix("| "): marks[cells[3]] for cells in
             (line.split(" | ") for line in text.splitlines() if line.startswith("| "))
             if len(cells) >= 5 and cells[3] in marks}
    assert table == status
    assert "FAST MODE" in text
    assert "figures/fig5_displacement_vs_mass.png" in text


def test_figures_command_rejects_a_file_as_out_dir(tmp_path, capsys):
    target = tmp_path / "file"
    target.write_text("x")
    assert main(["figures", "--out", str(target)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--out" in err
