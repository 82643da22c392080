"""``hintik list``: the bundled robots and spaces, the controllers and hint generators."""

from __future__ import annotations

import argparse
import json

from hintik.arm import bundled_robots
from hintik.controllers import CONTROLLERS
from hintik.hints import HINTS, make_hint
from hintik.space import bundled_spaces

__all__ = ["add_parser"]


def _cmd_list(a: argparse.Namespace) -> int:
    make_hint("path")  # registers the fuzzy generators
    info = {
        "robots": bundled_robots(),
        "spaces": bundled_spaces(),
        "controllers": sorted(CONTROLLERS),
        "hints": sorted(HINTS),
    }
    if a.json:
        print(json.dumps(info))
    else:
        for k, v in info.items():
            print(f"{k}: {', '.join(v)}")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``list`` to the ``hintik`` subcommands."""
    ls = sub.add_parser("list", help="bundled robots and spaces, controllers, hints")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=_cmd_list)
