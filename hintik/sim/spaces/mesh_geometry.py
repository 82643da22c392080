"""Batched geometry kernels for triangle meshes: ray casting and link clearance.

A mesh batch is ``triangles (B, T, 3, 3)`` [m] (``triangles[b, t, k]`` the k-th
corner of triangle t of episode b; padding rows repeat a real triangle) with
``mask (B, T)`` bool (True for real triangles; ``None``: all real). The walls are
the triangles themselves, both faces alike: a mesh has no inside or outside here.

* :func:`cast_rays_mesh`: the Möller–Trumbore test of every ray against every
  triangle, nearest ``t >= 0``. With the origin shared by the rays of an episode,
  the three determinants of the test are dot products of the ray direction with
  per-triangle vectors (scalar triple products): one batched matrix product.
* :func:`segment_triangle_distance`: exact: 0 where the segment crosses (or touches)
  the triangle, else the least of the segment against the three edges and of the
  two end points against the triangle (two convex sets that do not meet are
  nearest at a boundary feature of one of them: an end point of the segment, or an
  edge of the triangle).
* :func:`mesh_clearance`: the least :func:`segment_triangle_distance` over the
  links and the triangles, exact, with a broad phase that skips no pair that could
  be nearest: a lower bound of every pair's distance (to the triangle's four
  supporting half-spaces: its plane and the planes through its edges), an upper
  bound from the exact distance of each link to its few best-bounded triangles, and
  the exact test on the pairs whose lower bound is within it.

Both work on blocks of rows and of triangles (:func:`hintik._chunks.row_blocks`),
so that B = 4096 rays or links against thousands of triangles stays in memory.
"""

from __future__ import annotations

import math

import torch

from hintik._chunks import row_blocks
from hintik.sim.geometry import point_segment_distance

__all__ = ["cast_rays_mesh", "point_triangle_distance", "segment_triangle_distance",
           "mesh_clearance", "triangle_bounds", "BLOCK_ELEMENTS"]

#: elements of one (rows, rays or links, triangles) array of a block on the CPU (8 MiB
#: in float64, cache-sized); on an accelerator 64 times as many (memory-sized)
BLOCK_ELEMENTS = 1 << 20
#: a ray or link whose |det| is below this many times the triangle's |n| |d| is parallel
_PARALLEL = 1e-12


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


def _budget(device: torch.device) -> int:
    """Elements of one array of a block on ``device`` (:data:`BLOCK_ELEMENTS`)."""
    return BLOCK_ELEMENTS if device.type == "cpu" else BLOCK_ELEMENTS << 6


def _blocks(rows: int, per_row: int, per_triangle: int, T: int, device: torch.device
            ) -> list[tuple[slice, slice]]:
    """(row slice, triangle slice) blocks whose arrays hold about :func:`_budget` elements
    (``per_row`` rays a row, ``per_triangle`` arrays of them per triangle)."""
    budget = _budget(device)
    out = []
    for rs in row_blocks(rows, per_row * T * 8, budget * 8):
        n = rs.stop - rs.start
        tc = max(1, budget // max(1, n * per_row * per_triangle))
        out += [(rs, slice(a, min(a + tc, T))) for a in range(0, T, tc)]
    return out


def _ray_hits(origin: torch.Tensor, direction: torch.Tensor, tri: torch.Tensor) -> torch.Tensor:
    """``(B, R)``: the nearest ``t >= 0`` of each ray over the triangles ``(B, T, 3, 3)``."""
    v0 = tri[:, :, 0]
    e1, e2 = tri[:, :, 1] - v0, tri[:, :, 2] - v0
    s = origin[:, None, :] - v0  # (B, T, 3)
    q = torch.linalg.cross(s, e1, dim=-1)
    # det = e1 . (d x e2) = d . (e2 x e1); u det = s . (d x e2) = d . (e2 x s); v det = d . q
    w = torch.stack([torch.linalg.cross(e2, e1, dim=-1), torch.linalg.cross(e2, s, dim=-1), q],
                    dim=1)  # (B, 3, T, 3)
    duv = torch.einsum("brk,bjtk->bjrt", direction, w)  # (B, 3, R, T)
    # det = 0 (a ray parallel to the plane): inv = inf, and u, v are inf or nan: no hit
    inv = duv[:, 0].reciprocal()
    u, v = duv[:, 1] * inv, duv[:, 2] * inv
    t = _dot(e2, q)[:, None, :] * inv
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0)
    return t.masked_fill_(~hit, math.inf).amin(-1)


def _unmasked(triangles: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """``triangles`` with each masked one replaced by its row's first real one (a copy
    changes no minimum over the row)."""
    if mask is None:
        return triangles
    first = mask.to(torch.int8).argmax(-1)  # (B,)
    real = triangles[torch.arange(len(first), device=first.device), first]  # (B, 3, 3)
    return torch.where(mask[..., None, None], triangles, real[:, None])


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
        A ray in a triangle's plane does not hit it (its neighbours' edges do). A
        masked triangle is replaced by a real one of its row, which changes no range.
    """
    B, R = direction.shape[:2]
    T = triangles.shape[1]
    triangles = _unmasked(triangles, mask)
    best = torch.full((B, R), math.inf, dtype=triangles.dtype, device=triangles.device)
    for rs, ts in _blocks(B, R, 4, T, triangles.device):
        t = _ray_hits(origin[rs], direction[rs], triangles[rs, ts])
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


_V = tuple[torch.Tensor, torch.Tensor, torch.Tensor]  # a vector as its three components


def _parts(x: torch.Tensor) -> _V:
    return x[..., 0], x[..., 1], x[..., 2]


def _norm3(a: _V) -> torch.Tensor:
    return torch.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _sub(a: _V, b: _V) -> _V:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _dot3(a: _V, b: _V) -> torch.Tensor:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross3(a: _V, b: _V) -> _V:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _point_segment3(p: _V, a: _V, ab: _V, abab: torch.Tensor) -> torch.Tensor:
    """Distance of ``p`` to the segment ``a + s ab``, ``0 <= s <= 1`` (``abab = |ab|^2``)."""
    ap = _sub(p, a)
    s = (_dot3(ap, ab) / abab.clamp_min(1e-12)).clamp(0.0, 1.0)
    return _norm3((ap[0] - s * ab[0], ap[1] - s * ab[1], ap[2] - s * ab[2]))


def _lines3(p0: _V, d1: _V, q0: _V, d2: _V, a: torch.Tensor, e: torch.Tensor) -> torch.Tensor:
    """The distance of the supporting lines' closest points where both fall inside the
    segments ``p0 + s d1``, ``q0 + t d2`` (``a = |d1|^2``, ``e = |d2|^2``), else inf:
    the interior candidate of :func:`hintik.sim.geometry.segment_distance`, same formulas."""
    r = _sub(p0, q0)
    b, c, f = _dot3(d1, d2), _dot3(d1, r), _dot3(d2, r)
    den = a * e - b * b
    ok = den > 1e-12 * (a * e).clamp_min(1e-12)
    safe = torch.where(ok, den, torch.ones_like(den))
    s, t = (b * f - c * e) / safe, (a * f - b * c) / safe
    inside = ok & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)
    n = _cross3(d1, d2)
    nn = _dot3(n, n)
    skew = nn > 1e-6 * (a * e)
    line = _dot3(r, n).abs() / torch.where(skew, nn.sqrt(), torch.ones_like(nn))
    gap = _norm3((r[0] + s * d1[0] - t * d2[0], r[1] + s * d1[1] - t * d2[1],
                  r[2] + s * d1[2] - t * d2[2]))
    return torch.where(inside, torch.where(skew, line, gap), torch.full_like(gap, math.inf))


def _foot_inside(p: _V, ring: tuple[tuple[_V, _V], ...], n: _V, nn: torch.Tensor,
                 ok: torch.Tensor) -> torch.Tensor:
    """Distance of ``p`` to the triangle's plane where its foot lies in the triangle
    (``ring``: its edges as corner pairs, ``n`` its normal, ``nn = |n|^2``), else inf
    (as :func:`point_triangle_distance`)."""
    h = _dot3(_sub(p, ring[0][0]), n) / torch.where(ok, nn, torch.ones_like(nn))
    foot = (p[0] - h * n[0], p[1] - h * n[1], p[2] - h * n[2])
    inside = ok
    for x, y in ring:
        inside = inside & (_dot3(_cross3(_sub(y, x), _sub(foot, x)), n) >= 0)
    plane = h.abs() * nn.sqrt()
    return torch.where(inside, plane, torch.full_like(plane, math.inf))


def segment_triangle_distance(p0: torch.Tensor, p1: torch.Tensor, tri: torch.Tensor
                              ) -> torch.Tensor:
    """Exact distance [m] between segments ``[p0, p1]`` ``(..., 3)`` and triangles ``tri``
    ``(..., 3, 3)`` (broadcasting); 0 where they meet.

    Not meeting, two convex sets are nearest at a boundary feature of one of them, so
    the distance is the least of the segment against the three edges (the exact
    segment distance of :func:`hintik.sim.geometry.segment_distance`: the lines' interior
    critical point, and the end points of each against the other) and of its end
    points against the triangle (:func:`point_triangle_distance`: the plane where the
    foot is inside, else the edges). Each shared candidate is computed once (nine
    point-segment distances), on the vectors' components (no reductions).
    """
    P0, P1 = _parts(p0), _parts(p1)
    corners = (_parts(tri[..., 0, :]), _parts(tri[..., 1, :]), _parts(tri[..., 2, :]))
    ring = ((corners[0], corners[1]), (corners[1], corners[2]), (corners[2], corners[0]))
    d1 = _sub(P1, P0)
    a = _dot3(d1, d1)
    n = _cross3(_sub(corners[1], corners[0]), _sub(corners[2], corners[0]))
    nn = _dot3(n, n)
    ok = nn > torch.finfo(nn.dtype).tiny
    d = torch.minimum(_foot_inside(P0, ring, n, nn, ok), _foot_inside(P1, ring, n, nn, ok))
    for x, y in ring:
        d2 = _sub(y, x)
        e = _dot3(d2, d2)
        d = torch.minimum(d, torch.minimum(_point_segment3(P0, x, d2, e),
                                           _point_segment3(P1, x, d2, e)))
        d = torch.minimum(d, torch.minimum(_point_segment3(x, P0, d1, a),
                                           _lines3(P0, d1, x, d2, a, e)))
    return torch.where(_segment_crosses(p0, p1, tri), torch.zeros_like(d), d)


def triangle_bounds(triangles: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The four supporting planes of each triangle ``(B, T, 3, 3)``, for
    :func:`mesh_clearance`'s broad phase: unit normals ``(B, T, 4, 3)`` and offsets
    ``(B, T, 4)``: the triangle's plane, then the plane through each edge normal to it,
    facing out (zeros for a degenerate triangle). A world computes them once."""
    a, b, c = triangles[..., 0, :], triangles[..., 1, :], triangles[..., 2, :]
    n = torch.linalg.cross(b - a, c - a, dim=-1)

    def unit(v: torch.Tensor) -> torch.Tensor:
        nv = torch.linalg.vector_norm(v, dim=-1, keepdim=True)
        return torch.where(nv > torch.finfo(v.dtype).tiny, v / nv, torch.zeros_like(v))

    n = unit(n)
    normals = [n] + [unit(torch.linalg.cross(y - x, n, dim=-1)) for x, y in
                     ((a, b), (b, c), (c, a))]
    offsets = [_dot(n, a)] + [_dot(m, x) for m, x in zip(normals[1:], (a, b, c), strict=True)]
    return torch.stack(normals, -2), torch.stack(offsets, -1)


#: [m] the bounds' allowance for rounding (a bound is lowered by it)
_ROUND = 1e-12


def _lower_bound(p0: torch.Tensor, p1: torch.Tensor, bounds: tuple[torch.Tensor, torch.Tensor]
                 ) -> torch.Tensor:
    """``(B, K, T)`` [m] a lower bound of the distance of each link ``(B, K, 3)`` to each
    triangle: the largest of its distances to the triangle's supporting half-spaces
    (a convex set's distance is at least its distance to any half-space holding it;
    over a segment, a half-space's signed distance is least at an end): the triangle's
    plane (two-sided; 0 where the link's ends are on both sides) and the three planes
    through its edges. Matrix products over the triangles."""
    normals, offsets = bounds

    def height(p: torch.Tensor, k: int) -> torch.Tensor:
        return torch.einsum("bkj,btj->bkt", p, normals[:, :, k]) - offsets[:, None, :, k]

    h0, h1 = height(p0, 0), height(p1, 0)
    lb = torch.where(h0 * h1 <= 0, torch.zeros_like(h0), torch.minimum(h0.abs(), h1.abs()))
    for k in (1, 2, 3):
        lb = torch.maximum(lb, torch.minimum(height(p0, k), height(p1, k)))
    return lb - _ROUND


def _exact_min(p0: torch.Tensor, p1: torch.Tensor, tri: torch.Tensor, pairs: torch.Tensor,
               rows: int) -> torch.Tensor:
    """``(rows,)``: the least exact distance over the ``pairs`` ``(N, 3)`` (row, link,
    triangle) of each row (inf for a row without one)."""
    b, k, t = pairs.unbind(-1)
    d = segment_triangle_distance(p0[b, k], p1[b, k], tri[b, t])
    return torch.full((rows,), math.inf, dtype=d.dtype, device=d.device).scatter_reduce(
        0, b, d, "amin")


def mesh_clearance(points: torch.Tensor, triangles: torch.Tensor, mask: torch.Tensor | None,
                   *, bounds: tuple[torch.Tensor, torch.Tensor] | None = None,
                   probe: int = 4
                   ) -> torch.Tensor:
    """The least distance between the arm's link segments and the triangles, ``(B,)`` [m].

    Exact (:func:`segment_triangle_distance`, unsigned: 0 where a link touches or
    crosses a triangle), with a broad phase that leaves out only pairs that cannot be
    nearest: a lower bound of every link-triangle distance (:func:`_lower_bound`: the
    triangle's supporting half-spaces); the exact distance of each link to the
    ``probe`` triangles of least bound gives an upper bound of the row's minimum; the
    exact test then runs on the pairs whose lower bound is within it.

    Args:
        points: ``(B, F, 3)`` [m] frame origins (consecutive points are link segments).
        triangles: ``(B, T, 3, 3)`` [m]; mask: ``(B, T)`` bool or None (a masked
            triangle is replaced by a real one of its row, which changes no minimum).
        bounds: :func:`triangle_bounds` of ``triangles`` (with ``mask``: of the
            triangles with the masked ones replaced), if already known.
        probe: triangles per link whose exact distance gives the upper bound.
    """
    B, F = points.shape[:2]
    T = triangles.shape[1]
    tri = _unmasked(triangles, mask)
    out = torch.full((B,), math.inf, dtype=points.dtype, device=points.device)
    if F < 2:
        return out
    if bounds is None:
        bounds = triangle_bounds(tri)
    p0, p1 = points[:, :-1], points[:, 1:]  # (B, K, 3)
    K = F - 1
    for rs in row_blocks(B, K * T * 24, _budget(points.device) * 8):
        a0, a1, tr = p0[rs], p1[rs], tri[rs]
        lb = _lower_bound(a0, a1, (bounds[0][rs], bounds[1][rs]))  # (b, K, T)
        n = rs.stop - rs.start
        near = lb.topk(min(probe, T), dim=-1, largest=False).indices  # (b, K, probe)
        grid = torch.stack(torch.broadcast_tensors(
            torch.arange(n, device=lb.device)[:, None, None],
            torch.arange(K, device=lb.device)[None, :, None], near), -1).reshape(-1, 3)
        ub = _exact_min(a0, a1, tr, grid, n)
        slack = 1e-12 * (1 + ub)  # rounding between the bound and the exact distance
        cand = (lb <= (ub + slack)[:, None, None]).nonzero()
        out[rs] = torch.minimum(ub, _exact_min(a0, a1, tr, cand, n))
    return out
