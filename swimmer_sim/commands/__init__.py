"""Sub-commands of the ``swimmer-sim`` command line, one module each.

Each module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``;
:mod:`swimmer_sim.cli` finds them by listing this package.
"""
