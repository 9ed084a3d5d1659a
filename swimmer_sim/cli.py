"""The ``swimmer-sim`` command line: one sub-command per module of :mod:`swimmer_sim.commands`.

A bad argument prints one line naming it and exits with status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import commands
from .commands._common import ArgumentError

__all__ = ["main", "ArgumentError", "build_parser"]


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        raise ArgumentError(message)


def _command_modules():
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if not info.name.startswith("_"):
            yield importlib.import_module(f"{commands.__name__}.{info.name}")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="swimmer-sim", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in _command_modules():
        command = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(command)
        command.set_defaults(handler=module.run)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        args._argv = list(sys.argv[1:] if argv is None else argv)  # for metadata (sweep)
        return int(args.handler(args) or 0)
    except ArgumentError as exc:
        print(f"swimmer-sim: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        # Physics validation errors name the offending parameter.
        print(f"swimmer-sim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader (e.g. `| head`) went away: stop quietly, as Unix tools do.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
