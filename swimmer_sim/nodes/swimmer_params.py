"""ROS parameters of a swimmer and its fluid, shared by the nodes that need the physics.

Declares the parameters (each with a description, a unit and, where it has one, a
FloatingPointRange), checks values with reasons that name the parameter, and builds the
:class:`~swimmer_sim.physics.Inchworm` and gait settings from them.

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

The parameters are declared with dynamic typing so that the checks here, not rclpy's type
test, decide, and every refusal names the parameter: an integer given for a double (``10`` in a
params file, ``ros2 param set ... 1``) is accepted and stored as a double (at start-up by
:func:`declare_parameters`, at run time by :func:`coerce_integers`, a pre-set callback); any
other wrong type is refused with a reason.

A node declares its parameters (these and its own) through :class:`NodeParameters`, which also
runs the run-time changes: checks, refusals with a logged reason, and the node's reaction.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

from ..physics import BIOFLUID_PRESETS, FLUID_NAMES, Inchworm, ReciprocalGait, make_drag

__all__ = [
    "ParameterError",
    "ParamSpec",
    "SWIMMER_PARAMETERS",
    "FLUID_OVERRIDES",
    "SwimmerConfig",
    "declare_parameters",
    "declare_swimmer_parameters",
    "swimmer_config",
    "check_parameters",
    "coerce_integers",
    "ignored_parameters",
    "NodeParameters",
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

    def descriptor(self):
        from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

        text = self.description + (f" [{self.unit}]" if self.unit else "")
        constraints = self.constraints
        if self.choices and not constraints:
            constraints = "one of: " + ", ".join(self.choices)
        kind = {float: "double", bool: "bool", str: "string"}[self.kind]
        constraints = f"{kind}; {constraints}" if constraints else kind
        desc = ParameterDescriptor(name=self.name, description=text,
                                   additional_constraints=constraints, dynamic_typing=True)
        if self.range is not None:
            desc.floating_point_range = [FloatingPointRange(
                from_value=float(self.range[0]), to_value=float(self.range[1]), step=0.0)]
        return desc

    def validate(self, value, values: Mapping[str, Any] | None = None) -> str | None:
        """None when ``value`` is acceptable, else the reason (naming the parameter)."""
        reason = self._reason(value, values or {})
        return None if reason is None else f"parameter '{self.name}': {reason}"

    def _reason(self, value, values) -> str | None:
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


def _is_set(value) -> bool:
    return value is not None and not (isinstance(value, float) and math.isnan(value))


def _check_n(value, values):
    if _is_set(value) and not 0 < value <= 1:
        return f"must be in (0, 1] (shear thinning), got {value!r}"
    return None


SWIMMER_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec("fluid", "synovial", "Fluid: newtonian, power (set beta) or a biofluid preset of "
              "the paper's Table 1 (Carreau-Yasuda)", kind=str, choices=FLUID_NAMES),
    ParamSpec("beta", math.nan, "Power-law flow index, eta = sign(v)|v|^beta; used when fluid "
              "is power (NaN = unset)", positive=True, nan_unset=True,
              constraints="> 0; required when fluid is power"),
    ParamSpec("eta0", math.nan, "Carreau-Yasuda zero-shear viscosity, overrides the preset "
              "(NaN = preset value)", unit="Pa s", positive=True, nan_unset=True,
              constraints="> 0 and >= eta_inf, or NaN"),
    ParamSpec("eta_inf", math.nan, "Carreau-Yasuda infinite-shear viscosity, overrides the "
              "preset (NaN = preset value)", unit="Pa s", nan_unset=True,
              constraints=">= 0 and <= eta0, or NaN",
              check=lambda v, _: (f"must be >= 0, got {v!r}" if _is_set(v) and v < 0 else None)),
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
        reason = spec._reason(vals[name], vals)
        if reason is not None:
            raise ParameterError(name, reason)
    fluid = vals["fluid"]
    beta = float(vals["beta"]) if _is_set(vals["beta"]) else None
    if fluid == "power" and beta is None:
        raise ParameterError("beta", "must be set (> 0) when fluid is 'power'")
    overrides = {k: float(vals[k]) for k in FLUID_OVERRIDES if _is_set(vals[k])}
    if fluid in BIOFLUID_PRESETS:
        merged = {**BIOFLUID_PRESETS[fluid], **overrides}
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
    if fluid != "power" and _is_set(values.get("beta")):
        names.append("beta")
    if fluid not in BIOFLUID_PRESETS:
        names += [k for k in FLUID_OVERRIDES if _is_set(values.get(k))]
    return names


def _rclpy_text(exc, spec) -> str:
    """rclpy's message without its trailing ': <name>'."""
    text = str(exc)
    suffix = f": {spec.name}"
    text = text[:-len(suffix)] if text.endswith(suffix) else text
    return text.replace("Invalid parameter value ", "invalid value ").replace(
        " for parameter. Reason: ", ": ")


def declare_parameters(node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node``; their values (overrides applied) by name.

    Raises :class:`ParameterError` naming the parameter when an override (params file or
    ``-p``) has the wrong type or is out of range. Integers given for doubles are converted
    and stored as doubles.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    values = {}
    converted = []
    for spec in specs:
        try:
            param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except InvalidParameterTypeException as exc:
            raise ParameterError(spec.name, f"wrong type: {_rclpy_text(exc, spec)}") from None
        except InvalidParameterValueException as exc:
            raise ParameterError(spec.name, _rclpy_text(exc, spec)) from None
        value = param.value
        reason = spec._reason(value, values)
        if reason is not None:
            raise ParameterError(spec.name, reason)
        if spec.kind is float and not isinstance(value, float):
            value = float(value)
            converted.append(Parameter(spec.name, Parameter.Type.DOUBLE, value))
        values[spec.name] = value
    if converted:
        for result in node.set_parameters(converted):
            if not result.successful:
                raise ParameterError(converted[0].name, result.reason)
    return values


def declare_swimmer_parameters(node) -> SwimmerConfig:
    """Declare :data:`SWIMMER_PARAMETERS` on ``node`` and build the configuration."""
    return swimmer_config(declare_parameters(node, SWIMMER_PARAMETERS))


def check_parameters(specs: Mapping[str, ParamSpec], params, current: Mapping[str, Any]):
    """Reason (str) why setting ``params`` (rclpy Parameters) is refused, or None.

    Each value is checked against its spec; parameters not in ``specs`` are left alone. When a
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


def coerce_integers(specs: Mapping[str, ParamSpec], params):
    """Pre-set callback body: integer values for double parameters become doubles."""
    from rclpy.parameter import Parameter

    out = []
    for param in params:
        spec = specs.get(param.name)
        if (spec is not None and spec.kind is float
                and param.type_ == Parameter.Type.INTEGER):
            param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
        out.append(param)
    return out


class NodeParameters:
    """The declared parameters of one node and their values, kept current at run time.

    Declares ``specs`` (in order, so that a check may use the values declared before it) on
    ``node`` with :func:`declare_parameters`; raises :class:`ParameterError` naming the
    parameter for a bad start-up value. :attr:`values` maps every name to its value (doubles as
    floats); the node reads it, the callbacks that :meth:`watch` installs update it.

    Parameters
    ----------
    node : rclpy.node.Node
    specs : the node's :class:`ParamSpec` s (typically :data:`SWIMMER_PARAMETERS` and its own).
    """

    def __init__(self, node, specs: Iterable[ParamSpec]):
        specs = tuple(specs)
        self.node = node
        self.specs: dict[str, ParamSpec] = {spec.name: spec for spec in specs}
        self.values: dict[str, Any] = declare_parameters(node, specs)
        self._check = self._apply = None

    def watch(self, *, check=None, apply=None):
        """Take run-time changes through rclpy's three set-parameters callbacks.

        Install this once the node can react (not before :func:`declare_parameters` has stored
        its integer-to-double conversions, which would go through the callbacks). Integers for
        doubles become doubles (pre-set). A change is refused, with a warning ``refused
        parameter change: <reason>`` logged and the reason returned to the caller, when a value
        fails its spec, the swimmer configuration no longer builds (:func:`check_parameters`)
        or ``check(params)`` raises :class:`ParameterError` (the node's own rules; it runs only
        when the values themselves are acceptable). An accepted change is stored in
        :attr:`values`, then ``apply(changed)`` gets the new values of the declared parameters
        by name.

        Parameters
        ----------
        check : callable(list of rclpy.parameter.Parameter), optional
        apply : callable(dict of name to value), optional
        """
        self._check, self._apply = check, apply
        self.node.add_pre_set_parameters_callback(lambda ps: coerce_integers(self.specs, ps))
        self.node.add_on_set_parameters_callback(self._on_set)
        self.node.add_post_set_parameters_callback(self._on_changed)

    def _on_set(self, params):
        from rcl_interfaces.msg import SetParametersResult

        reason = check_parameters(self.specs, params, self.values)
        if reason is None and self._check is not None:
            try:
                self._check(params)
            except ParameterError as exc:
                reason = str(exc)
        if reason is not None:
            self.node.get_logger().warning(f"refused parameter change: {reason}")
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _on_changed(self, params):
        changed = {}
        for param in params:
            spec = self.specs.get(param.name)
            if spec is not None:
                value = float(param.value) if spec.kind is float else param.value
                self.values[param.name] = changed[param.name] = value
        if changed and self._apply is not None:
            self._apply(changed)
