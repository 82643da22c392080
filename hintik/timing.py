"""The wall time of the batched control loop (``hintik bench``, ``benchmarks/``).

One :func:`simulate` of ``batch`` episodes for at most ``steps`` control steps,
timed per step through its ``on_step`` hook. The step time is the median of the
intervals between consecutive steps, so the set-up and the first step (warm-up,
lazy initialisation) are left out; throughput is ``batch * intervals / time``.
Throughput counts the episode-steps of running episodes only (an episode that has
ended no longer counts, and the loop cuts finished rows out of the batch). The
episodes of one bench share their tube and start, so they usually run in lockstep
and every timed step counts B.

Speed is measured here and in ``benchmarks/``, never asserted in the tests.
"""

from __future__ import annotations

import math
import platform
import resource
import time
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import torch

from hintik.errors import ConfigError
from hintik.machine import check_device, machine_info
from hintik.robot.controllers import make_controller
from hintik.sim.loop import Rollout, RunConfig, simulate

__all__ = ["BenchResult", "bench", "controller_for", "machine_info", "DTYPES"]

#: ``--dtype`` names -> torch dtypes
DTYPES = {"float64": torch.float64, "float32": torch.float32}


@dataclass(frozen=True)
class BenchResult:
    """One timed rollout.

    Attributes:
        robot, space, controller, hint, device, dtype: what ran.
        batch: episodes B; steps: control steps run (<= steps_requested: the loop stops
            once every episode has ended).
        step_ms_median, step_ms_p90: [ms] wall time of one batched control step.
        robot_step_ms_median: [ms] the robot side's cycle alone (:class:`hintik.OnlineIK`:
            planning, hint, controller, guard; not the simulator's ray casting and
            evaluation), median over the same steps.
        episode_steps_per_s: episode-steps of running episodes in the timed steps / their
            wall time (B x timed steps while no episode has ended).
        loop_s: [s] the timed steps' wall time; total_s: [s] the whole ``simulate`` call.
        nn_iters_median: median online iterations per step over running episodes
            (0 for closed-form controllers).
        jacobian_ms_median: [ms] one ``Arm.jacobian`` call (pytorch-kinematics FK and
            ``jacobian_tensor``) at the same batch, dtype and device, the reference cost.
        peak_mem_mb: [MiB] peak resident memory of the process (CPU) or peak allocated
            device memory (CUDA); peak_mem_delta_mb: its growth during the run.
        timing: ``"per_step"`` (the ``on_step`` hook) or ``"total"`` (no hook: total / steps).
        machine: :func:`machine_info`.
    """

    robot: str
    space: str
    controller: str
    hint: str
    device: str
    dtype: str
    batch: int
    steps: int
    steps_requested: int
    step_ms_median: float
    step_ms_p90: float
    robot_step_ms_median: float
    episode_steps_per_s: float
    loop_s: float
    total_s: float
    nn_iters_median: float
    jacobian_ms_median: float
    peak_mem_mb: float
    peak_mem_delta_mb: float
    timing: str
    machine: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def controller_for(arm: Any, name: str, **options: Any) -> Any:
    """A registered controller, given ``arm``'s structure where it asks for it (``use_arm``)."""
    ctrl = make_controller(name, **options)
    ctrl.use_arm(arm)
    return ctrl


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def _rss_mb() -> float:
    # ru_maxrss is in KiB on Linux, bytes on macOS
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024.0 * 1024.0) if platform.system() == "Darwin" else r / 1024.0


def _mem_mb(dev: torch.device) -> float:
    """[MiB] peak allocated device memory (CUDA) or peak resident memory (CPU)."""
    if dev.type == "cuda":
        return torch.cuda.max_memory_allocated(dev) / 2**20
    return _rss_mb()


def _jacobian_times(
    arm: Any, theta0: Any, batch: int, dev: torch.device, dtype: torch.dtype, calls: int
) -> list[float]:
    """[s] wall times of ``calls`` pytorch-kinematics Jacobians at the batch (after a warm-up)."""
    th = torch.as_tensor(np.asarray(theta0, dtype=np.float64), dtype=dtype, device=dev)
    th = th.reshape(1, -1).expand(batch, -1).contiguous()
    arm.jacobian(th)  # warm-up (chain built and moved)
    jt = []
    for _ in range(max(1, calls)):
        _sync(dev)
        t0 = time.perf_counter()
        arm.jacobian(th)
        _sync(dev)
        jt.append(time.perf_counter() - t0)
    return jt


def _step_times(
    stamps: list[float], r: Rollout, total: float, batch: int
) -> tuple[str, float, float, float, float]:
    """(timing, loop_s, median and p90 step [s], episode-steps/s) from the step stamps."""
    run = int(r.theta.shape[1] - 1)
    if len(stamps) >= 2:
        dt = np.diff(np.asarray(stamps))
        loop_s = float(dt.sum())
        # the timed steps are 1 .. len(dt); an episode runs in steps 0 .. ended - 1
        busy = np.clip(r.ended - 1, 0, len(dt)).sum()
        eps = float(busy) / loop_s if loop_s > 0 else math.inf
        return "per_step", loop_s, float(np.median(dt)), float(np.percentile(dt, 90)), eps
    step = total / max(1, run)
    return "total", total, step, step, batch * max(1, run) / total


def bench(
    arm: Any,
    space: Any,
    theta0: Any,
    config: Any = None,
    *,
    batch: int = 1,
    steps: int = 100,
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float64,
    jacobian_calls: int = 30,
) -> BenchResult:
    """Time one batched rollout.

    Args:
        arm: the :class:`hintik.Arm`; space: one :class:`hintik.Space` shared by the batch.
        theta0: ``(n,)`` [rad] start pose, shared.
        config: a :class:`hintik.RunConfig` (its ``max_steps`` is replaced by ``steps``).
        batch: B; steps: control steps at most.
        jacobian_calls: repetitions of the reference Jacobian call.
    """
    if batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {batch}")
    if steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {steps}")
    dev = check_device(str(device), types=("cpu", "cuda"))
    cfg = replace(config or RunConfig(), max_steps=steps)
    ctrl = controller_for(arm, cfg.controller, **cfg.controller_options)
    # the reference: one pytorch-kinematics Jacobian at the same batch
    jt = _jacobian_times(arm, theta0, batch, dev, dtype, jacobian_calls)

    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)
    mem0 = _mem_mb(dev)
    stamps: list[float] = []

    def on_step(_k: int) -> None:
        _sync(dev)
        stamps.append(time.perf_counter())

    t0 = time.perf_counter()
    r = simulate(arm, space, theta0, cfg, batch=batch, controller=ctrl, device=dev, dtype=dtype,
                 on_step=on_step)
    _sync(dev)
    total = time.perf_counter() - t0
    mem1 = _mem_mb(dev)

    timing, loop_s, med, p90, eps = _step_times(stamps, r, total, batch)
    iters = [r.iters[b, 1 : int(r.length[b]) + 1] for b in range(r.batch)]
    flat = np.concatenate(iters) if iters else np.zeros(0)
    return BenchResult(
        robot=arm.name,
        space=r.spaces[0].name,
        controller=cfg.controller,
        hint=cfg.hint if ctrl.uses_hint else "none",
        device=str(dev),
        dtype=str(dtype).replace("torch.", ""),
        batch=batch,
        steps=int(r.theta.shape[1] - 1),
        steps_requested=steps,
        step_ms_median=1e3 * med,
        step_ms_p90=1e3 * p90,
        robot_step_ms_median=1e3 * float(np.median(r.robot_step_s[1:]))
        if r.robot_step_s.size > 1 else math.nan,
        episode_steps_per_s=float(eps),
        loop_s=loop_s,
        total_s=total,
        nn_iters_median=float(np.median(flat)) if flat.size else 0.0,
        jacobian_ms_median=1e3 * float(np.median(jt)),
        peak_mem_mb=float(mem1),
        peak_mem_delta_mb=float(max(0.0, mem1 - mem0)),
        timing=timing,
        machine=machine_info(dev),
    )
