"""A frozen copy of the round-pipe kernels as of commit bc09f71, the reference
for the fast kernels of :mod:`hintik.sim.spaces.pipe_geometry`: the same semantics, computed
the straightforward way (every segment's cylinder and both end balls, (..., 3) temporaries,
a fixed S-pass chain, 33 samples on every link). Do not optimise this file.
"""

from __future__ import annotations

import math

import torch

_EPS = 1e-12  # hintik.sim.geometry's clamp of a segment's squared length


def point_segment_distance(p: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Distance from points ``p`` to segments ``[a, b]`` (broadcasting, last dim 3) [m]."""
    ab = b - a
    denom = (ab * ab).sum(-1).clamp_min(_EPS)
    t = (((p - a) * ab).sum(-1) / denom).clamp(0.0, 1.0)
    return torch.linalg.vector_norm(p - (a + t[..., None] * ab), dim=-1)


__all__ = ["cast_rays_pipe", "pipe_free", "pipe_point_clearance", "pipe_clearance"]

_PARALLEL = 1e-20  # |d_perp|^2 below this: a ray parallel to a segment's axis
_TOL = 64  # chaining tolerance [machine epsilons of 1 + |t|]: intervals this close overlap


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


def _empty_where(bad: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lo, hi)`` with the ``bad`` entries made empty (``+inf, -inf``)."""
    inf = torch.full_like(lo, math.inf)
    return torch.where(bad, inf, lo), torch.where(bad, -inf, hi)


def _ball(o: torch.Tensor, d: torch.Tensor, c: torch.Tensor, r: torch.Tensor
          ) -> tuple[torch.Tensor, torch.Tensor]:
    """The interval of ``t`` with ``|o + t d - c| <= r``."""
    q = o - c
    dd = _dot(d, d)
    hb = _dot(q, d)
    disc = hb * hb - dd * (_dot(q, q) - r * r)
    sq = torch.sqrt(disc.clamp_min(0.0))
    return _empty_where(disc < 0, (-hb - sq) / dd, (-hb + sq) / dd)


def _cylinder(o: torch.Tensor, d: torch.Tensor, a: torch.Tensor, w: torch.Tensor,
              L: torch.Tensor, r: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The interval of ``t`` in the cylinder of radius r about ``a + s w``, ``0 <= s <= L``."""
    q = o - a
    qw, dw = _dot(q, w), _dot(d, w)
    qp = q - qw[..., None] * w
    dp = d - dw[..., None] * w
    A, Bh, C = _dot(dp, dp), _dot(qp, dp), _dot(qp, qp) - r * r
    disc = Bh * Bh - A * C
    sq = torch.sqrt(disc.clamp_min(0.0))
    k = torch.where(Bh >= 0, -Bh - sq, -Bh + sq)  # the stable pair of roots: k / A, C / k
    par = A <= _PARALLEL
    t1 = k / torch.where(par, torch.ones_like(A), A)
    t2 = torch.where(k != 0, C / torch.where(k != 0, k, torch.ones_like(k)), torch.zeros_like(k))
    inf = torch.full_like(A, math.inf)
    lo_c = torch.where(par, -inf, torch.minimum(t1, t2))
    hi_c = torch.where(par, inf, torch.maximum(t1, t2))
    empty = torch.where(par, C >= 0, disc < 0)
    flat = dw.abs() <= 1e-15  # a ray normal to the axis: inside the slab or never
    safe = torch.where(flat, torch.ones_like(dw), dw)
    ta, tb = -qw / safe, (L - qw) / safe
    lo_s = torch.where(flat, -inf, torch.minimum(ta, tb))
    hi_s = torch.where(flat, inf, torch.maximum(ta, tb))
    empty = empty | (flat & ((qw < 0) | (qw > L)))
    lo, hi = torch.maximum(lo_c, lo_s), torch.minimum(hi_c, hi_s)
    return _empty_where(empty | (lo > hi) | (L <= 0), lo, hi)


def _capsule_intervals(o: torch.Tensor, d: torch.Tensor, centerline: torch.Tensor,
                       mask: torch.Tensor | None, r: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lo, hi)`` ``(B, R, S)``: each ray's interval of ``t`` in each segment's capsule."""
    a = centerline[:, None, :-1, :]  # (B, 1, S, 3)
    b = centerline[:, None, 1:, :]
    e = b - a
    L = torch.linalg.norm(e, dim=-1)
    w = e / L.clamp_min(torch.finfo(L.dtype).tiny)[..., None]
    o = o[:, None, None, :]
    d = d[:, :, None, :]
    rr = r[:, None, None]
    lo_c, hi_c = _cylinder(o, d, a, w, L, rr)
    lo_a, hi_a = _ball(o, d, a, rr)
    lo_b, hi_b = _ball(o, d, b, rr)
    lo = torch.minimum(torch.minimum(lo_c, lo_a), lo_b)
    hi = torch.maximum(torch.maximum(hi_c, hi_a), hi_b)
    if mask is not None:
        lo, hi = _empty_where(~mask[:, None, :].expand_as(lo), lo, hi)
    return lo, hi


def _chain(t: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """The end of the union of the intervals chained to ``t`` ``(B, R)`` (``t`` if none)."""
    neg = torch.full_like(hi, -math.inf)
    eps = _TOL * torch.finfo(t.dtype).eps
    for _ in range(lo.shape[-1]):
        tol = eps * (1 + t.abs().nan_to_num(posinf=0.0))
        reach = torch.where(lo <= (t + tol)[..., None], hi, neg).amax(-1)
        t = torch.maximum(t, reach)
    return t


def _bulkhead(centerline: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The mouth ``(B, 3)`` and the bulkhead's unit normal into the pipe ``(B, 3)``."""
    m = centerline[:, 0]
    u = centerline[:, 1] - m
    return m, u / torch.linalg.norm(u, dim=-1, keepdim=True)


def cast_rays_pipe(
    origin: torch.Tensor,
    direction: torch.Tensor,
    centerline: torch.Tensor,
    mask: torch.Tensor | None,
    radius: torch.Tensor | float,
    max_range: torch.Tensor | float,
) -> torch.Tensor:
    """Range along each ray to the first solid surface of a round pipe (analytic).

    Args:
        origin: ``(B, 3)`` [m] ray origins, in free space (inside the pipe or on the
            arm's side of the bulkhead); a ray from a solid point has range 0.
        direction: ``(B, R, 3)`` unit ray directions.
        centerline: ``(B, S + 1, 3)`` [m]; mask: ``(B, S)`` bool or None.
        radius: ``(B,)`` or float [m].
        max_range: ``(B,)`` or float [m].

    Returns:
        ``(B, R)`` [m] range, ``max_range`` where no wall is closer.
    """
    dt = centerline.dtype
    r = torch.as_tensor(radius, dtype=dt, device=centerline.device).expand(origin.shape[0])
    lo, hi = _capsule_intervals(origin, direction, centerline, mask, r)
    m, u = _bulkhead(centerline)
    s0 = _dot(origin - m, u)[:, None]  # (B, 1) signed distance past the bulkhead
    dn = _dot(direction, u[:, None, :])  # (B, R)
    tp = -s0 / torch.where(dn != 0, dn, torch.ones_like(dn))  # the bulkhead crossing
    hit = origin[:, None, :] + tp[..., None] * direction - m[:, None, :]
    in_disc = _dot(hit, hit) < (r * r)[:, None]
    inf = torch.full_like(dn, math.inf)
    behind = (s0 < 0).expand_as(dn)
    # the arm's side: never crossing (free for ever), crossing the wall, or entering
    # through the opening, which lies in the first capsule (so its interval holds tp)
    enter = torch.maximum(tp, hi[..., 0])
    start = torch.where(behind, torch.where(dn > 0, enter, inf), torch.zeros_like(dn))
    t = _chain(start, lo, hi)
    t = torch.where(behind & (dn > 0) & ~in_disc, tp, t)
    # the pipe's side: going back out through the bulkhead plane within the chain
    back = ~behind & (dn < 0) & (tp <= t)
    t = torch.where(back, torch.where(in_disc, inf, tp), t)
    mr = torch.as_tensor(max_range, dtype=dt, device=t.device)
    if mr.ndim == 1:
        mr = mr[:, None]
    return torch.minimum(t, mr.expand_as(t))


def _centerline_distance(points: torch.Tensor, centerline: torch.Tensor,
                         mask: torch.Tensor | None) -> torch.Tensor:
    """``(B, N)`` [m] distance of each point to the (masked) centerline polyline."""
    d = point_segment_distance(points[:, :, None, :], centerline[:, None, :-1, :],
                               centerline[:, None, 1:, :])  # (B, N, S)
    if mask is not None:
        d = d.masked_fill(~mask[:, None, :], math.inf)
    return d.amin(-1)


def pipe_free(points: torch.Tensor, centerline: torch.Tensor, mask: torch.Tensor | None,
              radius: torch.Tensor | float) -> torch.Tensor:
    """``(B, N)`` bool: the point ``(B, N, 3)`` lies in the pipe's (open) free space."""
    r = torch.as_tensor(radius, dtype=points.dtype, device=points.device).expand(points.shape[0])
    m, u = _bulkhead(centerline)
    v = points - m[:, None, :]
    s = _dot(v, u[:, None, :])
    rho = _centerline_distance(points, centerline, mask)
    on_plane = (s == 0) & (_dot(v, v) < (r * r)[:, None])
    return (s < 0) | on_plane | ((s > 0) & (rho < r[:, None]))


def pipe_point_clearance(points: torch.Tensor, centerline: torch.Tensor,
                         mask: torch.Tensor | None, radius: torch.Tensor | float
                         ) -> torch.Tensor:
    """``(B, N)`` [m] a lower bound of each point's distance to the solid.

    Positive in free space, <= 0 on or in a wall. With ``inner = radius - dist(x,
    centerline)`` (a lower bound of the distance to every solid point, each at least
    ``radius`` from the centerline), ``annulus`` the exact distance to the bulkhead's
    solid face and ``s`` the signed distance past the bulkhead plane:

    * past the bulkhead: ``min(inner, annulus)``, exact inside a straight run (on the
      inside of a bend the true distance may be larger);
    * before it: ``max(inner, min(annulus, L_1 - s))``, ``L_1`` the first segment's
      length. A solid point past the plane at least ``radius`` off the axis is at least
      ``annulus`` away (its offset along the axis and across it are each no smaller
      than the rim's); one nearer the axis lies past the first segment's cylinder, at
      least ``L_1 - s`` away. So before the bulkhead the bound is the exact distance to
      the rim or face wherever ``L_1 - s`` exceeds it.
    """
    r = torch.as_tensor(radius, dtype=points.dtype, device=points.device).expand(points.shape[0])
    r = r[:, None]
    m, u = _bulkhead(centerline)
    v = points - m[:, None, :]
    s = _dot(v, u[:, None, :])
    radial = torch.linalg.norm(v - s[..., None] * u[:, None, :], dim=-1)
    annulus = torch.where(radial >= r, s.abs(), torch.hypot(s, r - radial))
    inner = r - _centerline_distance(points, centerline, mask)
    L1 = torch.linalg.norm(centerline[:, 1] - centerline[:, 0], dim=-1)[:, None]
    return torch.where(s < 0, torch.maximum(inner, torch.minimum(annulus, L1 - s)),
                       torch.minimum(inner, annulus))


def pipe_clearance(points: torch.Tensor, centerline: torch.Tensor, mask: torch.Tensor | None,
                   radius: torch.Tensor | float, *, samples: int = 33,
                   certified: bool = True) -> torch.Tensor:
    """The minimum clearance of the arm's link segments in a pipe, ``(B,)`` [m].

    Args:
        points: ``(B, F, 3)`` [m] frame origins (consecutive points are link segments).
        centerline, mask, radius: the pipe batch.
        samples: points per link (both ends included), >= 2.
        certified: subtract ``h / 2`` per link (``h`` the sample spacing): the point
            clearance is 1-Lipschitz, so the result is a lower bound over the whole
            link; False: the minimum over the samples only.

    Returns:
        ``(B,)`` [m]; <= 0 where a link touches or crosses a wall.
    """
    if samples < 2:
        raise ValueError("pipe_clearance: samples must be >= 2")
    p0, p1 = points[:, :-1, None, :], points[:, 1:, None, :]  # (B, F-1, 1, 3)
    s = torch.linspace(0.0, 1.0, samples, dtype=points.dtype, device=points.device)
    x = p0 + s[:, None] * (p1 - p0)  # (B, F-1, n, 3)
    B, K = x.shape[0], x.shape[1]
    c = pipe_point_clearance(x.reshape(B, -1, 3), centerline, mask, radius).reshape(B, K, -1)
    c = c.amin(-1)
    if certified:
        c = c - torch.linalg.norm(p1 - p0, dim=-1)[..., 0] / (2 * (samples - 1))
    return c.amin(-1)
