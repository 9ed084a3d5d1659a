"""The sweep table: one column set, written as Apache Parquet, CSV or JSON, and read back.

Columns (SI units; see :data:`UNITS`): ``fluid, beta, m1, mass_ratio, drag_ratio, mu1,
amplitude, contraction_ratio, period, frequency, net_displacement_per_cycle, mean_speed, v0,
reynolds, cycle_map_slope, error``. ``beta`` is null for fluids other than ``power``; ``error``
is null, or the message of a point that failed, whose numbers are then null. Rows are in grid
order (:mod:`.grid`).

* Parquet: the schema's metadata key ``swimmer_sim`` holds the sweep's metadata as JSON
  (package version, tolerances, command line, grid, ...; :func:`sweep_metadata`). Row groups of
  :data:`ROW_GROUP_ROWS` rows, whatever the chunking.
* CSV: a header line, then one line per row; floats in the shortest form that reads back
  exactly, null as an empty field. No metadata.
* JSON: ``{"metadata": {...}, "columns": [...], "rows": [{column: value}, ...]}``, null for
  null.

Writers stream (memory stays flat for any number of rows) and replace the file atomically.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
import pyarrow.parquet as pq

from .. import __version__
from .grid import Grid

__all__ = ["COLUMNS", "UNITS", "SCHEMA", "PART_SCHEMA", "FORMATS", "ROW_GROUP_ROWS",
           "METADATA_KEY", "format_of", "rows_to_table", "table_from_atlas", "sweep_metadata",
           "TableWriter", "write_table", "read_table", "read_metadata", "atomic_file"]

COLUMNS = ("fluid", "beta", "m1", "mass_ratio", "drag_ratio", "mu1", "amplitude",
           "contraction_ratio", "period", "frequency", "net_displacement_per_cycle",
           "mean_speed", "v0", "reynolds", "cycle_map_slope", "error")
UNITS = dict(fluid="name", beta="1 (power-law flow index)", m1="kg", mass_ratio="1 (m2/m1)",
             drag_ratio="1 (mu2/mu1)", mu1="N per unit of eta", amplitude="m",
             contraction_ratio="1 (contraction/expansion time)", period="s", frequency="Hz",
             net_displacement_per_cycle="m", mean_speed="m/s",
             v0="m/s (COM velocity at the cycle start)", reynolds="1 (effective)",
             cycle_map_slope="1", error="text, null when converged")
SCHEMA = pa.schema([pa.field("fluid", pa.string(), nullable=False),
                    *[pa.field(c, pa.float64()) for c in COLUMNS[1:-1]],
                    pa.field("error", pa.string())])
#: Part files carry the grid index too.
PART_SCHEMA = pa.schema([pa.field("grid_index", pa.int64(), nullable=False), *SCHEMA])
FORMATS = {".parquet": "parquet", ".csv": "csv", ".json": "json"}
ROW_GROUP_ROWS = 65536
METADATA_KEY = b"swimmer_sim"
SIGN_CONVENTION = "positive = towards body 1 (+x), from body 2"


def format_of(path) -> str:
    """``parquet``, ``csv`` or ``json`` from the file name; ValueError otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"cannot tell the format of {str(path)!r}: the name must end in "
                         + ", ".join(FORMATS))
    return FORMATS[suffix]


def rows_to_table(rows: dict) -> pa.Table:
    """A part table (:data:`PART_SCHEMA`) from :func:`~.compute.compute_blocks` rows.

    NaN results become null (only failed points have them), as does ``beta`` off the power law.
    """
    arrays = []
    for field in PART_SCHEMA:
        value = rows[field.name]
        if pa.types.is_floating(field.type):
            value = np.asarray(value, dtype=float)
            arrays.append(pa.array(value, type=field.type, mask=np.isnan(value)))
        else:
            arrays.append(pa.array(value, type=field.type))
    return pa.Table.from_arrays(arrays, schema=PART_SCHEMA)


def table_from_atlas(sweep, fluid: str, beta: float | None = None) -> pa.Table:
    """The rows of a :class:`~swimmer_sim.physics.atlas.Sweep` (one fluid, frequency x mass)
    in this column set: m1 outer, period inner (ascending), as in a sweep grid."""
    net = np.asarray(sweep.net_displacement_per_cycle, dtype=float)
    n_f, n_m = net.shape
    order = np.argsort(sweep.periods, kind="stable")
    fi = np.tile(order, n_m)
    mi = np.repeat(np.arange(n_m), n_f)

    def grid(name):
        value = getattr(sweep, name)
        return np.full(net.shape, np.nan) if value is None else np.asarray(value, dtype=float)

    n = fi.size
    rows = dict(grid_index=np.arange(n, dtype=np.int64), fluid=[fluid] * n,
                beta=np.full(n, np.nan if beta is None else float(beta)),
                m1=np.asarray(sweep.m1, dtype=float)[mi],
                period=sweep.periods[fi], frequency=np.asarray(sweep.frequencies)[fi],
                error=[None] * n)
    for name in ("mass_ratio", "drag_ratio", "mu1", "amplitude", "contraction_ratio"):
        rows[name] = np.full(n, float(getattr(sweep, name)))
    for name in ("net_displacement_per_cycle", "mean_speed", "v0", "reynolds",
                 "cycle_map_slope"):
        rows[name] = grid(name)[fi, mi]
    return rows_to_table(rows).drop_columns(["grid_index"])


def sweep_metadata(grid: Grid, *, rtol: float, rows: int, failed: int,
                   command_line: str) -> dict:
    """The metadata of a finished sweep (identical for equal sweeps but the command line)."""
    from ..physics.atlas import DEFAULT_ZERO_TOL

    return dict(
        package="swimmer_sim", version=__version__, table="sweep", format_version=1,
        tolerances=dict(rtol=rtol, zero_tol=DEFAULT_ZERO_TOL),
        command_line=command_line,
        grid=grid.to_dict(), grid_digest=grid.digest(), rows=rows, failed=failed,
        fluids={c.label: c.drag.describe() for c in grid.cases},
        columns=dict(UNITS), sign_convention=SIGN_CONVENTION,
        solver="swimmer_sim.physics.periodic_orbit (on_failure='nan'), one call per block "
               f"of at most {grid.block_size} points",
    )


class atomic_file:  # noqa: N801 - used like open()
    """``with atomic_file(path) as tmp:`` write ``tmp``; on success it is fsynced and renamed
    to ``path`` (and the directory fsynced); on an exception it is removed."""

    def __init__(self, path):
        self.path = Path(path)

    def __enter__(self) -> Path:
        fd, name = tempfile.mkstemp(prefix=f".{self.path.name}.", suffix=".tmp",
                                    dir=self.path.parent)
        umask = os.umask(0o22)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # as open() would, not mkstemp's 0600
        os.close(fd)
        self.tmp = Path(name)
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            self.tmp.unlink(missing_ok=True)
            return False
        with open(self.tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(self.tmp, self.path)
        fsync_dir(self.path.parent)
        return False


def fsync_dir(path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _json_value(v):
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


class TableWriter:
    """Streams tables of :data:`SCHEMA` (or part tables) into one file of the given format."""

    def __init__(self, path, fmt: str, metadata: dict | None):
        self.path, self.fmt, self.metadata = Path(path), fmt, metadata
        self.rows = 0
        self._buffer: list[pa.Table] = []
        self._buffered = 0
        self._first_json_row = True
        if fmt == "parquet":
            meta = {METADATA_KEY: json.dumps(metadata or {}, sort_keys=True).encode()}
            self._writer = pq.ParquetWriter(self.path, SCHEMA.with_metadata(meta))
        elif fmt == "csv":
            self._writer = pa_csv.CSVWriter(self.path, SCHEMA, write_options=pa_csv.WriteOptions(
                quoting_style="needed"))
        elif fmt == "json":
            self._fh = open(self.path, "w")  # noqa: SIM115 - closed in close()
            head = json.dumps(dict(metadata=metadata or {}, columns=list(COLUMNS)), indent=1)
            self._fh.write(head[:-2] + ',\n "rows": [')
        else:
            raise ValueError(f"unknown format {fmt!r}")

    def write(self, table: pa.Table) -> None:
        table = table.select(list(COLUMNS)).cast(SCHEMA)
        self.rows += table.num_rows
        if self.fmt == "parquet":
            self._buffer.append(table)
            self._buffered += table.num_rows
            while self._buffered >= ROW_GROUP_ROWS:
                self._flush(ROW_GROUP_ROWS)
        elif self.fmt == "csv":
            self._writer.write_table(table)
        else:
            for row in table.to_pylist():
                text = json.dumps({k: _json_value(v) for k, v in row.items()}, allow_nan=False)
                self._fh.write(("\n  " if self._first_json_row else ",\n  ") + text)
                self._first_json_row = False

    def _flush(self, n: int) -> None:
        whole = pa.concat_tables(self._buffer)
        head, rest = whole.slice(0, n), whole.slice(n)
        self._writer.write_table(head, row_group_size=ROW_GROUP_ROWS)
        self._buffer = [rest] if rest.num_rows else []
        self._buffered = rest.num_rows

    def close(self) -> None:
        if self.fmt == "parquet":
            if self._buffered:
                self._flush(self._buffered)
            self._writer.close()
        elif self.fmt == "csv":
            self._writer.close()
        else:
            self._fh.write("\n ]\n}\n" if not self._first_json_row else "]\n}\n")
            self._fh.close()


def write_table(path, tables: Iterable[pa.Table], *, metadata: dict | None = None,
                fmt: str | None = None) -> int:
    """Write ``tables`` (in order) to ``path`` atomically; the format from the name by default.

    Returns the number of rows written.
    """
    fmt = fmt or format_of(path)
    with atomic_file(path) as tmp:
        writer = TableWriter(tmp, fmt, metadata)
        try:
            for table in tables:
                writer.write(table)
        finally:
            writer.close()
    return writer.rows


def read_table(path) -> tuple[pa.Table, dict | None]:
    """A sweep table written by :func:`write_table` (any format), and its metadata (None for
    CSV)."""
    fmt = format_of(path)
    if fmt == "parquet":
        table = pq.read_table(path)
        meta = table.schema.metadata or {}
        metadata = json.loads(meta[METADATA_KEY]) if METADATA_KEY in meta else None
        return table.cast(SCHEMA.with_metadata(meta)), metadata
    if fmt == "csv":
        options = pa_csv.ConvertOptions(column_types={f.name: f.type for f in SCHEMA},
                                        strings_can_be_null=True, include_columns=list(COLUMNS))
        table = pa_csv.read_csv(path, convert_options=options,
                                parse_options=pa_csv.ParseOptions(newlines_in_values=True))
        return table.select(list(COLUMNS)).cast(SCHEMA), None
    with open(path) as fh:
        doc = json.load(fh)
    return pa.Table.from_pylist(doc["rows"], schema=SCHEMA), doc.get("metadata")


def read_metadata(path) -> dict | None:
    """Only the metadata of a Parquet or JSON sweep table (None for CSV)."""
    if format_of(path) == "parquet":
        meta = pq.read_schema(path).metadata or {}
        return json.loads(meta[METADATA_KEY]) if METADATA_KEY in meta else None
    return read_table(path)[1]
