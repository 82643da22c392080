"""Where a control step goes: aten ops, host syncs and time per stage, and the floor.

    OMP_NUM_THREADS=1 python benchmarks/robot_ops.py [--robot planar3]
        [--space planar3-bend45L] [--steps 300] [--batch 1] [--threads 1]

At B = 1 a control step costs (number of dispatched ops) x (cost of one op) plus the
host syncs (``bool(t)``, ``int(t)``, ``t.item()``), each a wait on the tensor. This
runs one episode of ``simulate`` (default controller) twice: once timing each stage (mean) of
:class:`hintik.OnlineIK` (the functions of :mod:`hintik.robot.online`) and the network's
parts (:class:`hintik.robot.network.HintNetwork` ``_problem``, ``_iterate``, ``_result``), and
once under a ``TorchDispatchMode`` that counts the aten ops and the syncs
(``aten._local_scalar_dense``, ``aten.is_nonzero``) each makes. Times are inclusive
(a stage's row contains the network's rows it calls); op counts are exclusive (an op is
booked on the innermost stage running). ``sim`` is the simulator's side, with its parts:
``sim.scan`` (ray casting for the scans the robot asks for) and ``sim.evaluate`` (the
deferred certified check); ``kinematics`` is pytorch-kinematics' FK + Jacobian
(``Arm.kinematics``, inside ``propose_stage``).

The floor at B = 1: the robot side's ops per step times the cost of one small op here
(the fastest of five means of 2,000 calls of a (1, 3) ``add``, measured in the same
run), plus its syncs. At a large B
(``--batch``) the op counts are nearly the same and the times say where the memory
traffic is.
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

import hintik.robot.network as network  # noqa: E402
import hintik.robot.online as online  # noqa: E402
import hintik.sim.loop as loop  # noqa: E402
from hintik.cli.common import suggested_theta0, theta0  # noqa: E402
from hintik.machine import cpu_name  # noqa: E402
from hintik.robot.arm import Arm  # noqa: E402
from hintik.sim.loop import RunConfig, simulate  # noqa: E402
from hintik.sim.spaces.tube import Space  # noqa: E402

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
    ap.add_argument("--batch", type=int, default=1,
                    help="episodes B (one tube and start, the networks' weights differ)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    book = Book()
    for s in STAGES:
        instrument(book, online, s, s)
    for s in NET_PARTS:
        instrument(book, network.HintNetwork, s, "net." + s)
    instrument(book, online.OnlineIK, "step", "robot")
    instrument(book, Arm, "kinematics", "kinematics")
    instrument(book, loop.WorldState, "scan", "sim.scan")
    instrument(book, loop, "evaluate_stage", "sim.evaluate")
    arm, space = Arm(a.robot), Space.load(a.space)
    th = np.radians(theta0(suggested_theta0(arm, space), arm.dof))
    cfg = RunConfig(max_steps=a.steps)
    simulate(arm, space, th, cfg, batch=a.batch)  # warm-up
    book.clear()
    t0 = time.perf_counter()
    r = simulate(arm, space, th, cfg, batch=a.batch)
    wall = time.perf_counter() - t0
    steps = int(r.theta.shape[1] - 1)
    seconds = dict(book.seconds)
    book.clear()
    with Count(book):
        simulate(arm, space, th, cfg, batch=a.batch)
    x = torch.zeros(1, 3, dtype=torch.float64)
    per_op = min(_per_call(lambda: x + x) for _ in range(5))
    print(f"{a.robot} in {a.space}, B = {a.batch}, {steps} steps, {cpu_name()}, "
          f"{torch.get_num_threads()} thread(s): robot side median "
          f"{1e3 * np.median(r.robot_step_s[1:]):.3f} ms, the whole step "
          f"{1e3 * wall / steps:.3f} ms (mean)")
    print(f"{'stage':16s} {'mean ms':>8s} {'share':>6s} {'ops/step':>9s} {'syncs/step':>10s}")
    robot_ops = robot_syncs = 0.0
    robot = ("robot", *STAGES, "kinematics", *("net." + p for p in NET_PARTS))
    for k in (*robot, "sim", "sim.scan", "sim.evaluate"):
        ops, ms = book.ops[k] / steps, 1e3 * seconds.get(k, 0.0) / steps
        if k in robot:
            robot_ops += ops
            robot_syncs += book.syncs[k] / steps
        share = f"{100 * ms / (1e3 * wall / steps):5.0f}%" if k != "sim" else "     -"
        print(f"{k:16s} {ms:8.3f} {share} {ops:9.1f} {book.syncs[k] / steps:10.2f}")
    line = f"robot side: {robot_ops:.1f} ops and {robot_syncs:.1f} syncs per step"
    if a.batch == 1:
        line += (f"; one small op costs {1e6 * per_op:.2f} us here, so the floor of this "
                 f"design (its ops, nothing else) is about {1e3 * robot_ops * per_op:.2f} ms "
                 "a step")
    print(line + " (shares: of the whole step; 'sim' books the ops outside every stage)")
    return 0


def _per_call(f: Any, n: int = 2000) -> float:
    """[s] the mean time of one call of ``f`` over ``n`` calls."""
    t0 = time.perf_counter()
    for _ in range(n):
        f()
    return (time.perf_counter() - t0) / n


if __name__ == "__main__":
    raise SystemExit(main())
