"""The multi-segment trajectory planned from the exploring sensor (section 2, eqs. 2-4).

After each segment is tracked the sensor scans again and the next segment
starts where the last one ended, along the scan's heading. ``phi_i`` is the
signed angle between consecutive segments (eq. 2 gives only its magnitude;
the fuzzy rules need a sign: positive is counter-clockwise about the base z
axis). ``psi_e`` (eq. 4) is the angle between the first segment and X_e, and
``psi_j,max`` (eq. 3) the cone limit of each link.

Two planners share this state:

* ``bisector`` (the paper): each segment runs along the bisector of the
  interval at maximum range.
* ``centered`` (the default): the same heading, then the segment's end point
  is moved across the heading to the middle of the walls the same scan saw
  near it (or ``d_r / 2`` from the one wall it saw). A bisector at a bend passes
  close to the inner corner; centring keeps the path, which the links follow,
  away from it. It uses the scan's ranges only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch

from hintik.errors import ConfigError, UnknownNameError
from hintik.sensor import Heading, Scan

__all__ = [
    "PlannerConfig",
    "Path",
    "Projection",
    "PLANNERS",
    "new_path",
    "append_segment",
    "advance",
    "project",
    "psi_max",
    "signed_angle",
]

PLANNERS = ("centered", "bisector")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner.

    Attributes:
        kind: ``"centered"`` (default) or ``"bisector"`` (the paper as written).
        segment_length: t_s [m] the nominal length of each segment.
        step_length: [m] the end-effector's advance along the path per control step.
        standoff: [m] a segment ends at least this far short of the range measured along it.
        lookahead: [m] half-width of the band of scan points, around the segment's end,
            that the centring reads.
        max_segments: capacity of the path.
        depth: [m] path length to travel before the episode counts as ``reached``;
            ``inf``: go as far as the arm can (the episode then ends ``blocked``).
    """

    kind: str = "centered"
    segment_length: float = 0.25
    step_length: float = 0.005
    standoff: float = 0.1
    lookahead: float = 0.15
    max_segments: int = 64
    depth: float = math.inf

    def __post_init__(self) -> None:
        if self.kind not in PLANNERS:
            raise UnknownNameError("planner", self.kind, PLANNERS)
        for name in ("segment_length", "step_length", "lookahead"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"planner.{name} must be a finite positive number, got {v!r}")
        if self.step_length > self.segment_length:
            raise ConfigError("planner.step_length must not exceed planner.segment_length")
        if not (self.depth > 0):
            raise ConfigError(f"planner.depth must be positive, got {self.depth!r}")


@dataclass(frozen=True)
class Path:
    """Batched planned paths.

    Attributes:
        vertices: ``(B, S + 1, 3)`` [m] segment start points (vertex k starts segment k).
        dirs: ``(B, S, 3)`` unit segment directions u_si^b.
        lengths: ``(B, S)`` [m] segment lengths (0 for unused slots).
        phi: ``(B, S)`` [rad] signed phi_i between segment i-1 and i (phi_1 = 0).
        count: ``(B,)`` number of segments planned.
        seg: ``(B,)`` index of the segment the end-effector tracks.
        s: ``(B,)`` [m] progress along it.
        travelled: ``(B,)`` [m] path length tracked so far.
    """

    vertices: torch.Tensor
    dirs: torch.Tensor
    lengths: torch.Tensor
    phi: torch.Tensor
    count: torch.Tensor
    seg: torch.Tensor
    s: torch.Tensor
    travelled: torch.Tensor

    @property
    def batch(self) -> int:
        return self.vertices.shape[0]

    def _take(self, t: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        ar = torch.arange(self.batch, device=idx.device)
        return t[ar, idx]

    @property
    def target(self) -> torch.Tensor:
        """``(B, 3)`` [m] p_d, the current desired end-effector position."""
        return self._take(self.vertices, self.seg) + self.s[:, None] * self._take(
            self.dirs, self.seg
        )

    @property
    def x_prime(self) -> torch.Tensor:
        """``(B,)`` x' of eq. (15): progress / segment length, in [0, 1]."""
        L = self._take(self.lengths, self.seg)
        return (self.s / L.clamp_min(1e-12)).clamp(0.0, 1.0)

    @property
    def current_dir(self) -> torch.Tensor:
        """``(B, 3)`` direction of the segment being tracked."""
        return self._take(self.dirs, self.seg)

    @property
    def current_phi(self) -> torch.Tensor:
        """``(B,)`` [rad] phi_i of the segment being tracked."""
        return self._take(self.phi, self.seg)

    @property
    def segment_done(self) -> torch.Tensor:
        """``(B,)`` True where the end-effector reached the end of its segment."""
        return self.s >= self._take(self.lengths, self.seg) - 1e-12


def signed_angle(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Signed angle from ``u`` to ``v`` ``(..., 3)``: eq. (2)'s magnitude, sign of the z turn."""
    cross = torch.linalg.cross(u, v, dim=-1)
    dot = (u * v).sum(-1)
    mag = torch.atan2(torch.linalg.vector_norm(cross, dim=-1), dot)
    return torch.where(cross[..., 2] < 0, -mag, mag)


def psi_max(diameter: torch.Tensor, link_lengths: torch.Tensor) -> torch.Tensor:
    """Eq. (3): psi_j,max = asin(d_r / (2 a_j)), pi/2 where d_r >= 2 a_j.

    Args:
        diameter: ``(B,)`` [m]; link_lengths: ``(n,)`` [m].

    Returns:
        ``(B, n)`` [rad].
    """
    ratio = diameter[:, None] / (2 * link_lengths[None, :].clamp_min(1e-12))
    return torch.asin(ratio.clamp(max=1.0))


def new_path(batch: int, capacity: int, start: torch.Tensor) -> Path:
    """An empty path starting at ``start`` ``(B, 3)``."""
    dt, dev = start.dtype, start.device
    S = capacity
    vertices = torch.zeros(batch, S + 1, 3, dtype=dt, device=dev)
    vertices[:, 0] = start
    dirs = torch.zeros(batch, S, 3, dtype=dt, device=dev)
    dirs[:, :, 0] = 1.0
    z = torch.zeros(batch, S, dtype=dt, device=dev)
    zi = torch.zeros(batch, dtype=torch.long, device=dev)
    zf = torch.zeros(batch, dtype=dt, device=dev)
    return Path(
        vertices=vertices,
        dirs=dirs,
        lengths=z.clone(),
        phi=z.clone(),
        count=zi,
        seg=zi.clone(),
        s=zf,
        travelled=zf.clone(),
    )


def _center(
    config: PlannerConfig,
    scan: Scan,
    start: torch.Tensor,
    u: torch.Tensor,
    length: torch.Tensor,
    diameter: torch.Tensor,
) -> torch.Tensor:
    """Direction to the middle of the walls seen around the segment's end (the default)."""
    pts = scan.points.reshape(scan.points.shape[0], -1, 3)
    hit = scan.hit.reshape(pts.shape[0], -1)
    n = torch.stack([-u[:, 1], u[:, 0], torch.zeros_like(u[:, 0])], dim=-1)
    rel = pts - start[:, None, :]
    a = (rel * u[:, None, :]).sum(-1)
    b = (rel * n[:, None, :]).sum(-1)
    band = hit & ((a - length[:, None]).abs() <= config.lookahead)
    inf = torch.full_like(b, math.inf)
    left = torch.where(band & (b > 0), b, inf).amin(-1)
    right = torch.where(band & (b < 0), -b, inf).amin(-1)
    half = diameter / 2
    has_l, has_r = torch.isfinite(left), torch.isfinite(right)
    shift = torch.where(
        has_l & has_r,
        (left - right) / 2,
        torch.where(has_l, left - half, torch.where(has_r, half - right, torch.zeros_like(left))),
    )
    # never shift by more than the free half-width on the side it moves to
    shift = shift.clamp(-half, half)
    end = start + length[:, None] * u + shift[:, None] * n
    d = end - start
    return d / torch.linalg.vector_norm(d, dim=-1, keepdim=True).clamp_min(1e-12)


def append_segment(
    path: Path,
    config: PlannerConfig,
    heading: Heading,
    scan: Scan,
    diameter: torch.Tensor,
    mask: torch.Tensor,
) -> tuple[Path, torch.Tensor]:
    """Plan the next segment where ``mask`` is True; the end-effector moves onto it.

    Args:
        heading: the sensor's heading from ``scan``; diameter: ``(B,)`` [m] d_r.
        mask: ``(B,)`` bool, the episodes to replan.

    Returns:
        The new path and a ``(B,)`` bool: True where no segment could be planned (no
        opening, a dead end closer than ``standoff``, or the path is full); the path is
        unchanged there.
    """
    B = path.batch
    ar = torch.arange(B, device=mask.device)
    first = path.count == 0
    start = torch.where(
        first[:, None],
        path.vertices[:, 0],
        path.vertices[ar, path.count.clamp_min(1) - 1]
        + path.lengths[ar, path.count.clamp_min(1) - 1, None]
        * path.dirs[ar, path.count.clamp_min(1) - 1],
    )
    length = torch.minimum(
        torch.full_like(heading.opening, config.segment_length), heading.opening - config.standoff
    )
    u = heading.direction
    if config.kind == "centered":
        u = _center(config, scan, start, u, length.clamp_min(config.step_length), diameter)
    fail = mask & (
        ~heading.ok | (length < config.step_length) | (path.count >= path.lengths.shape[1])
    )
    do = mask & ~fail
    k = path.count.clamp(max=path.lengths.shape[1] - 1)
    prev_dir = path.dirs[ar, (path.count - 1).clamp_min(0)]
    phi_new = torch.where(first, torch.zeros_like(length), signed_angle(prev_dir, u))
    vertices = path.vertices.clone()
    dirs = path.dirs.clone()
    lengths = path.lengths.clone()
    phi = path.phi.clone()
    vertices[ar[do], k[do]] = start[do]
    dirs[ar[do], k[do]] = u[do]
    lengths[ar[do], k[do]] = length[do]
    phi[ar[do], k[do]] = phi_new[do]
    count = torch.where(do, path.count + 1, path.count)
    seg = torch.where(do, k, path.seg)
    s = torch.where(do, torch.zeros_like(path.s), path.s)
    return replace(
        path, vertices=vertices, dirs=dirs, lengths=lengths, phi=phi, count=count, seg=seg, s=s
    ), fail


def advance(path: Path, config: PlannerConfig, mask: torch.Tensor) -> Path:
    """Move p_d one step along the current segment where ``mask`` is True (not past its end)."""
    L = path.lengths[torch.arange(path.batch, device=mask.device), path.seg]
    step = torch.minimum(torch.full_like(path.s, config.step_length), (L - path.s).clamp_min(0))
    step = torch.where(mask, step, torch.zeros_like(step))
    return replace(path, s=path.s + step, travelled=path.travelled + step)


@dataclass(frozen=True)
class Projection:
    """Points projected onto the planned path.

    Attributes:
        seg: ``(B, K)`` index of the nearest segment.
        arc: ``(B, K)`` [m] arc length of the projection from the path's start; negative
            before the mouth (on the first segment's backward extension).
        t: ``(B, K)`` [m] position along that segment.
        side: ``(B, K)`` [m] signed distance from the segment's line, > 0 to the left
            ("above" the path in Table 3).
        dist: ``(B, K)`` [m] distance to the path.
    """

    seg: torch.Tensor
    arc: torch.Tensor
    t: torch.Tensor
    side: torch.Tensor
    dist: torch.Tensor


def project(path: Path, points: torch.Tensor) -> Projection:
    """Project ``points`` ``(B, K, 3)`` onto the segments planned so far (the controller's view)."""
    B, K, _ = points.shape
    S = path.lengths.shape[1]
    v = path.vertices[:, :S]  # (B, S, 3)
    d = path.dirs
    L = path.lengths
    used = torch.arange(S, device=points.device)[None, :] < path.count.clamp_min(1)[:, None]
    rel = points[:, :, None, :] - v[:, None, :, :]  # (B, K, S, 3)
    t = (rel * d[:, None]).sum(-1)
    lo = torch.where(torch.arange(S, device=points.device) == 0, -math.inf, 0.0)
    lo = lo.to(points.dtype)[None, None, :]
    last = (path.count.clamp_min(1) - 1)[:, None, None]
    is_last = torch.arange(S, device=points.device)[None, None, :] == last
    hi = torch.where(is_last, torch.full_like(t, math.inf), L[:, None, :].expand_as(t))
    tc = torch.maximum(torch.minimum(t, hi), lo.expand_as(t))
    foot = v[:, None] + tc[..., None] * d[:, None]
    dist = torch.linalg.vector_norm(points[:, :, None, :] - foot, dim=-1)
    dist = torch.where(used[:, None, :], dist, torch.full_like(dist, math.inf))
    dmin, k = dist.min(-1)  # (B, K)
    cum = torch.cumsum(L, dim=1) - L  # arc at each segment start
    tk = tc.gather(2, k[..., None])[..., 0]
    arc = cum.gather(1, k) + tk
    dk = d.gather(1, k[..., None].expand(B, K, 3))
    relk = rel.gather(2, k[..., None, None].expand(B, K, 1, 3))[:, :, 0]
    side = dk[..., 0] * relk[..., 1] - dk[..., 1] * relk[..., 0]
    return Projection(seg=k, arc=arc, t=tk, side=side, dist=dmin)
