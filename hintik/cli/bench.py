"""``hintik bench``: time the batched control loop (the timing itself is :mod:`hintik.timing`)."""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch

from hintik.cli.common import option_help, suggested_theta0, theta0, with_flags
from hintik.errors import ConfigError
from hintik.machine import check_device
from hintik.robot.arm import Arm
from hintik.robot.controllers import CONTROLLERS
from hintik.robot.hints import HINTS
from hintik.robot.planner import PLANNERS, PlannerConfig
from hintik.sim.loop import RunConfig
from hintik.sim.spaces.tube import Space
from hintik.timing import DTYPES, BenchResult, bench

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
    if a.threads is not None:
        if a.threads < 1:
            raise ConfigError(f"--threads must be >= 1, got {a.threads}")
        torch.set_num_threads(a.threads)
    if a.dtype not in DTYPES:
        raise ConfigError(f"--dtype {a.dtype!r}: choose one of {', '.join(DTYPES)}")
    check_device(a.device, types=("cpu", "cuda"))
    arm = Arm(a.robot)
    space = Space.load(a.space)
    text = a.theta0 if a.theta0 is not None else suggested_theta0(arm, space)
    th = np.radians(theta0(text, arm.dof))
    cfg = with_flags(lambda: RunConfig(
        controller=a.controller,
        hint=a.hint,
        seed=a.seed,
        planner=PlannerConfig(kind=a.planner),
        guard=not a.no_guard,
    ), {"seed": "--seed"})
    res = bench(
        arm, space, th, cfg, batch=a.batch, steps=a.steps, device=a.device, dtype=DTYPES[a.dtype]
    )
    print(json.dumps(res.to_dict()) if a.json else _human(res))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` to the ``hintik`` subcommands."""
    p = sub.add_parser("bench", help="time the batched control loop")
    p.add_argument("robot", help="a bundled robot's name (planar3, ...) or a URDF file")
    p.add_argument("space", help="a bundled space's name or a space JSON file")
    p.add_argument("--theta0", default=None,
                   help="start pose, degrees: DEG,DEG,...; default: the space's suggested pose")
    p.add_argument("--controller", default="hint-nn",
                   help=option_help("the controller", CONTROLLERS, "hint-nn"))
    p.add_argument("--hint", default="path", help=option_help("the hint generator", HINTS, "path"))
    p.add_argument("--planner", default="centered",
                   help=option_help("the path planner", PLANNERS, "centered"))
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
