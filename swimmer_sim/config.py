"""The swimmer a set of parameter values describes: checks, defaults and the physics objects.

ROS-free: the nodes declare these as ROS parameters (:mod:`swimmer_sim.nodes.swimmer_params`),
fleet files (:mod:`swimmer_sim.fleet`) and the command line use the same checks, so every
refusal names the parameter in the same words.

Swimmer and fluid parameters (:data:`SWIMMER_PARAMETERS`):

============================  =========================================================
fluid                         ``newtonian``, ``power`` (needs ``beta``) or a Table 1 preset:
                              blood_tapered, blood_large_artery, synovial, synovial_ha,
                              airway_mucus
beta                          power-law flow index (> 0); NaN = unset; ``power`` only
eta0, eta_inf, lam, a, n      Carreau-Yasuda overrides of the preset (NaN = preset value)
m1                            mass of body 1, kg (default 2^-8)
mass_ratio, mu1, drag_ratio   m2 / m1 (10), drag coefficient of body 1 (1), mu2 / mu1 (0.1)
amplitude, contraction_ratio  stroke length, m (1); contraction time / expansion time (0.2)
============================  =========================================================
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .physics import BIOFLUID_PRESETS, FLUID_NAMES, Inchworm, ReciprocalGait, make_drag
from .physics.drag import CUSTOM_CARREAU_YASUDA

__all__ = [
    "FLUID_OVERRIDES",
    "ParameterError",
    "ParamSpec",
    "SWIMMER_PARAMETERS",
    "SwimmerConfig",
    "swimmer_config",
    "check_parameters",
    "ignored_parameters",
    "is_set",
]

#: Carreau-Yasuda parameters a params file may override (NaN = the preset's value).
FLUID_OVERRIDES = ("eta0", "eta_inf", "lam", "a", "n")


class ParameterError(ValueError):
    """A bad parameter value; ``name`` is the parameter, the message says why."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter.

    ``kind`` is ``float``, ``bool`` or ``str``. ``range`` (inclusive, doubles only) becomes the
    descriptor's FloatingPointRange, so rclpy itself refuses values outside it; ``nan_unset``
    allows NaN as "not set" (such parameters have no FloatingPointRange, their bounds are in
    ``constraints`` and checked here). ``check(value, values)`` may add a reason (str) against
    the other parameters' values.
    """

    name: str
    default: Any
    description: str
    kind: type = float
    unit: str = ""
    range: tuple[float, float] | None = None
    positive: bool = False
    nan_unset: bool = False
    constraints: str = ""
    choices: tuple[str, ...] = ()
    check: Callable[[Any, Mapping[str, Any]], str | None] | None = field(default=None,
                                                                         compare=False)

    def validate(self, value, values: Mapping[str, Any] | None = None) -> str | None:
        """None when ``value`` is acceptable, else the reason (naming the parameter)."""
        reason = self.reason(value, values or {})
        return None if reason is None else f"parameter '{self.name}': {reason}"

    def reason(self, value, values: Mapping[str, Any]) -> str | None:
        """None when ``value`` is acceptable, else the reason (without the name)."""
        if self.kind is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                return f"must be a double, got {value!r}"
            value = float(value)
            if math.isnan(value):
                return None if self.nan_unset else "must be a number, got NaN"
            if not math.isfinite(value):
                return f"must be finite, got {value!r}"
            if self.positive and value <= 0:
                return f"must be > 0, got {value!r}"
            if self.range is not None and not self.range[0] <= value <= self.range[1]:
                return (f"must be in [{self.range[0]:g}, {self.range[1]:g}]"
                        f"{' ' + self.unit if self.unit else ''}, got {value!r}")
        elif self.kind is bool:
            if not isinstance(value, bool):
                return f"must be true or false, got {value!r}"
        elif self.kind is str:
            if not isinstance(value, str):
                return f"must be a string, got {value!r}"
            if self.choices and value not in self.choices:
                return f"unknown value {value!r}; choose one of {', '.join(self.choices)}"
        if self.check is not None:
            return self.check(value, values)
        return None


def is_set(value) -> bool:
    """False for None and NaN (a parameter left at \"unset\")."""
    return value is not None and not (isinstance(value, float) and math.isnan(value))


def _check_n(value, values):
    if is_set(value) and not 0 < value <= 1:
        return f"must be in (0, 1] (shear thinning), got {value!r}"
    return None


SWIMMER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("fluid", "synovial", "Fluid: newtonian, power (set beta), a biofluid preset of "
              "the paper's Table 1 (Carreau-Yasuda) or carreau_yasuda (set eta0, eta_inf, lam, "
              "a, n)", kind=str, choices=(*FLUID_NAMES, CUSTOM_CARREAU_YASUDA)),
    ParamSpec("beta", math.nan, "Power-law flow index, eta = sign(v)|v|^beta; used when fluid "
              "is power (NaN = unset)", positive=True, nan_unset=True,
              constraints="> 0; required when fluid is power"),
    ParamSpec("eta0", math.nan, "Carreau-Yasuda zero-shear viscosity, overrides the preset "
              "(NaN = preset value)", unit="Pa s", positive=True, nan_unset=True,
              constraints="> 0 and >= eta_inf, or NaN"),
    ParamSpec("eta_inf", math.nan, "Carreau-Yasuda infinite-shear viscosity, overrides the "
              "preset (NaN = preset value)", unit="Pa s", nan_unset=True,
              constraints=">= 0 and <= eta0, or NaN",
              check=lambda v, _: (f"must be >= 0, got {v!r}" if is_set(v) and v < 0 else None)),
    ParamSpec("lam", math.nan, "Carreau-Yasuda relaxation time lambda, overrides the preset "
              "(NaN = preset value)", unit="s", positive=True, nan_unset=True,
              constraints="> 0, or NaN"),
    ParamSpec("a", math.nan, "Carreau-Yasuda (Yasuda) exponent a, overrides the preset "
              "(NaN = preset value)", positive=True, nan_unset=True, constraints="> 0, or NaN"),
    ParamSpec("n", math.nan, "Carreau-Yasuda power-law index n, overrides the preset "
              "(NaN = preset value)", nan_unset=True, constraints="in (0, 1], or NaN",
              check=_check_n),
    ParamSpec("m1", 2.0**-8, "Mass of body 1 (the paper sweeps m1 = 2^n kg)", unit="kg",
              range=(1e-12, 1e6), positive=True),
    ParamSpec("mass_ratio", 10.0, "Mass ratio m2 / m1", range=(1e-6, 1e6), positive=True),
    ParamSpec("mu1", 1.0, "Drag coefficient of body 1 (N per unit of eta)", range=(1e-12, 1e12),
              positive=True),
    ParamSpec("drag_ratio", 0.1, "Drag coefficient ratio mu2 / mu1", range=(1e-6, 1e6),
              positive=True),
    ParamSpec("amplitude", 1.0, "Stroke length A of the reciprocal gait (r: 0 -> A -> 0)",
              unit="m", range=(1e-9, 1e3), positive=True),
    ParamSpec("contraction_ratio", 0.2, "Contraction time over expansion time of the gait "
              "(the paper's Carreau-Yasuda runs use 0.2)", range=(1e-3, 1e3), positive=True),
)


@dataclass(frozen=True)
class SwimmerConfig:
    """The swimmer and gait shape that a set of parameter values describes."""

    fluid: str
    beta: float | None
    overrides: Mapping[str, float]
    m1: float
    mass_ratio: float
    mu1: float
    drag_ratio: float
    amplitude: float
    contraction_ratio: float

    def drag(self):
        return make_drag(self.fluid, self.beta, **self.overrides)

    def model(self) -> Inchworm:
        return Inchworm(self.drag(), m1=self.m1, mass_ratio=self.mass_ratio, mu1=self.mu1,
                        drag_ratio=self.drag_ratio)

    def gait(self, frequency: float) -> ReciprocalGait:
        """The gait at ``frequency`` Hz (> 0)."""
        return ReciprocalGait(1.0 / frequency, self.amplitude, self.contraction_ratio)

    def describe(self) -> str:
        return (f"{self.drag().describe()}; m1 = {self.m1:g} kg, m2/m1 = {self.mass_ratio:g}, "
                f"mu1 = {self.mu1:g}, mu2/mu1 = {self.drag_ratio:g}; amplitude "
                f"{self.amplitude:g} m, contraction/expansion {self.contraction_ratio:g}")


_SPECS = {spec.name: spec for spec in SWIMMER_PARAMETERS}


def swimmer_config(values: Mapping[str, Any]) -> SwimmerConfig:
    """Check the swimmer/fluid values (by parameter name) and build a :class:`SwimmerConfig`.

    Missing names take their defaults. Raises :class:`ParameterError` naming the culprit.
    """
    vals = {name: values.get(name, spec.default) for name, spec in _SPECS.items()}
    for name, spec in _SPECS.items():
        reason = spec.reason(vals[name], vals)
        if reason is not None:
            raise ParameterError(name, reason)
    fluid = vals["fluid"]
    beta = float(vals["beta"]) if is_set(vals["beta"]) else None
    if fluid == "power" and beta is None:
        raise ParameterError("beta", "must be set (> 0) when fluid is 'power'")
    overrides = {k: float(vals[k]) for k in FLUID_OVERRIDES if is_set(vals[k])}
    if fluid == CUSTOM_CARREAU_YASUDA:
        missing = [k for k in FLUID_OVERRIDES if k not in overrides]
        if missing:
            raise ParameterError(missing[0], "must be set for fluid 'carreau_yasuda' (a "
                                             "Carreau-Yasuda fluid of one's own)")
    if fluid in BIOFLUID_PRESETS or fluid == CUSTOM_CARREAU_YASUDA:
        merged = {**BIOFLUID_PRESETS.get(fluid, {}), **overrides}
        if merged["eta_inf"] > merged["eta0"]:
            culprit = "eta_inf" if "eta_inf" in overrides else "eta0"
            raise ParameterError(culprit, f"eta_inf ({merged['eta_inf']:g} Pa s) must be <= "
                                          f"eta0 ({merged['eta0']:g} Pa s)")
    else:
        overrides = {}
    config = SwimmerConfig(
        fluid=fluid, beta=beta if fluid == "power" else None, overrides=overrides,
        **{k: float(vals[k]) for k in ("m1", "mass_ratio", "mu1", "drag_ratio", "amplitude",
                                       "contraction_ratio")})
    try:
        config.model()
        config.gait(1.0)
    except ValueError as exc:
        raise ParameterError("fluid", str(exc)) from None
    return config


def ignored_parameters(values: Mapping[str, Any]) -> list[str]:
    """Names of fluid parameters that are set but do not apply to the chosen fluid."""
    fluid = values.get("fluid", _SPECS["fluid"].default)
    names = []
    if fluid != "power" and is_set(values.get("beta")):
        names.append("beta")
    if fluid not in BIOFLUID_PRESETS and fluid != CUSTOM_CARREAU_YASUDA:
        names += [k for k in FLUID_OVERRIDES if is_set(values.get(k))]
    return names


def check_parameters(specs: Mapping[str, ParamSpec], params, current: Mapping[str, Any]):
    """Reason (str) why setting ``params`` (rclpy Parameters) is refused, or None.

    ``params`` are objects with ``name`` and ``value`` (rclpy Parameters). Each value is
    checked against its spec; parameters not in ``specs`` are left alone. When a
    swimmer/fluid parameter changes, the whole swimmer configuration (``current`` updated by
    ``params``) must also build.
    """
    values = dict(current)
    touched_swimmer = False
    for param in params:
        spec = specs.get(param.name)
        if spec is None:
            continue
        value = param.value
        if spec.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        values[param.name] = value
        touched_swimmer |= param.name in _SPECS
    for param in params:
        spec = specs.get(param.name)
        if spec is not None:
            reason = spec.validate(values[param.name], values)
            if reason is not None:
                return reason
    if touched_swimmer:
        try:
            swimmer_config(values)
        except ParameterError as exc:
            return str(exc)
    return None
