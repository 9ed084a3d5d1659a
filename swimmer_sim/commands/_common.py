"""Argument helpers shared by the sub-commands: the swimmer and its fluid."""

from __future__ import annotations

import argparse
import math

from ..physics import FLUID_NAMES, Inchworm, make_drag

__all__ = ["ArgumentError", "finite_float", "positive_float", "integer_in", "comma_list",
           "add_swimmer_arguments", "add_ratio_arguments", "model_from_args", "fail"]


class ArgumentError(Exception):
    """A bad command-line argument; the message names it (one line, exit status 2)."""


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


def integer_in(low: int, high: int | None = None):
    """An argparse ``type``: an integer in ``[low, high]`` (no upper bound when None)."""
    def convert(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {text!r}")
        if high is not None and value > high:
            raise argparse.ArgumentTypeError(f"must be <= {high}, got {text!r}")
        return value

    return convert


def comma_list(items, convert=finite_float, *, required: str | None = None) -> list:
    """``["0.5", "-0.5,0.2"]`` -> ``[convert("0.5"), convert("-0.5"), convert("0.2")]``.

    The values of an option given separately, as comma lists, or both; empty parts are
    skipped. ``convert`` raises :class:`argparse.ArgumentTypeError` naming a bad part; with
    ``required`` (what a value is, e.g. "goal") an empty list is refused too.
    """
    out = [convert(part.strip()) for item in items or () for part in str(item).split(",")
           if part.strip()]
    if required and not out:
        raise argparse.ArgumentTypeError(f"no {required} given")
    return out


def add_swimmer_arguments(parser: argparse.ArgumentParser, *, mass_required=True) -> None:
    """--fluid, --beta, --m1 and the paper's ratios (defaults: the paper's set-up)."""
    parser.add_argument("--fluid", required=True, choices=FLUID_NAMES, metavar="NAME",
                        help="newtonian, power (needs --beta) or a Table 1 preset: "
                             + ", ".join(FLUID_NAMES[2:]))
    parser.add_argument("--beta", type=positive_float, help="power-law flow index (> 0)")
    if mass_required:
        parser.add_argument("--m1", type=positive_float, help="mass of body 1 in kg")
    add_ratio_arguments(parser)


def add_ratio_arguments(parser: argparse.ArgumentParser, *, lists: bool = False) -> None:
    """--contraction-ratio, --mass-ratio, --drag-ratio, --mu1, --amplitude (the paper's set-up).

    The part of :func:`add_swimmer_arguments` that does not name the fluid or the mass. With
    ``lists``, each option takes one or more values (an axis of ``sweep``); the defaults are
    the same single values.
    """
    options = (("--contraction-ratio", 0.2, "contraction time / expansion time"),
               ("--mass-ratio", 10.0, "m2 / m1"),
               ("--drag-ratio", 0.1, "mu2 / mu1"),
               ("--mu1", 1.0, "drag coefficient of body 1"),
               ("--amplitude", 1.0, "stroke length in m"))
    for flag, default, text in options:
        if lists:
            parser.add_argument(flag, type=positive_float, nargs="+", default=[default],
                                metavar="X", help=f"{text}, one or more (default {default:g})")
        else:
            parser.add_argument(flag, type=positive_float, default=default,
                                help=f"{text} (default {default:g})")


def model_from_args(args, m1=None) -> Inchworm:
    """The Inchworm the arguments describe; an inconsistent --beta raises ArgumentError."""
    if args.fluid == "power" and args.beta is None:
        raise ArgumentError("argument --beta: required with --fluid power")
    if args.fluid != "power" and args.beta is not None:
        raise ArgumentError(f"argument --beta: only applies to --fluid power, not {args.fluid}")
    drag = make_drag(args.fluid, args.beta)
    return Inchworm(drag, m1=args.m1 if m1 is None else m1, mass_ratio=args.mass_ratio,
                    mu1=args.mu1, drag_ratio=args.drag_ratio)


def fail(message: str):
    """Raise :class:`ArgumentError`: one line naming the argument, exit status 2."""
    raise ArgumentError(message)
