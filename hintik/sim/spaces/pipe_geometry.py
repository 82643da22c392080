"""Batched geometry kernels for round pipes: analytic ray casting, free-space test, clearance.

A pipe batch is ``centerline (B, S + 1, 3)`` [m] (padded by repeating the last
point), ``mask (B, S)`` bool (True for real segments; ``None``: all real) and
``radius (B,)`` [m]; the geometry is :mod:`hintik.sim.spaces.pipe`'s: a bulkhead
plane through ``centerline[:, 0]`` normal to the first segment with an opening of
radius ``radius``, free space past it = the union of capsules of radius ``radius``
around the segments, free space before it.

Ray casting is analytic: each ray meets each capsule in one interval (the union
of its intervals with the segment's slab-clipped cylinder and the two end balls);
the range is the end of the chain of overlapping intervals that holds the ray's
start (or its crossing of the opening), or the bulkhead crossing outside the
opening.

Clearance is a lower bound of the distance to the nearest solid point, positive in
free space, <= 0 on and inside a wall: past the bulkhead ``radius - dist(x,
centerline)`` (exact in a straight run; on the inside of a bend the true distance
may be larger), and the exact distance to the bulkhead's solid annulus.

How it is fast (the same answers as the plain formulation, kept in
``tests/pipe_frozen.py``, to rounding): every segment has an orthonormal frame
``(w, n1, n2)`` along its axis (:func:`pipe_frames`, computed once per pipe batch
where the caller keeps it), so one batched matrix product gives every ray's (or
point's) coordinates in every frame and the rest is elementwise on ``(b, S, R)``
arrays; consecutive capsules share their end ball (one ball per centerline point,
not two per segment); the chain of intervals stops as soon as no ray's range moves;
the link clearance samples only the links whose lower bound (from their ends) is
below the least value found at a link's first sample, which gives the same minimum
to the bit; and the work runs in blocks of rows and rays that fit the CPU's cache.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import NamedTuple

import torch

__all__ = ["pipe_frames", "cast_rays_pipe", "pipe_free", "pipe_point_clearance",
           "pipe_clearance"]

_PARALLEL = 1e-20  # |d_perp|^2 below this: a ray parallel to a segment's axis
_FLAT = 1e-15  # |d . w| at most this: a ray normal to a segment's axis
_TOL = 64  # chaining tolerance [machine epsilons of 1 + |t|]: intervals this close overlap
#: elements of one ``(rows, S, columns)`` array of a block (fits a core's L2 with the others)
_BLOCK = 1 << 15
#: links (B K) from which the clearance samples only the links that can hold the minimum
_PRUNE_AT = 64
_FRAME_COLS = 5  # a frame row: its unit vector (3), its dot with the segment's start, length


class _Frames(NamedTuple):
    """The segments' frames: views into :func:`pipe_frames`' ``(B, 3 S, 5)``."""

    axes: torch.Tensor  # (B, 3 S, 3): the rows w_1..w_S, n1_1..n1_S, n2_1..n2_S
    offset: torch.Tensor  # (B, 3 S) [m]: a_j . w_j, ..., a_j . n1_j, ..., a_j . n2_j
    length: torch.Tensor  # (B, S) [m]


def pipe_frames(centerline: torch.Tensor) -> torch.Tensor:
    """Each segment's orthonormal frame, for the kernels' ``frames`` argument.

    Args:
        centerline: ``(B, S + 1, 3)`` [m].

    Returns:
        ``(B, 3 S, 5)``: for segment ``j`` (``a_j -> b_j``), row ``j`` holds its unit axis
        ``w_j = (b_j - a_j) / |b_j - a_j|`` (``e_x`` for a zero-length segment), rows
        ``S + j`` and ``2 S + j`` two unit normals ``n1_j, n2_j`` completing it to a
        right-handed frame; columns 0-2 the vector, 3 its dot product with ``a_j`` [m],
        4 the segment's length ``|b_j - a_j|`` [m]. It depends on the centerline only: a
        caller that casts or measures clearance in the same pipes many times (a
        :class:`~hintik.sim.world.PipeWorld`) computes it once.
    """
    a = centerline[:, :-1]
    e = centerline[:, 1:] - a
    L = torch.linalg.vector_norm(e, dim=-1, keepdim=True)
    ex = torch.zeros_like(e)
    ex[..., 0] = 1.0
    w = torch.where(L > 0, e / L.clamp_min(torch.finfo(L.dtype).tiny), ex)
    # n1: w x (the coordinate axis least along w), normalised; n2 = w x n1
    helper = torch.zeros_like(w).scatter_(-1, w.abs().argmin(-1, keepdim=True), 1.0)
    n1 = torch.linalg.cross(w, helper)
    n1 = n1 / torch.linalg.vector_norm(n1, dim=-1, keepdim=True)
    axes = torch.cat([w, n1, torch.linalg.cross(w, n1)], dim=1)  # (B, 3 S, 3)
    off = (a.repeat(1, 3, 1) * axes).sum(-1, keepdim=True)
    return torch.cat([axes, off, L.repeat(1, 3, 1)], dim=-1)


def _frames(centerline: torch.Tensor, frames: torch.Tensor | None) -> _Frames:
    f = pipe_frames(centerline) if frames is None else frames
    S = centerline.shape[1] - 1
    if f.shape[1:] != (3 * S, _FRAME_COLS):
        raise ValueError(f"pipe frames: expected (B, {3 * S}, {_FRAME_COLS}) from "
                         f"pipe_frames(centerline), got {tuple(f.shape)}")
    return _Frames(f[..., :3], f[..., 3], f[:, :S, 4])


def _blocks(rows: int, cols: int, per: int) -> Iterator[tuple[slice, slice]]:
    """``(rows, cols)`` cut into blocks of about ``_BLOCK`` elements of ``per`` each."""
    whole = slice(0, cols)
    if rows * cols * per <= _BLOCK:
        yield slice(0, rows), whole
    elif cols * per <= _BLOCK:
        step = _BLOCK // (cols * per)
        for r in range(0, rows, step):
            yield slice(r, min(r + step, rows)), whole
    else:
        step = max(1, _BLOCK // per)
        for r in range(rows):
            for c in range(0, cols, step):
                yield slice(r, r + 1), slice(c, min(c + step, cols))


def _dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return (a * b).sum(-1)


def _as_rows(x: torch.Tensor | float, like: torch.Tensor) -> torch.Tensor:
    """A ``(B,)`` or scalar argument as ``(B,)`` of ``like``'s dtype and device."""
    return torch.as_tensor(x, dtype=like.dtype, device=like.device).expand(like.shape[0])


class _Rays(NamedTuple):
    """What the ray kernels need of one origin in the pipe, per segment ``(B, S, 1)``
    (``q = origin - a`` in the segment's frame) or per centerline point ``(B, S + 1, 1)``."""

    q1: torch.Tensor
    q2: torch.Tensor
    cyl_c: torch.Tensor  # q1^2 + q2^2 - r^2: the cylinder's constant term
    neg_qw: torch.Tensor  # -q . w: the slab's near face
    far_qw: torch.Tensor  # L - q . w: its far face
    off_slab: torch.Tensor  # bool: q . w outside [0, L]
    ball_c: torch.Tensor  # |origin - c_k|^2 - r^2: the end balls' constant terms
    no_cyl: torch.Tensor | None  # bool: L <= 0 (no cylinder; None: every segment has one)
    masked: torch.Tensor | None  # bool: a masked-out segment (None: none is)

    def rows(self, rows: slice) -> _Rays:
        return _Rays._make(None if v is None else v[rows] for v in self)


def _ray_terms(origin: torch.Tensor, centerline: torch.Tensor, mask: torch.Tensor | None,
               r: torch.Tensor, fr: _Frames) -> tuple[_Rays, torch.Tensor]:
    """The per-origin terms and the matrix ``(B, 4 S + 1, 3)`` whose product with a ray
    direction gives ``d . w_j, d . n1_j, d . n2_j`` and ``d . (origin - c_k)``."""
    S = fr.length.shape[1]
    q = origin[:, None, :] - centerline[:, :-1]  # (B, S, 3)
    qf = (q.repeat(1, 3, 1) * fr.axes).sum(-1)  # (B, 3 S): q . w, q . n1, q . n2
    qw, q1, q2 = qf[:, :S, None], qf[:, S:2 * S, None], qf[:, 2 * S:, None]
    qb = origin[:, None, :] - centerline  # (B, S + 1, 3)
    rr = (r * r)[:, None, None]
    L = fr.length[..., None]
    no_cyl = L <= 0
    masked = None if mask is None or bool(mask.all()) else ~mask[..., None]
    terms = _Rays(q1, q2, q1 * q1 + q2 * q2 - rr, -qw, L - qw, (qw < 0) | (qw > L),
                  _dot(qb, qb)[..., None] - rr, no_cyl if bool(no_cyl.any()) else None, masked)
    return terms, torch.cat([fr.axes, qb], dim=1)


def _cylinders(P: torch.Tensor, k: _Rays) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lo, hi)`` ``(b, S, R)``: each ray's interval in each segment's slab-clipped
    cylinder (empty: ``+inf, -inf``), from ``P``'s rows ``d . w, d . n1, d . n2``."""
    S = k.q1.shape[1]
    dw, d1, d2 = P[:, :S], P[:, S:2 * S], P[:, 2 * S:3 * S]
    A = torch.addcmul(d1 * d1, d2, d2)  # |d_perp|^2
    Bh = torch.addcmul(k.q1 * d1, k.q2, d2)
    disc = torch.addcmul(Bh * Bh, A, k.cyl_c, value=-1)
    # the stable pair of roots k / A, C / k with k = -Bh - sign(Bh) sqrt(disc)
    kk = -(Bh + disc.clamp_min(0.0).sqrt().copysign(Bh))
    t1 = kk / A
    t2 = torch.div(k.cyl_c, kk).nan_to_num_(nan=0.0, posinf=math.inf, neginf=-math.inf)  # 0 / 0
    lo, hi = torch.minimum(t1, t2), torch.maximum(t1, t2)
    par = A <= _PARALLEL
    empty = torch.where(par, k.cyl_c >= 0, disc < 0)
    lo.masked_fill_(par, -math.inf)
    hi.masked_fill_(par, math.inf)
    flat = dw.abs() <= _FLAT  # a ray normal to the axis: inside the slab or never
    inv = dw.reciprocal()
    ta, tb = k.neg_qw * inv, k.far_qw * inv
    lo = torch.maximum(lo, torch.minimum(ta, tb).masked_fill_(flat, -math.inf))
    hi = torch.minimum(hi, torch.maximum(ta, tb).masked_fill_(flat, math.inf))
    empty |= flat & k.off_slab
    empty |= lo > hi
    if k.no_cyl is not None:
        empty |= k.no_cyl
    return lo.masked_fill_(empty, math.inf), hi.masked_fill_(empty, -math.inf)


def _capsules(P: torch.Tensor, dd: torch.Tensor, k: _Rays
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """``(lo, hi)`` ``(b, S, R)``: each ray's interval in each segment's capsule, the
    union of the cylinder's and the two end balls' (``|o + t d - c_k| <= r``);
    ``dd (b, 1, R)`` is ``|d|^2``."""
    S = k.q1.shape[1]
    lo, hi = _cylinders(P, k)
    hb = P[:, 3 * S:]  # (b, S + 1, R): d . (o - c_k)
    disc = torch.addcmul(hb * hb, dd, k.ball_c, value=-1)
    sq = disc.clamp_min(0.0).sqrt()
    inv = -dd.reciprocal()
    lo_b, hi_b = (hb + sq).mul_(inv), (hb - sq).mul_(inv)  # (-hb -+ sq) / dd
    miss = disc < 0
    lo_b.masked_fill_(miss, math.inf)
    hi_b.masked_fill_(miss, -math.inf)
    lo = torch.minimum(lo, torch.minimum(lo_b[:, :-1], lo_b[:, 1:]))
    hi = torch.maximum(hi, torch.maximum(hi_b[:, :-1], hi_b[:, 1:]))
    if k.masked is not None:
        lo.masked_fill_(k.masked, math.inf)
        hi.masked_fill_(k.masked, -math.inf)
    return lo, hi


def _chain(t: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """The end of the union of the intervals ``(b, S, R)`` chained to ``t >= 0`` ``(b, R)``
    (``t`` if none): at most S passes, fewer once no range moves (the same answer)."""
    eps = _TOL * torch.finfo(t.dtype).eps
    for _ in range(lo.shape[1]):
        tol = t.nan_to_num(posinf=0.0).add_(1.0).mul_(eps)
        reach = torch.where(lo <= (t + tol)[:, None], hi, -math.inf).amax(1)
        nt = torch.maximum(t, reach)
        if torch.equal(nt, t):
            break
        t = nt
    return t


def _cast_block(d: torch.Tensor, M: torch.Tensor, k: _Rays, r: torch.Tensor,
                s0: torch.Tensor) -> torch.Tensor:
    """The ranges ``(b, R)`` (before the cap at the maximum range) of one block of rays
    ``d (b, R, 3)``; ``s0 (b, 1)`` the origin's signed distance past the bulkhead."""
    dT = d.transpose(1, 2).contiguous()  # (b, 3, R)
    P = torch.bmm(M, dT)  # (b, 4 S + 1, R)
    dd = torch.addcmul(torch.addcmul(dT[:, :1] * dT[:, :1], dT[:, 1:2], dT[:, 1:2]),
                       dT[:, 2:], dT[:, 2:])  # (b, 1, R)
    lo, hi = _capsules(P, dd, k)
    dn = P[:, 0]  # d . u: the bulkhead's normal is the first segment's axis
    tp = -s0 / dn  # the bulkhead crossing (only where dn != 0 is it used)
    behind = s0 < 0
    if bool(behind.any()):
        # the arm's side: never crossing (free for ever), crossing the wall, or entering
        # through the opening, which lies in the first capsule (so its interval holds tp)
        enter = torch.maximum(tp, hi[:, 0])
        t = _chain(torch.where(behind, torch.where(dn > 0, enter, math.inf), 0.0), lo, hi)
        t = torch.where(behind & (dn > 0) & ~_in_opening(P, k, r, tp), tp, t)
    else:
        t = _chain(torch.zeros_like(dn), lo, hi)
    # the pipe's side: going back out through the bulkhead plane within the chain
    back = ~behind & (dn < 0) & (tp <= t)
    if bool(back.any()):
        t = torch.where(back, torch.where(_in_opening(P, k, r, tp), math.inf, tp), t)
    return t


def _in_opening(P: torch.Tensor, k: _Rays, r: torch.Tensor, tp: torch.Tensor
                ) -> torch.Tensor:
    """``(b, R)`` bool: the ray crosses the bulkhead plane (at ``tp``) inside the opening."""
    S = k.q1.shape[1]
    # the crossing's offset from the mouth, in the first segment's frame (along it: 0)
    h1 = torch.addcmul(k.q1[:, 0], tp, P[:, S])
    h2 = torch.addcmul(k.q2[:, 0], tp, P[:, 2 * S])
    return torch.addcmul(h1 * h1, h2, h2) < (r * r)[:, None]


def cast_rays_pipe(
    origin: torch.Tensor,
    direction: torch.Tensor,
    centerline: torch.Tensor,
    mask: torch.Tensor | None,
    radius: torch.Tensor | float,
    max_range: torch.Tensor | float,
    *,
    frames: torch.Tensor | None = None,
) -> torch.Tensor:
    """Range along each ray to the first solid surface of a round pipe (analytic).

    Args:
        origin: ``(B, 3)`` [m] ray origins, in free space (inside the pipe or on the
            arm's side of the bulkhead); a ray from a solid point has range 0.
        direction: ``(B, R, 3)`` unit ray directions.
        centerline: ``(B, S + 1, 3)`` [m]; mask: ``(B, S)`` bool or None.
        radius: ``(B,)`` or float [m].
        max_range: ``(B,)`` or float [m].
        frames: ``pipe_frames(centerline)``, if the caller keeps it (computed here
            otherwise).

    Returns:
        ``(B, R)`` [m] range, ``max_range`` where no wall is closer.
    """
    r = _as_rows(radius, centerline)
    fr = _frames(centerline, frames)
    k, M = _ray_terms(origin.to(centerline.dtype), centerline, mask, r, fr)
    s0 = -k.neg_qw[:, 0]  # (B, 1)
    B, R = direction.shape[:2]
    S = fr.length.shape[1]
    out = torch.empty(B, R, dtype=centerline.dtype, device=centerline.device)
    for rows, cols in _blocks(B, R, S):
        out[rows, cols] = _cast_block(direction[rows, cols], M[rows], k.rows(rows), r[rows],
                                      s0[rows])
    mr = torch.as_tensor(max_range, dtype=out.dtype, device=out.device)
    return torch.minimum(out, mr[:, None] if mr.ndim == 1 else mr)


# ---------------------------------------------------------------- free space and clearance
def _project(points: torch.Tensor, fr: _Frames) -> torch.Tensor:
    """``(B, 3 S, N)`` the points ``(B, N, 3)`` in every segment's frame (``p - a_j`` along
    ``w_j``, ``n1_j``, ``n2_j``)."""
    return torch.baddbmm(fr.offset[..., None], fr.axes, points.transpose(1, 2), beta=-1)


def _sqrt(x: torch.Tensor) -> torch.Tensor:
    """``sqrt(x)`` of a squared distance, with the gradient 0 (not inf) at 0, as a
    norm's: ``x`` is raised to the smallest normal number first (no change to any sum
    with a length)."""
    return x.clamp_min(torch.finfo(x.dtype).tiny).sqrt()


def _segment_d2(P: torch.Tensor, length: torch.Tensor, mask: torch.Tensor | None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """From the projections ``P (b, 3 S, N)``: the squared distance to each (masked:
    ``inf``) segment ``(b, S, N)`` [m^2], and the distance to the first segment's axis
    line ``(b, N)`` [m]."""
    S = length.shape[1]
    pw, p1, p2 = P[:, :S], P[:, S:2 * S], P[:, 2 * S:]
    line2 = torch.addcmul(p1 * p1, p2, p2)  # squared distance to each axis line
    along = pw - torch.minimum(pw.clamp_min(0.0), length[..., None])
    d2 = torch.addcmul(line2, along, along)
    if mask is not None:
        d2 = d2.masked_fill(~mask[..., None], math.inf)
    return d2, _sqrt(line2[:, 0])


def _point_clearance(P: torch.Tensor, length: torch.Tensor, mask: torch.Tensor | None,
                     r: torch.Tensor) -> torch.Tensor:
    """:func:`pipe_point_clearance` from the projections ``P (b, 3 S, N)``."""
    d2, radial = _segment_d2(P, length, mask)
    r = r[:, None]
    s = P[:, 0]  # past the bulkhead: along the first segment from the mouth
    annulus = torch.hypot(s, (r - radial).clamp_min(0.0))  # |s| off the opening
    inner = r - _sqrt(d2.amin(1))
    L1 = length[:, :1]
    return torch.where(s < 0, torch.maximum(inner, torch.minimum(annulus, L1 - s)),
                       torch.minimum(inner, annulus))


def pipe_free(points: torch.Tensor, centerline: torch.Tensor, mask: torch.Tensor | None,
              radius: torch.Tensor | float, *, frames: torch.Tensor | None = None
              ) -> torch.Tensor:
    """``(B, N)`` bool: the point ``(B, N, 3)`` lies in the pipe's (open) free space
    (``frames``: as in :func:`cast_rays_pipe`)."""
    r = _as_rows(radius, points)[:, None]
    fr = _frames(centerline, frames)
    P = _project(points, fr)
    d2, radial = _segment_d2(P, fr.length, mask)
    s = P[:, 0]
    on_plane = (s == 0) & (radial < r)
    return (s < 0) | on_plane | ((s > 0) & (_sqrt(d2.amin(1)) < r))


def pipe_point_clearance(points: torch.Tensor, centerline: torch.Tensor,
                         mask: torch.Tensor | None, radius: torch.Tensor | float, *,
                         frames: torch.Tensor | None = None) -> torch.Tensor:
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

    ``frames``: as in :func:`cast_rays_pipe`.
    """
    r = _as_rows(radius, points)
    fr = _frames(centerline, frames)
    B, N = points.shape[:2]
    S = fr.length.shape[1]
    out = torch.empty(B, N, dtype=points.dtype, device=points.device)
    for rows, cols in _blocks(B, N, S):
        fb = _Frames(*(v[rows] for v in fr))
        P = _project(points[rows, cols], fb)
        out[rows, cols] = _point_clearance(P, fb.length, None if mask is None else mask[rows],
                                           r[rows])
    return out


def _link_bounds(Pf: torch.Tensor, length: torch.Tensor, mask: torch.Tensor | None,
                 r: torch.Tensor) -> torch.Tensor:
    """``(B, K)`` [m] a lower bound of the point clearance all along each link, from its
    ends' projections ``Pf (B, 3 S, K + 1)``.

    The distance to a segment is convex along a link, so at most its larger value at
    the ends; ``inner`` is at least ``r`` less the smallest of these over the segments.
    The point clearance is at least ``min(inner, |s|)`` (``annulus >= |s|``), and before
    the bulkhead at least ``max(inner, |s|)`` (``L_1 - s > |s|`` there); ``|s|`` along a
    link that does not meet the bulkhead plane is at least its smaller value at the ends.
    """
    d2, _ = _segment_d2(Pf, length, mask)
    inner = r[:, None] - _sqrt(torch.maximum(d2[..., :-1], d2[..., 1:]).amin(1))
    s0, s1 = Pf[:, 0, :-1], Pf[:, 0, 1:]
    plane = torch.where(s0 * s1 > 0, torch.minimum(s0.abs(), s1.abs()), 0.0)
    return torch.where((s0 < 0) & (s1 < 0), torch.maximum(inner, plane),
                       torch.minimum(inner, plane))


def _sampled(P0: torch.Tensor, dP: torch.Tensor, s: torch.Tensor, length: torch.Tensor,
             mask: torch.Tensor | None, r: torch.Tensor) -> torch.Tensor:
    """The smallest point clearance ``(b, K)`` over the samples ``P0 + s dP`` of each
    link (projections ``P0, dP (b, 3 S, K)``, ``s (n,)``)."""
    P = torch.addcmul(P0[..., None], dP[..., None], s)  # (b, 3 S, K, n)
    c = _point_clearance(P.flatten(2), length, mask, r)
    return c.view(*P0.shape[::2], -1).amin(-1)


def _pruned(Pf: torch.Tensor, s: torch.Tensor, length: torch.Tensor,
            mask: torch.Tensor | None, r: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """:func:`pipe_clearance` sampling only the links that can hold the minimum.

    A link's first sample less ``half`` bounds the minimum from above; a link whose
    lower bound (:func:`_link_bounds` less ``half``, less a margin over the rounding)
    is not below the least of these cannot hold it, and is skipped. The link that
    gives the least bound always holds a value no larger, so it is sampled: the result
    is the minimum over every link's samples, to the bit.
    """
    upper = (_point_clearance(Pf[..., :-1], length, mask, r) - half).amin(-1)
    margin = 64 * torch.finfo(Pf.dtype).eps * (1 + Pf.abs().amax((1, 2)) + r)
    todo = _link_bounds(Pf, length, mask, r) - half - margin[:, None] < upper[:, None]
    b, k = todo.nonzero(as_tuple=True)
    c = torch.empty(b.shape[0], dtype=Pf.dtype, device=Pf.device)
    for rows, _ in _blocks(b.shape[0], s.shape[0], length.shape[1]):
        bb, kk = b[rows], k[rows]
        P0 = Pf[bb, :, kk]  # (e, 3 S)
        dP = Pf[bb, :, kk + 1] - P0
        m = None if mask is None else mask[bb]
        c[rows] = _sampled(P0[..., None], dP[..., None], s, length[bb], m, r[bb])[:, 0]
    return torch.full_like(upper, math.inf).scatter_reduce(0, b, c - half[b, k], "amin")


def pipe_clearance(points: torch.Tensor, centerline: torch.Tensor, mask: torch.Tensor | None,
                   radius: torch.Tensor | float, *, samples: int = 33,
                   certified: bool = True, frames: torch.Tensor | None = None
                   ) -> torch.Tensor:
    """The minimum clearance of the arm's link segments in a pipe, ``(B,)`` [m].

    Args:
        points: ``(B, F, 3)`` [m] frame origins (consecutive points are link segments).
        centerline, mask, radius: the pipe batch.
        samples: points per link (both ends included), >= 2.
        certified: subtract ``h / 2`` per link (``h`` the sample spacing): the point
            clearance is 1-Lipschitz, so the result is a lower bound over the whole
            link; False: the minimum over the samples only.
        frames: as in :func:`cast_rays_pipe`.

    Returns:
        ``(B,)`` [m]; <= 0 where a link touches or crosses a wall. In large batches
        (``B K >= 64`` links) only the links that can hold the minimum are sampled
        (:func:`_pruned`); the result is the same, to the bit.
    """
    if samples < 2:
        raise ValueError("pipe_clearance: samples must be >= 2")
    r = _as_rows(radius, points)
    fr = _frames(centerline, frames)
    B, K = points.shape[0], points.shape[1] - 1
    s = torch.linspace(0.0, 1.0, samples, dtype=points.dtype, device=points.device)
    half = torch.linalg.vector_norm(points[:, 1:] - points[:, :-1], dim=-1) / (
        2 * (samples - 1)) if certified else torch.zeros_like(points[:, 1:, 0])
    Pf = _project(points, fr)  # (B, 3 S, F): the frame points in every segment's frame
    if B * K >= _PRUNE_AT:
        return _pruned(Pf, s, fr.length, mask, r, half)
    P0 = Pf[..., :-1]
    return (_sampled(P0, Pf[..., 1:] - P0, s, fr.length, mask, r) - half).amin(-1)
