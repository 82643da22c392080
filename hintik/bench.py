"""``hintik bench``: the wall time of the batched control loop.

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

import argparse
import inspect
import json
import math
import os
import platform
import resource
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from hintik.errors import ConfigError

__all__ = ["BenchResult", "bench", "controller_for", "machine_info", "add_commands"]

_DTYPES = {"float64": torch.float64, "float32": torch.float32}


@dataclass(frozen=True)
class BenchResult:
    """One timed rollout.

    Attributes:
        robot, space, controller, hint, device, dtype: what ran.
        batch: episodes B; steps: control steps run (<= steps_requested: the loop stops
            once every episode has ended).
        step_ms_median, step_ms_p90: [ms] wall time of one batched control step.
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


def machine_info(device: str | torch.device = "cpu") -> dict[str, Any]:
    """CPU model, cores, torch version and threads, the load (and the GPU's name on CUDA)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    info: dict[str, Any] = {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "python": platform.python_version(),
    }
    if hasattr(os, "getloadavg"):  # other work on the machine skews every timing
        info["load_avg_1m"] = round(os.getloadavg()[0], 2)
    dev = torch.device(device)
    if dev.type == "cuda" and torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(dev)
    return info


def controller_for(arm: Any, name: str, **options: Any) -> Any:
    """A registered controller, given ``arm``'s structure where it asks for it (``use_arm``)."""
    from hintik.controllers import make_controller

    ctrl = make_controller(name, **options)
    use_arm = getattr(ctrl, "use_arm", None)
    if use_arm is not None:
        use_arm(arm)
    return ctrl


def _sync(dev: torch.device) -> None:
    if dev.type == "cuda":
        torch.cuda.synchronize(dev)


def _rss_mb() -> float:
    # ru_maxrss is in KiB on Linux, bytes on macOS
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024.0 * 1024.0) if platform.system() == "Darwin" else r / 1024.0


def _check_device(device: str) -> torch.device:
    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError):
        raise ConfigError(f"--device {device!r}: not a torch device (cpu, cuda, cuda:0)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {device!r}: no CUDA device is available here")
    if dev.type not in ("cpu", "cuda"):
        raise ConfigError(f"--device {device!r}: hintik runs on cpu or cuda")
    return dev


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
    from dataclasses import replace

    from hintik.loop import RunConfig, simulate

    if batch < 1:
        raise ConfigError(f"--batch must be >= 1, got {batch}")
    if steps < 1:
        raise ConfigError(f"--steps must be >= 1, got {steps}")
    dev = _check_device(str(device))
    cfg = replace(config or RunConfig(), max_steps=steps)
    ctrl = controller_for(arm, cfg.controller, **cfg.controller_options)

    # the reference: one pytorch-kinematics Jacobian at the same batch
    th = torch.as_tensor(np.asarray(theta0, dtype=np.float64), dtype=dtype, device=dev)
    th = th.reshape(1, -1).expand(batch, -1).contiguous()
    arm.jacobian(th)  # warm-up (chain built and moved)
    jt = []
    for _ in range(max(1, jacobian_calls)):
        _sync(dev)
        t0 = time.perf_counter()
        arm.jacobian(th)
        _sync(dev)
        jt.append(time.perf_counter() - t0)

    if dev.type == "cuda":
        torch.cuda.reset_peak_memory_stats(dev)
        mem0 = torch.cuda.max_memory_allocated(dev) / 2**20
    else:
        mem0 = _rss_mb()
    stamps: list[float] = []

    def on_step(_k: int) -> None:
        _sync(dev)
        stamps.append(time.perf_counter())

    kwargs: dict[str, Any] = {}
    has_hook = "on_step" in inspect.signature(simulate).parameters
    if has_hook:
        kwargs["on_step"] = on_step
    t0 = time.perf_counter()
    r = simulate(
        arm, space, theta0, cfg, batch=batch, controller=ctrl, device=dev, dtype=dtype, **kwargs
    )
    _sync(dev)
    total = time.perf_counter() - t0
    if dev.type == "cuda":
        mem1 = torch.cuda.max_memory_allocated(dev) / 2**20
    else:
        mem1 = _rss_mb()

    run = int(r.theta.shape[1] - 1)
    if has_hook and len(stamps) >= 2:
        dt = np.diff(np.asarray(stamps))
        timing = "per_step"
        loop_s = float(dt.sum())
        med, p90 = float(np.median(dt)), float(np.percentile(dt, 90))
        # the timed steps are 1 .. len(dt); an episode runs in steps 0 .. ended - 1
        busy = np.clip(r.ended - 1, 0, len(dt)).sum()
        eps = float(busy) / loop_s if loop_s > 0 else math.inf
    else:
        timing = "total"
        loop_s = total
        med = p90 = total / max(1, run)
        eps = batch * max(1, run) / total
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
        steps=run,
        steps_requested=steps,
        step_ms_median=1e3 * med,
        step_ms_p90=1e3 * p90,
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


def _cmd_bench(a: argparse.Namespace) -> int:
    from hintik.arm import Arm
    from hintik.cli import _theta0
    from hintik.loop import RunConfig
    from hintik.planner import PlannerConfig
    from hintik.space import Space

    if a.threads is not None:
        if a.threads < 1:
            raise ConfigError(f"--threads must be >= 1, got {a.threads}")
        torch.set_num_threads(a.threads)
    if a.dtype not in _DTYPES:
        raise ConfigError(f"--dtype {a.dtype!r}: choose one of {', '.join(_DTYPES)}")
    _check_device(a.device)
    arm = Arm(a.robot)
    space = Space.load(a.space)
    th = np.radians(_theta0(a.theta0, arm.dof))
    cfg = RunConfig(
        controller=a.controller,
        hint=a.hint,
        seed=a.seed,
        planner=PlannerConfig(kind=a.planner),
        guard=not a.no_guard,
    )
    res = bench(
        arm, space, th, cfg, batch=a.batch, steps=a.steps, device=a.device, dtype=_DTYPES[a.dtype]
    )
    if a.json:
        print(json.dumps(res.to_dict()))
    else:
        m = res.machine
        print(
            f"{res.robot} in {res.space}, {res.controller} ({res.hint} hint), B = {res.batch}, "
            f"{res.steps} steps on {res.device} ({res.dtype}): "
            f"{res.step_ms_median:.2f} ms per step (median), "
            f"{res.episode_steps_per_s:.0f} episode-steps/s, "
            f"{res.nn_iters_median:g} iterations per step, "
            f"Jacobian call {res.jacobian_ms_median:.3f} ms; "
            f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}, {m['threads']} threads"
        )
    return 0


def add_commands(sub: Any) -> None:
    """Add ``bench`` to the ``hintik`` command line's subparsers."""
    p = sub.add_parser("bench", help="time the batched control loop")
    p.add_argument("robot", help="a bundled robot's name (planar3, ...) or a URDF file")
    p.add_argument("space", help="a bundled space's name or a space JSON file")
    p.add_argument("--theta0", required=True, help="start pose, degrees: DEG,DEG,...")
    p.add_argument("--controller", default="hint-nn")
    p.add_argument("--hint", default="path", help="hint generator")
    p.add_argument("--planner", default="centered", help="centered (default) or bisector")
    p.add_argument("--no-guard", action="store_true", help="run without the loop's guard")
    p.add_argument("--batch", type=int, default=1, help="episodes B in the batch")
    p.add_argument("--steps", type=int, default=100, help="control steps at most")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.add_argument("--dtype", default="float64", help="float64 (default) or float32")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    p.set_defaults(func=_cmd_bench)
