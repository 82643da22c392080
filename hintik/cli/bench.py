"""``hintik bench``: time the batched control loop (the timing itself is :mod:`hintik.timing`)."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from hintik.cli.common import with_flags
from hintik.cli.run import add_episode_arguments, add_method_arguments, episode_inputs
from hintik.errors import ConfigError

if TYPE_CHECKING:  # the command's modules are imported when it runs: `hintik --help` is quick
    from hintik.timing import BenchResult

__all__ = ["add_parser"]


def _human(res: BenchResult) -> str:
    """The result on one line."""
    m = res.machine
    return (
        f"{res.robot} in {res.space}, {res.controller} ({res.hint} hint), B = {res.batch}, "
        f"{res.steps} steps on {res.device} ({res.dtype}): "
        f"{res.step_ms_median:.2f} ms per step (median; robot side "
        f"{res.robot_step_ms_median:.2f} ms), "
        f"{res.episode_steps_per_s:.0f} episode-steps/s, "
        f"{res.nn_iters_median:g} iterations per step, "
        f"Jacobian call {res.jacobian_ms_median:.3f} ms; "
        f"{m['cpu']}, {m['cores']} cores, torch {m['torch']}, {m['threads']} threads"
    )


def _cmd_bench(a: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from hintik.machine import check_device
    from hintik.robot.config import RunConfig, Safety
    from hintik.robot.planner import PlannerConfig
    from hintik.sim.sensor import SensorConfig
    from hintik.timing import DTYPES, bench

    if a.threads is not None:
        if a.threads < 1:
            raise ConfigError(f"--threads must be >= 1, got {a.threads}")
        torch.set_num_threads(a.threads)
    if a.dtype not in DTYPES:
        raise ConfigError(f"--dtype {a.dtype!r}: choose one of {', '.join(DTYPES)}")
    check_device(a.device, types=("cpu", "cuda"))
    cfg = with_flags(lambda: RunConfig(
        controller=a.controller,
        hint=a.hint,
        seed=a.seed,
        planner=PlannerConfig(kind=a.planner),
        sensor=SensorConfig(axis=a.sensor_axis),
        safety=Safety(guard=not a.no_guard),
    ), {"seed": "--seed"})
    arm, space, th = episode_inputs(a)
    res = bench(arm, space, np.asarray(th), cfg, batch=a.batch, steps=a.steps, device=a.device,
                dtype=DTYPES[a.dtype])
    print(json.dumps(res.to_dict()) if a.json else _human(res))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``hintik`` subcommands."""
    p = sub.add_parser("bench", help="time the batched control loop")
    add_episode_arguments(p)
    add_method_arguments(p)
    p.add_argument("--no-guard", action="store_true", help="run without the loop's guard")
    p.add_argument("--batch", type=int, default=1, help="episodes B in the batch")
    p.add_argument("--steps", type=int, default=300,
                   help="control steps at most (300: the entrance and the tracking after it)")
    p.add_argument("--seed", type=int, default=0, help="seed of the network's initial weights")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.add_argument("--dtype", default="float64", help="float64 (default) or float32")
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    p.add_argument("--json", action="store_true", help="print the result as one JSON line")
    p.set_defaults(func=_cmd_bench)
