"""Batched geometry kernels: ray casting and segment distances.

Used by the simulated sensor (ray casting, eq. 42 generalised to finite
segments) and by the evaluation (clearance). Never by a controller.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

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


def point_segment_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance from points ``p`` to segments ``[a, b]`` (broadcasting, last dim 3) [m]."""
    ab = b - a
    denom = (ab * ab).sum(-1).clamp_min(_EPS)
    t = (((p - a) * ab).sum(-1) / denom).clamp(0.0, 1.0)
    return torch.linalg.vector_norm(p - (a + t[..., None] * ab), dim=-1)


class _Lines(NamedTuple):
    d1: torch.Tensor
    d2: torch.Tensor
    r: torch.Tensor
    a: torch.Tensor
    e: torch.Tensor
    s: torch.Tensor
    t: torch.Tensor
    ok: torch.Tensor
    inside: torch.Tensor


def _line_params(p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor
                 ) -> _Lines:
    """The supporting lines' closest-point parameters ``s`` (on p) and ``t`` (on q).

    ``ok``: the lines are not (nearly) parallel; ``inside``: both parameters in [0, 1].
    """
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = (d1 * d1).sum(-1)
    e = (d2 * d2).sum(-1)
    b = (d1 * d2).sum(-1)
    c = (d1 * r).sum(-1)
    f = (d2 * r).sum(-1)
    den = a * e - b * b
    ok = den > 1e-12 * (a * e).clamp_min(_EPS)
    safe = torch.where(ok, den, torch.ones_like(den))
    s = (b * f - c * e) / safe
    t = (a * f - b * c) / safe
    inside = ok & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    return _Lines(d1, d2, r, a, e, s, t, ok, inside)


def closest_points(
    p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Closest points of segments ``[p0, p1]`` and ``[q0, q1]`` (broadcasting, last dim 3).

    The minimum over a segment pair is at the supporting lines' closest points when both
    parameters fall in [0, 1], otherwise at an end point of one segment against the
    other: the five candidates are evaluated and the nearest kept.

    Returns:
        ``(dist [m], u, point_on_p [m], point_on_q [m])`` with ``u`` in [0, 1] the
        parameter of the point on ``[p0, p1]``; shapes ``(...)``, ``(...)``, ``(..., 3)``,
        ``(..., 3)``.
    """
    d1, d2, _, a, e, s_int, t_int, _, inside = _line_params(p0, p1, q0, q1)

    def on_q(p: torch.Tensor) -> torch.Tensor:  # parameter of the point of [q0, q1] nearest p
        return (((p - q0) * d2).sum(-1) / e.clamp_min(_EPS)).clamp(0, 1)

    def on_p(q: torch.Tensor) -> torch.Tensor:
        return (((q - p0) * d1).sum(-1) / a.clamp_min(_EPS)).clamp(0, 1)

    zeros = torch.zeros_like(a.expand_as(s_int))
    ones = torch.ones_like(zeros)
    cand_s = [s_int.clamp(0, 1), zeros, ones, on_p(q0).expand_as(zeros), on_p(q1).expand_as(zeros)]
    cand_t = [t_int.clamp(0, 1), on_q(p0).expand_as(zeros), on_q(p1).expand_as(zeros), zeros, ones]
    s = torch.stack(cand_s, -1)  # (..., 5)
    t = torch.stack(cand_t, -1)
    pc = p0[..., None, :] + s[..., None] * d1[..., None, :]
    qc = q0[..., None, :] + t[..., None] * d2[..., None, :]
    dist = torch.linalg.vector_norm(pc - qc, dim=-1)
    dist = torch.where(
        torch.stack([inside] + [torch.ones_like(inside)] * 4, -1),
        dist,
        torch.full_like(dist, math.inf),
    )
    k = dist.argmin(-1, keepdim=True)
    best = dist.gather(-1, k)[..., 0]
    u = s.gather(-1, k)[..., 0]
    k3 = k[..., None].expand(*k.shape, 3)
    return best, u, pc.gather(-2, k3)[..., 0, :], qc.gather(-2, k3)[..., 0, :]


def segment_distance(
    p0: torch.Tensor, p1: torch.Tensor, q0: torch.Tensor, q1: torch.Tensor
) -> torch.Tensor:
    """Minimum distance between segments ``[p0, p1]`` and ``[q0, q1]`` (broadcasting, dim 3).

    Exact for 3-D segments: the minimum over the segment pair is either at an
    interior critical point (the two closest points of the supporting lines, when
    both parameters fall in [0, 1]) or on the boundary, i.e. an end point of one
    segment against the other segment. All five candidates are evaluated and the
    smallest kept, which needs no case analysis for parallel or degenerate segments.
    """
    d1, d2, r, a, e, s, t, ok, inside = _line_params(p0, p1, q0, q1)
    # interior critical point: the distance between the supporting lines,
    # |r . (d1 x d2)| / |d1 x d2|, which is exactly 0 for crossing coplanar segments
    # (the difference of the two closest points would leave ~1e-16 of rounding)
    # (used where the segments are not nearly parallel; there the two closest points are
    # better conditioned)
    nrm = torch.linalg.cross(d1, d2, dim=-1)
    nn_ = torch.linalg.vector_norm(nrm, dim=-1)
    skew = nn_**2 > 1e-6 * (a * e)
    line = (r * nrm).sum(-1).abs() / torch.where(skew, nn_, torch.ones_like(nn_))
    points = torch.linalg.vector_norm((p0 + s[..., None] * d1) - (q0 + t[..., None] * d2), dim=-1)
    interior = torch.where(skew, line, points)
    inf = torch.full_like(interior, float("inf"))
    best = torch.where(inside, interior, inf)
    for cand in (
        point_segment_distance(p0, q0, q1),
        point_segment_distance(p1, q0, q1),
        point_segment_distance(q0, p0, p1),
        point_segment_distance(q1, p0, p1),
    ):
        best = torch.minimum(best, cand)
    return best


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
