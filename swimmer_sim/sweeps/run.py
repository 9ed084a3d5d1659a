"""Running a sweep: in-process or on Dask distributed, with part files and resume.

Backends (:func:`open_backend`):

* in-process (the default): chunks run one after another in this process;
* ``workers=N``: a Dask ``LocalCluster`` of N worker processes with one thread each, every
  server on 127.0.0.1 (the dashboard off, the scheduler's HTTP endpoint on a free loopback
  port); its workers die with this process, even on SIGKILL;
* ``scheduler=ADDRESS``: an existing cluster (``dask scheduler`` / ``dask worker``), reached
  within a bounded time, whose workers must import the same version of swimmer_sim.

Execution (:func:`prepare` then :func:`execute`): the grid's blocks (:mod:`.grid`) are cut into
chunks, runs of whole blocks sized from measured time: the first chunks are one block each;
then every new chunk is sized from the compute time per orbit of the finished ones (a decaying
average) to take ``chunk_seconds`` (default 1 s) and never less than 0.1 s, with the last ones
cut finer so the workers finish together (or a fixed ``chunk_orbits``). At most two chunks per
worker thread are in flight; as each finishes the client writes its rows to a part file in
``FILE.parts/`` (one Parquet file per chunk, written to a temporary name, fsynced, renamed), so
memory stays flat. ``FILE.parts/manifest.json`` holds the sweep's digest (grid, tolerance,
version): a resumed run skips every block found in a part file and refuses a different sweep.
At the end the parts are merged in grid order into FILE (any format, written atomically) and
the parts directory is removed. Results never depend on the chunking, the resumption or the
worker count: every block is solved by the same call whatever chunk it belongs to.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import math
import os
import re
import shutil
import sys
import time
import uuid
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from .. import __version__
from .compute import compute_blocks, warm_up
from .grid import Grid
from .table import (
    PART_SCHEMA,
    atomic_file,
    format_of,
    rows_to_table,
    sweep_metadata,
    write_table,
)

__all__ = ["SweepError", "SweepRunError", "Plan", "Summary", "prepare", "execute", "open_backend",
           "InProcessBackend", "DaskBackend", "ChunkPlanner", "parts_dir_of",
           "DEFAULT_CHUNK_SECONDS", "MIN_CHUNK_SECONDS"]

DEFAULT_CHUNK_SECONDS = 1.0
MIN_CHUNK_SECONDS = 0.1
#: Upper bound of one chunk, in blocks (keeps part files and worker replies modest).
MAX_BLOCKS_PER_CHUNK = 4096
MANIFEST = "manifest.json"
LOCK = ".lock"
_PART = re.compile(r"^blocks-(\d{10})-(\d{10})\.parquet$")


class SweepError(Exception):
    """A sweep that cannot start: bad output path, resume mismatch, unreachable cluster.

    ``option`` names the command-line option at fault.
    """

    def __init__(self, option: str, message: str):
        super().__init__(f"argument {option}: {message}")
        self.option = option


class SweepRunError(RuntimeError):
    """A chunk failed as a whole (a worker died, a bug); the finished chunks are kept."""


def parts_dir_of(out) -> Path:
    out = Path(out)
    return out.with_name(out.name + ".parts")


def _sweep_digest(grid: Grid, rtol: float) -> str:
    text = json.dumps(dict(grid=grid.to_dict(), rtol=rtol, version=__version__,
                           part_schema=str(PART_SCHEMA)), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


# --------------------------------------------------------------------------------------------
# Planning


@dataclass
class Plan:
    """What :func:`execute` will do: the grid, the output and the blocks still to compute."""

    grid: Grid
    rtol: float
    out: Path
    fmt: str
    parts: Path
    digest: str
    done: np.ndarray            # bool per block
    resumed: bool

    @property
    def todo_runs(self) -> list[tuple[int, int]]:
        """Runs [first, stop) of consecutive blocks still to compute."""
        return _runs(~self.done)

    @property
    def done_orbits(self) -> int:
        return sum(self.grid.blocks_orbits(a, b) for a, b in _runs(self.done))


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.view(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _scan_parts(parts: Path, n_blocks: int) -> tuple[np.ndarray, list[tuple[int, int, Path]]]:
    done = np.zeros(n_blocks, dtype=bool)
    found = []
    for entry in sorted(parts.iterdir()):
        m = _PART.match(entry.name)
        if not m:
            continue
        first, stop = int(m.group(1)), int(m.group(2))
        if not 0 <= first < stop <= n_blocks or done[first:stop].any():
            raise SweepError("--resume", f"{entry} does not fit this sweep's blocks; "
                                         f"remove {parts} and run again")
        done[first:stop] = True
        found.append((first, stop, entry))
    return done, found


def prepare(grid: Grid, out, *, rtol: float, resume: bool = False) -> Plan:
    """Check the output and the parts directory (writing nothing) and plan the work.

    Raises :class:`SweepError` for an unusable output path, parts of an unfinished sweep
    without ``resume``, or parts of a different sweep.
    """
    out = Path(out)
    try:
        fmt = format_of(out)
    except ValueError as exc:
        raise SweepError("--out", str(exc)) from None
    if out.is_dir():
        raise SweepError("--out", f"{str(out)!r} is a directory")
    ancestor = out.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise SweepError("--out", f"cannot create {str(out.parent)!r}: {str(ancestor)!r} is "
                                  "not a directory")
    if not os.access(ancestor, os.W_OK):
        raise SweepError("--out", f"cannot write in {str(ancestor)!r}")
    parts = parts_dir_of(out)
    digest = _sweep_digest(grid, rtol)
    done = np.zeros(grid.n_blocks, dtype=bool)
    resumed = False
    if parts.exists():
        if not resume:
            raise SweepError("--resume", f"{str(parts)!r} holds the parts of an unfinished "
                                         "sweep: add --resume to continue it, or remove it")
        try:
            manifest = json.loads((parts / MANIFEST).read_text())
        except (OSError, ValueError):
            raise SweepError("--resume", f"{str(parts)!r} has no readable {MANIFEST}; "
                                         "remove it and run again") from None
        if manifest.get("digest") != digest:
            raise SweepError("--resume", f"{str(parts)!r} holds a different sweep (other axes, "
                                         "tolerance or version): run it with its own "
                                         "arguments, or remove it")
        done, _ = _scan_parts(parts, grid.n_blocks)
        resumed = True
    return Plan(grid=grid, rtol=rtol, out=out, fmt=fmt, parts=parts, digest=digest, done=done,
                resumed=resumed)


class ChunkPlanner:
    """Cuts runs of blocks into chunks sized from the measured compute time."""

    def __init__(self, grid: Grid, runs, *, chunk_seconds: float = DEFAULT_CHUNK_SECONDS,
                 chunk_orbits: int | None = None, decay: float = 0.7):
        self.grid = grid
        self.runs = deque(runs)
        self.remaining = sum(b - a for a, b in self.runs)
        self.chunk_seconds = chunk_seconds
        self.chunk_orbits = chunk_orbits
        self.decay = decay
        self._seconds = 0.0
        self._orbits = 0.0

    def record(self, seconds: float, orbits: int) -> None:
        """A finished chunk: its compute time and number of orbits."""
        self._seconds = self.decay * self._seconds + seconds
        self._orbits = self.decay * self._orbits + orbits

    @property
    def seconds_per_orbit(self) -> float | None:
        return self._seconds / self._orbits if self._orbits else None

    def blocks_per_chunk(self, nthreads: int) -> int:
        if self.chunk_orbits is not None:
            return max(1, math.ceil(self.chunk_orbits / self.grid.block_size))
        rate = self.seconds_per_orbit
        if rate is None:
            return 1
        per_block = max(rate * self.grid.block_size, 1e-9)
        target = int(self.chunk_seconds / per_block)
        floor = math.ceil(MIN_CHUNK_SECONDS / per_block)
        tail = math.ceil(self.remaining / (4 * max(1, nthreads)))
        return max(1, min(MAX_BLOCKS_PER_CHUNK, max(floor, min(target, tail))))

    def next(self, nthreads: int) -> tuple[int, int] | None:
        """The next chunk [first, stop) of blocks, or None when all are handed out."""
        if not self.runs:
            return None
        first, stop = self.runs[0]
        end = min(stop, first + self.blocks_per_chunk(nthreads))
        if end == stop:
            self.runs.popleft()
        else:
            self.runs[0] = (end, stop)
        self.remaining -= end - first
        return first, end


# --------------------------------------------------------------------------------------------
# Backends


class InProcessBackend:
    """Chunks run here, one at a time (no Dask)."""

    description = "in-process"

    def __init__(self):
        self._queue = deque()

    def nthreads(self) -> int:
        return 1

    def max_in_flight(self) -> int:
        return 1

    def warm(self, grid: Grid) -> None:
        warm_up(grid)

    def submit(self, grid: Grid, first: int, stop: int, rtol: float) -> None:
        self._queue.append((grid, first, stop, rtol))

    def next_done(self) -> dict:
        return compute_blocks(*self._queue.popleft())

    def close(self) -> None:
        self._queue.clear()


class DaskBackend:
    """Chunks run as tasks of a Dask distributed ``Client``, collected as they complete."""

    def __init__(self, client, cluster=None, description: str = "dask"):
        from distributed import as_completed

        self.client, self.cluster, self.description = client, cluster, description
        self._done = as_completed(loop=client.loop)
        self._token = uuid.uuid4().hex[:8]
        self._nthreads = (0, -math.inf)  # (count, when): asked of the scheduler every 2 s

    def nthreads(self) -> int:
        """Worker threads of the cluster now (workers may come and go)."""
        count, when = self._nthreads
        if time.monotonic() - when > 2.0:
            count = max(1, sum(self.client.nthreads().values()))
            self._nthreads = (count, time.monotonic())
        return count

    def max_in_flight(self) -> int:
        return 2 * self.nthreads()

    def warm(self, grid: Grid) -> None:
        self.client.run(warm_up, grid)

    def submit(self, grid: Grid, first: int, stop: int, rtol: float) -> None:
        future = self.client.submit(compute_blocks, grid, first, stop, rtol, pure=False,
                                    key=f"sweep-blocks-{first}-{stop}-{self._token}")
        self._done.add(future)

    def next_done(self) -> dict:
        future = next(self._done)
        try:
            return future.result()
        finally:
            future.release()

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def _worker_version() -> str:
    from swimmer_sim import __version__ as version

    return version


@contextlib.contextmanager
def _quiet_dask():
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


def open_backend(*, workers: int | None = None, scheduler: str | None = None,
                 connect_timeout: float = 10.0):
    """In-process (neither given), a new LocalCluster (``workers``) or an existing scheduler.

    Raises :class:`SweepError` when the scheduler cannot be reached within
    ``connect_timeout`` seconds, has no workers by then, or its workers cannot run this
    version of swimmer_sim.
    """
    if workers is not None and scheduler is not None:
        raise SweepError("--scheduler", "not allowed with --workers")
    if workers is None and scheduler is None:
        return InProcessBackend()
    with _quiet_dask():
        from distributed import Client, LocalCluster

        if workers is not None:
            if workers < 1:
                raise SweepError("--workers", f"must be >= 1, got {workers}")
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   scheduler_kwargs=dict(dashboard_address="127.0.0.1:0"),
                                   worker_dashboard_address=None, silence_logs=logging.CRITICAL)
            client = Client(cluster, set_as_default=False)
            return DaskBackend(client, cluster, f"LocalCluster({workers} worker"
                                                f"{'s' * (workers != 1)}, 1 thread each)")
        from distributed.comm import parse_address, parse_host_port

        try:
            parse_host_port(parse_address(scheduler)[1])
        except ValueError as exc:
            raise SweepError("--scheduler", f"not an address like tcp://HOST:8786: {exc}") \
                from None
        try:
            client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError, TypeError) as exc:
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SweepError("--scheduler", f"cannot reach {scheduler} within "
                                            f"{connect_timeout:g} s ({reason})") from None
        try:
            client.wait_for_workers(1, timeout=connect_timeout)
        except (TimeoutError, OSError):
            client.close()
            raise SweepError("--scheduler", f"{scheduler} has no workers (waited "
                                            f"{connect_timeout:g} s)") from None
        try:
            versions = set(client.run(_worker_version).values())
        except Exception as exc:  # the workers cannot import swimmer_sim
            client.close()
            raise SweepError("--scheduler", f"the workers of {scheduler} cannot run "
                                            f"swimmer_sim: {type(exc).__name__}: {exc}") from None
        if versions != {__version__}:
            client.close()
            raise SweepError("--scheduler", f"the workers of {scheduler} run swimmer_sim "
                                            f"{', '.join(sorted(versions))}, this client "
                                            f"{__version__}")
        n = len(client.nthreads())
        return DaskBackend(client, None, f"scheduler {scheduler} ({n} worker{'s' * (n != 1)})")


# --------------------------------------------------------------------------------------------
# Execution


@dataclass
class Summary:
    """What :func:`execute` did."""

    out: Path
    rows: int
    computed: int               # orbits computed by this run
    resumed: int                # orbits found done in part files
    failed: int                 # rows with an error (whole table)
    seconds: float              # wall time of the computation (after warm-up)
    chunks: int
    metadata: dict = field(repr=False)

    @property
    def orbits_per_second(self) -> float:
        return self.computed / self.seconds if self.seconds > 0 else float("nan")


def _write_part(parts: Path, first: int, stop: int, rows: dict) -> None:
    table = rows_to_table(rows)
    with atomic_file(parts / f"blocks-{first:010d}-{stop:010d}.parquet") as tmp:
        pq.write_table(table, tmp)


def _merged(grid: Grid, found):
    """Check that the parts cover the grid in order; count the failed rows."""
    expected, failed = 0, 0
    for first, stop, path in found:
        index = pq.read_table(path, columns=["grid_index", "error"])
        start, end = grid.block_range(first)[0], grid.block_range(stop - 1)[1]
        got = index.column("grid_index").to_numpy()
        if start != expected or not np.array_equal(got, np.arange(start, end)):
            raise SweepRunError(f"{path} does not hold grid indices [{start}, {end}): remove "
                              f"{path.parent} and run again")
        failed += index.num_rows - index.column("error").null_count
        expected = end
    if expected != grid.size:
        raise SweepRunError(f"the parts cover {expected} of {grid.size} orbits")
    return failed


def execute(plan: Plan, backend, *, command_line: str = "", progress: bool = True,
            chunk_seconds: float = DEFAULT_CHUNK_SECONDS, chunk_orbits: int | None = None,
            on_chunk=None) -> Summary:
    """Compute every block not yet done, write part files as chunks finish, then the table.

    ``on_chunk(first, stop)`` is called after each part file is written (for tests).
    """
    from tqdm import tqdm

    grid = plan.grid
    plan.parts.mkdir(parents=True, exist_ok=True)
    lock = open(plan.parts / LOCK, "a")  # noqa: SIM115 - held until the end
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.close()
        raise SweepError("--out", f"another sweep is writing {str(plan.parts)!r}") from None
    try:
        if not (plan.parts / MANIFEST).exists():
            with atomic_file(plan.parts / MANIFEST) as tmp:
                tmp.write_text(json.dumps(dict(digest=plan.digest, grid=grid.to_dict(),
                                               rtol=plan.rtol, version=__version__),
                                          indent=1) + "\n")
        for stale in plan.parts.glob(".*.tmp"):
            stale.unlink(missing_ok=True)
        done_orbits = plan.done_orbits
        planner = ChunkPlanner(grid, plan.todo_runs, chunk_seconds=chunk_seconds,
                               chunk_orbits=chunk_orbits)
        chunks = 0
        try:
            backend.warm(grid)
        except Exception as exc:
            raise SweepRunError(f"the workers could not start the solver ({type(exc).__name__}: "
                                f"{exc})") from exc
        start = time.monotonic()
        with tqdm(total=grid.size, initial=done_orbits, unit="orbit", desc="sweep",
                  file=sys.stderr, smoothing=0.1,
                  disable=True if not progress else None) as bar:
            in_flight = {}
            while True:
                while len(in_flight) < backend.max_in_flight():
                    chunk = planner.next(backend.nthreads())
                    if chunk is None:
                        break
                    backend.submit(grid, *chunk, plan.rtol)
                    in_flight[chunk] = True
                if not in_flight:
                    break
                try:
                    result = backend.next_done()
                except Exception as exc:
                    raise SweepRunError(f"a chunk failed ({type(exc).__name__}: {exc}); the "
                                      f"finished ones are kept in {plan.parts}: rerun with "
                                      "--resume") from exc
                first, stop = result["first"], result["stop"]
                del in_flight[(first, stop)]
                _write_part(plan.parts, first, stop, result["rows"])
                orbits = grid.blocks_orbits(first, stop)
                planner.record(result["seconds"], orbits)
                chunks += 1
                bar.update(orbits)
                if on_chunk is not None:
                    on_chunk(first, stop)
        seconds = time.monotonic() - start
        done, found = _scan_parts(plan.parts, grid.n_blocks)
        if not done.all():
            raise SweepRunError(f"{int((~done).sum())} blocks have no part file")
        failed = _merged(grid, found)
        metadata = sweep_metadata(grid, rtol=plan.rtol, rows=grid.size, failed=failed,
                                  command_line=command_line)
        plan.out.parent.mkdir(parents=True, exist_ok=True)
        rows = write_table(plan.out, (pq.read_table(path).drop_columns(["grid_index"])
                                      for _, _, path in found),
                           metadata=metadata, fmt=plan.fmt)
    finally:
        lock.close()
    shutil.rmtree(plan.parts)
    return Summary(out=plan.out, rows=rows, computed=grid.size - done_orbits,
                   resumed=done_orbits, failed=failed, seconds=seconds, chunks=chunks,
                   metadata=metadata)
