"""Batched geometry kernels for triangle meshes: ray casting and link clearance.

A mesh batch is ``triangles (B, T, 3, 3)`` [m] (``triangles[b, t, k]`` the k-th
corner of triangle t of episode b; padding rows repeat a real triangle) with
``mask (B, T)`` bool (True for real triangles; ``None``: all real). The walls are
the triangles themselves, both faces alike: a mesh has no inside or outside here.

* :func:`cast_rays_mesh`: the Möller–Trumbore test of every ray against every
  triangle, nearest ``t >= 0``. With the origin shared by the rays of an episode,
  the three determinants of the test are dot products of the ray direction with
  per-triangle vectors (scalar triple products), one batched matrix product.
* :func:`segment_triangle_distance`: exact: 0 where the segment crosses (or touches)
  the triangle, else the least of the segment against the three edges and of the
  two end points against the triangle (two convex sets that do not meet are
  nearest at a boundary feature of one of them: an end point of the segment, or an
  edge of the triangle).
* :func:`mesh_clearance`: the least :func:`segment_triangle_distance` over the
  links and the triangles, exact, with a broad phase that skips no pair that could
  be nearest (a triangle lies in the ball about its centroid through its farthest
  corner, so ``dist(link, centroid) - radius`` bounds its distance from below,
  ``dist(link, centroid)`` from above).

Both work on blocks of rows and of triangles (:func:`hintik._chunks.row_blocks`),
so that B = 4096 rays or links against thousands of triangles stays in memory.
"""

from __future__ import annotations

import math

import torch

from hintik._chunks import row_blocks
from hintik.geometry import point_segment_distance, segment_distance

__all__ = ["cast_rays_mesh", "point_triangle_distance", "segment_triangle_distance",
           "mesh_clearance", "BLOCK_ELEMENTS"]

#: elements of one (rows, rays or links, triangles) array of a block (8 MiB in float64)
BLOCK_ELEMENTS = 1 << 20
#: a ray or link whose |det| is below this many times the triangle's |n| |d| is parallel
_PARALLEL = 1e-12


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


def _blocks(rows: int, per_row: int, per_triangle: int, T: int, device: torch.device
            ) -> list[tuple[slice, slice]]:
    """(row slice, triangle slice) blocks whose arrays hold about :data:`BLOCK_ELEMENTS`."""
    if device.type != "cpu":
        return [(slice(0, rows), slice(0, T))]
    out = []
    for rs in row_blocks(rows, per_row * T * 8, BLOCK_ELEMENTS * 8):
        n = rs.stop - rs.start
        tc = max(1, BLOCK_ELEMENTS // max(1, n * per_row * per_triangle))
        out += [(rs, slice(a, min(a + tc, T))) for a in range(0, T, tc)]
    return out


def _ray_hits(origin: torch.Tensor, direction: torch.Tensor, tri: torch.Tensor,
              mask: torch.Tensor | None) -> torch.Tensor:
    """``(B, R)``: the nearest ``t >= 0`` of each ray over the triangles ``(B, T, 3, 3)``."""
    v0 = tri[:, :, 0]
    e1, e2 = tri[:, :, 1] - v0, tri[:, :, 2] - v0
    s = origin[:, None, :] - v0  # (B, T, 3)
    q = torch.linalg.cross(s, e1, dim=-1)
    # det = e1 . (d x e2) = d . (e2 x e1); u det = s . (d x e2) = d . (e2 x s); v det = d . q
    w = torch.stack([torch.linalg.cross(e2, e1, dim=-1), torch.linalg.cross(e2, s, dim=-1), q],
                    dim=1)  # (B, 3, T, 3)
    duv = torch.einsum("brk,bjtk->bjrt", direction, w)  # (B, 3, R, T)
    det, u, v = duv[:, 0], duv[:, 1], duv[:, 2]
    tn = _dot(e2, q)[:, None, :]  # t det, (B, 1, T)
    scale = torch.linalg.vector_norm(w[:, 0], dim=-1)[:, None, :]  # |e1 x e2| (|d| = 1)
    sg = torch.where(det < 0, -1.0, 1.0).to(det.dtype)
    det, u, v, tn = det * sg, u * sg, v * sg, tn * sg  # det > 0 from here
    hit = (det > _PARALLEL * scale) & (u >= 0) & (v >= 0) & (u + v <= det) & (tn >= 0)
    if mask is not None:
        hit = hit & mask[:, None, :]
    t = tn / torch.where(hit, det, torch.ones_like(det))
    return torch.where(hit, t, torch.full_like(t, math.inf)).amin(-1)


def cast_rays_mesh(
    origin: torch.Tensor,
    direction: torch.Tensor,
    triangles: torch.Tensor,
    mask: torch.Tensor | None,
    max_range: torch.Tensor | float = math.inf,
) -> torch.Tensor:
    """Range along each ray to the nearest triangle (either face), Möller–Trumbore.

    Args:
        origin: ``(B, 3)`` [m] ray origins.
        direction: ``(B, R, 3)`` unit ray directions.
        triangles: ``(B, T, 3, 3)`` [m]; mask: ``(B, T)`` bool or None.
        max_range: ``(B,)`` or float [m].

    Returns:
        ``(B, R)`` [m]: the least ``t >= 0`` with ``origin + t direction`` on a triangle
        (its edges included), ``max_range`` where that is nearer or nothing is hit.
        A ray in a triangle's plane does not hit it (its neighbours' edges do).
    """
    B, R = direction.shape[:2]
    T = triangles.shape[1]
    best = torch.full((B, R), math.inf, dtype=triangles.dtype, device=triangles.device)
    for rs, ts in _blocks(B, R, 4, T, triangles.device):
        m = None if mask is None else mask[rs, ts]
        t = _ray_hits(origin[rs], direction[rs], triangles[rs, ts], m)
        best[rs] = torch.minimum(best[rs], t)
    mr = torch.as_tensor(max_range, dtype=best.dtype, device=best.device)
    if mr.ndim == 1:
        mr = mr[:, None]
    return torch.minimum(best, mr.expand_as(best))


def point_triangle_distance(p: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """Exact distance [m] of points ``p`` ``(..., 3)`` to triangles ``tri`` ``(..., 3, 3)``
    (broadcasting): the distance to the plane where the foot lies in the triangle, else
    the least distance to its three edges. A degenerate triangle is its edges."""
    a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    n = torch.linalg.cross(b - a, c - a, dim=-1)
    nn = _dot(n, n)
    ok = nn > torch.finfo(n.dtype).tiny
    h = _dot(p - a, n) / torch.where(ok, nn, torch.ones_like(nn))  # signed height / |n|
    foot = p - h[..., None] * n
    # the foot is inside when it is on the inner side of every edge
    inside = ok
    for x, y in ((a, b), (b, c), (c, a)):
        inside = inside & (_dot(torch.linalg.cross(y - x, foot - x, dim=-1), n) >= 0)
    plane = h.abs() * torch.sqrt(nn)
    edges = torch.minimum(torch.minimum(point_segment_distance(p, a, b),
                                        point_segment_distance(p, b, c)),
                          point_segment_distance(p, c, a))
    return torch.where(inside, plane, edges)


def _segment_crosses(p0: torch.Tensor, p1: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """True where the segment ``[p0, p1]`` meets the triangle off its plane (Möller–
    Trumbore with ``0 <= t <= 1``); a segment in the triangle's plane is left to the
    edge and end-point distances, which are 0 wherever it meets the triangle."""
    v0 = tri[..., 0, :]
    e1, e2 = tri[..., 1, :] - v0, tri[..., 2, :] - v0
    d = p1 - p0
    pv = torch.linalg.cross(d, e2, dim=-1)
    det = _dot(e1, pv)
    s = p0 - v0
    q = torch.linalg.cross(s, e1, dim=-1)
    u, v, t = _dot(s, pv), _dot(d, q), _dot(e2, q)
    sg = torch.where(det < 0, -1.0, 1.0).to(det.dtype)
    det, u, v, t = det * sg, u * sg, v * sg, t * sg
    scale = torch.linalg.vector_norm(torch.linalg.cross(e1, e2, dim=-1), dim=-1)
    scale = scale * torch.linalg.vector_norm(d, dim=-1)
    return (det > _PARALLEL * scale) & (u >= 0) & (v >= 0) & (u + v <= det) & (t >= 0) & (
        t <= det)


def segment_triangle_distance(p0: torch.Tensor, p1: torch.Tensor, tri: torch.Tensor
                              ) -> torch.Tensor:
    """Exact distance [m] between segments ``[p0, p1]`` ``(..., 3)`` and triangles ``tri``
    ``(..., 3, 3)`` (broadcasting); 0 where they meet.

    Not meeting, two convex sets are nearest at a boundary feature of one of them, so
    the distance is the least of the segment against the three edges
    (:func:`hintik.geometry.segment_distance`, exact) and of its end points against
    the triangle (:func:`point_triangle_distance`).
    """
    a, b, c = tri[..., 0, :], tri[..., 1, :], tri[..., 2, :]
    d = torch.minimum(point_triangle_distance(p0, tri), point_triangle_distance(p1, tri))
    for x, y in ((a, b), (b, c), (c, a)):
        d = torch.minimum(d, segment_distance(p0, p1, x, y))
    return torch.where(_segment_crosses(p0, p1, tri), torch.zeros_like(d), d)


def _spheres(triangles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Each triangle's centroid ``(B, T, 3)`` and the radius ``(B, T)`` of the ball about
    it through the farthest corner (a little inflated: the ball holds the triangle)."""
    c = triangles.mean(-2)
    r = torch.linalg.vector_norm(triangles - c[..., None, :], dim=-1).amax(-1)
    return c, r * (1 + 1e-9) + 1e-12


def mesh_clearance(points: torch.Tensor, triangles: torch.Tensor, mask: torch.Tensor | None
                   ) -> torch.Tensor:
    """The least distance between the arm's link segments and the triangles, ``(B,)`` [m].

    Exact (:func:`segment_triangle_distance`, unsigned: 0 where a link touches or
    crosses a triangle). The broad phase computes a link's distance to each
    triangle's centroid; only the pairs whose lower bound (that minus the triangle's
    radius) is within the episode's upper bound (the least centroid distance) get the
    exact test, which is the same minimum.

    Args:
        points: ``(B, F, 3)`` [m] frame origins (consecutive points are link segments).
        triangles: ``(B, T, 3, 3)`` [m]; mask: ``(B, T)`` bool or None.
    """
    B, F = points.shape[:2]
    T = triangles.shape[1]
    c, rad = _spheres(triangles)
    out = torch.full((B,), math.inf, dtype=points.dtype, device=points.device)
    if F < 2:
        return out
    p0, p1 = points[:, :-1], points[:, 1:]  # (B, K, 3)
    for rs in row_blocks(B, (F - 1) * T * 24, (1 << 20) * 8) if points.is_cpu else [
            slice(0, B)]:
        dc = point_segment_distance(c[rs, None], p0[rs, :, None], p1[rs, :, None])  # (b, K, T)
        if mask is not None:
            dc = dc.masked_fill(~mask[rs, None, :], math.inf)
        ub = dc.flatten(1).amin(-1)  # (b,)
        cand = (dc - rad[rs, None, :]) <= ub[:, None, None]
        bi, ki, ti = cand.nonzero(as_tuple=True)
        bb = bi + rs.start
        d = segment_triangle_distance(p0[bb, ki], p1[bb, ki], triangles[bb, ti])
        out[rs] = torch.full_like(ub, math.inf).scatter_reduce(0, bi, d, "amin")
    return out
