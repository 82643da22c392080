"""The sweep driver (:func:`sweep`): expand, skip what a resumed folder holds, plan the
batches, run them locally or on Ray, write each chunk, consolidate the results."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hintik import __version__
from hintik.errors import ConfigError
from hintik.extras import require
from hintik.sweeps.batches import BatchSpec, plan
from hintik.sweeps.cache import _Cache
from hintik.sweeps.expansion import EpisodeSpec, expand
from hintik.sweeps.progress import _Progress
from hintik.sweeps.ray_backend import _ray, _run_ray
from hintik.sweeps.runner import run_batch
from hintik.sweeps.spec import SweepSpec, load_sweep, parse_sweep
from hintik.sweeps.store import _consolidate, _done_ids, _Store

__all__ = ["SweepResult", "sweep"]


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did.

    Attributes:
        out: the output folder (None for a dry run without one).
        results: ``out/results.parquet`` (None for a dry run).
        total: episodes in the sweep (duplicates once).
        ran: episodes run (or, for a dry run, that would run).
        skipped: episodes already in the folder's chunks (resume).
        groups, batches: of the episodes run.
        duplicates: grid points whose normalised parameters repeat an earlier one.
        wall_s: [s].
        dry_run: nothing was run.
    """

    out: Path | None
    results: Path | None
    total: int
    ran: int
    skipped: int
    groups: int
    batches: int
    duplicates: int
    wall_s: float
    dry_run: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["out"] = str(self.out) if self.out else None
        d["results"] = str(self.results) if self.results else None
        d["episodes"] = self.ran
        return d


def _grid_points(spec: SweepSpec) -> int:
    return math.prod(len(v) for v in spec.grid.values()) * max(spec.samples, 1)


def sweep(
    config: str | Path | SweepSpec | Mapping[str, Any],
    out: str | Path | None = None,
    *,
    resume: bool = False,
    dry_run: bool = False,
    backend: str = "local",
    address: str | None = None,
    device: str = "cpu",
    batch_size: int | None = None,
    progress: bool | None = None,
) -> SweepResult:
    """Run a parameter sweep.

    Args:
        config: a sweep file (TOML), its decoded dict, or a :class:`SweepSpec`.
        out: the output folder: ``results.parquet``, ``chunks/``, ``sweep.json``.
        resume: continue a sweep in ``out``: run only the episodes no chunk holds.
        dry_run: count, group and validate only; ``ran`` is what would run.
        backend: ``local`` (this process) or ``ray`` (Ray tasks, one per batch).
        address: the Ray cluster to join (``ray start --head`` prints it; ``auto``);
            default: an already initialised Ray, else a local one on this machine's CPUs.
        device: torch device of the rollouts.
        batch_size: overrides the file's ``batch_size``.
        progress: ``True``: a progress bar on stderr when it is a terminal, else a log
            line every 10 s and one at the end (redirected to a file, in a notebook);
            ``False``: nothing; ``None`` (default): a bar on a terminal, nothing otherwise.

    Raises:
        ConfigError: a bad sweep description; OutputError: ``out`` cannot be written.
    """
    t0 = time.perf_counter()
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend {backend!r}; choose one of: local, ray")
    # before any work: the modules this backend needs ([sweep], or [ray])
    require("ray" if backend == "ray" else "sweep",
            "a sweep with the Ray backend" if backend == "ray" else "a sweep")
    spec = _spec(config)
    if batch_size is not None and batch_size < 1:
        raise ConfigError(f"batch_size must be >= 1, got {batch_size}")
    cache = _Cache(spec.base_dir)
    episodes = expand(spec, cache=cache)
    dup = _grid_points(spec) - len(episodes)
    if out is None and not dry_run:
        raise ConfigError("an output folder (--out) is needed to run a sweep")
    store = _Store(Path(out)) if out is not None else None
    done: set[str] = set()
    if store is not None and resume and store.chunks.is_dir():
        done = _done_ids(store)
    todo = [e for e in episodes if e.episode_id not in done]
    skipped = len(episodes) - len(todo)
    batches = plan(spec, todo, cache=cache, batch_size=batch_size)
    groups = len({b.group_id for b in batches})
    if dry_run:
        return SweepResult(store.out if store else None, None, len(episodes), len(todo),
                           skipped, groups, len(batches), dup, time.perf_counter() - t0, True)
    assert store is not None
    if backend == "ray":
        _ray(address)  # before anything is written
    store.open(resume)
    try:
        store.write_manifest(_manifest(spec, episodes, batch_size))
        bar = _Progress(batches, progress)
        try:
            _run_batches(batches, store, bar, cache, spec=spec, backend=backend,
                         address=address, device=device)
        finally:
            bar.close()
        results = _consolidate(store, episodes)
    finally:
        store.close()
    return SweepResult(store.out, results, len(episodes), len(todo), skipped, groups,
                       len(batches), dup, time.perf_counter() - t0)


def _spec(config: str | Path | SweepSpec | Mapping[str, Any]) -> SweepSpec:
    """A sweep file, its decoded dict or a spec -> the spec."""
    if isinstance(config, SweepSpec):
        return config
    if isinstance(config, Mapping):
        return parse_sweep(config)
    return load_sweep(config)


def _manifest(
    spec: SweepSpec, episodes: Sequence[EpisodeSpec], batch_size: int | None
) -> dict[str, Any]:
    """``sweep.json``: what the sweep is (the report reads its name and swept parameters)."""
    return {
        "name": spec.name,
        "source": spec.source,
        "episodes": len(episodes),
        "swept": spec.swept,
        "grid": {k: list(v) for k, v in spec.grid.items()},
        "random": {k: [d, list(a)] for k, (d, a) in spec.random.items()},
        "fixed": dict(spec.fixed),
        "batch_size": batch_size or spec.batch_size,
        "hintik_version": __version__,
    }


def _run_batches(
    batches: Sequence[BatchSpec],
    store: _Store,
    bar: _Progress,
    cache: _Cache,
    *,
    spec: SweepSpec,
    backend: str,
    address: str | None,
    device: str,
) -> None:
    """Run every batch on the backend, writing each batch's chunk as it finishes."""
    if backend == "local":
        for b in batches:
            on_step, finish = bar.stepper(b)
            res = run_batch(b, device=device, threads=spec.threads, on_step=on_step,
                            cache=cache)
            store.write_chunk(res.rows)
            finish()
    else:
        _run_ray(batches, store, bar, address=address, device=device, threads=spec.threads)
