"""The ``ct2fibre`` command line: one subcommand per stage.

Each subcommand lives in ``ct2fibre/_cli/<name>.py`` and provides ``HELP``
(one line), ``add_args(parser)`` and ``run(args) -> int``. ``main(argv)``
is callable from tests without a subprocess. Bad input (an
:class:`~ct2fibre.InputError` or an OS error on a named file) ends with a
one-line message and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys

from .._shared.errors import InputError

# Subcommand name -> module under ct2fibre._cli (the order is the --help order).
COMMANDS = {
    "info": "info",
    "phantom": "phantom",
    "preprocess": "preprocess",
    "centreline": "centreline",
    "stitch": "stitch",
    "track": "track",
    "migration": "migration",
    "model": "model",
    "demo": "demo",
}


def _load(name: str):
    try:
        return importlib.import_module(f"{__name__}.{COMMANDS[name]}")
    except ModuleNotFoundError as exc:
        if exc.name == f"{__name__}.{COMMANDS[name]}":
            return None  # stage not built yet
        raise


def build_parser(prog: str = "ct2fibre") -> argparse.ArgumentParser:
    from .. import __version__

    parser = argparse.ArgumentParser(
        prog=prog,
        description="Micro-CT scans of yarns to fibre-scale finite-element models (μm units).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        mod = _load(name)
        if mod is None:
            continue
        p = sub.add_parser(name, help=mod.HELP, description=getattr(mod, "DESCRIPTION", mod.HELP))
        mod.add_args(p)
        p.set_defaults(_run=mod.run)
    return parser


def run_parser(parser: argparse.ArgumentParser, argv: list[str] | None) -> int:
    """Parse ``argv``, run the chosen subcommand and map bad input to exit status 2."""
    args = parser.parse_args(argv)
    # idle OpenMP threads sleep instead of spinning: with another process on the machine a
    # spinning thread takes a core from the serial parts (contact kernels on a 3 mm yarn with
    # one core busy: 105 ms per step, 82 ms passive, 77 ms serial; both cores free: equal).
    # Read when numba first starts its threads, i.e. after this; a user's setting wins.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    logging.basicConfig(
        level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "_run", None):
        parser.print_help()
        return 1
    try:
        return int(args._run(args) or 0)
    except InputError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        print(f"{parser.prog}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ct2fibre`` console script."""
    return run_parser(build_parser(), argv)
