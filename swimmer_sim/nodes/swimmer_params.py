"""ROS parameters of a swimmer and its fluid: declaration, run-time changes, refusals.

The values, their checks and the swimmer they describe are ROS-free, in
:mod:`swimmer_sim.config`; this module declares them on an rclpy node (each with a
description, a unit and, where it has one, a FloatingPointRange) and runs run-time changes.

The parameters are declared with dynamic typing so that the checks, not rclpy's type test,
decide, and every refusal names the parameter: an integer given for a double (``10`` in a
params file, ``ros2 param set ... 1``) is accepted and stored as a double (at start-up by
:func:`declare_parameters`, at run time by :func:`coerce_integers`, a pre-set callback); any
other wrong type is refused with a reason.

A node declares its parameters (the swimmer's and its own) through :class:`NodeParameters`,
which also runs the run-time changes: checks, refusals with a logged reason, and the node's
reaction.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from ..config import (
    SWIMMER_PARAMETERS,
    ParameterError,
    ParamSpec,
    SwimmerConfig,
    check_parameters,
    swimmer_config,
)

__all__ = [
    "parameter_descriptor",
    "declare_parameters",
    "declare_swimmer_parameters",
    "coerce_integers",
    "NodeParameters",
]


def parameter_descriptor(spec):
    """The rcl_interfaces ParameterDescriptor of a :class:`~swimmer_sim.config.ParamSpec`."""
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor

    text = spec.description + (f" [{spec.unit}]" if spec.unit else "")
    constraints = spec.constraints
    if spec.choices and not constraints:
        constraints = "one of: " + ", ".join(spec.choices)
    kind = {float: "double", bool: "bool", str: "string"}[spec.kind]
    constraints = f"{kind}; {constraints}" if constraints else kind
    desc = ParameterDescriptor(name=spec.name, description=text,
                               additional_constraints=constraints, dynamic_typing=True)
    if spec.range is not None:
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(spec.range[0]), to_value=float(spec.range[1]), step=0.0)]
    return desc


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
            param = node.declare_parameter(spec.name, spec.default, parameter_descriptor(spec))
        except InvalidParameterTypeException as exc:
            raise ParameterError(spec.name, f"wrong type: {_rclpy_text(exc, spec)}") from None
        except InvalidParameterValueException as exc:
            raise ParameterError(spec.name, _rclpy_text(exc, spec)) from None
        value = param.value
        reason = spec.reason(value, values)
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
