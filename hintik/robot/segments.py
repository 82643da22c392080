"""Distances between segments and points in 3-D, batched: the kernels both sides use (the
robot side for its bodies, the simulator for its evaluation, :mod:`hintik.sim.geometry`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

__all__ = ["closest_points", "point_segment_distance", "segment_distance"]

_EPS = 1e-12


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
