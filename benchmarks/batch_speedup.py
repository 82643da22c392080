"""Batched rollout vs the same episodes run one by one (issue 6: >= 50x at B = 4096).

The episodes are a sweep grid (planar3, hint-nn, bent tubes of several angles and
diameters, several learning rates and seeds), as ``hintik sweep`` runs them: one
``simulate`` call per batch through :func:`hintik.sweeps.run_batch`, metrics of every
episode included. One by one, each episode is a batch of one. Running all 4096
alone takes about an hour here, so by default a subset (``--subset``, spread over
the grid) is run alone and the time is extrapolated to B episodes by control steps
(every episode's step count is known from the batched run); ``--subset 0`` runs
them all. Prints a Markdown table. Run:

    OMP_NUM_THREADS=1 python benchmarks/batch_speedup.py [--batch 64 256 1024 4096]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import torch

from hintik.machine import cpu_name
from hintik.sweeps import BatchSpec, _Cache, parse_sweep, plan, run_batch


def grid(batch: int, steps: int, segments: int, eta: list[float]) -> dict:
    """A sweep of at least ``batch`` episodes (bends x diameters x eta x seeds)."""
    bends = [20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0]
    diam = [0.7, 0.8, 0.9, 1.0]
    per = len(bends) * len(diam) * len(eta)
    seeds = list(range(max(1, -(-batch // per))))
    return {
        "sweep": {"batch_size": batch},
        "fixed": {"run": {"max_steps": steps}, "planner": {"max_segments": segments}},
        "grid": {"tube": {"bend_deg": bends, "diameter": diam}, "eta": eta, "seed": seeds},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[64, 256, 1024, 4096])
    ap.add_argument("--steps", type=int, default=200, help="max_steps of every episode")
    ap.add_argument("--segments", type=int, default=16, help="planner.max_segments")
    ap.add_argument(
        "--subset",
        type=int,
        default=16,
        help="episodes run alone to extrapolate from (0: all of the largest B)",
    )
    ap.add_argument(
        "--eta",
        type=float,
        nargs="+",
        default=[1.0],
        help="learning rates in the grid (default: hint-nn's 1.0); with several, "
        "a batch iterates each control step until its slowest episode converges",
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--json", action="store_true", help="also print the rows as JSON lines")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    B_max = max(a.batch)
    spec = parse_sweep(grid(B_max, a.steps, a.segments, a.eta))
    cache = _Cache(spec.base_dir)
    full = plan(spec, cache=cache, batch_size=10**9)[0]
    eps, spaces = full.episodes, full.spaces
    cache.arm(full.robot)

    def spread(n: int) -> list[int]:
        """n episodes spread over the grid, so a small B still mixes bends and etas."""
        return np.unique(np.linspace(0, full.size - 1, n).round().astype(int)).tolist()

    def batch_of(idx: list[int]) -> BatchSpec:
        return BatchSpec(
            full.group_id,
            full.robot,
            full.robot_source,
            tuple(eps[i] for i in idx),
            tuple(spaces[i] for i in idx),
        )

    # one by one: a subset spread over the grid (or all), each a batch of one
    pick = spread(full.size if a.subset <= 0 else min(a.subset, B_max))
    alone_s: dict[int, float] = {}
    alone_steps = 0
    run_batch(batch_of([pick[0]]), device=a.device, cache=cache)  # warm-up
    for i in pick:
        t = time.perf_counter()
        r = run_batch(batch_of([i]), device=a.device, cache=cache)
        alone_s[i] = time.perf_counter() - t
        alone_steps += r.rows[0]["steps"] + 1
    per_step_alone = sum(alone_s.values()) / alone_steps  # [s] per control step, B = 1

    print(
        f"machine: {platform.node()} | {cpu_name()} | {os.cpu_count()} cores | "
        f"{platform.system()} {platform.release()}"
    )
    print(
        f"python {platform.python_version()}, torch {torch.__version__}, "
        f"{torch.get_num_threads()} torch thread(s), float64, device {a.device}"
    )
    print(
        f"episodes: planar3, hint-nn, path hint, max_steps {a.steps}, planner.max_segments "
        f"{a.segments}; bends 20-90 deg x diameters 0.7-1.0 m x eta {a.eta} x seeds"
    )
    print(
        f"one by one: {len(pick)} episodes run alone, {1e3 * per_step_alone:.2f} ms per "
        f"control step; for B > {len(pick)} the one-by-one time is extrapolated by steps"
    )
    print()
    print(
        "| B | steps run (sum) | batched wall [s] | per episode [ms] | one by one [s] | speedup |"
    )
    print("|---|---|---|---|---|---|")
    rows = []
    for B in sorted(a.batch):
        idx = spread(B)
        t = time.perf_counter()
        res = run_batch(batch_of(idx), device=a.device, cache=cache)
        wall = time.perf_counter() - t
        steps = sum(r["steps"] + 1 for r in res.rows)
        measured = all(i in alone_s for i in idx)
        serial = sum(alone_s[i] for i in idx) if measured else per_step_alone * steps
        note = "" if measured else " (extrapolated)"
        B = len(idx)
        row = {
            "B": B,
            "steps": steps,
            "batched_s": wall,
            "per_episode_ms": 1e3 * wall / B,
            "one_by_one_s": serial,
            "extrapolated": not measured,
            "speedup": serial / wall,
        }
        rows.append(row)
        print(
            f"| {B} | {steps} | {wall:.2f} | {row['per_episode_ms']:.2f} | "
            f"{serial:.1f}{note} | {row['speedup']:.1f}x |",
            flush=True,
        )
    if a.json:
        for r in rows:
            print(json.dumps(r))


if __name__ == "__main__":
    main()
