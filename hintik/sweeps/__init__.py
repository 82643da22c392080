"""Parameter sweeps: a TOML grid -> grouped batched rollouts -> ``results.parquet``.

A sweep file (``docs/sweeps.md`` is the reference) names parameters of an episode
(the robot, its start pose, the space or the tube builder's parameters, the
controller, hint, network, run, sensor and planner settings, the seed) in four
tables::

    [sweep]   how to run it: name, batch_size, threads, samples, sample_seed
    [fixed]   values every episode shares
    [grid]    a list of values per parameter: every combination is an episode
    [random]  a distribution per parameter, drawn ``samples`` times per grid point

Every episode gets an ``episode_id``: a hash of its full, normalised parameter
set (defaults filled in, settings that do not apply blanked), so the same file
gives the same ids and a resumed sweep knows what is done. Episodes that share
everything but their space, start pose, seed, eta and alpha form a *group* and run
as one batched :func:`hintik.sim.loop.simulate` call (split into batches of at most
``batch_size``); a finished episode stays in its batch, masked, while the rest go
on. Each finished batch is written at once as ``DIR/chunks/part-XXXX.parquet``
(temp file, fsync, ``os.replace``), and ``DIR/results.parquet`` is consolidated
from the chunks at the end, atomically too: a sweep killed at any moment and rerun
with ``resume=True`` runs only the episodes that no chunk holds.

The pieces are importable for tests: :func:`load_sweep` (file -> :class:`SweepSpec`),
:func:`expand` (-> :class:`EpisodeSpec` list), :func:`plan` (-> :class:`BatchSpec`
list), :func:`run_batch` (one batched rollout -> rows), :func:`report`.

The modules, in the order a sweep uses them: ``params`` (the :class:`Param` table),
``spec`` (the sweep file), ``cache`` (arms and spaces built once), ``expansion``
(episodes and their ids), ``batches`` (grouping, a batch's RunConfig), ``runner``
(one batch -> rows), ``store`` (the parquet chunks, resume, ``results.parquet``),
``progress`` (the bar or log lines), ``ray_backend``, ``driver`` (:func:`sweep`),
``reporting`` (:func:`report`) with ``report_data`` (levels, statistics, the split by
controller), ``intervals`` (95 % confidence intervals) and ``report_figures``.
"""

from __future__ import annotations

# the names in __all__, and (``x as x``) those the single module this package was also
# had: _Cache (benchmarks/batch_speedup.py), the folder's file names, the per-episode keys
from hintik.sweeps.batches import BatchSpec, plan
from hintik.sweeps.cache import _Cache as _Cache
from hintik.sweeps.driver import SweepResult, sweep
from hintik.sweeps.expansion import EpisodeSpec, expand
from hintik.sweeps.params import PARAMS, Param
from hintik.sweeps.params import PER_EPISODE as PER_EPISODE
from hintik.sweeps.reporting import REPORT_DIR as REPORT_DIR
from hintik.sweeps.reporting import ReportResult, report
from hintik.sweeps.runner import INVALID_START as INVALID_START
from hintik.sweeps.runner import BatchResult, run_batch
from hintik.sweeps.spec import SweepSpec, load_sweep, parse_sweep
from hintik.sweeps.store import CHUNKS as CHUNKS
from hintik.sweeps.store import MANIFEST as MANIFEST
from hintik.sweeps.store import RESULTS as RESULTS
from hintik.sweeps.store import read_results

__all__ = [
    "PARAMS",
    "Param",
    "SweepSpec",
    "EpisodeSpec",
    "BatchSpec",
    "BatchResult",
    "SweepResult",
    "ReportResult",
    "load_sweep",
    "parse_sweep",
    "expand",
    "plan",
    "run_batch",
    "sweep",
    "read_results",
    "report",
]
