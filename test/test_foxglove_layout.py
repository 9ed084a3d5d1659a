"""docs/foxglove_layout.json (issue 14, item 7): a Foxglove Studio layout (configById, layout
tree, ...) with a 3D panel following frame world with fleet_markers visible, a Plot of every
swimmer's x of pair.yaml and trio.yaml, a Plot of the shared frequency; every topic it names is
one the fleet demo records (the recorder's fleet_topics; test_fleet_demo checks the bag)."""

from __future__ import annotations

import json
from pathlib import Path

from swimmer_sim import supervisor as sv
from swimmer_sim.fleet import load_fleet

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove_layout.json"


def fleet_topics(names) -> list[str]:
    """The fleet demo's recorded topics, absolute (the recorder runs in the root namespace)."""
    return [t if t.startswith("/") else "/" + t for t in sv.fleet_topics(names)]


def topics_named(layout) -> set[str]:
    """Every topic a Foxglove layout names: 3D panel topics, Plot paths, RawMessages paths."""
    out = set()
    for panel_id, config in layout["configById"].items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            out |= set(config.get("topics", {}))
        elif kind == "Plot":
            out |= {p["value"].split(".")[0] for p in config["paths"]}
        elif kind == "RawMessages":
            out.add(config["topicPath"].split(".")[0])
    return out


def layout_leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert node["direction"] in ("row", "column") and 0 < node["splitPercentage"] < 100
    return layout_leaves(node["first"]) + layout_leaves(node["second"])


def test_foxglove_layout():
    layout = json.loads(LAYOUT.read_text())
    assert {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"} <= set(
        layout)
    panels = layout["configById"]
    assert sorted(layout_leaves(layout["layout"])) == sorted(panels)
    three_d = [c for p, c in panels.items() if p.startswith("3D!")]
    assert len(three_d) == 1
    (scene,) = three_d
    assert scene["followTf"] == "world" and scene["followMode"] in (
        "follow-pose", "follow-position", "follow-none")
    assert scene["topics"]["/fleet_markers"]["visible"] is True
    plots = {p: [path["value"] for path in c["paths"]] for p, c in panels.items()
             if p.startswith("Plot!")}
    for p, c in panels.items():
        if p.startswith("Plot!"):
            assert c["xAxisVal"] == "timestamp"
            assert all(path["timestampMethod"] in ("receiveTime", "headerStamp")
                       and path["enabled"] for path in c["paths"])
    names = set()
    for fleet in ("pair", "trio"):
        names |= set(load_fleet(sv.fleet_file(fleet)).names)
    positions = {f"/{n}/odom.pose.pose.position.x" for n in names}
    assert any(positions <= set(paths) for paths in plots.values()), plots
    assert any("/field/drive_frequency.data" in paths for paths in plots.values()), plots
    recorded = set()
    for fleet in ("pair", "trio"):
        recorded |= set(fleet_topics(load_fleet(sv.fleet_file(fleet)).names))
    assert topics_named(layout) <= recorded, topics_named(layout) - recorded
