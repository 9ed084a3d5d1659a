"""The fleet demo (issue 14, items 6-8): ``python -m swimmer_sim.demo --fleet FILE`` end to end,
asserted on its MCAP bag (with the Foxglove layout's topics); Ctrl-C mid-run; the recorded
markers against the physics; the ROS-free parts (the per-cycle lines, the arguments).

The two demo runs are subprocesses tagged as in test_supervisor (no stray process may survive
them) in this run's isolated ROS domain; every wait is bounded.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest
from test_foxglove_layout import LAYOUT, fleet_topics, topics_named
from test_supervisor import Launched, assert_complete_bag, assert_no_strays

from swimmer_sim import supervisor as sv
from swimmer_sim.fleet import load_fleet

TOLERANCE = 0.05          # fleet_steer_node's default, which the demo keeps
MARKER_RATE = 10.0        # fleet_sim_node's default (Hz of wall time)
CYCLE_LINE = re.compile(r"^    t = +([\d.]+) s  cycle at +([\d.]+) Hz, commanded +([\d.]+) Hz"
                        r"((?: \| \w+ x = [+-][\d.]+ m \(to go [+-][\d.]+\))+)$", re.M)


@pytest.fixture(scope="module")
def pair_run(tmp_path_factory):
    """The demo with pair.yaml at real-time factor 40, once for the tests that read its bag."""
    tmp = tmp_path_factory.mktemp("fleet_demo")
    bag = tmp / "bag"
    run = Launched(tmp, dict(os.environ, PYTHONUNBUFFERED="1"), [
        "-m", "swimmer_sim.demo", "--fleet", str(sv.fleet_file("pair")),
        "--real-time-factor", "40", "--duration", "60", "--out", str(bag)], name="fleet_demo")
    try:
        code = run.wait(150.0)
        yield run, code, bag, run.output()
    finally:
        run.cleanup()


# ------------------------------------------------------------------------------ end to end
@pytest.mark.ros
def test_pair_demo_end_to_end(pair_run):
    from swimmer_sim.analysis.fleet_analysis import analyze_fleet_bag
    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.recording.tables import com_trajectory, cycle_table

    run, code, bag, out = pair_run
    fleet = load_fleet(sv.fleet_file("pair"))
    goals = {s.name: s.goal for s in fleet.swimmers}
    assert code == 0, out
    assert "margin +0.32" in out and "controllable" in out
    lines = CYCLE_LINE.findall(out)
    assert len(lines) >= 10, out
    assert all(" s1 x = " in line[3] and " s2 x = " in line[3] for line in lines)
    assert "every goal reached" in out and "fleet_steer_node: holding" in out
    assert "Topic information:" in out and "== Fleet (from the bag)" in out
    assert (bag / "fleet.png").stat().st_size > 10_000
    assert {"recorder.log", "fleet_sim_node.log", "fleet_steer_node.log"} <= {
        p.name for p in (bag / "logs").iterdir()}
    counts = assert_complete_bag(bag, topics=[t for t in fleet_topics(fleet.names)
                                              if not t.endswith("/goal")])
    assert counts["/fleet_markers"] > 0 and counts["/field/drive_frequency"] > 0
    with open_bag(bag) as b:
        for name, goal in goals.items():
            traj = com_trajectory(b, namespace=name)
            assert traj["t"][0] == 0.0                        # the whole run is recorded
            assert abs(traj["x"][-1] - goal) <= TOLERANCE, (name, traj["x"][-1], goal)
            assert abs(traj["v"][-1]) < 1e-2
        starts = [cycle_table(b, namespace=n)["start"] for n in fleet.names]
        np.testing.assert_array_equal(starts[0], starts[1])      # in lockstep
    # the last per-cycle line shows the exact positions of the bag's last cycle ends
    analysis = analyze_fleet_bag(bag)
    assert analysis.names == fleet.names and analysis.final_mode == "holding"
    assert all(analysis.reached(n) for n in fleet.names)
    last = dict(re.findall(r"(\w+) x = ([+-][\d.]+) m", lines[-1][3]))
    for name in fleet.names:
        assert float(last[name]) == pytest.approx(analysis.ends[name]["x"][-1], abs=1e-4)
    assert float(lines[-1][0]) == pytest.approx(analysis.ends["s1"]["t"][-1], abs=0.01)
    # every topic of the Foxglove layout that this fleet has is in the bag
    layout_topics = {t for t in topics_named(json.loads(LAYOUT.read_text()))
                     if not t.startswith("/s3/")}
    assert layout_topics <= set(counts), layout_topics - set(counts)
    assert_no_strays(run.tag)


@pytest.mark.ros
def test_recorded_markers_are_the_physics_bodies(pair_run):
    """Field by field: every recorded MarkerArray draws each swimmer's bodies at
    x1 = x + (m2/M) r, x2 = x - (m1/M) r of the odom and joint_states recorded at its stamp, in
    frame world, in its lane, with stable ids; at most marker_rate arrays per wall second."""
    from visualization_msgs.msg import Marker

    from swimmer_sim.recording.reader import open_bag
    from swimmer_sim.visuals import fleet_drawing

    _, code, bag, out = pair_run
    assert code == 0, out
    fleet = load_fleet(sv.fleet_file("pair"))
    drawing = fleet_drawing(fleet, lane_spacing=0.5)
    models = [s.config.model() for s in fleet.swimmers]

    def ns(stamp):
        return stamp.sec * 1_000_000_000 + stamp.nanosec

    with open_bag(bag) as b:
        x = {n: {ns(m.message.header.stamp): m.message.pose.pose.position.x
                 for m in b.messages(f"/{n}/odom")} for n in fleet.names}
        r = {n: {ns(m.message.header.stamp): m.message.position[0]
                 for m in b.messages(f"/{n}/joint_states")} for n in fleet.names}
        arrays = [m.message for m in b.messages("/fleet_markers")]
        wall = b.duration_ns * 1e-9
    assert len(arrays) >= 10
    assert len(arrays) <= MARKER_RATE * wall + 2, (len(arrays), wall)
    moving = 0
    for array in arrays:
        assert len(array.markers) == 2 * len(fleet.names)
        stamps = {ns(m.header.stamp) for m in array.markers}
        assert len(stamps) == 1
        (stamp,) = stamps
        for k, m in enumerate(array.markers):
            i, body = divmod(k, 2)
            name, style = fleet.names[i], drawing.bodies[i][body]
            assert (m.header.frame_id, m.ns, m.id) == ("world", name, body + 1)
            assert m.type == Marker.SPHERE and m.action == Marker.ADD
            assert stamp in x[name] and stamp in r[name], (name, stamp)
            expected = models[i].body_positions(x[name][stamp], r[name][stamp])[body]
            assert m.pose.position.x == expected
            assert (m.pose.position.y, m.pose.position.z) == (0.5 * i, 0.0)
            assert m.pose.orientation.w == 1.0
            assert m.scale.x == m.scale.y == m.scale.z == style.diameter
            assert [m.color.r, m.color.g, m.color.b, m.color.a] == pytest.approx(
                style.rgba, abs=1e-6)
        moving += r[fleet.names[0]][stamp] != 0.0
    assert moving >= 5                     # drawn mid-stroke too, not only at rest


@pytest.mark.ros
def test_ctrl_c_mid_run_leaves_a_complete_bag(tmp_path, ros_env):
    bag = tmp_path / "bag"
    run = Launched(tmp_path, ros_env, ["-m", "swimmer_sim.demo", "--fleet", "pair",
                                       "--real-time-factor", "10", "--out", str(bag)],
                   name="fleet_demo")
    try:
        run.wait_output(r"    t = .* \| s2 x = ", 90.0)     # a cycle of the live part
        run.proc.send_signal(signal.SIGINT)
        code = run.wait(60.0)
        out = run.output()
        assert code == 130, out
        assert "interrupted" in out and "Topic information:" in out
        fleet = load_fleet(sv.fleet_file("pair"))
        counts = assert_complete_bag(bag, topics=[f"/{n}/{t}" for n in fleet.names
                                                  for t in ("odom", "joint_states", "cycle")]
                                     + ["/fleet_markers", "/clock", "/field/drive_frequency"])
        assert counts["/s1/cycle"] >= 1
        assert (bag / "fleet.png").exists() and (bag / "logs" / "recorder.log").exists()
        assert_no_strays(run.tag)
    finally:
        run.cleanup()


# ------------------------------------------------------------------------------ ROS-free parts
def test_cycle_lines_exact_positions_when_every_swimmer_has_reported():
    from swimmer_sim.fleet_demo import CycleLines

    lines = CycleLines(["a", "b"], {"a": 0.5, "b": -0.5})
    lines.commanded = 0.5
    for k in range(40):                               # samples at 0.1 s; at rest at 0.2, -0.1
        lines.on_odom(0, k / 10, 0.2 + (0.3 if k > 10 else 0.0))
        lines.on_odom(1, k / 10, -0.1)
    # a cycle from a hold starts on the sample grid (t = 1.0 s): x there is x at its start
    lines.on_cycle(0, 1.0, 2.0, 0.05)
    assert lines.lines() == []                        # b has not reported this cycle yet
    lines.on_cycle(1, 1.0, 2.0, -0.04)
    (first,) = lines.lines()
    assert first.startswith("    t =     3.00 s  cycle at     0.5 Hz, commanded     0.5 Hz")
    assert "a x = +0.2500 m (to go +0.2500)" in first
    assert "b x = -0.1400 m (to go -0.3600)" in first
    # the next cycle follows it: it starts where that one ended, whatever odom says then
    lines.on_cycle(1, 3.0, 1.0, -0.01)
    lines.on_cycle(0, 3.0, 1.0, 0.02)
    (second,) = lines.lines()
    assert lines.positions == pytest.approx([0.27, -0.15])
    assert "cycle at       1 Hz" in second and lines.count == 2
    # a cycle whose start sample has not arrived yet waits for it
    lines.on_cycle(0, 9.0, 1.0, 0.1)
    lines.on_cycle(1, 9.0, 1.0, 0.1)
    assert lines.lines() == []
    lines.on_odom(0, 9.0, 1.0)
    lines.on_odom(1, 9.0, 2.0)
    (third,) = lines.lines()
    assert lines.positions == pytest.approx([1.1, 2.1])


def test_arguments():
    from swimmer_sim.commands._common import comma_list
    from swimmer_sim.fleet_demo import default_publish_rate, named_goal

    assert dict(comma_list(["s1=0.3,s2=-0.2", "s3=1"], named_goal)) == {
        "s1": 0.3, "s2": -0.2, "s3": 1.0}
    for bad in ("s1", "=1", "s1=x", "s1=nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="NAME=X|number|finite"):
            named_goal(bad)
    assert [default_publish_rate(r) for r in (0, 0.5, 5, 20, 40, 100)] == [10, 100, 20, 5, 2.5,
                                                                          2]


@pytest.mark.parametrize("argv, message", [
    (["--fleet", "no_such_fleet"], "no fleet file 'no_such_fleet'"),
    (["--fleet", "pair", "--goal", "s9=0.1"], "no swimmer 's9'"),
    (["--fleet", "pair", "--goal", "s1"], "expected NAME=X"),
    (["--fleet", "pair", "--duration", "0"], "--duration: must be a finite number > 0"),
    (["--fleet", "pair", "--fluid", "synovial"], "unrecognized arguments: --fluid"),
], ids=["unknown fleet", "unknown swimmer", "bad goal", "bad duration", "single-demo option"])
def test_bad_arguments_exit_2(capsys, argv, message):
    from swimmer_sim import demo

    with pytest.raises(SystemExit) as exc:
        demo.main(argv)                             # demo.py --fleet delegates
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "python -m swimmer_sim.demo: error:" in err and message in err, err


def test_a_swimmer_without_goal_needs_one(tmp_path, capsys):
    from swimmer_sim import fleet_demo

    path = tmp_path / "nogoal.yaml"
    path.write_text("fluid: synovial\nswimmers:\n  - {name: a, goal: 0.1}\n  - {name: b}\n")
    with pytest.raises(SystemExit) as exc:
        fleet_demo.main(["--fleet", str(path), "--out", str(tmp_path / "bag")])
    assert exc.value.code == 2
    assert "swimmer 'b' has no goal" in capsys.readouterr().err
    assert not (tmp_path / "bag").exists()


def test_default_bag_directory_is_utc_stamped(tmp_path, monkeypatch):
    from swimmer_sim.demo_support import output_dir

    monkeypatch.chdir(tmp_path)
    out = output_dir(None, "fleet")
    assert re.fullmatch(r"bags/fleet-\d{8}-\d{6}Z", str(out)), out
    (tmp_path / "taken").mkdir()
    with pytest.raises(ValueError, match="exists already"):
        output_dir(Path("taken"), "fleet")
