"""The sweep table: one column set in Parquet, CSV and JSON, exact round trips, metadata."""

from __future__ import annotations

import csv
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import swimmer_sim
from swimmer_sim.physics import Inchworm, PowerLaw
from swimmer_sim.physics.atlas import sweep
from swimmer_sim.sweeps.grid import Grid
from swimmer_sim.sweeps.table import (
    COLUMNS,
    METADATA_KEY,
    ROW_GROUP_ROWS,
    SCHEMA,
    format_of,
    read_table,
    rows_to_table,
    sweep_metadata,
    table_from_atlas,
    write_table,
)

EXPECTED_COLUMNS = ("fluid", "beta", "m1", "mass_ratio", "drag_ratio", "mu1", "amplitude",
                    "contraction_ratio", "period", "frequency", "net_displacement_per_cycle",
                    "mean_speed", "v0", "reynolds", "cycle_map_slope", "error")


def _rows(n=5, start=0):
    rng = np.random.default_rng(start)
    fluids = ["power", "synovial", "power", "newtonian", "power"]
    errors = [None, "Newton shooting did not converge", None, None, 'a, "quoted"\nline']
    rows = dict(grid_index=np.arange(start, start + n, dtype=np.int64),
                fluid=[fluids[i % 5] for i in range(n)], error=[errors[i % 5] for i in range(n)])
    for name in COLUMNS[1:-1]:
        rows[name] = rng.random(n) * 10.0 ** rng.integers(-20, 5, n) * rng.choice([-1, 1], n)
    rows["beta"][1::2] = np.nan  # not the power law: null
    for name in ("net_displacement_per_cycle", "v0"):
        rows[name][1] = np.nan  # the failed point: null results
    return rows


def test_the_column_set():
    assert COLUMNS == EXPECTED_COLUMNS
    assert SCHEMA.names == list(EXPECTED_COLUMNS)


def test_nan_becomes_null():
    table = rows_to_table(_rows())
    assert table.column("beta").null_count == 2
    assert table.column("net_displacement_per_cycle").to_pylist()[1] is None
    assert table.column("error").to_pylist()[0] is None


@pytest.mark.parametrize("ext", [".parquet", ".csv", ".json"])
def test_round_trip_is_exact(tmp_path, ext):
    parts = [rows_to_table(_rows(5, 0)), rows_to_table(_rows(5, 5))]
    meta = dict(command_line="swimmer-sim sweep ...", tolerances=dict(rtol=1e-11))
    path = tmp_path / f"t{ext}"
    assert write_table(path, parts, metadata=meta) == 10
    table, got_meta = read_table(path)
    expected = pa.concat_tables(parts).drop_columns(["grid_index"])
    assert table.column_names == list(EXPECTED_COLUMNS)
    assert table.equals(expected.cast(table.schema))  # exact floats, nulls where null
    assert got_meta == (None if ext == ".csv" else meta)
    assert not list(tmp_path.glob(".*tmp"))  # written through a temporary file


def test_csv_and_json_are_plain(tmp_path):
    parts = [rows_to_table(_rows())]
    write_table(tmp_path / "t.csv", parts)
    with open(tmp_path / "t.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == EXPECTED_COLUMNS
    assert rows[1]["beta"] == "" and rows[1]["v0"] == "" and rows[0]["error"] == ""
    assert rows[4]["error"] == 'a, "quoted"\nline'
    write_table(tmp_path / "t.json", parts, metadata={"x": 1})
    doc = json.loads((tmp_path / "t.json").read_text())
    assert doc["metadata"] == {"x": 1} and doc["columns"] == list(EXPECTED_COLUMNS)
    assert doc["rows"][1]["beta"] is None and doc["rows"][0]["error"] is None


def test_parquet_metadata_and_row_groups(tmp_path):
    grid = Grid.make(["power", "synovial"], beta=[0.5, 2.0], m1=[0.25, 1.0], period=[1.0])
    meta = sweep_metadata(grid, rtol=1e-9, rows=grid.size, failed=0, command_line="cmd")
    assert meta["version"] == swimmer_sim.__version__
    assert meta["tolerances"]["rtol"] == 1e-9 and meta["command_line"] == "cmd"
    assert Grid(**meta["grid"]) == grid
    assert set(meta["columns"]) == set(EXPECTED_COLUMNS)
    n = ROW_GROUP_ROWS + 10
    big = _rows(n)
    path = tmp_path / "t.parquet"
    # row groups follow the row count, not how the rows arrive
    write_table(path, [rows_to_table({k: v[:7] for k, v in big.items()}),
                       rows_to_table({k: v[7:] for k, v in big.items()})], metadata=meta)
    info = pq.ParquetFile(path)
    assert [info.metadata.row_group(i).num_rows for i in range(info.num_row_groups)] == [
        ROW_GROUP_ROWS, 10]
    stored = json.loads(info.schema_arrow.metadata[METADATA_KEY])
    assert stored == meta


def test_format_by_extension():
    assert [format_of(f"a{e}") for e in (".parquet", ".CSV", ".json")] == ["parquet", "csv",
                                                                          "json"]
    with pytest.raises(ValueError, match="must end in"):
        format_of("a.txt")


def test_an_atlas_sweep_in_the_same_columns():
    s = sweep(Inchworm(PowerLaw(0.5)), [2.0, 0.5], [0.25, 1.0, 4.0], {"amplitude": 0.5})
    table = table_from_atlas(s, "power", 0.5)
    assert table.column_names == list(EXPECTED_COLUMNS) and table.num_rows == 6
    rows = table.to_pylist()
    # m1 outer, period inner and ascending, as in a sweep grid
    assert [(r["m1"], r["period"]) for r in rows] == [(m, p) for m in (0.25, 1.0, 4.0)
                                                      for p in (0.5, 2.0)]
    assert rows[1]["net_displacement_per_cycle"] == s.net_displacement_per_cycle[1, 0]
    assert rows[1]["v0"] == s.v0[1, 0] and rows[0]["amplitude"] == 0.5
    assert {r["error"] for r in rows} == {None}
