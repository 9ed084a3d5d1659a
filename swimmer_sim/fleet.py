"""Fleet files: several swimmers in one fluid, driven by one shared frequency.

A fleet file (YAML, e.g. ``config/fleets/pair.yaml``) names the fluid and lists the swimmers,
each with the ROS namespace it runs in and any of its design parameters (SI units, the
defaults of :data:`swimmer_sim.config.SWIMMER_PARAMETERS` otherwise) and, optionally, a goal
position in m::

    fluid: synovial                 # a Table 1 preset, newtonian, or power (with beta: ...)
    swimmers:
      - {name: s1, m1: 0.00390625, drag_ratio: 0.1, goal: 0.3}
      - {name: s2, m1: 0.00390625, drag_ratio: 0.5, goal: -0.2}

``fluid`` may also be a mapping: a preset with overrides (``{name: synovial, lam: 2.0}``), a
power law (``{name: power, beta: 0.5}``) or a Carreau-Yasuda fluid of one's own, given by all of
``eta0, eta_inf, lam, a, n``. Every swimmer shares the fluid.

:func:`load_fleet` reads and checks a file; a problem raises :class:`FleetFileError` whose
message is one line naming the file and the field (``swimmers[1].m1: must be > 0, got -1.0``).
ROS-free.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import yaml

from .config import ParameterError, SwimmerConfig, swimmer_config
from .physics.drag import BIOFLUID_PRESETS

__all__ = ["FleetFileError", "FleetSwimmer", "Fleet", "load_fleet", "parse_fleet",
           "SWIMMER_KEYS"]

#: Design parameters a swimmer entry may set (besides ``name`` and ``goal``).
SWIMMER_KEYS = ("m1", "mass_ratio", "mu1", "drag_ratio", "amplitude", "contraction_ratio")
_CY_KEYS = ("eta0", "eta_inf", "lam", "a", "n")
# A ROS name token: it becomes the swimmer's namespace and frame prefix.
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class FleetFileError(ValueError):
    """A fleet file that cannot be used; the message names the file and the field."""


@dataclass(frozen=True)
class FleetSwimmer:
    """One swimmer of a fleet: its namespace, its design, its goal (m, or None)."""

    name: str
    config: SwimmerConfig
    goal: float | None = None


@dataclass(frozen=True)
class Fleet:
    """The swimmers of a fleet file (all in one fluid) and where the file came from."""

    swimmers: tuple[FleetSwimmer, ...]
    source: str = ""

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.swimmers)

    @property
    def goals(self) -> tuple[float | None, ...]:
        return tuple(s.goal for s in self.swimmers)

    def describe(self) -> str:
        return "; ".join(f"{s.name}: {s.config.describe()}" for s in self.swimmers)


def load_fleet(path) -> Fleet:
    """Read and check the fleet file at ``path`` (see the module docstring)."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise FleetFileError(f"fleet file {path}: cannot read it: {exc.strerror or exc}") from None
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        where = getattr(exc, "problem_mark", None)
        at = f" (line {where.line + 1})" if where is not None else ""
        raise FleetFileError(f"fleet file {path}: not valid YAML{at}") from None
    return parse_fleet(document, source=str(path))


def parse_fleet(document, source: str = "<fleet>") -> Fleet:
    """A :class:`Fleet` from the parsed YAML ``document`` (a mapping)."""

    def fail(field: str, reason: str):
        raise FleetFileError(f"fleet file {source}: {field}: {reason}")

    if not isinstance(document, Mapping):
        fail("(top level)", "must be a mapping with 'fluid' and 'swimmers'")
    unknown = sorted(set(document) - {"fluid", "beta", "swimmers"})
    if unknown:
        fail(unknown[0], "unknown field; expected fluid, beta, swimmers")
    if "fluid" not in document:
        fail("fluid", "missing")
    fluid_values = _fluid_values(document["fluid"], document.get("beta"), fail)
    swimmers = document.get("swimmers")
    if not isinstance(swimmers, list) or not swimmers:
        fail("swimmers", "must be a non-empty list")
    out, seen = [], set()
    for index, entry in enumerate(swimmers):
        field = f"swimmers[{index}]"
        if not isinstance(entry, Mapping):
            fail(field, "must be a mapping with at least 'name'")
        unknown = sorted(set(entry) - {"name", "goal", *SWIMMER_KEYS})
        if unknown:
            fail(f"{field}.{unknown[0]}", f"unknown field; expected name, goal, "
                                         f"{', '.join(SWIMMER_KEYS)}")
        name = entry.get("name")
        if not isinstance(name, str) or not _NAME.match(name):
            fail(f"{field}.name", f"must be a ROS name (a letter, then letters, digits or _), "
                                  f"got {name!r}")
        if name in seen:
            fail(f"{field}.name", f"{name!r} is used twice")
        seen.add(name)
        values = dict(fluid_values)
        for key in SWIMMER_KEYS:
            if key in entry:
                values[key] = _number(entry[key], f"{field}.{key}", fail)
        try:
            config = swimmer_config(values)
        except ParameterError as exc:
            fail(f"{field}.{exc.name}" if exc.name in SWIMMER_KEYS else f"fluid.{exc.name}",
                 exc.reason)
        goal = None
        if entry.get("goal") is not None:
            goal = _number(entry["goal"], f"{field}.goal", fail)
            if not math.isfinite(goal):
                fail(f"{field}.goal", f"must be finite, got {goal!r}")
        out.append(FleetSwimmer(name=name, config=config, goal=goal))
    return Fleet(swimmers=tuple(out), source=source)


def _number(value, field, fail) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        fail(field, f"must be a number, got {value!r}")
    return float(value)


def _fluid_values(fluid, beta, fail) -> dict:
    """The swimmer-parameter values (by name) that describe the fleet's fluid."""
    if isinstance(fluid, str):
        values = {"fluid": fluid}
        if beta is not None:
            if fluid != "power":
                fail("beta", "applies only to fluid 'power'")
            values["beta"] = _number(beta, "beta", fail)
        elif fluid == "power":
            fail("beta", "must be set (> 0) when fluid is 'power'")
        if fluid not in ("newtonian", "power", *BIOFLUID_PRESETS):
            fail("fluid", f"unknown fluid {fluid!r}; choose newtonian, power or one of "
                          f"{', '.join(BIOFLUID_PRESETS)}, or give eta0, eta_inf, lam, a, n")
        return values
    if not isinstance(fluid, Mapping):
        fail("fluid", "must be a fluid name or a mapping")
    if beta is not None:
        fail("beta", "goes inside the fluid mapping ({name: power, beta: ...})")
    unknown = sorted(set(fluid) - {"name", "beta", *_CY_KEYS})
    if unknown:
        fail(f"fluid.{unknown[0]}", "unknown field; expected name, beta, eta0, eta_inf, lam, "
                                    "a, n")
    name = fluid.get("name")
    values = {}
    for key in ("beta", *_CY_KEYS):
        if key in fluid:
            values[key] = _number(fluid[key], f"fluid.{key}", fail)
    if name is None:
        missing = [k for k in _CY_KEYS if k not in fluid]
        if missing:
            fail(f"fluid.{missing[0]}", "missing: a Carreau-Yasuda fluid of one's own needs "
                                        "eta0, eta_inf, lam, a and n (or give a preset name)")
        values["fluid"] = "carreau_yasuda"
        return values
    if not isinstance(name, str):
        fail("fluid.name", f"must be a fluid name, got {name!r}")
    values["fluid"] = name
    return values
