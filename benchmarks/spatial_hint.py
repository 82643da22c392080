"""The ``path3d`` hint on the bundled pipes' centerlines: distance to the path and cost.

For ``snake`` and ``spatial7``, one batch of an episode per bundled pipe: the arm starts
at the pipe's suggested start pose, p_d advances 5 mm a call along the centerline (the
planned path stands in for the planner's) to a depth (snake 0.6 m, 0.45 m in the dead
end; spatial7 0.28 m, where its frames fit a straight axis), the hint driving the arm
alone (each theta_h becomes the next theta), then it settles for 60 calls. Reported: the
largest distance of a frame of a link inside from the path while p_d advances (the
hint's lag) and after settling, and the end-effector's distance from p_d. Then the cost
of one call at B = 1 and B = 1024 (median of repeated calls, the context prepared as the
loop prepares it). Writes ``docs/spatial_hint.md``. Run (about a minute):

    python benchmarks/spatial_hint.py
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from hintik.machine import cpu_name
from hintik.robot.arm import Arm
from hintik.robot.hints import HintContext, SpatialPathHint, inside_from_arc
from hintik.robot.planner import Path as PlannedPath
from hintik.robot.planner import Segments, new_path, project
from hintik.sim.spaces.tube import Space, bundled_spaces

DOCS = Path(__file__).resolve().parent.parent / "docs"
T = torch.float64
STEP = 0.005  # [m]
DEPTH = {"snake": 0.6, "spatial7": 0.28}  # [m]
SETTLE = 60


def planned(lines: list[np.ndarray]) -> PlannedPath:
    """One path per episode through the points ``lines[b]``."""
    B, S = len(lines), max(len(c) for c in lines) - 1
    path = new_path(B, S + 1, torch.zeros(B, 3, dtype=T))
    for b, c in enumerate(lines):
        seg = np.diff(c, axis=0)
        L = np.linalg.norm(seg, axis=1)
        path.vertices[b, : len(c)] = torch.as_tensor(c, dtype=T)
        path.vertices[b, len(c):] = torch.as_tensor(c[-1], dtype=T)
        path.dirs[b, : len(L)] = torch.as_tensor(seg / L[:, None], dtype=T)
        path.lengths[b, : len(L)] = torch.as_tensor(L, dtype=T)
    return replace(path, count=torch.tensor([len(c) - 1 for c in lines]))


def at(path: PlannedPath, arc: torch.Tensor) -> PlannedPath:
    """``path`` with p_d at arc length ``arc`` ``(B,)``."""
    cum = torch.cumsum(path.lengths, 1) - path.lengths
    seg = ((cum <= arc[:, None]) & (torch.arange(cum.shape[1]) < path.count[:, None])).sum(1)
    seg = (seg - 1).clamp_min(0)
    return replace(path, seg=seg, s=arc - cum.gather(1, seg[:, None])[:, 0], travelled=arc)


def context(arm: Arm, theta: torch.Tensor, path: PlannedPath,
            previous: torch.Tensor | None) -> HintContext:
    """The hint's context as the loop builds it (tips projected once, segments shared)."""
    joints = arm.fk(theta)[:, arm.joint_frames + [arm.n_frames - 1]]
    g = Segments.of(path)
    tips = project(g, joints[:, 1:])
    B, n = theta.shape
    return HintContext(theta=theta, joints=joints, target=path.target, path=path,
                       inside=inside_from_arc(tips.arc, previous, 0.01),
                       link_lengths=torch.tensor(arm.link_lengths),
                       axis_sign=torch.ones(n, dtype=T), psi_max=torch.ones(B, n, dtype=T),
                       tips=tips, segs=g)


def distance(arm: Arm, theta: torch.Tensor, path: PlannedPath, inside: torch.Tensor
             ) -> torch.Tensor:
    """``(B,)`` [m] the largest distance of a frame of a link inside from the path."""
    jf = torch.tensor(arm.joint_frames)
    first = torch.where(inside.any(1), jf[inside.int().argmax(1)], arm.n_frames)
    mask = torch.arange(arm.n_frames)[None, :] >= first[:, None]
    return torch.where(mask, project(path, arm.fk(theta)).dist, 0.0).amax(1)


def follow(robot: str) -> list[tuple[str, float, float, float]]:
    """Rows (pipe, lag [m], settled distance [m], end-effector error [m])."""
    arm = Arm(robot)
    names = [n for n in bundled_spaces() if Space.load(n).kind == "pipe"]
    pipes = [Space.load(n) for n in names]
    lines = [p.centerline for p in pipes]  # type: ignore[union-attr]
    theta = torch.tensor(np.radians([p.start_poses[robot] for p in pipes]), dtype=T)
    depth = torch.tensor([min(DEPTH[robot], p.length() - 0.05) for p in pipes],  # type: ignore[union-attr]
                         dtype=T)
    path, hint = planned(lines), SpatialPathHint(arm)
    arc = project(path, arm.fk(theta)[:, -1:]).arc[:, 0]
    steps = int(math.ceil(float((depth - arc).max()) / STEP))
    lag = torch.zeros(len(names), dtype=T)
    inside = None
    for k in range(steps + SETTLE):
        p = at(path, torch.minimum(arc + k * STEP, depth))
        ctx = context(arm, theta, p, inside)
        inside = ctx.inside
        theta = hint(ctx)
        if k < steps:
            lag = torch.maximum(lag, distance(arm, theta, p, inside))
    d = distance(arm, theta, p, inside)
    ee = (p.target - arm.fk(theta)[:, -1]).norm(dim=-1)
    return [(n, float(a), float(b), float(c)) for n, a, b, c in zip(names, lag, d, ee,
                                                                    strict=True)]


def cost_ms(robot: str, B: int, repeats: int) -> float:
    """Median [ms] of one call at batch size B (snake: mid-pipe; context prepared)."""
    arm = Arm(robot)
    sp = Space.load("pipe_bend30")
    theta = torch.tensor(np.radians(sp.start_poses[robot]), dtype=T).expand(B, -1).clone()
    theta += 0.01 * torch.randn(B, arm.dof, generator=torch.Generator().manual_seed(0),
                                dtype=T)
    path = at(planned([sp.centerline] * B), torch.full((B,), 0.2, dtype=T))  # type: ignore[union-attr]
    ctx = context(arm, theta, path, None)
    hint = SpatialPathHint(arm)
    hint(ctx)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        hint(ctx)
        times.append(1e3 * (time.perf_counter() - t))
    return statistics.median(times)


def main() -> None:
    torch.set_num_threads(1)
    lines = ["# The `path3d` hint on the bundled pipes' centerlines", "",
             "Written by `benchmarks/spatial_hint.py` (protocol in its docstring): the",
             "hint drives the arm alone from the pipe's start pose while p_d advances 5 mm",
             f"a call, then settles {SETTLE} calls. Distances [mm]: the largest of a frame of a",
             "link inside from the path while p_d advances (lag) and after settling; the",
             "end-effector's distance from p_d after settling.", ""]
    for robot in ("snake", "spatial7"):
        lines += [f"## {robot} (to {DEPTH[robot]} m deep)", "",
                  "| pipe | lag | settled | end-effector |", "|---|---|---|---|"]
        lines += [f"| {n} | {1e3 * a:.3g} | {1e3 * b:.3g} | {1e3 * c:.3g} |"
                  for n, a, b, c in follow(robot)]
        lines.append("")
    lines += ["## Cost per call (default settings: 4 iterations)", "",
              f"{cpu_name()}, 1 thread, float64.", "",
              "| arm | B = 1 [ms] | B = 1024 [ms] | B = 1024, per episode [us] |",
              "|---|---|---|---|"]
    for robot in ("snake", "spatial7"):
        one, big = cost_ms(robot, 1, 50), cost_ms(robot, 1024, 5)
        lines.append(f"| {robot} | {one:.2f} | {big:.1f} | {1e3 * big / 1024:.1f} |")
    out = DOCS / "spatial_hint.md"
    out.write_text("\n".join(lines) + "\n")
    print(out.read_text())


if __name__ == "__main__":
    main()
