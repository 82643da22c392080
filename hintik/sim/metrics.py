"""The evaluation: clearance, collisions, tracking, depth, smoothness.

This module knows the walls. The simulator uses it to stop an episode that
touched a wall; no controller, planner or hint generator ever calls it.

Collisions between steps are certified, not sampled: between two configurations
every point of the arm moves at most ``delta = sum_j |dtheta_j| r_j`` (``r_j`` the
distance from joint j to the farthest point after it), so the clearance at any
intermediate time is at least ``(c_a + c_b - delta) / 2``. Steps where that bound
is not positive are bisected in joint space until it is, or until a sample
touches (a collision), or until the motion is below ``resolution``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch

from hintik.sim.geometry import segment_distance, segment_distance2_2d

__all__ = ["clearance", "swept_clearance", "Swept", "EpisodeMetrics", "episode_metrics"]


def clearance(
    points: torch.Tensor,
    walls: torch.Tensor,
    wall_mask: torch.Tensor | None,
    *,
    planar: bool = False,
) -> torch.Tensor:
    """Minimum distance between the arm's link segments and the walls.

    Args:
        points: ``(B, F, 3)`` [m] frame origins (consecutive points are link segments).
        walls: ``(B, W, 2, 3)`` [m]; wall_mask: ``(B, W)`` bool or None.
        planar: every point and wall lies in z = 0 (the 2-D kernel is used).

    Returns:
        ``(B,)`` [m]; 0 where a link touches or crosses a wall.
    """
    p0 = points[:, :-1, None, :]
    p1 = points[:, 1:, None, :]
    q0 = walls[:, None, :, 0, :]
    q1 = walls[:, None, :, 1, :]
    if planar:  # squared distances; one square root after the minimum
        d2 = segment_distance2_2d(p0, p1, q0, q1)  # (B, F-1, W)
        if wall_mask is not None:
            d2 = d2.masked_fill(~wall_mask[:, None, :], math.inf)
        return torch.sqrt(d2.flatten(1).amin(-1))
    d = segment_distance(p0, p1, q0, q1)  # (B, F-1, W)
    if wall_mask is not None:
        d = d.masked_fill(~wall_mask[:, None, :], math.inf)
    return d.flatten(1).amin(-1)


def swept_clearance(
    fk,
    theta_a: torch.Tensor,
    theta_b: torch.Tensor,
    c_a: torch.Tensor,
    c_b: torch.Tensor,
    radius: torch.Tensor,
    walls: Any,
    wall_mask: torch.Tensor | None = None,
    *,
    resolution: float = 1e-5,
    max_depth: int = 12,
    planar: bool = False,
) -> Swept:
    """The clearance along the joint-space segment a -> b: a certified bound and samples.

    Args:
        fk: ``theta (K, n) -> points (K, F, 3)``.
        theta_a, theta_b: ``(B, n)`` [rad]; c_a, c_b: ``(B,)`` [m] clearances at a and b.
        radius: ``(n,)`` [m] r_j (1 for prismatic joints).
        walls: a :class:`~hintik.sim.world.World` (anything with ``rows(index)`` and
            ``clearance(points)``: planar walls, pipes, meshes), or wall segments with
            ``wall_mask`` and ``planar`` as in :func:`clearance`.
        resolution: [m] motion below which a sub-interval is not split further.

    Returns:
        :class:`Swept`: ``lower`` (B,) [m], a certified lower bound (0 where a sample
        touches: the motion collides), and ``sampled`` (B,) [m], the smallest clearance
        of the configurations evaluated (a, b and the bisection points), an upper bound.
    """
    result = torch.minimum(c_a, c_b)
    delta = ((theta_b - theta_a).abs() * radius).sum(-1)
    bound = 0.5 * (c_a + c_b - delta)
    todo = (bound <= 0) & (result > 0)
    if not bool(todo.any()):
        return Swept(lower=torch.minimum(bound, result).clamp_min(0), sampled=result)
    # intervals to refine: (episode index, ta, tb, ca, cb)
    idx = torch.nonzero(todo).squeeze(1)
    ta = theta_a[idx]
    tb = theta_b[idx]
    ca = c_a[idx]
    cb = c_b[idx]
    best = result.clone()
    lower = bound.clone()
    lower[idx] = math.inf
    for _ in range(max_depth):
        if idx.numel() == 0:
            break
        tm = 0.5 * (ta + tb)
        if isinstance(walls, torch.Tensor):
            cm = clearance(fk(tm), walls[idx], None if wall_mask is None else wall_mask[idx],
                           planar=planar)
        else:
            cm = walls.rows(idx).clearance(fk(tm))
        best.scatter_reduce_(0, idx, cm, reduce="amin")
        # children: (ta, tm), (tm, tb)
        ta2 = torch.cat([ta, tm])
        tb2 = torch.cat([tm, tb])
        ca2 = torch.cat([ca, cm])
        cb2 = torch.cat([cm, cb])
        idx2 = torch.cat([idx, idx])
        d2 = ((tb2 - ta2).abs() * radius).sum(-1)
        b2 = 0.5 * (ca2 + cb2 - d2)
        hit = torch.minimum(ca2, cb2) <= 0
        done = (b2 > 0) | hit | (d2 < resolution)
        lower.scatter_reduce_(
            0,
            idx2[done],
            torch.where(hit[done], torch.zeros_like(b2[done]), b2[done].clamp_min(0)),
            reduce="amin",
        )
        keep = ~done
        idx, ta, tb, ca, cb = idx2[keep], ta2[keep], tb2[keep], ca2[keep], cb2[keep]
    if idx.numel():
        lower.scatter_reduce_(0, idx, torch.zeros_like(ca), reduce="amin")
    lower = torch.where(todo, lower, torch.minimum(bound, result)).clamp_min(0)
    return Swept(lower=torch.minimum(lower, best), sampled=best)


class Swept(NamedTuple):
    """Clearance of a motion (see :func:`swept_clearance`).

    Attributes:
        lower: ``(B,)`` [m] certified lower bound; 0 means the motion touches a wall.
        sampled: ``(B,)`` [m] smallest clearance of the configurations evaluated.
    """

    lower: torch.Tensor
    sampled: torch.Tensor


@dataclass(frozen=True)
class EpisodeMetrics:
    """Metrics of one episode (all from the recorded trajectory and the walls).

    Attributes:
        collided: a link touched a wall.
        min_clearance: [m] smallest link-wall distance of the configurations evaluated
            (every step, and bisection points between steps where the certified bound
            needed them): within the motion's sweep of the true minimum.
        tracking_max, tracking_rms: [m] |p_d - p| after each tracking step.
        depth: [m] deepest end-effector position along the space's centerline (or along
            the planned path where the space has none).
        max_joint_step: [rad] largest |dtheta_j| of one step.
        psi_ratio_max: max over steps of psi_j / psi_j,max per link inside, ``(n,)``.
        steps: control steps run.
    """

    collided: bool
    min_clearance: float
    tracking_max: float
    tracking_rms: float
    depth: float
    max_joint_step: float
    psi_ratio_max: np.ndarray
    steps: int


def episode_metrics(
    *,
    theta: np.ndarray,
    ee: np.ndarray,
    target: np.ndarray,
    clearance_min: float,
    tracking_mask: np.ndarray,
    depth: float,
    psi_ratio: np.ndarray,
    touched: bool = False,
) -> EpisodeMetrics:
    """Assemble :class:`EpisodeMetrics` from one episode's recorded arrays.

    Args:
        theta: ``(T + 1, n)``; ee, target: ``(T + 1, 3)``; tracking_mask: ``(T + 1,)`` bool,
        the steps where the end-effector was meant to be on target; psi_ratio: ``(T + 1, n)``.
        clearance_min: [m] smallest sampled clearance.
        touched: the certified check found a motion touching a wall.
    """
    err = np.linalg.norm(target - ee, axis=-1)
    e = err[tracking_mask] if tracking_mask.any() else np.zeros(1)
    steps = len(theta) - 1
    dth = np.abs(np.diff(theta, axis=0)).max() if steps > 0 else 0.0
    psi = np.nan_to_num(psi_ratio, nan=0.0).max(0) if len(psi_ratio) else np.zeros(theta.shape[1])
    return EpisodeMetrics(
        collided=bool(touched or clearance_min <= 0.0),
        min_clearance=float(clearance_min),
        tracking_max=float(e.max()),
        tracking_rms=float(np.sqrt((e**2).mean())),
        depth=float(depth),
        max_joint_step=float(dth),
        psi_ratio_max=psi,
        steps=int(steps),
    )
