"""Where the robot side's B = 1 step goes: aten ops, host syncs and time per stage.

    OMP_NUM_THREADS=1 python benchmarks/robot_ops.py [--robot planar3]
        [--space planar3-bend45L] [--steps 300]

At B = 1 a control step costs (number of dispatched ops) x (cost of one op) plus the
host syncs (``bool(t)``, ``int(t)``, ``t.item()``), each a wait on the tensor. This
runs one episode of ``simulate`` (default controller) twice: once timing each stage (mean) of
:class:`hintik.OnlineIK` (the functions of :mod:`hintik.online`) and the network's
parts (:class:`hintik.network.HintNetwork` ``_problem``, ``_iterate``, ``_result``), and
once under a ``TorchDispatchMode`` that counts the aten ops and the syncs
(``aten._local_scalar_dense``, ``aten.is_nonzero``) each makes. Times are inclusive
(a stage's row contains the network's rows it calls); op counts are exclusive (an op is
booked on the innermost stage running). ``sim`` is the simulator's side.
"""

from __future__ import annotations

import argparse
import collections
import functools
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils._python_dispatch import TorchDispatchMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

import hintik.network as network  # noqa: E402
import hintik.online as online  # noqa: E402
from hintik.arm import Arm  # noqa: E402
from hintik.cli.common import suggested_theta0, theta0  # noqa: E402
from hintik.loop import RunConfig, simulate  # noqa: E402
from hintik.space import Space  # noqa: E402

STAGES = ("plan_stage", "advance_stage", "hint_stage", "control_stage", "propose_stage",
          "guard_stage", "apply_stage")
NET_PARTS = ("_problem", "_iterate", "_result")
SYNCS = {torch.ops.aten._local_scalar_dense.default, torch.ops.aten.is_nonzero.default}


class Book:
    """Per-stage counters, and the stack of stages running."""

    def __init__(self) -> None:
        self.stack = ["sim"]
        self.ops: collections.Counter[str] = collections.Counter()
        self.syncs: collections.Counter[str] = collections.Counter()
        self.seconds: collections.Counter[str] = collections.Counter()

    def clear(self) -> None:
        for c in (self.ops, self.syncs, self.seconds):
            c.clear()


class Count(TorchDispatchMode):
    """Books every dispatched aten op (and every host sync) on the innermost stage."""

    def __init__(self, book: Book) -> None:
        super().__init__()
        self.book = book

    def __torch_dispatch__(self, func: Any, types: Any, args: Any = (), kwargs: Any = None
                           ) -> Any:
        stage = self.book.stack[-1]
        self.book.ops[stage] += 1
        if func in SYNCS:
            self.book.syncs[stage] += 1
        return func(*args, **(kwargs or {}))


def instrument(book: Book, owner: Any, name: str, label: str) -> None:
    """Replace ``owner.name`` by a wrapper that times it and marks it as the stage."""
    f = getattr(owner, name)

    @functools.wraps(f)
    def wrapped(*args: Any, **kwargs: Any) -> Any:
        book.stack.append(label)
        t0 = time.perf_counter()
        try:
            return f(*args, **kwargs)
        finally:
            book.seconds[label] += time.perf_counter() - t0
            book.stack.pop()

    setattr(owner, name, wrapped)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="planar3")
    ap.add_argument("--space", default="planar3-bend45L")
    ap.add_argument("--steps", type=int, default=300)
    a = ap.parse_args()
    torch.set_num_threads(1)
    book = Book()
    for s in STAGES:
        instrument(book, online, s, s)
    for s in NET_PARTS:
        instrument(book, network.HintNetwork, s, "net." + s)
    instrument(book, online.OnlineIK, "step", "robot")
    arm, space = Arm(a.robot), Space.load(a.space)
    th = np.radians(theta0(suggested_theta0(arm, space), arm.dof))
    cfg = RunConfig(max_steps=a.steps)
    simulate(arm, space, th, cfg)  # warm-up
    book.clear()
    r = simulate(arm, space, th, cfg)
    steps = int(r.length[0])
    seconds = dict(book.seconds)
    book.clear()
    with Count(book):
        simulate(arm, space, th, cfg)
    print(f"{a.robot} in {a.space}, {steps} steps, robot side median "
          f"{1e3 * np.median(r.robot_step_s[1:]):.3f} ms")
    print(f"{'stage':16s} {'mean ms':>8s} {'ops/step':>9s} {'syncs/step':>10s}")
    robot_ops = 0.0
    for k in ("robot", *STAGES, *("net." + p for p in NET_PARTS), "sim"):
        ops = book.ops[k] / steps
        robot_ops += ops if k != "sim" else 0.0
        print(f"{k:16s} {1e3 * seconds.get(k, 0.0) / steps:8.3f} {ops:9.1f} "
              f"{book.syncs[k] / steps:10.2f}")
    print(f"robot side: {robot_ops:.1f} ops per step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
