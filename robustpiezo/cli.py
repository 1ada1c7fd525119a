"""Command line: ``robustpiezo [--version] COMMAND ...``.

Each subcommand lives in the module that owns its job; that module provides
``add_arguments(parser)`` and ``run(args) -> int``. Bad input exits with status 2 and a
one-line message, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence
from typing import NoReturn

from . import __version__

__all__ = ["COMMANDS", "add_arguments", "main", "run"]

# name -> (module, help)
COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("robustpiezo.cli", "a short tour of the interval kernel"),
    "paper": ("robustpiezo.reproduce", "reproduce the paper's Fig. 3, Fig. 4 and Sec. 4.2 simulation"),
    "observer": ("robustpiezo.observer_error", "guaranteed observer error under tolerances: table, T*, envelope"),
    "design": ("robustpiezo.design", "robust design by set inversion: the designs meeting a spec for all tolerances"),
    "dynamics": ("robustpiezo.dynamics", "guaranteed step-response tube and Bode envelope of the first mode"),
    "verify": ("robustpiezo.results", "re-check a JSON result from scratch: content hash and every claim"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``robustpiezo demo`` (none)."""


def run(args: argparse.Namespace) -> int:
    """``robustpiezo demo``: the dependency problem and exact decimal input, printed."""
    import numpy as np

    from .formatting import format_lower, interval_text
    from .intervals import Interval, interval

    x = Interval(-1.0, 2.0)

    def show(v: Interval) -> str:  # each end rounded outward (repr of the floats may round inward)
        return interval_text(v.lo, v.hi)

    print("robustpiezo", __version__, "interval kernel")
    print(f"  x            = {show(x)}")
    print(f"  x*x          = {show(x * x)}   (naive: x appears twice)")
    print(f"  x**2         = {show(x**2)}   (sqr: tight)")
    print(f"  1/x          = {show(1 / x)}   (hull, IEEE 1788)")
    print(f"  '320e-12'    = {show(interval('320e-12'))}   (320e-12 is not a binary float)")
    print(f"  sqrt([2, 3]) = {show(np.sqrt(Interval(2.0, 3.0)))}")
    batch = Interval(np.linspace(1, 2, 5), np.linspace(1, 2, 5) + 0.25)
    lows = ", ".join(format_lower(v, digits=9, trim=True) for v in np.exp(batch).lo)
    print(f"  exp of a batch of 5 intervals: lo >= [{lows}] (rounded down)")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (``prog: error: message``, exit 2), no usage block."""

    def error(self, message: str) -> NoReturn:
        one_line = " ".join(message.split())
        self.exit(2, f"{self.prog}: error: {one_line} (see {self.prog} --help)\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="robustpiezo",
        description="Interval and robust analysis of piezoelectric actuators with a collocated sensor.",
    )
    parser.add_argument("--version", action="version", version=f"robustpiezo {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        importlib.import_module(module).add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``robustpiezo`` script; returns the exit status."""
    if sys.stderr is None:
        # started with stderr closed (2>&-): Python sets sys.stderr to None, and print(...,
        # file=None) writes to stdout, so messages and progress lines would land in a JSON
        # written there; they go nowhere instead (the exit status still says what happened)
        sys.stderr = open(os.devnull, "w")
    try:
        parser = _parser()  # imports every command's module
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        print("robustpiezo: interrupted", file=sys.stderr)
        return 130
    if args.command is None:
        parser.print_help()
        return 2
    from .errors import RobustPiezoError

    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except KeyboardInterrupt:
        # Ctrl-C: every command writes its files in one transaction at its end, so an
        # interrupt leaves the previous files; 130 = 128 + SIGINT, as a shell reports it
        print(f"robustpiezo {args.command}: interrupted; no output written", file=sys.stderr)
        return 130
    except (RobustPiezoError, ValueError, KeyError, TypeError, OSError, OverflowError, MemoryError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        if isinstance(exc, MemoryError):
            msg = f"out of memory: {msg or 'the problem is too large'}"
        one_line = " ".join(str(msg).split())
        print(f"robustpiezo {args.command}: error: {one_line}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
