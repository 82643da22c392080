"""Start poses in a planar tube: the end-effector on the tube's axis, facing into it,
the arm clear of the walls (the search :meth:`hintik.sim.spaces.tube.Space.start_pose`
runs; also importable as ``hintik.sim.spaces.random_tube.start_pose``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from hintik.errors import PoseError
from hintik.robot.arm import Arm
from hintik.sim.metrics import clearance

__all__ = ["start_pose"]


def _rng(seed: int | np.random.Generator) -> np.random.Generator:
    return seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)


def start_pose(arm: Arm, space: Any, depth: float, seed: int | np.random.Generator = 0, *,
               guess: Any = None, tries: int = 256, iters: int = 150,
               heading_tol: float | None = None, min_clearance: float | None = None
               ) -> np.ndarray:
    """A start pose ``(n,)`` [rad]: the end-effector ``depth`` [m] along the axis from the
    mouth (> 0 inside, < 0 outside), X_e within ``heading_tol`` of the axis, clear.

    Damped least squares on the arm's own position kinematics from ``tries`` seeded
    random poses (and ``guess``); of the poses that reach the point, face into the tube
    and keep ``min_clearance`` (default a fifth of the clearance the axis itself has,
    ``d_r / 10``) from every wall, the clearest. ``heading_tol`` defaults to the last
    link's cone, psi_max = asin(d_r / 2 a_n) of eq. (3), inside (the method's premise for
    a link inside), and to 45 deg outside (the way in well within the scan's +-60 deg).
    Raises :class:`PoseError` if none does.
    """
    rng = _rng(seed)
    if space.centerline is None:
        raise PoseError(f"start_pose: space {space.name!r} has no centerline")
    c = space.centerline
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    goal = c[0] + depth * u
    lo, hi = (t.numpy() for t in arm.limits())
    th = rng.uniform(np.maximum(lo, -math.pi), np.minimum(hi, math.pi), (tries, arm.dof))
    if guess is not None:
        th = np.concatenate([np.asarray(guess, dtype=float)[None], th])
    th_t = _solve(arm, torch.as_tensor(th), torch.as_tensor(goal[:2]), iters)
    kin = arm.kinematics(th_t)
    err = torch.linalg.vector_norm(kin.ee[:, :2] - torch.as_tensor(goal[:2]), dim=-1)
    face = (kin.rotation[:, :, 0] * torch.as_tensor(u)).sum(-1)
    walls = space.walls_tensor()[None].expand(len(th_t), -1, -1, -1)
    clr = clearance(kin.points, walls, None, planar=True)
    need = space.diameter / 10 if min_clearance is None else min_clearance
    if heading_tol is None:
        ratio = min(1.0, space.diameter / (2 * float(arm.link_lengths[-1])))
        heading_tol = math.asin(ratio) if depth > 0 else math.radians(45.0)
    inside = ((th_t >= torch.as_tensor(lo)) & (th_t <= torch.as_tensor(hi))).all(-1)
    ok = (err < 1e-9) & (face > math.cos(heading_tol)) & (clr >= need) & inside
    if not bool(ok.any()):
        raise PoseError(f"start_pose: no clear pose of {arm.name} with its end-effector "
                        f"{depth:+.3f} m from the mouth of {space.name!r}")
    best = int(torch.where(ok, clr, -math.inf).argmax())
    return th_t[best].numpy().copy()


def _solve(arm: Arm, theta: torch.Tensor, goal: torch.Tensor, iters: int) -> torch.Tensor:
    """Damped least-squares iterations of the end-effector's x, y onto ``goal``."""
    th = theta.clone()
    eye = torch.eye(2, dtype=th.dtype)
    for _ in range(iters):
        kin = arm.kinematics(th)
        e = goal[None] - kin.ee[:, :2]
        J = kin.jacobian[:, :2]
        step = J.mT @ torch.linalg.solve(J @ J.mT + 1e-4 * eye, e[..., None])
        th = th + step[..., 0].clamp(-0.3, 0.3)
    return th
