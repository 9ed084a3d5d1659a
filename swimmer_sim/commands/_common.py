"""Argument helpers shared by the sub-commands: the swimmer and its fluid."""

from __future__ import annotations

import argparse
import math

from ..physics import FLUID_NAMES, Inchworm, make_drag

__all__ = ["finite_float", "positive_float", "add_swimmer_arguments", "add_ratio_arguments",
           "model_from_args", "fail"]


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def add_swimmer_arguments(parser: argparse.ArgumentParser, *, mass_required=True) -> None:
    """--fluid, --beta, --m1 and the paper's ratios (defaults: the paper's set-up)."""
    parser.add_argument("--fluid", required=True, choices=FLUID_NAMES, metavar="NAME",
                        help="newtonian, power (needs --beta) or a Table 1 preset: "
                             + ", ".join(FLUID_NAMES[2:]))
    parser.add_argument("--beta", type=positive_float, help="power-law flow index (> 0)")
    if mass_required:
        parser.add_argument("--m1", type=positive_float, help="mass of body 1 in kg")
    add_ratio_arguments(parser)


def add_ratio_arguments(parser: argparse.ArgumentParser) -> None:
    """--contraction-ratio, --mass-ratio, --drag-ratio, --mu1, --amplitude (the paper's set-up).

    The part of :func:`add_swimmer_arguments` that does not name the fluid or the mass, for
    commands that take lists of those (``sweep``).
    """
    parser.add_argument("--contraction-ratio", type=positive_float, default=0.2,
                        help="contraction time / expansion time (default 0.2)")
    parser.add_argument("--mass-ratio", type=positive_float, default=10.0,
                        help="m2 / m1 (default 10)")
    parser.add_argument("--drag-ratio", type=positive_float, default=0.1,
                        help="mu2 / mu1 (default 0.1)")
    parser.add_argument("--mu1", type=positive_float, default=1.0,
                        help="drag coefficient of body 1 (default 1)")
    parser.add_argument("--amplitude", type=positive_float, default=1.0,
                        help="stroke length in m (default 1)")


def model_from_args(args, m1=None) -> Inchworm:
    """The Inchworm the arguments describe; raises ArgumentError-style ValueError messages."""
    from ..cli import ArgumentError

    if args.fluid == "power" and args.beta is None:
        raise ArgumentError("argument --beta: required with --fluid power")
    if args.fluid != "power" and args.beta is not None:
        raise ArgumentError(f"argument --beta: only applies to --fluid power, not {args.fluid}")
    drag = make_drag(args.fluid, args.beta)
    return Inchworm(drag, m1=args.m1 if m1 is None else m1, mass_ratio=args.mass_ratio,
                    mu1=args.mu1, drag_ratio=args.drag_ratio)


def fail(message: str):
    """Raise the command line's ArgumentError: one line naming the argument, exit status 2."""
    from ..cli import ArgumentError

    raise ArgumentError(message)
