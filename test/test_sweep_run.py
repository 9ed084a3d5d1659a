"""Running sweeps: rows against direct solver calls, the same numbers in-process, on a
2-worker LocalCluster and for any chunking, failed points, resume, refusals."""

from __future__ import annotations

import json
import types

import numpy as np
import psutil
import pytest

from swimmer_sim.physics import Inchworm, ReciprocalGait, make_drag, periodic_orbit
from swimmer_sim.sweeps import compute
from swimmer_sim.sweeps import run as sweeps_run
from swimmer_sim.sweeps.grid import Grid
from swimmer_sim.sweeps.table import COLUMNS, read_table

RTOL = 1e-9
NUMBERS = ("net_displacement_per_cycle", "mean_speed", "v0", "reynolds", "cycle_map_slope")


def small_grid():
    """3 cases x 4 m1 x 2 mass ratios x 3 periods = 72 orbits, 6 blocks."""
    return Grid.make(["power", "synovial"], beta=[0.5, 2.0], m1=2.0 ** np.arange(-5, -1),
                     mass_ratio=[5.0, 10.0], period=[0.5, 1.0, 4.0])


def run_sweep(grid, out, backend=None, *, resume=False, **kwargs):
    plan = sweeps_run.prepare(grid, out, rtol=RTOL, resume=resume)
    summary = sweeps_run.execute(plan, backend or sweeps_run.InProcessBackend(),
                                 command_line=f"test {out}", progress=False, **kwargs)
    table, meta = read_table(out)
    return summary, table, meta


def assert_same_table(a, b):
    assert a.column_names == b.column_names == list(COLUMNS)
    for name in COLUMNS:
        x, y = a.column(name).to_pylist(), b.column(name).to_pylist()
        if name in NUMBERS:
            np.testing.assert_allclose(np.array(x, dtype=float), np.array(y, dtype=float),
                                       rtol=1e-12, atol=0)
        else:
            assert x == y, name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small grid in-process, with the automatic chunking."""
    out = tmp_path_factory.mktemp("ref") / "ref.parquet"
    return run_sweep(small_grid(), out)


def test_rows_equal_direct_solver_calls(reference):
    summary, table, meta = reference
    grid = small_grid()
    assert summary.rows == table.num_rows == grid.size == 72 and summary.failed == 0
    rows = table.to_pylist()
    for index in (0, 13, 29, 47, 71):
        row = rows[index]
        case, pts = grid.points(index, index + 1)
        assert (row["fluid"], row["beta"]) == (case.fluid, case.beta)
        assert row["m1"] == pts["m1"][0] and row["period"] == pts["period"][0]
        assert row["frequency"] == 1.0 / row["period"]
        model = Inchworm(make_drag(row["fluid"], row["beta"]), m1=row["m1"],
                         mass_ratio=row["mass_ratio"], mu1=row["mu1"],
                         drag_ratio=row["drag_ratio"])
        gait = ReciprocalGait(row["period"], row["amplitude"], row["contraction_ratio"])
        direct = periodic_orbit(model, gait, rtol=RTOL)
        # one orbit alone against the same orbit in a block of 16 (a batch solver may
        # iterate a batch together): to well within the integration tolerance
        for name in NUMBERS:
            assert row[name] == pytest.approx(float(getattr(direct, name)), rel=1e-9), name
        assert row["error"] is None
    assert meta["grid"] == grid.to_dict() and meta["tolerances"]["rtol"] == RTOL
    assert meta["rows"] == 72 and meta["failed"] == 0


def test_linear_drag_does_not_swim(tmp_path):
    grid = Grid.make("newtonian", m1=[0.01, 1.0], amplitude=[0.5, 2.0],
                     contraction_ratio=[0.2, 3.0], frequency=[0.1, 10.0])
    _, table, _ = run_sweep(grid, tmp_path / "lin.csv")
    net = np.array(table.column("net_displacement_per_cycle").to_pylist())
    amplitude = np.array(table.column("amplitude").to_pylist())
    assert table.num_rows == 16 and np.all(np.abs(net) <= 1e-10 * amplitude)
    assert table.column("beta").null_count == 16


@pytest.mark.parametrize("chunk_orbits", [16, 40, 1000])
def test_chunking_does_not_change_the_numbers(reference, tmp_path, chunk_orbits):
    summary, table, meta = run_sweep(small_grid(), tmp_path / "c.parquet",
                                     chunk_orbits=chunk_orbits)
    assert summary.chunks == -(-6 // -(-chunk_orbits // 16))
    assert_same_table(table, reference[1])
    assert {k: v for k, v in meta.items() if k != "command_line"} == \
        {k: v for k, v in reference[2].items() if k != "command_line"}


def _listening(process):
    out = []
    for proc in [process, *process.children(recursive=True)]:
        for conn in proc.net_connections(kind="inet"):
            if conn.status == psutil.CONN_LISTEN:
                out.append(conn.laddr)
    return out


@pytest.mark.slow
@pytest.mark.timeout(120)
def test_a_two_worker_local_cluster_gives_the_same_table(reference, tmp_path):
    backend = sweeps_run.open_backend(workers=2)
    try:
        assert sorted(backend.client.nthreads().values()) == [1, 1]  # 2 processes, 1 thread
        me = psutil.Process()
        assert len(me.children(recursive=True)) >= 2
        listening = _listening(me)
        assert listening and {addr.ip for addr in listening} == {"127.0.0.1"}
        summary, table, meta = run_sweep(small_grid(), tmp_path / "lc.json", backend,
                                         chunk_orbits=16)
        workers = set(backend.client.run(lambda: __import__("os").getpid()).values())
    finally:
        backend.close()
    assert len(workers) == 2 and summary.chunks == 6
    assert_same_table(table, reference[1])
    assert {k: v for k, v in meta.items() if k != "command_line"} == \
        {k: v for k, v in reference[2].items() if k != "command_line"}


def test_a_failed_point_keeps_the_others(reference, tmp_path, monkeypatch):
    real = compute.periodic_orbit
    raising_m1, unconverged_m1 = 2.0**-4, 2.0**-3

    def flaky(model, gait, **kwargs):
        m1 = np.atleast_1d(model.m1)
        if np.any(m1 == raising_m1) and np.any(np.asarray(gait.period) == 1.0) \
                and np.any(np.asarray(model.mass_ratio) == 5.0) and model.drag.kind == 2:
            raise RuntimeError("boom\nsecond line")
        orbit = real(model, gait, **kwargs)
        bad = np.broadcast_to(m1 == unconverged_m1, np.shape(orbit.status)) & \
            (model.drag.kind == 1)
        status = np.where(bad, 1, orbit.status)
        fields = {n: getattr(orbit, n) for n in NUMBERS}
        return types.SimpleNamespace(**fields, status=status,
                                     messages=lambda: np.where(bad, "did not converge", None))

    monkeypatch.setattr(compute, "periodic_orbit", flaky)
    summary, table, meta = run_sweep(small_grid(), tmp_path / "f.parquet")
    rows, ref = table.to_pylist(), reference[1].to_pylist()
    raised = [i for i, r in enumerate(rows) if r["error"] and r["error"].startswith("Runtime")]
    unconverged = [i for i, r in enumerate(rows) if r["error"] == "did not converge"]
    assert len(raised) == 1 and rows[raised[0]]["error"] == "RuntimeError: boom"
    assert rows[raised[0]]["fluid"] == "synovial" and rows[raised[0]]["m1"] == raising_m1
    assert len(unconverged) == 2 * 2 * 3  # two betas x two mass ratios x three periods
    for i, (row, good) in enumerate(zip(rows, ref, strict=True)):
        if i in raised or i in unconverged:
            assert all(row[n] is None for n in NUMBERS)
            assert row["m1"] == good["m1"] and row["period"] == good["period"]
        else:
            for name in NUMBERS:
                assert row[name] == pytest.approx(good[name], rel=1e-12, abs=0)
            assert {k: v for k, v in row.items() if k not in NUMBERS} == \
                {k: v for k, v in good.items() if k not in NUMBERS}
    assert summary.failed == meta["failed"] == 13


class StopError(Exception):
    pass


def test_resume_skips_finished_chunks_and_gives_the_same_table(reference, tmp_path):
    out = tmp_path / "r.csv"
    done = []

    def interrupt(first, stop):
        done.append((first, stop))
        if len(done) == 2:
            raise StopError

    plan = sweeps_run.prepare(small_grid(), out, rtol=RTOL)
    with pytest.raises(StopError):
        sweeps_run.execute(plan, sweeps_run.InProcessBackend(), progress=False,
                           chunk_orbits=16, on_chunk=interrupt)
    parts = sweeps_run.parts_dir_of(out)
    assert not out.exists() and len(list(parts.glob("blocks-*.parquet"))) == 2
    with pytest.raises(sweeps_run.SweepError, match="--resume"):
        sweeps_run.prepare(small_grid(), out, rtol=RTOL)  # parts, but no --resume
    with pytest.raises(sweeps_run.SweepError, match="different sweep"):
        sweeps_run.prepare(small_grid(), out, rtol=RTOL * 2, resume=True)
    recomputed = []
    summary, table, meta = run_sweep(small_grid(), out, resume=True,
                                     on_chunk=lambda a, b: recomputed.append((a, b)))
    assert summary.resumed == 16 + 8 and summary.computed == 72 - 24  # blocks of 16 and 8
    assert not set(range(2)) & {b for a, z in recomputed for b in range(a, z)}
    assert not parts.exists()
    assert_same_table(table, reference[1])


def test_manifest_names_the_sweep(tmp_path):
    out = tmp_path / "m.parquet"
    plan = sweeps_run.prepare(small_grid(), out, rtol=RTOL)

    def stop(first, last):
        raise StopError

    with pytest.raises(StopError):
        sweeps_run.execute(plan, sweeps_run.InProcessBackend(), progress=False, on_chunk=stop)
    manifest = json.loads((sweeps_run.parts_dir_of(out) / "manifest.json").read_text())
    assert manifest["digest"] == plan.digest and Grid(**manifest["grid"]) == small_grid()


def test_chunks_are_sized_from_measured_time():
    grid = Grid.make("newtonian", m1=np.arange(1, 1001), period=[1.0])  # 63 blocks of 16
    planner = sweeps_run.ChunkPlanner(grid, [(0, grid.n_blocks)], chunk_seconds=1.0)
    assert planner.next(2) == (0, 1)  # nothing measured yet: one block
    planner.record(seconds=0.16, orbits=16)  # 10 ms per orbit: 1 s is 100 orbits
    first, stop = planner.next(2)
    assert stop - first == 6
    planner.record(seconds=16.0, orbits=16)  # now slow: never less than one block
    first, stop = planner.next(2)
    assert stop - first == 1
    fast = sweeps_run.ChunkPlanner(grid, [(0, grid.n_blocks)], chunk_seconds=1.0)
    fast.record(seconds=1e-3 * 16, orbits=16)  # 1 ms per orbit: 1 s would be 62 blocks, but
    first, stop = fast.next(2)                 # 63 blocks over 2 workers: 4 chunks each
    assert stop - first == 8
    faster = sweeps_run.ChunkPlanner(grid, [(0, grid.n_blocks)], chunk_seconds=1.0)
    faster.record(seconds=1e-5 * 16, orbits=16)  # 10 us per orbit: never less than 0.1 s,
    assert faster.next(2) == (0, grid.n_blocks)  # here 625 blocks: all of them
