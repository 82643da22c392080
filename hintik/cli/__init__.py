"""The ``hintik`` command line: run, plot, reproduce, bench, sweep, sweep-report, list, show.

One module per command, each adding its subparser (``add_parser``); what they share
(the parser class, ``--theta0``, the error handling) is :mod:`hintik.cli.common`.
Bad input gets one line on stderr and exit status 2; an episode that ran exits
0 whatever its outcome (its status says how it ended).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from hintik import __version__
from hintik.cli import bench as _bench
from hintik.cli import list as _list
from hintik.cli import plot as _plot
from hintik.cli import report as _report
from hintik.cli import reproduce as _reproduce
from hintik.cli import run as _run
from hintik.cli import show as _show
from hintik.cli import sweep as _sweep
from hintik.cli.common import Parser, dispatch

__all__ = ["main"]

#: the commands, in the order ``hintik --help`` lists them
_COMMANDS = (_run, _plot, _reproduce, _bench, _sweep, _report, _list, _show)


def _parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="hintik",
        description="Online, sensor-guided, collision-free inverse kinematics of redundant arms.",
    )
    p.add_argument("--version", action="version", version=f"hintik {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for command in _COMMANDS:
        command.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hintik`` console script.

    Returns 0 when the command ran, 2 for bad input (one line on stderr), 1 for an
    internal error (a bug: two lines on stderr; ``HINTIK_DEBUG=1`` re-raises it
    with its traceback), 130 when interrupted.
    """
    return dispatch(_parser().parse_args(argv))
