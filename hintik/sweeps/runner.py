"""Running one batch (:func:`run_batch`): one batched :func:`hintik.sim.loop.simulate` call
-> one row of parameters and metrics per episode."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hintik.robot.arm import Arm
from hintik.sim.loop import simulate
from hintik.sim.world import world_of
from hintik.sweeps.batches import BatchSpec, _run_config
from hintik.sweeps.cache import _Cache
from hintik.sweeps.expansion import EpisodeSpec

__all__ = ["BatchResult", "run_batch", "INVALID_START"]

#: status of an episode whose start pose already touches its space (not simulated)
INVALID_START = "invalid_start"

#: the metrics columns of a row, with their types (after the parameters)
_METRICS: tuple[tuple[str, str], ...] = (
    ("status", "string"),
    ("reason", "string"),
    ("collided", "bool"),
    ("min_clearance_m", "float"),
    ("tracking_max_m", "float"),
    ("tracking_rms_m", "float"),
    ("depth_m", "float"),
    ("max_joint_step_deg", "float"),
    ("psi_ratio_max", "floats"),
    ("steps", "int"),
    ("nn_iters_median", "float"),
    ("psi_e_deg", "float"),
    ("space_name", "string"),
    ("batch_size", "int"),
    ("batch_wall_s", "float"),
    ("ms_per_step", "float"),
)


@dataclass
class BatchResult:
    """One batch's rows (one per episode, in the batch's order) and, if kept, its rollout."""

    rows: list[dict[str, Any]]
    rollout: Any = None
    wall_s: float = 0.0


@contextlib.contextmanager
def _threads(n: int | None) -> Iterator[None]:
    if n is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _row(e: EpisodeSpec, metrics: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"episode_id": e.episode_id, "index": e.index, "group_id": e.group_id}
    row.update(e.params)
    row.update(metrics)
    return row


def run_batch(
    batch: BatchSpec,
    *,
    device: str = "cpu",
    threads: int | None = None,
    keep_rollout: bool = False,
    on_step: Callable[[int], None] | None = None,
    cache: _Cache | None = None,
) -> BatchResult:
    """Run one batch as one :func:`hintik.sim.loop.simulate` call.

    Episodes whose start pose already touches their space are not simulated: their
    row has status ``invalid_start``.

    Args:
        batch: the batch.
        device: torch device of the rollout.
        threads: torch threads while it runs (``None``: leave as is).
        keep_rollout: return the :class:`hintik.sim.loop.Rollout` (tests).
        on_step: called after every control step with the step index.
    """
    t0 = time.perf_counter()
    with _threads(threads):
        arm = cache.arm(batch.robot) if cache is not None else Arm(batch.robot_source)
        B = batch.size
        theta0 = np.radians(np.array([e.params["theta0_deg"] for e in batch.episodes]))
        keep = _valid_starts(arm, batch, theta0)
        rows: list[dict[str, Any] | None] = [None] * B
        rollout = None
        if keep:
            rollout = _simulate(arm, batch, theta0, keep, device, on_step)
            for i, b in enumerate(keep):
                rows[b] = _row(batch.episodes[b], _metrics(rollout, i, len(keep)))
        for b in range(B):
            if rows[b] is None:
                rows[b] = _row(batch.episodes[b], _invalid_metrics(batch.spaces[b].name))
    return BatchResult(
        rows=[r for r in rows if r is not None],
        rollout=rollout if keep_rollout else None,
        wall_s=time.perf_counter() - t0,
    )


def _valid_starts(arm: Any, batch: BatchSpec, theta0: np.ndarray) -> list[int]:
    """The batch's episodes whose start pose is clear of their space."""
    world = world_of(list(batch.spaces), torch.float64, "cpu", planar_arm=arm.is_planar)
    kin = arm.kinematics(torch.as_tensor(theta0, dtype=torch.float64))
    ok = (world.clearance(kin.points) > 0).numpy()
    return [b for b in range(batch.size) if ok[b]]


def _simulate(
    arm: Any,
    batch: BatchSpec,
    theta0: np.ndarray,
    keep: Sequence[int],
    device: str,
    on_step: Callable[[int], None] | None,
) -> Any:
    """One rollout of the episodes ``keep`` of the batch."""
    eps = [batch.episodes[b] for b in keep]
    cfg = _run_config(eps[0].params, [e.params for e in eps], "batch")
    return simulate(
        arm,
        [batch.spaces[b] for b in keep],
        theta0[keep],
        cfg,
        batch=len(keep),
        seeds=[int(e.params["seed"]) for e in eps],
        device=device,
        on_step=on_step,
    )


def _metrics(rollout: Any, i: int, size: int) -> dict[str, Any]:
    """The metrics columns of episode ``i`` of a rollout of ``size`` episodes."""
    s = rollout.episode(i).summary()
    m = {k: s[k] for k, _ in _METRICS if k in s}
    m.update(
        space_name=s["space"],
        batch_size=size,
        batch_wall_s=rollout.wall_s,
        ms_per_step=1e3 * rollout.wall_s / max(1, rollout.theta.shape[1] - 1),
    )
    return m


def _invalid_metrics(space_name: str) -> dict[str, Any]:
    """The metrics columns of an episode not simulated (its start touches its space)."""
    m: dict[str, Any] = {k: None for k, _ in _METRICS}
    m.update(status=INVALID_START, reason="", steps=0, batch_size=0, space_name=space_name)
    return m
