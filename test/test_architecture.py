"""The layers of docs/ARCHITECTURE.md, checked on the source: no import cycles (imports inside
functions included) and no ROS below the nodes."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "swimmer_sim"
ROS = ("rclpy", "rcl_interfaces", "std_msgs", "std_srvs", "geometry_msgs", "nav_msgs",
       "sensor_msgs", "rosgraph_msgs", "diagnostic_msgs", "visualization_msgs",
       "builtin_interfaces", "ament_index_python")
#: What each layer may import of the package (a layer always may import itself).
ALLOWED = {
    "physics": set(),
    "config": {"physics"},
    "fleet": {"physics", "config"},
    "visuals": {"physics", "config", "fleet"},
    "lockstep": {"physics"},
    "throttle": set(),
    "control": {"physics", "config", "fleet"},
    "sweeps": {"physics", "config"},
    "recording": set(),
    "analysis": {"physics", "config", "recording", "control", "sweeps", "visuals"},
}
#: Layers that must not import ROS (the recorder node reads bags through ``recording``).
ROS_FREE = set(ALLOWED)


def modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = modules()


def imports_of(name: str) -> set[str]:
    """Every module (ours or not) that ``name`` imports anywhere in its source (a package's
    own ``__init__`` is not counted for an import of one of its modules)."""
    path = MODULES[name]
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = (".".join(package[:len(package) - node.level + 1] + ([node.module]
                                                                          if node.module else []))
                    if node.level else node.module)
            # ``from pkg import x`` imports the module pkg.x where there is one, else pkg
            found.update(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base
                         for alias in node.names)
    return found


def package_imports(name: str) -> set[str]:
    """The package's modules that ``name`` imports (a name imported from a module counts as
    that module)."""
    out = set()
    for target in imports_of(name):
        while target and target not in MODULES:
            target = target.rpartition(".")[0]
        if target and target != name and target.startswith("swimmer_sim"):
            out.add(target)
    return out


def layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else None


def test_no_import_cycles():
    graph = {name: package_imports(name) for name in MODULES}
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []

    def visit(node):                     # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in graph[node]:
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                other = stack.pop()
                on_stack.discard(other)
                component.append(other)
                if other == node:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for name in graph:
        if name not in index:
            visit(name)
    assert not cycles, f"import cycles: {cycles}"


@pytest.mark.parametrize("name", sorted(n for n in MODULES if layer(n) in ALLOWED))
def test_layers_import_only_what_they_may(name):
    own = layer(name)
    for target in package_imports(name):
        other = layer(target)
        if other is None or other == own:
            continue
        assert other in ALLOWED[own], f"{name} ({own}) imports {target} ({other})"
    if own in ROS_FREE:
        ros = sorted(t for t in imports_of(name) if t and t.split(".")[0] in ROS)
        assert not ros, f"{name} imports ROS: {ros}"


def test_the_checks_see_a_cycle_and_a_layer_break(tmp_path, monkeypatch):
    """The checker itself: a cycle between two modules and physics importing a node fail."""
    pkg = tmp_path / "swimmer_sim"
    (pkg / "physics").mkdir(parents=True)
    (pkg / "nodes").mkdir()
    for part in ("", "physics/", "nodes/"):
        (pkg / f"{part}__init__.py").write_text("")
    (pkg / "physics" / "a.py").write_text("def f():\n    from . import b\n")
    (pkg / "physics" / "b.py").write_text("from .a import f\nimport rclpy\n")
    (pkg / "physics" / "c.py").write_text("from ..nodes import sim\n")
    (pkg / "nodes" / "sim.py").write_text("")
    monkeypatch.setattr(__import__(__name__), "PACKAGE", pkg)
    monkeypatch.setattr(__import__(__name__), "MODULES", modules())
    with pytest.raises(AssertionError, match="import cycles"):
        test_no_import_cycles()
    with pytest.raises(AssertionError, match="imports ROS"):
        test_layers_import_only_what_they_may("swimmer_sim.physics.b")
    with pytest.raises(AssertionError, match="imports swimmer_sim.nodes.sim"):
        test_layers_import_only_what_they_may("swimmer_sim.physics.c")
