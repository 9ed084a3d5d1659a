"""The supervisor and the demo: Ctrl-C / SIGTERM / SIGKILL leave a complete bag and no stray
process; stop order, stragglers and start failures; the demo end to end in a short mode.

Processes are found by an environment tag: every supervisor (or demo) started here gets a
unique ``SWIMMER_SIM_TEST_TAG``, its nodes inherit it, and ``/proc/*/environ`` tells which
processes carry it. Every wait is bounded.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest
from conftest import wait_bag_recorded, wait_for
from test_integration import check_recorder_exit

from swimmer_sim import demo
from swimmer_sim import supervisor as sv

pytestmark = pytest.mark.ros

TAG = "SWIMMER_SIM_TEST_TAG"


def tagged_pids(tag: str) -> list[int]:
    """Processes whose environment carries ``TAG=tag``."""
    needle = f"{TAG}={tag}".encode()
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if needle in (entry / "environ").read_bytes().split(b"\0"):
                state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    pids.append(int(entry.name))
        except OSError:
            continue
    return pids


def assert_no_strays(tag: str, timeout=15.0):
    wait_for(lambda: not tagged_pids(tag), timeout, interval=0.1,
             message=f"no process left with {TAG}={tag} (left: {tagged_pids(tag)})")


def assert_complete_bag(bag: Path, topics=("/odom", "/clock")):
    from rosbags.highlevel import AnyReader

    from swimmer_sim.recording.reader import open_bag

    assert (bag / "metadata.yaml").exists(), f"no metadata.yaml in {bag}"
    with open_bag(bag) as b:
        assert b.complete, [f.error for f in b.files]
        counts = {name: t.message_count for name, t in b.topics.items()}
        total = sum(1 for _ in b.messages(decode=False))
    assert sum(counts.values()) == total
    for topic in topics:
        assert counts.get(topic, 0) > 0, counts
    with AnyReader([bag]) as reader:
        assert sum(1 for _ in reader.messages()) == total
    return counts


def stamps_ns(bag: Path, topic: str) -> list[int]:
    """Header stamps (ns) of ``topic`` in the bag, in bag order (the stamp follows the CDR
    header: int32 sec, uint32 nanosec)."""
    import struct

    from swimmer_sim.recording.reader import open_bag

    with open_bag(bag) as b:
        return [sec * 1_000_000_000 + nsec for sec, nsec in (
            struct.unpack_from("<iI", m.data, 4) for m in b.messages(decode=False)
            if m.topic == topic)]


def assert_unbroken_grid(bag: Path, publish_rate: float, topics=("/odom", "/clock")):
    """Every state sample from t = 0 to the last one recorded is in the bag, once, in order:
    the stamps are exactly k / publish_rate, k = 0, 1, 2, ..."""
    step = round(1e9 / publish_rate)
    for topic in topics:
        stamps = stamps_ns(bag, topic)
        assert stamps, topic
        expected = [k * step for k in range(len(stamps))]
        if stamps != expected:
            gaps = sum(1 for a, b in zip(stamps, stamps[1:], strict=False) if b - a != step)
            raise AssertionError(f"{topic}: {len(stamps)} stamps up to {stamps[-1] / 1e9} s, "
                                 f"{gaps} gaps off the {step} ns grid, first {stamps[:3]}")


class Launched:
    """A tagged subprocess (supervisor CLI or demo) with its output in a file."""

    def __init__(self, tmp_path, ros_env, argv, name="run"):
        self.tag = uuid.uuid4().hex
        env = dict(ros_env, **{TAG: self.tag})
        self.out_path = tmp_path / f"{name}.out"
        self._out = open(self.out_path, "w")  # noqa: SIM115 - closed in wait()
        self.proc = subprocess.Popen([sys.executable, *argv], env=env, stdout=self._out,
                                     stderr=subprocess.STDOUT, cwd=tmp_path)

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.out_path.read_text()

    def wait_output(self, pattern, timeout):
        def seen():
            assert self.proc.poll() is None or re.search(pattern, self.output()), \
                f"exited {self.proc.returncode} before /{pattern}/:\n{self.output()}"
            return re.search(pattern, self.output()) is not None

        wait_for(seen, timeout, interval=0.05,
                 message=f"/{pattern}/ in the output:\n{self.output()}")

    def wait(self, timeout) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
            raise AssertionError(f"did not exit within {timeout} s:\n{self.output()}") from None
        finally:
            self._out.close()

    def cleanup(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)
        for pid in tagged_pids(self.tag):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        if not self._out.closed:
            self._out.close()


@pytest.fixture
def launch(tmp_path, ros_env):
    made = []

    def start(argv, name="run"):
        item = Launched(tmp_path, ros_env, argv, name)
        made.append(item)
        return item

    yield start
    for item in made:
        item.cleanup()


SUPERVISOR = ["-m", "swimmer_sim.supervisor", "--no-steer", "--real-time-factor", "10",
              "--publish-rate", "20", "--drive-frequency", "1.0"]


# ----------------------------------------------------------------------------- signals
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_run_leaves_complete_bag_and_no_strays(launch, tmp_path, sig,
                                                          validate_bag):
    bag = tmp_path / "bag"
    run = launch([*SUPERVISOR, "--out", str(bag), "--log-dir", str(tmp_path / "logs")])
    run.wait_output(r"running recorder .* sim_node", 90.0)
    # mid-run: sim_node's states are flowing into the bag
    wait_bag_recorded(bag, {"/odom": 1, "/clock": 1}, 30.0, [run.proc])
    run.proc.send_signal(sig)
    code = run.wait(60.0)
    assert code == 130, run.output()
    assert "bag: " in run.output()
    assert_complete_bag(bag)
    assert_no_strays(run.tag)
    recorder_log = (tmp_path / "logs" / "recorder.log").read_text()
    assert "recorder: wrote" in recorder_log
    validate_bag(bag)


def test_double_ctrl_c_still_leaves_complete_bag(launch, tmp_path, validate_bag):
    """A second Ctrl-C hurries the stop; the recorder still finishes its bag."""
    bag = tmp_path / "bag"
    run = launch([*SUPERVISOR, "--out", str(bag), "--log-dir", str(tmp_path / "logs")])
    run.wait_output(r"running recorder .* sim_node", 90.0)
    wait_bag_recorded(bag, {"/odom": 1, "/clock": 1}, 30.0, [run.proc])
    run.proc.send_signal(signal.SIGINT)
    time.sleep(0.05)           # the scenario: a second Ctrl-C while the first one is handled
    run.proc.send_signal(signal.SIGINT)
    started = time.monotonic()
    assert run.wait(30.0) == 130, run.output()
    assert time.monotonic() - started < 15.0
    assert_complete_bag(bag)
    assert_no_strays(run.tag)
    validate_bag(bag)


def test_sigint_while_starting_leaves_complete_bag(launch, tmp_path, validate_bag):
    """Ctrl-C right after start: the recorder is let open its bag, then closed."""
    bag = tmp_path / "bag"
    run = launch([*SUPERVISOR, "--out", str(bag), "--log-dir", str(tmp_path / "logs")])
    wait_for(lambda: (tmp_path / "logs" / "recorder.log").exists(), 30.0, interval=0.01,
             message="the recorder to be started")
    run.proc.send_signal(signal.SIGINT)
    code = run.wait(90.0)
    assert code == 130, run.output()
    assert_complete_bag(bag, topics=())
    assert_no_strays(run.tag)
    validate_bag(bag)


def test_sigkill_of_supervisor_leaves_no_strays(launch, tmp_path, validate_bag):
    """Even SIGKILL of the supervisor: the nodes get SIGTERM from the kernel
    (PR_SET_PDEATHSIG), and the recorder still finishes its bag."""
    bag = tmp_path / "bag"
    run = launch([*SUPERVISOR, "--out", str(bag), "--log-dir", str(tmp_path / "logs")])
    run.wait_output(r"running recorder .* sim_node", 90.0)
    wait_bag_recorded(bag, {"/odom": 1}, 30.0, [run.proc])
    run.proc.kill()
    assert run.wait(10.0) == -signal.SIGKILL
    assert_no_strays(run.tag, timeout=30.0)
    assert_complete_bag(bag, topics=("/odom",))
    validate_bag(bag)


# ----------------------------------------------------------------------------- in-process
@pytest.fixture
def supervisor(tmp_path, ros_env):
    sup = sv.Supervisor(log_dir=tmp_path / "logs", env=ros_env)
    try:
        yield sup
    finally:
        sup.stop()


def test_stop_order_recorder_last(supervisor, tmp_path, monkeypatch, validate_bag):
    bag = tmp_path / "bag"
    supervisor.start(sv.recorder(bag))
    supervisor.start(sv.sim_node(sv.config_file("synovial"), drive_frequency=1.0,
                                 real_time_factor=20.0, publish_rate=10.0))
    wait_bag_recorded(bag, {"/odom": 1, "/clock": 1}, 30.0,
                      [p.popen for p in supervisor.processes])
    order = []
    original = sv.ManagedProcess.signal

    def spy(self, sig):
        order.append((self.name, sig, sorted(p.name for p in supervisor.processes
                                             if p.running)))
        return original(self, sig)

    monkeypatch.setattr(sv.ManagedProcess, "signal", spy)
    codes = supervisor.stop()
    assert order[0][:2] == ("sim_node", signal.SIGINT)
    assert ("recorder", signal.SIGINT, ["recorder"]) in order
    assert codes["sim_node"] == 0 and set(codes) == {"recorder", "sim_node"}
    check_recorder_exit(codes["recorder"], supervisor.get("recorder").log_text())
    assert_complete_bag(bag)
    assert supervisor.stop() == codes                     # idempotent
    validate_bag(bag)


def test_straggler_is_killed_within_bounds(supervisor):
    stubborn = ("import signal, time\n"
                "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
                "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
                "print('ready', flush=True)\n"
                "time.sleep(120)\n")
    proc = supervisor.start(sv.NodeSpec("stubborn", [sys.executable, "-c", stubborn],
                                        ready="ready", stop_timeout=1.0))
    started = time.monotonic()
    codes = supervisor.stop()
    assert time.monotonic() - started < 15.0
    assert codes["stubborn"] == -signal.SIGKILL
    assert not proc.running


def test_start_failure_reports_the_node_log(supervisor):
    with pytest.raises(sv.NodeExitedError, match=r"parameter 'm1'"):
        supervisor.start(sv.sim_node(sv.config_file("synovial"), m1=-1.0))


def test_recording_at_real_time_factor_0_loses_nothing(launch, tmp_path, validate_bag):
    """The supervisor paces sim_node on its recorder: as fast as possible (the case that lost
    92 % of the states before pacing), the bag still has every state sample from t = 0."""
    bag = tmp_path / "bag"
    run = launch(["-m", "swimmer_sim.supervisor", "--no-steer", "--real-time-factor", "0",
                  "--publish-rate", "100", "--drive-frequency", "0.5", "--duration", "4",
                  "--out", str(bag), "--log-dir", str(tmp_path / "logs")])
    assert run.wait(120.0) == 0, run.output()
    counts = assert_complete_bag(bag, topics=("/odom", "/joint_states", "/clock", "/cycle"))
    # faster than real time (4 s at 100 Hz would be 400), even on a loaded machine
    assert counts["/odom"] > 800, counts
    assert_unbroken_grid(bag, 100.0, ("/odom", "/joint_states", "/clock"))
    assert "pacing on /recorder_progress" in (tmp_path / "logs" / "sim_node.log").read_text()
    validate_bag(bag)


def test_sim_specs_pace_on_their_recorder():
    rec = sv.recorder("bags/x", namespace="swimmer1")
    assert rec.progress_topic == "/swimmer1/recorder_progress"
    assert "pace_on:=/swimmer1/recorder_progress" in sv.sim_node(paced_by=rec).command
    fleet = sv.fleet_sim_node(sv.fleet_file("pair"), paced_by=sv.recorder("bags/y"))
    assert "pace_on:=/recorder_progress" in fleet.command
    assert not any("pace_on" in a for a in sv.sim_node().command)
    with pytest.raises(ValueError, match="not a recorder"):
        sv.sim_node(paced_by=sv.steer_node())


def test_ros_args_keep_doubles_doubles():
    args = sv.ros_args(["a.yaml"], {"m1": 1.0, "x": 1e-5, "n": float("nan"), "b": True,
                                    "topics": ["odom", "/clock"]}, "swimmer1")
    assert args[:3] == ["--ros-args", "-r", "__ns:=/swimmer1"]
    assert args[3:5] == ["--params-file", "a.yaml"]
    assert "m1:=1.0" in args and "x:=1e-05" in args and "n:=.nan" in args
    assert "b:=true" in args and "topics:=['odom', '/clock']" in args


# ----------------------------------------------------------------------------- the demo
def test_demo_end_to_end_short(launch, tmp_path, validate_bag):
    bag = tmp_path / "demo"
    run = launch(["-m", "swimmer_sim.demo", "--goal", "0.15,-0.15", "--real-time-factor",
                  "40", "--duration", "60", "--out", str(bag)], name="demo")
    code = run.wait(120.0)
    out = run.output()
    assert code == 0, out
    assert "direction flips at about" in out
    assert "reached goal 1/2" in out and "reached goal 2/2" in out
    assert "Topic information:" in out and "/odom" in out
    assert re.search(r"Per-cycle table \(\d+ cycles", out)
    assert (bag / "demo.png").stat().st_size > 10_000
    assert (bag / "logs" / "sim_node.log").exists()
    assert_complete_bag(bag)
    rate = min(float(demo.fluid_config("synovial")[1].get("publish_rate", 100.0)),
               demo.SAMPLES_PER_WALL_SECOND / 40)        # the demo's publish_rate at RTF 40
    assert_unbroken_grid(bag, rate)                       # paced: nothing lost
    assert_no_strays(run.tag)
    validate_bag(bag)


def test_demo_ctrl_c_leaves_complete_bag(launch, tmp_path, validate_bag):
    bag = tmp_path / "demo"
    run = launch(["-m", "swimmer_sim.demo", "--no-map", "--real-time-factor", "5",
                  "--out", str(bag)], name="demo")
    run.wait_output(r"goal 1/2", 90.0)
    wait_bag_recorded(bag, {"/odom": 1, "/clock": 1}, 30.0, [run.proc])
    run.proc.send_signal(signal.SIGINT)
    code = run.wait(60.0)
    out = run.output()
    assert code == 130, out
    assert "interrupted" in out and "Topic information:" in out
    assert_complete_bag(bag)
    assert_no_strays(run.tag)
    validate_bag(bag)
