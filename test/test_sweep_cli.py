"""``swimmer-sim sweep`` and ``sweep-plot`` from the command line: bad inputs, an external
Dask cluster, resume after SIGKILL, the progress bar, the phase diagram."""

from __future__ import annotations

import contextlib
import fcntl
import os
import pty
import signal
import socket
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from swimmer_sim.cli import main
from swimmer_sim.sweeps.plot import phase_diagram
from swimmer_sim.sweeps.run import parts_dir_of
from swimmer_sim.sweeps.table import COLUMNS, read_table, rows_to_table

BIN = Path(sys.executable).parent
PNG = b"\x89PNG\r\n\x1a\n"
SMALL = ["--fluid", "power", "synovial", "--beta", "0.5", "--n-min", "-5", "--n-max", "-2",
         "--period", "0.5", "2", "--rtol", "1e-9"]  # 2 cases x 4 m1 x 2 periods = 16 orbits


def sweep_cmd(*args):
    return [str(BIN / "swimmer-sim"), "sweep", *args]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def same_table(a, b, rtol=1e-12):
    assert a.column_names == b.column_names == list(COLUMNS)
    for name in COLUMNS:
        x, y = a.column(name).to_pylist(), b.column(name).to_pylist()
        if a.schema.field(name).type == "double":
            np.testing.assert_allclose(np.array(x, dtype=float), np.array(y, dtype=float),
                                       rtol=rtol, atol=0)
        else:
            assert x == y, name


# --- bad input: one line, exit status 2, nothing written --------------------------------------


@pytest.mark.parametrize("args, option", [
    (["--fluid", "water", "--m1", "1", "--period", "1"], "--fluid"),
    (["--fluid", "power", "--m1", "1", "--period", "1"], "--beta"),
    (["--fluid", "newtonian", "--beta", "2", "--m1", "1", "--period", "1"], "--beta"),
    (["--fluid", "newtonian", "--m1", "0", "--period", "1"], "--m1"),
    (["--fluid", "newtonian", "--m1", "1", "-1", "--period", "1"], "--m1"),
    (["--fluid", "newtonian", "--m1", "--period", "1"], "--m1"),
    (["--fluid", "newtonian", "--n-min", "2", "--n-max", "1", "--period", "1"], "--n-max"),
    (["--fluid", "newtonian", "--m1", "1", "--period", "1", "--mass-ratio"], "--mass-ratio"),
    (["--fluid", "newtonian", "--m1", "1", "--period", "1", "--amplitude", "0"], "--amplitude"),
    (["--fluid", "newtonian", "--m1", "1"], "--period"),
    (["--fluid", "synovial", "power", "--beta", "1", "--m1", "1", "--period-lambda", "1"],
     "--period-lambda"),
    (["--fluid", "newtonian", "--m1", "1", "--period", "1", "--workers", "0"], "--workers"),
    (["--fluid", "newtonian", "--m1", "1", "--period", "1", "--scheduler", "nowhere"],
     "--scheduler"),
    (["--fluid", "newtonian", "--m1", "1", "--period", "1", "--rtol", "0.1"], "--rtol"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(args, option, tmp_path, capsys):
    out = tmp_path / "sub" / "x.parquet"
    assert main(["sweep", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err and err.startswith("swimmer-sim: error:")
    assert list(tmp_path.iterdir()) == []


def test_an_unknown_output_format_is_refused(tmp_path, capsys):
    assert main(["sweep", "--out", str(tmp_path / "x.txt"), *SMALL]) == 2
    assert "--out" in capsys.readouterr().err and list(tmp_path.iterdir()) == []


@pytest.mark.timeout(60)
def test_an_unreachable_scheduler_fails_fast(tmp_path):
    out = tmp_path / "x.parquet"
    start = time.monotonic()
    proc = subprocess.run(sweep_cmd("--out", str(out), *SMALL, "--scheduler",
                                    f"tcp://127.0.0.1:{free_port()}", "--connect-timeout", "1"),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "--scheduler" in err[0] and "cannot reach" in err[0]
    assert time.monotonic() - start < 30
    assert list(tmp_path.iterdir()) == []


# --- an external cluster ------------------------------------------------------------------------


@contextlib.contextmanager
def dask_cluster(n_workers=2):
    """``dask scheduler`` and ``dask worker`` subprocesses on a free loopback port."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                               str(port), "--no-dashboard", "--dashboard-address",
                               "127.0.0.1:0"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        procs.append(subprocess.Popen([str(BIN / "dask"), "worker", address, "--nworkers",
                                       str(n_workers), "--nthreads", "1", "--no-dashboard",
                                       "--host", "127.0.0.1", "--dashboard-address",
                                       "127.0.0.1:0", "--death-timeout", "60"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address, procs
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_an_external_cluster_gives_the_in_process_table(tmp_path):
    local, remote = tmp_path / "local.parquet", tmp_path / "remote.parquet"
    assert main(["sweep", "--out", str(local), *SMALL, "--no-progress"]) == 0
    with dask_cluster(2) as (address, procs):
        proc = subprocess.run(sweep_cmd("--out", str(remote), *SMALL, "--scheduler", address,
                                        "--chunk-size", "16", "--connect-timeout", "60",
                                        "--no-progress"),
                              capture_output=True, text=True, timeout=150)
        assert proc.returncode == 0, proc.stderr
        assert f"scheduler {address} (2 workers)" in proc.stdout
        for p in procs:  # the test's cluster listens on loopback only
            for child in [psutil.Process(p.pid), *psutil.Process(p.pid).children(True)]:
                for conn in child.net_connections(kind="inet"):
                    if conn.status == psutil.CONN_LISTEN:
                        assert conn.laddr.ip == "127.0.0.1"
    a, meta_a = read_table(local)
    b, meta_b = read_table(remote)
    same_table(a, b)
    assert meta_a.pop("command_line") != meta_b.pop("command_line")
    assert meta_a == meta_b


# --- resume after SIGKILL -----------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_resume_after_sigkill_gives_the_uninterrupted_table(tmp_path):
    grid = ["--fluid", "power", "synovial", "--beta", "0.5", "2", "--n-min", "-6", "--n-max", "0",
            "--n-step", "0.5", "--period", "0.5", "1", "2", "--rtol", "1e-10"]  # 3x13x3 = 117
    out = tmp_path / "r.parquet"
    parts = parts_dir_of(out)
    sweep = subprocess.Popen(sweep_cmd("--out", str(out), *grid, "--workers", "2",
                                       "--chunk-size", "16", "--no-progress"),
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(parts.glob("blocks-*.parquet"))) < 2:
            assert sweep.poll() is None, sweep.stderr.read()
            assert time.monotonic() < deadline, "no part files"
            time.sleep(0.02)
        workers = psutil.Process(sweep.pid).children(recursive=True)
        assert len(workers) >= 2
        sweep.send_signal(signal.SIGKILL)
        sweep.wait(timeout=10)
    finally:
        if sweep.poll() is None:
            sweep.kill()
    # the LocalCluster's workers die with the killed client
    _, alive = psutil.wait_procs(workers, timeout=20)
    assert alive == []
    finished = len(list(parts.glob("blocks-*.parquet")))
    assert not out.exists() and 2 <= finished < 9  # 3 cases x 3 blocks (16, 16, 7)
    # continued in-process: the backend may change between runs
    again = subprocess.run(sweep_cmd("--out", str(out), *grid, "--resume", "--no-progress"),
                           capture_output=True, text=True, timeout=180)
    assert again.returncode == 0, again.stderr
    assert "resuming:" in again.stdout and not parts.exists()
    ref = tmp_path / "ref.parquet"
    assert main(["sweep", "--out", str(ref), *grid, "--no-progress"]) == 0
    a, meta_a = read_table(out)
    b, meta_b = read_table(ref)
    same_table(a, b)
    assert "--resume" in meta_a.pop("command_line") and "--resume" not in meta_b.pop(
        "command_line")
    assert meta_a == meta_b


def test_parts_of_another_sweep_are_refused(tmp_path, capsys):
    out = tmp_path / "x.csv"
    parts = parts_dir_of(out)
    parts.mkdir()
    (parts / "manifest.json").write_text('{"digest": "something else"}')
    assert main(["sweep", "--out", str(out), *SMALL, "--resume"]) == 2
    assert "different sweep" in capsys.readouterr().err
    assert main(["sweep", "--out", str(out), *SMALL]) == 2
    assert "--resume" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.csv.parts"]


# --- output and progress ------------------------------------------------------------------------


def test_each_format_holds_the_same_table(tmp_path, capsys):
    tables = []
    for ext in (".parquet", ".csv", ".json"):
        out = tmp_path / f"s{ext}"
        assert main(["sweep", "--out", str(out), *SMALL, "--no-progress"]) == 0
        assert f"wrote {out}" in capsys.readouterr().out
        tables.append(read_table(out)[0])
        assert out.exists() and not list(tmp_path.glob("*.parts"))  # no parts left
    same_table(tables[0], tables[1], rtol=0)
    same_table(tables[0], tables[2], rtol=0)
    assert tables[0].num_rows == 16


@pytest.mark.timeout(60)
def test_the_progress_bar_shows_orbits_per_second(tmp_path):
    def stderr_on_a_terminal(*extra):
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))
        proc = subprocess.Popen(sweep_cmd("--out", str(tmp_path / "p.parquet"), *SMALL, *extra),
                                stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
        os.close(master)
        assert proc.wait(timeout=50) == 0
        return b"".join(chunks).decode(errors="replace")

    shown = stderr_on_a_terminal()
    assert "orbit/s" in shown and "16/16" in shown
    assert stderr_on_a_terminal("--no-progress") == ""


# --- sweep-plot ---------------------------------------------------------------------------------


def synthetic_table(mass_ratios=(10.0,)):
    """Two cases whose direction flips along f = 1 / m1 (power) or nowhere (newtonian)."""
    m1 = 2.0 ** np.arange(-6, 3)
    freq = np.geomspace(0.05, 20, 7)
    rows = {c: [] for c in COLUMNS}
    for fluid, beta in (("power", 0.5), ("newtonian", None)):
        for q in mass_ratios:
            for m in m1:
                for f in freq:
                    net = np.log(f * m) * 1e-3 if fluid == "power" else 1e-14
                    values = dict(fluid=fluid, beta=np.nan if beta is None else beta, m1=m,
                                  mass_ratio=q, drag_ratio=0.1, mu1=1.0, amplitude=1.0,
                                  contraction_ratio=0.2, period=1 / f, frequency=f,
                                  net_displacement_per_cycle=net, mean_speed=net * f, v0=0.0,
                                  reynolds=1.0, cycle_map_slope=0.5, error=None)
                    for c in COLUMNS:
                        rows[c].append(values[c])
    rows["grid_index"] = np.arange(len(rows["fluid"]))
    return rows_to_table(rows).drop_columns(["grid_index"])


def test_phase_diagram_panels_and_flip_curve(tmp_path):
    import matplotlib.image

    one = phase_diagram(synthetic_table(), tmp_path / "one.png")
    assert one == dict(cases=["power beta=0.5", "newtonian"], facets=[None], flips=1)
    two = phase_diagram(synthetic_table((5.0, 10.0, 20.0)), tmp_path / "three.png",
                        facet="mass_ratio")
    assert two["facets"] == [5.0, 10.0, 20.0] and two["flips"] == 3
    h1, w1 = matplotlib.image.imread(tmp_path / "one.png").shape[:2]
    h3, w3 = matplotlib.image.imread(tmp_path / "three.png").shape[:2]
    assert w1 == w3 and h3 > 2 * h1  # one row of panels per facet


def test_sweep_plot_command(tmp_path, capsys):
    from swimmer_sim.sweeps.table import write_table

    table = tmp_path / "t.csv"
    write_table(table, [synthetic_table((5.0, 10.0))])
    fig = tmp_path / "figs" / "f.png"
    assert main(["sweep-plot", str(table), "--out", str(fig)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--facet mass_ratio" in err and not fig.exists()
    assert main(["sweep-plot", str(table), "--out", str(fig), "--select", "mass_ratio=5"]) == 0
    assert "2 cases; flip curves in 1 panels" in capsys.readouterr().out
    assert fig.read_bytes()[:8] == PNG
    assert main(["sweep-plot", str(table), "--out", str(fig), "--facet", "mass_ratio"]) == 0
    assert "2 cases x 2 mass_ratio" in capsys.readouterr().out
    assert main(["sweep-plot", str(table), "--out", str(fig), "--select", "mass_ratio=7"]) == 2
    assert "not in the table" in capsys.readouterr().err
    assert main(["sweep-plot", str(tmp_path / "missing.parquet"), "--out", str(fig)]) == 2
    capsys.readouterr()


def test_sweep_then_plot_end_to_end(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["sweep", "--out", str(out), "--fluid", "synovial", "--m1", "0.0625", "1",
                 "--frequency", "0.01", "0.1", "1", "--rtol", "1e-8", "--no-progress"]) == 0
    fig = tmp_path / "s.png"
    assert main(["sweep-plot", str(out), "--out", str(fig)]) == 0
    assert fig.read_bytes()[:8] == PNG and "1 cases" in capsys.readouterr().out
