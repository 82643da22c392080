"""The critical point of an arm (its point nearest the solid) for the map-aware ``distance``
controller: against planar walls exactly, against round pipes from samples along the
links. Only the simulator's :class:`~hintik.sim.world.World` and the cheating ``distance``
controller use these; no map-free controller ever does.
"""

from __future__ import annotations

import math

import torch

from hintik.sim.geometry import closest_points

__all__ = ["CriticalPoint", "critical_point", "pipe_critical_point", "link_samples",
           "nearest_sample"]

_EPS = 1e-12


class CriticalPoint:
    """The point of the arm closest to any wall, per episode.

    Attributes:
        distance: ``(B,)`` [m] link-wall distance (inf where there is no wall).
        segment: ``(B,)`` index s of the link segment ``points[s] -> points[s+1]`` it lies on.
        u: ``(B,)`` its parameter in [0, 1] along that segment.
        point: ``(B, 3)`` [m] the critical point on the arm.
        wall_point: ``(B, 3)`` [m] the nearest point of the nearest wall.
        normal: ``(B, 3)`` unit vector from the wall point to the arm point (0 where d = 0).
    """

    __slots__ = ("distance", "segment", "u", "point", "wall_point", "normal")

    def __init__(self, distance, segment, u, point, wall_point, normal) -> None:
        self.distance = distance
        self.segment = segment
        self.u = u
        self.point = point
        self.wall_point = wall_point
        self.normal = normal


def critical_point(
    points: torch.Tensor, walls: torch.Tensor, wall_mask: torch.Tensor | None
) -> CriticalPoint:
    """The critical point of every episode: links ``(B, F-1)`` x walls ``(B, W)``.

    Args:
        points: ``(B, F, 3)`` [m] frame origins (consecutive points are link segments).
        walls: ``(B, W, 2, 3)`` [m] wall segments; wall_mask: ``(B, W)`` bool or None.
    """
    B, F, _ = points.shape
    W = walls.shape[1]
    d, u, pc, qc = closest_points(
        points[:, :-1, None], points[:, 1:, None], walls[:, None, :, 0], walls[:, None, :, 1]
    )  # (B, F-1, W), (B, F-1, W, 3)
    if wall_mask is not None:
        d = torch.where(wall_mask[:, None, :], d, torch.full_like(d, math.inf))
    k = d.flatten(1).argmin(-1)  # (B,)
    ar = torch.arange(B, device=points.device)
    seg, w = k // W, k % W
    dist = d[ar, seg, w]
    p, q = pc[ar, seg, w], qc[ar, seg, w]
    diff = p - q
    norm = torch.linalg.vector_norm(diff, dim=-1, keepdim=True)
    normal = torch.where(norm > _EPS, diff / norm.clamp_min(_EPS), torch.zeros_like(diff))
    return CriticalPoint(dist, seg, u[ar, seg, w], p, q, normal)


def _bulkhead(centerline: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    m = centerline[:, 0]
    u = centerline[:, 1] - m
    return m, u / torch.linalg.vector_norm(u, dim=-1, keepdim=True)


def _nearest_on_centerline(x: torch.Tensor, centerline: torch.Tensor,
                           mask: torch.Tensor | None) -> torch.Tensor:
    """``(B, N, 3)`` the point of the (masked) centerline polyline nearest each ``x``."""
    a = centerline[:, None, :-1, :]
    e = centerline[:, None, 1:, :] - a
    rel = x[:, :, None, :] - a
    t = ((rel * e).sum(-1) / (e * e).sum(-1).clamp_min(1e-30)).clamp(0, 1)
    c = a + t[..., None] * e  # (B, N, S, 3)
    d2 = ((x[:, :, None, :] - c) ** 2).sum(-1)
    if mask is not None:
        d2 = d2.masked_fill(~mask[:, None, :], math.inf)
    k = d2.argmin(-1)  # (B, N)
    return c.gather(2, k[..., None, None].expand(*k.shape, 1, 3))[:, :, 0]


def _wall_points(x: torch.Tensor, centerline: torch.Tensor, mask: torch.Tensor | None,
                 r: torch.Tensor) -> torch.Tensor:
    """``(B, N, 3)`` the nearer of two solid points for each ``x``: the pipe wall radially
    out from its nearest centerline point (past the bulkhead only), and the nearest
    point of the bulkhead's solid face (the plane outside the opening)."""
    c = _nearest_on_centerline(x, centerline, mask)
    out = x - c
    rho = torch.linalg.vector_norm(out, dim=-1, keepdim=True)
    m, u = _bulkhead(centerline)
    v = x - m[:, None, :]
    s = (v * u[:, None, :]).sum(-1, keepdim=True)
    across = v - s * u[:, None, :]
    rad = torch.linalg.vector_norm(across, dim=-1, keepdim=True)
    # a direction across the axis where x is on it (any will do: the rim is a circle)
    any_dir = torch.linalg.cross(u, torch.roll(u, 1, dims=-1), dim=-1)[:, None, :]
    unit = torch.where(rad > _EPS, across / rad.clamp_min(_EPS), any_dir)
    wall = torch.where(rho > _EPS, c + r * out / rho.clamp_min(_EPS), c + r * unit)
    rr = r.expand_as(rad)
    face = m[:, None, :] + torch.where(rad >= rr, across, rr * unit)
    # before the bulkhead the radial point of the mouth lies in free space, not solid
    d_wall = torch.linalg.vector_norm(x - wall, dim=-1).masked_fill(s[..., 0] < 0, math.inf)
    d_face = torch.linalg.vector_norm(x - face, dim=-1)
    return torch.where((d_face < d_wall)[..., None], face, wall)


def link_samples(points: torch.Tensor, samples: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``samples`` points along every link of ``points`` ``(B, F, 3)`` (both ends
    included): ``(x (B, (F - 1) * samples, 3), s (samples,))``, link by link."""
    s = torch.linspace(0.0, 1.0, samples, dtype=points.dtype, device=points.device)
    p0, p1 = points[:, :-1, None, :], points[:, 1:, None, :]
    return (p0 + s[:, None] * (p1 - p0)).reshape(points.shape[0], -1, 3), s


def nearest_sample(x: torch.Tensor, wall: torch.Tensor, s: torch.Tensor) -> CriticalPoint:
    """The critical point among the link samples ``x`` (:func:`link_samples`) given each
    sample's nearest solid point ``wall`` (same shape): the sample nearest its own."""
    d = torch.linalg.vector_norm(x - wall, dim=-1)
    k = d.argmin(-1)
    ar = torch.arange(x.shape[0], device=x.device)
    p, q = x[ar, k], wall[ar, k]
    diff = p - q
    norm = torch.linalg.vector_norm(diff, dim=-1, keepdim=True)
    normal = torch.where(norm > _EPS, diff / norm.clamp_min(_EPS), torch.zeros_like(diff))
    n = s.numel()
    return CriticalPoint(d[ar, k], k // n, s[k % n], p, q, normal)


def pipe_critical_point(points: torch.Tensor, centerline: torch.Tensor,
                        mask: torch.Tensor | None, radius: torch.Tensor,
                        samples: int = 33) -> CriticalPoint:
    """The critical point of every episode in a round pipe, among ``samples`` points per
    link (both ends included): the sample nearest its nearest solid point.

    Args:
        points: ``(B, F, 3)`` [m] frame origins; centerline ``(B, S + 1, 3)``, mask
            ``(B, S)`` and radius ``(B,)``: the pipe batch (:mod:`hintik.sim.spaces.pipe`).
    """
    x, s = link_samples(points, samples)
    r = radius.to(points.dtype)[:, None, None]
    return nearest_sample(x, _wall_points(x, centerline, mask, r), s)
