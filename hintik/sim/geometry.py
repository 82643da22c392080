"""Batched geometry kernels: ray casting and segment distances.

Used by the simulated sensor (ray casting, eq. 42 generalised to finite
segments) and by the evaluation (clearance). Never by a controller.
"""

from __future__ import annotations

import torch

from hintik.robot.segments import closest_points, point_segment_distance, segment_distance

__all__ = [
    "cast_rays",
    "closest_points",
    "segment_distance",
    "segment_distance_2d",
    "segment_distance2_2d",
    "point_segment_distance",
    "segments_intersect",
]

_EPS = 1e-12


def _cross2(ax: torch.Tensor, ay: torch.Tensor, bx: torch.Tensor, by: torch.Tensor) -> torch.Tensor:
    return ax * by - ay * bx


def cast_rays(
    origin: torch.Tensor,
    direction: torch.Tensor,
    walls: torch.Tensor,
    wall_mask: torch.Tensor | None,
    max_range: torch.Tensor | float,
) -> torch.Tensor:
    """Range along each ray to the nearest wall, in the wall plane.

    Walls are segments in the x-y plane, extruded along z (vertical walls), so a
    ray with a z component travels ``t_xy / |d_xy|`` to reach a wall seen at
    planar distance ``t_xy``. The paper's eq. (42) intersects the ray with the
    infinite line ``y = m x + c``; here the intersection must also lie within
    the segment, and vertical walls need no special case.

    Args:
        origin: ``(B, 3)`` [m] ray origin.
        direction: ``(B, R, 3)`` unit ray directions.
        walls: ``(B, W, 2, 3)`` [m] wall end points (z ignored).
        wall_mask: ``(B, W)`` bool, False for padding walls; ``None``: all valid.
        max_range: ``(B,)`` or float [m] the sensor's maximum range.

    Returns:
        ``(B, R)`` [m] range, ``max_range`` where no wall is closer.
    """
    ox = origin[:, None, None, 0]
    oy = origin[:, None, None, 1]
    dx = direction[:, :, None, 0]
    dy = direction[:, :, None, 1]
    ax = walls[:, None, :, 0, 0]
    ay = walls[:, None, :, 0, 1]
    ex = walls[:, None, :, 1, 0] - ax
    ey = walls[:, None, :, 1, 1] - ay
    denom = _cross2(dx, dy, ex, ey)  # (B, R, W)
    wx, wy = ax - ox, ay - oy
    safe = torch.where(denom.abs() > _EPS, denom, torch.ones_like(denom))
    t = _cross2(wx, wy, ex, ey) / safe  # along the ray (direction's full length)
    u = _cross2(wx, wy, dx, dy) / safe  # along the wall, in [0, 1] on the segment
    hit = (denom.abs() > _EPS) & (t >= 0) & (u >= 0) & (u <= 1)
    if wall_mask is not None:
        hit = hit & wall_mask[:, None, :]
    inf = torch.full_like(t, float("inf"))
    t = torch.where(hit, t, inf).amin(-1)
    mr = torch.as_tensor(max_range, dtype=t.dtype, device=t.device)
    if mr.ndim == 1:
        mr = mr[:, None]
    return torch.minimum(t, mr.expand_as(t))


def segments_intersect(
    p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor, tol: float = 0.0
) -> torch.Tensor:
    """True where the segments touch (distance <= ``tol``) (broadcasting, dim 3)."""
    return segment_distance(p0, p1, q0, q1) <= tol


def segment_distance_2d(p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor
                        ) -> torch.Tensor:
    """Minimum distance between segments in the x-y plane (broadcasting, last dim >= 2).

    Zero where they cross (strict orientation test); otherwise the smallest of the four
    end-point-to-segment distances, which is exact for non-crossing planar segments.
    Collinear or touching segments fall to the end-point distances. Cheaper than
    :func:`segment_distance` for planar arms among planar walls.
    """
    return torch.sqrt(segment_distance2_2d(p0, p1, q0, q1))


def segment_distance2_2d(p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor,
                         q1: torch.Tensor) -> torch.Tensor:
    """The square of :func:`segment_distance_2d` (no square root: take it after a min).

    Written on x and y separately: every array has the broadcast shape of the
    segments, without a trailing coordinate axis (at large B, 4x less memory traffic
    than vector operations on stacked end points).
    """
    px, py = p0[..., 0], p0[..., 1]
    d1x, d1y = p1[..., 0] - px, p1[..., 1] - py
    d2x, d2y = q1[..., 0] - q0[..., 0], q1[..., 1] - q0[..., 1]
    wx, wy = q0[..., 0] - px, q0[..., 1] - py  # q0 - p0, the full broadcast shape
    # orientations of q0, q1 about p and of p0, p1 about q, from three cross products
    c12 = d1x * d2y - d1y * d2x
    o1 = d1x * wy - d1y * wx  # q0 about p
    o3 = wx * d2y - wy * d2x  # p0 about q
    crossing = (o1 * (o1 + c12) < 0) & (o3 * (o3 - c12) < 0)
    inv1 = torch.reciprocal((d1x * d1x + d1y * d1y).clamp_min(_EPS))
    inv2 = torch.reciprocal((d2x * d2x + d2y * d2y).clamp_min(_EPS))

    def point_to(rx, ry, dx, dy, inv):  # squared distance of start + r to start + [0, 1] d
        t = ((rx * dx + ry * dy) * inv).clamp(0.0, 1.0)
        ex, ey = rx - t * dx, ry - t * dy
        return ex * ex + ey * ey

    # the four end-point-to-segment distances: p0, p1 to q; q0, q1 to p
    to_q = torch.minimum(point_to(-wx, -wy, d2x, d2y, inv2),
                         point_to(d1x - wx, d1y - wy, d2x, d2y, inv2))
    to_p = torch.minimum(point_to(wx, wy, d1x, d1y, inv1),
                         point_to(wx + d2x, wy + d2y, d1x, d1y, inv1))
    best = torch.minimum(to_q, to_p)
    return best.masked_fill(crossing, 0.0)
