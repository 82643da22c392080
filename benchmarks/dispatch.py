"""What one small torch call costs here: the floor under the B = 1 control step.

    OMP_NUM_THREADS=1 python benchmarks/dispatch.py [--compile]

At B = 1 every tensor of the loop holds a handful of numbers, so a control step
costs (number of torch calls) x (cost of one call). This prints, measured in one
run on this machine:

* one elementwise op on a (1, 3) tensor, and one ``bmm`` of a (1, 1, 31) by (1, 31, 30);
* one pytorch-kinematics FK + ``jacobian_tensor`` call (``Arm.kinematics``) at B = 1;
* one forward pass of the 6-30-30-3 network (about a dozen calls), eager, and with
  ``--compile`` the same function through ``torch.compile`` (the compile time is
  printed too);
* the full control step of ``hint-nn`` (``hintik bench``'s median) and the number
  of torch calls it makes (counted with a ``TorchFunctionMode``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch
from torch.overrides import TorchFunctionMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from hintik.machine import cpu_name  # noqa: E402
from hintik.robot.arm import Arm  # noqa: E402
from hintik.sim.loop import RunConfig, simulate  # noqa: E402
from hintik.sim.scenarios import START_POSES  # noqa: E402
from hintik.sim.spaces.tube import Space  # noqa: E402
from hintik.timing import bench  # noqa: E402


def per_call_us(f, n: int = 3000) -> float:
    for _ in range(100):
        f()
    t = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t) / n * 1e6


def forward(X, U, V, W):
    one = X[:, :1]
    Z1 = torch.cat([one, torch.tanh(torch.bmm(X[:, None, :], U)[:, 0])], 1)
    Z2 = torch.cat([one, torch.tanh(torch.bmm(Z1[:, None, :], V)[:, 0])], 1)
    return torch.bmm(Z2[:, None, :], W)[:, 0]


class _Count(TorchFunctionMode):
    def __init__(self) -> None:
        super().__init__()
        self.n = 0

    def __torch_function__(self, func, types, args=(), kwargs=None):
        self.n += 1
        return func(*args, **(kwargs or {}))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compile", action="store_true", help="also time torch.compile")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--out", default=None, help="also write the table to this Markdown file")
    a = ap.parse_args()
    torch.set_num_threads(1)
    f64 = torch.float64
    x = torch.rand(1, 3, dtype=f64)
    y = torch.rand(1, 3, dtype=f64)
    A = torch.rand(1, 1, 31, dtype=f64)
    Bm = torch.rand(1, 31, 30, dtype=f64)
    arm = Arm("planar3")
    th = torch.as_tensor(np.radians(START_POSES["planar3"]), dtype=f64)[None]
    X = torch.rand(1, 6, dtype=f64)
    U, V, W = (torch.rand(1, *s, dtype=f64) for s in ((6, 30), (31, 30), (31, 3)))
    rows = [
        ("elementwise add, (1, 3)", per_call_us(lambda: x + y)),
        ("bmm (1,1,31) x (1,31,30)", per_call_us(lambda: torch.bmm(A, Bm))),
        ("Arm.kinematics (pytorch-kinematics FK + Jacobian), B = 1",
         per_call_us(lambda: arm.kinematics(th), 1000)),
        ("network forward 6-30-30-3, eager", per_call_us(lambda: forward(X, U, V, W))),
    ]
    if a.compile:
        t = time.perf_counter()
        g = torch.compile(forward, dynamic=True)
        g(X, U, V, W)
        compile_s = time.perf_counter() - t
        rows.append((f"network forward, torch.compile (compiled in {compile_s:.0f} s)",
                     per_call_us(lambda: g(X, U, V, W))))
    space = Space.load("planar3-bend45L")
    th0 = np.radians(START_POSES["planar3"])
    cfg = RunConfig(max_steps=a.steps)
    res = bench(arm, space, th0, cfg, batch=1, steps=a.steps)
    count = _Count()
    with count:
        simulate(arm, space, th0, RunConfig(max_steps=a.steps))
    calls = count.n / a.steps
    lines = [
        f"machine: {cpu_name()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, 1 thread, float64",
        "",
        "| what | us per call |",
        "|---|---:|",
        *(f"| {name} | {us:.1f} |" for name, us in rows),
        f"| hint-nn control step, B = 1 (median; {calls:.0f} torch calls) | "
        f"{1e3 * res.step_ms_median:.0f} |",
        "",
        f"{1e3 * res.step_ms_median / calls:.2f} us per torch call on average in the step.",
    ]
    print("\n".join(lines))
    if a.out:
        Path(a.out).write_text(
            "# What one torch call costs\n\nWritten by `python benchmarks/dispatch.py"
            + (" --compile" if a.compile else "") + "`.\n\n" + "\n".join(lines) + "\n"
        )


if __name__ == "__main__":
    main()
