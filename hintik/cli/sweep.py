"""``hintik sweep``: run a sweep file's episodes in batches (:func:`hintik.sweeps.sweep`)."""

from __future__ import annotations

import argparse
import json

from hintik.cli.common import with_flags
from hintik.errors import ConfigError
from hintik.extras import require

__all__ = ["add_parser"]


def _cmd_sweep(a: argparse.Namespace) -> int:
    if a.backend == "ray":  # before any work: the extras this run needs
        require("ray", "hintik sweep --backend ray")
    else:
        require("sweep", "hintik sweep")
    if a.out is None and not a.dry_run:
        raise ConfigError("sweep: --out DIR is needed (except with --dry-run)")
    from hintik.sweeps import report, sweep

    r = with_flags(lambda: sweep(
        a.config,
        a.out,
        resume=a.resume,
        dry_run=a.dry_run,
        backend=a.backend,
        address=a.address,
        device=a.device,
        batch_size=a.batch_size,
        progress=not a.quiet,
    ), {"batch_size": "--batch-size"})
    rep = None
    if a.report and not a.dry_run:
        rep = report(a.out)
    if a.json:
        d = r.to_dict()
        if rep is not None:
            d["report"] = str(rep.markdown)
        print(json.dumps(d))
    elif a.dry_run:
        print(
            f"{r.ran} episodes would run ({r.total} in the sweep, {r.skipped} done, "
            f"{r.duplicates} duplicate grid points) in {r.batches} batches of "
            f"{r.groups} groups"
        )
    else:
        print(
            f"ran {r.ran} episodes ({r.skipped} were done) in {r.batches} batches of "
            f"{r.groups} groups, {r.wall_s:.1f} s; wrote {r.results}"
            + (f" and {rep.markdown}" if rep is not None else "")
        )
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` to the ``hintik`` subcommands."""
    s = sub.add_parser(
        "sweep",
        help="a parameter sweep: batched rollouts -> DIR/results.parquet",
        description="Run every episode of a sweep file (TOML; see docs/sweeps.md), "
        "one batched rollout per group, writing results as batches finish.",
    )
    s.add_argument("config", help="the sweep file (TOML)")
    s.add_argument("--out", help="output folder (results.parquet, chunks/, sweep.json)")
    s.add_argument("--resume", action="store_true",
                   help="finish a sweep in --out: run only the episodes it lacks")
    s.add_argument("--dry-run", action="store_true",
                   help="validate and count the episodes; run nothing")
    s.add_argument("--json", action="store_true", help="print the outcome as one JSON line")
    s.add_argument("--device", default="cpu", help="torch device of the rollouts")
    s.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: this process; ray: one Ray task per batch")
    s.add_argument("--address", default=None,
                   help="Ray cluster to join (host:port or 'auto'); default: a local Ray")
    s.add_argument("--batch-size", type=int, default=None,
                   help="episodes per rollout at most (overrides the file's batch_size)")
    s.add_argument("--quiet", action="store_true",
                   help="no progress on stderr (default: a bar on a terminal, else a log line "
                   "every 10 s)")
    s.add_argument("--report", action="store_true",
                   help="also write DIR/report/ (as hintik sweep-report)")
    s.set_defaults(func=_cmd_sweep)
