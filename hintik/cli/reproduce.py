"""``hintik reproduce``: the paper's scenarios, with figures (:mod:`hintik.reproduce`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hintik.extras import require

__all__ = ["add_parser"]


def _cmd_reproduce(a: argparse.Namespace) -> int:
    require("plot", "hintik reproduce", ["matplotlib"])  # its figures, before any run
    from hintik.reproduce import reproduce

    summary = reproduce(Path(a.out), quick=a.quick, progress=sys.stderr.isatty(), table=not a.json)
    print(json.dumps(summary) if a.json else f"wrote {a.out}/summary.json and figures")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``reproduce`` to the ``hintik`` subcommands."""
    q = sub.add_parser("reproduce", help="the paper's scenarios, with figures")
    q.add_argument("--out", required=True, help="output folder")
    q.add_argument("--quick", action="store_true", help="a faster, smaller example 3.2")
    q.add_argument("--json", action="store_true",
                   help="print summary.json as one JSON line (no table)")
    q.set_defaults(func=_cmd_reproduce)
