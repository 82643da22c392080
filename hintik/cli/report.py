"""``hintik sweep-report``: plots and a Markdown table of a sweep's results."""

from __future__ import annotations

import argparse
import json

from hintik.errors import ConfigError
from hintik.extras import require

__all__ = ["add_parser"]


def _heatmaps(specs: list[str] | None) -> list[tuple[str, str]]:
    """``--heatmap P,P`` (repeated) -> parameter pairs."""
    heat = []
    for h in specs or []:
        parts = [p.strip() for p in h.split(",")]
        if len(parts) != 2 or not all(parts):
            raise ConfigError(f"--heatmap {h!r}: expected two parameters, PARAM,PARAM")
        heat.append((parts[0], parts[1]))
    return heat


def _cmd_report(a: argparse.Namespace) -> int:
    require("sweep", "hintik sweep-report", ["pyarrow"])  # the figures need [plot] (optional)
    heat = _heatmaps(a.heatmap)
    from hintik.sweeps import report

    params = [p.strip() for p in a.params.split(",")] if a.params else None
    r = report(a.dir, params=params, heatmaps=heat or None, dest=a.dest)
    if a.json:
        print(json.dumps({"markdown": str(r.markdown), "figures": [str(f) for f in r.figures]}))
    else:
        print(f"wrote {r.markdown} and {len(r.figures)} figures")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep-report`` to the ``hintik`` subcommands."""
    r = sub.add_parser(
        "sweep-report",
        help="plots and a Markdown table of a sweep's results",
        description="Collision rate and depth against each swept parameter, heatmaps for "
        "pairs, and DIR/report/report.md.",
    )
    r.add_argument("dir", help="the sweep's output folder")
    r.add_argument("--params", help="parameters to plot, P,P,... (default: the swept ones)")
    r.add_argument("--heatmap", action="append",
                   help="a heatmap for two parameters, P,P (repeatable; default: the first two)")
    r.add_argument("--dest", help="folder for the report (default: DIR/report)")
    r.add_argument("--json", action="store_true", help="print the report's files as one JSON line")
    r.set_defaults(func=_cmd_report)
