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
from dataclasses import dataclass, fields, replace

import torch

from hintik._chunks import row_blocks
from hintik.errors import ConfigError, UnknownNameError
from hintik.robot.scan import Heading, Scan

__all__ = [
    "PlannerConfig",
    "Path",
    "Projection",
    "PLANNERS",
    "new_path",
    "append_segment",
    "plan_segment",
    "max_turn",
    "advance",
    "project",
    "psi_max",
    "signed_angle",
    "turn_axes",
    "window",
    "Segments",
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
        corridor: fraction of d_r / 2 (by default the guard's ``cone_margin``): the
            half-width of the corridor the arm's links may use around the path. A new
            segment that turns by ``phi`` needs ``w = min(corridor d_r / 2,
            (a_max / 2) tan(phi / 2))`` beside it, how far the longest link bows
            following the turn: no point the scan hit may lie within ``w`` beside it
            (it is shortened until none does; where it cannot, the episode stops
            ``dead_end``; a straight continuation needs only the standoff), and a turn
            ``phi`` between segments sharper than ``2 asin(corridor d_r / a_max)``, the
            turn at which the longest link, its ends on the two segments, bows to the
            inner corner of the tube around the path (:func:`max_turn`), is not
            followed: the segment goes on straight ahead, ``standoff`` short of what the
            scan hit (a dead end's cap, a sharp bend's outer wall), and where that
            leaves less than a step the episode stops (``sharp_turn``). The default, 0.9,
            is the guard's default ``cone_margin`` (:meth:`hintik.RunConfig.with_safety`
            sets it to the run's); ``None``: neither check, as the
            paper is written (:meth:`hintik.RunConfig.without_safety`).
        aim: the first segment starts along the start's aim: where the first scan's
            chosen interval (the bisector of its maximum-range rays) reaches the sweep's
            edge, does not hold the ray along X_e, and lies on a side where the start's
            survey saw no wall beside the start, and that ray is open (at least the
            sensor's ``min_opening``; a first segment shorter than a step then stops the
            run ``no_opening``), the first heading is X_e
            (:meth:`hintik.robot.scan.Sensor.heading`,
            :func:`hintik.robot.online.open_sides`; centred like any segment). From a start
            outside the mouth the maximum-range rays are those beside the tube. It needs
            the survey (``sensor.survey``, taken where ``scan_memory`` or
            ``locate_mouth`` is on): without one it is off. ``False``: the bisector, as
            the paper is written (:meth:`hintik.RunConfig.without_safety`).
    """

    kind: str = "centered"
    segment_length: float = 0.25
    step_length: float = 0.005
    standoff: float = 0.1
    lookahead: float = 0.15
    max_segments: int = 64
    depth: float = math.inf
    corridor: float | None = 0.9
    aim: bool = True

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
        if self.corridor is not None and not (0 < self.corridor <= 1):
            raise ConfigError(f"planner.corridor must be in (0, 1] or None, got "
                              f"{self.corridor!r}")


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
        first: ``(B,)`` global index of slot 0 (non-zero in a :func:`window`); only slot 0
            of a path whose ``first`` is 0 extends backward past the mouth.
        arc0: ``(B,)`` [m] arc length at the start of slot 0.
    """

    vertices: torch.Tensor
    dirs: torch.Tensor
    lengths: torch.Tensor
    phi: torch.Tensor
    count: torch.Tensor
    seg: torch.Tensor
    s: torch.Tensor
    travelled: torch.Tensor
    first: torch.Tensor | None = None
    arc0: torch.Tensor | None = None

    @property
    def batch(self) -> int:
        return self.vertices.shape[0]

    def rows(self, index: torch.Tensor) -> Path:
        """The paths of episodes ``index`` (``(B',)`` long)."""
        return replace(self, **{
            f.name: v[index] for f in fields(self) if (v := getattr(self, f.name)) is not None
        })

    def follow(self, path: Path) -> Path:
        """This path (a :func:`window` of ``path`` taken earlier, its segments unchanged
        since) with ``path``'s current segment and progress."""
        seg = path.seg if self.first is None else path.seg - self.first
        return replace(self, seg=seg, s=path.s, travelled=path.travelled)

    def put_rows(self, index: torch.Tensor, part: Path) -> Path:
        """This path with the episodes ``index`` replaced by ``part`` (``part.batch`` rows)."""
        return replace(self, **{
            f.name: v.index_copy(0, index, getattr(part, f.name))
            for f in fields(self) if (v := getattr(self, f.name)) is not None
        })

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
    def segment_done(self) -> torch.Tensor:
        """``(B,)`` True where the end-effector reached the end of its segment."""
        return self.s >= self._take(self.lengths, self.seg) - 1e-12


def signed_angle(u: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Signed angle from ``u`` to ``v`` ``(..., 3)``: eq. (2)'s magnitude, sign of the z turn."""
    cross = torch.linalg.cross(u, v, dim=-1)
    dot = (u * v).sum(-1)
    mag = torch.atan2(torch.linalg.vector_norm(cross, dim=-1), dot)
    return torch.where(cross[..., 2] < 0, -mag, mag)


def turn_axes(path: Path) -> torch.Tensor:
    """``(B, S, 3)`` the unit normal of the plane of each turn phi_i (eq. 2), from segment
    i-1 to segment i: ``u_{i-1} x u_i`` normalised (its sense makes the turn positive
    about it); zero for the first segment, unused slots and straight continuations.
    For a planar path it is +-z, and ``phi`` carries the same sign."""
    d = path.dirs
    prev = torch.cat([d[:, :1], d[:, :-1]], dim=1)
    n = torch.linalg.cross(prev, d, dim=-1)
    norm = torch.linalg.vector_norm(n, dim=-1, keepdim=True)
    used = (torch.arange(d.shape[1], device=d.device)[None, :] < path.count[:, None])
    ok = (norm > 1e-12) & used[..., None]
    return torch.where(ok, n / torch.where(ok, norm, torch.ones_like(norm)),
                       torch.zeros_like(n))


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


def _wall_at(a: torch.Tensor, b: torch.Tensor, m: torch.Tensor, at: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Lateral distance of one side's wall at ``a = at``, from the scan points ``(a, b)``.

    A least-squares line b(a) through the side's points in the band, evaluated at the
    segment's end: the nearest point of the band would sit at the band's edge when the
    heading is tilted, and move the end off the middle by ``lookahead * tan(tilt)``.
    With fewer than two points (or all at one ``a``) the mean is used.

    Returns:
        ``(b_at (B,), slope (B,), seen (B,) bool)``.
    """
    w = m.to(a.dtype)
    cnt = w.sum(-1)
    sa, sb = (w * a).sum(-1), (w * b).sum(-1)
    safe = cnt.clamp_min(1)
    ma, mb = sa / safe, sb / safe
    da = (a - ma[:, None]) * w
    var = (da * da).sum(-1)
    cov = (da * (b - mb[:, None])).sum(-1)
    fit = (cnt >= 2) & (var > 1e-12 * cnt.clamp_min(1))
    slope = torch.where(fit, cov / torch.where(fit, var, torch.ones_like(var)), 0.0)
    return mb + slope * (at - ma), slope, cnt > 0


def _across_axes(u: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two unit vectors across the unit heading ``u`` ``(B, 3)``: ``n1``, ``u`` turned left
    in the x-y plane (as it is for a heading in the plane, unit; normalised otherwise;
    the y axis for a vertical heading), and ``n2 = u x n1``."""
    n1 = torch.stack([-u[:, 1], u[:, 0], torch.zeros_like(u[:, 0])], dim=-1)
    flat = (u[:, 2] == 0)[:, None]
    norm = torch.linalg.vector_norm(n1, dim=-1, keepdim=True)
    vertical = norm <= 1e-9
    unit = n1 / torch.where(vertical, torch.ones_like(norm), norm)
    n1 = torch.where(flat, n1, torch.where(vertical, torch.tensor([0.0, 1.0, 0.0],
                                                                  dtype=u.dtype,
                                                                  device=u.device), unit))
    return n1, torch.linalg.cross(u, n1, dim=-1)


def _along_across(scan: Scan, start: torch.Tensor, u: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor,
                             torch.Tensor, torch.Tensor]:
    """The scan's points relative to ``start`` ``(B, 3)``: along the unit ``u`` ``(B, 3)``
    and across it, along ``n1`` and ``n2`` (:func:`_across_axes`), each ``(B, H)``;
    ``(B, H)`` bool, which of them are hits; and ``n1``, ``n2`` ``(B, 3)``. A planar
    scan of a planar space has every point at ``c = 0``."""
    pts = scan.points.reshape(scan.points.shape[0], -1, 3)
    hit = scan.hit.reshape(pts.shape[0], -1)
    n1, n2 = _across_axes(u)
    rel = pts - start[:, None, :]
    return ((rel * u[:, None, :]).sum(-1), (rel * n1[:, None, :]).sum(-1),
            (rel * n2[:, None, :]).sum(-1), hit, n1, n2)


def _free_length(scan: Scan, start: torch.Tensor, u: torch.Tensor, standoff: float,
                 diameter: torch.Tensor) -> torch.Tensor:
    """Longest segment from ``start`` along ``u`` whose end keeps ``standoff`` from every
    hit in its way.

    A hit ahead of the start at ``a`` along ``u`` and ``rho`` across it, with ``rho <
    min(standoff, d_r / 4)``, bounds the length by ``a - sqrt(standoff^2 - rho^2)``.
    Hits farther across are the walls beside the way: a segment on the axis of a tube
    is ``d_r / 2`` from them, so a standoff wider than that would forbid every
    segment in a narrow tube (a round pipe's two-axis scan sees its walls all around
    the sensor); ``d_r / 4`` leaves room for a start off the axis by as much.
    """
    a, b, c, hit, _, _ = _along_across(scan, start, u)
    rho = torch.hypot(b, c)  # |b| exactly where c = 0
    width = torch.clamp(diameter / 4, max=standoff)[:, None]
    near = hit & (rho < width) & (a > 0)
    bound = a - torch.sqrt((standoff**2 - rho * rho).clamp_min(0))
    return torch.where(near, bound, torch.full_like(bound, math.inf)).amin(-1)


def _corridor_length(scan: Scan, start: torch.Tensor, u: torch.Tensor, length: torch.Tensor,
                     w: torch.Tensor) -> torch.Tensor:
    """The longest length up to ``length`` whose end keeps ``w`` ``(B,)`` from every hit
    beside or behind it, the segment not passing one on its way; -1 where there is none.

    A hit at ``a`` along ``u`` and ``rho`` across it with ``rho < w`` forbids ends in
    ``(a, a + s)``, ``s = sqrt(w^2 - rho^2)``: past the hit's foot, within ``w`` of it (a
    hit ahead of the end is the standoff's: the links follow behind the end-effector,
    they do not pass it). Hits ahead of the start (``a > 0``) bound the length by
    ``a``, those beside or behind it whose ball the start is in must be left: the
    length is then at least ``a + s``.
    """
    a, b, c, hit, _, _ = _along_across(scan, start, u)
    rho = torch.hypot(b, c)
    near = hit & (rho < w[:, None])
    s = torch.sqrt((w[:, None] ** 2 - rho * rho).clamp_min(0))
    ahead = near & (a > 0)
    around = near & ~ahead & (a + s > 0)
    top = torch.where(ahead, a, torch.full_like(a, math.inf)).amin(-1)
    top = torch.minimum(top, length)
    bottom = torch.where(around, a + s, torch.zeros_like(a)).amax(-1)
    return torch.where(bottom <= top, top, torch.full_like(top, -1.0))


def max_turn(diameter: torch.Tensor, link_lengths: torch.Tensor, corridor: float
             ) -> torch.Tensor:
    """``(B,)`` [rad] the sharpest turn between segments the arm follows inside its corridor.

    In a tube of diameter d_r around the path (mitred, as :func:`hintik.sim.spaces.tube.tube`
    builds it) the inner corner of a turn ``phi`` lies ``(d_r / 2) / cos(phi / 2)`` from
    the vertex. A link of length a with its ends on the two segments bows at most
    ``(a / 2) tan(phi / 2)`` off the vertex toward it (the vertex at its middle); within
    ``corridor`` of that distance: ``sin(phi / 2) <= corridor d_r / a``, for the longest
    link (eq. (3)'s ratio, doubled).
    """
    ratio = corridor * diameter / link_lengths.max().clamp_min(1e-12)
    return 2 * torch.asin(ratio.clamp(max=1.0))


def _shift(config: PlannerConfig, a: torch.Tensor, b: torch.Tensor, side: torch.Tensor,
           band: torch.Tensor, length: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """``(B,)`` [m] the shift along one axis across the heading to the middle of the walls
    seen on its two sides (``side`` ``(B, H)`` bool: the hits nearer that axis than the
    other), or ``d_r / 2`` from the one wall seen; at most ``d_r / 2``."""
    left, sl, has_l = _wall_at(a, b, band & side & (b > 0), length)
    right, sr, has_r = _wall_at(a, -b, band & side & (b < 0), length)
    # d_r / 2 from a single wall, measured across the wall, not across the heading
    half_l = half * torch.sqrt(1 + sl * sl)
    half_r = half * torch.sqrt(1 + sr * sr)
    shift = torch.where(
        has_l & has_r,
        (left - right) / 2,
        torch.where(has_l, left - half_l,
                    torch.where(has_r, half_r - right, torch.zeros_like(left))),
    )
    # never shift by more than the free half-width on the side it moves to
    return shift.clamp(-half, half)


def _center(
    config: PlannerConfig,
    scan: Scan,
    start: torch.Tensor,
    u: torch.Tensor,
    length: torch.Tensor,
    diameter: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Direction and length to the middle of the walls seen around the segment's end.

    Across the heading there are two axes, ``n1`` (in the x-y plane) and ``n2``: each
    hit in the band counts for the one it lies nearer (``|b| > |c|``: ``n1``), and each
    axis is centred between the walls seen on its two sides. A planar scan of a planar
    space sees walls along ``n1`` only (``c = 0``), and ``n2`` does not move."""
    a, b, c, hit, n1, n2 = _along_across(scan, start, u)
    band = hit & ((a - length[:, None]).abs() <= config.lookahead)
    half = diameter / 2
    s1 = _shift(config, a, b, b.abs() > c.abs(), band, length, half)
    s2 = _shift(config, a, c, c.abs() > b.abs(), band, length, half)
    end = start + length[:, None] * u + s1[:, None] * n1 + s2[:, None] * n2
    d = end - start
    norm = torch.linalg.vector_norm(d, dim=-1).clamp_min(1e-12)
    return d / norm[:, None], norm  # the segment ends exactly at the centred point


def append_segment(
    path: Path,
    config: PlannerConfig,
    heading: Heading,
    scan: Scan,
    diameter: torch.Tensor,
    mask: torch.Tensor | None = None,
) -> tuple[Path, torch.Tensor]:
    """Plan the next segment where ``mask`` is True; the end-effector moves onto it.

    Args:
        heading: the sensor's heading from ``scan``; diameter: ``(B,)`` [m] d_r.
        mask: ``(B,)`` bool, the episodes to replan (default: every one).

    Returns:
        The new path and a ``(B,)`` bool: True where no segment could be planned (no
        opening, a dead end closer than ``standoff``, a segment blocked within the
        corridor, or the path is full); the path is unchanged there.
    """
    new, fail, _ = plan_segment(path, config, heading, scan, diameter, mask)
    return new, fail


def _start_of_next(path: Path) -> torch.Tensor:
    ar = torch.arange(path.batch, device=path.count.device)
    last = path.count.clamp_min(1) - 1
    return torch.where(
        (path.count == 0)[:, None],
        path.vertices[:, 0],
        path.vertices[ar, last] + path.lengths[ar, last, None] * path.dirs[ar, last],
    )


def plan_segment(
    path: Path,
    config: PlannerConfig,
    heading: Heading,
    scan: Scan,
    diameter: torch.Tensor,
    mask: torch.Tensor | None = None,
    link_lengths: torch.Tensor | None = None,
) -> tuple[Path, torch.Tensor, torch.Tensor]:
    """:func:`append_segment`, and with ``link_lengths`` ``(n,)`` [m] the turn check
    (``mask``: the episodes to replan, default every one).

    Returns:
        The new path, ``fail`` ``(B,)`` bool (no segment planned; the path is unchanged
        there) and ``sharp`` ``(B,)`` bool: the failures that are a turn sharper than
        :func:`max_turn` (a subset of ``fail``).
    """
    B = path.batch
    if mask is None:
        mask = torch.ones(B, dtype=torch.bool, device=path.count.device)
    ar = torch.arange(B, device=mask.device)
    first = path.count == 0
    start = _start_of_next(path)
    length = torch.minimum(
        torch.full_like(heading.opening, config.segment_length), heading.opening - config.standoff
    )
    u = heading.direction
    if config.kind == "centered":
        u, centred = _center(config, scan, start, u, length.clamp_min(config.step_length),
                             diameter)
        length = torch.where(length >= config.step_length, centred, length)
        # the centred segment must still end `standoff` short of everything the scan saw
        length = torch.minimum(length, _free_length(scan, start, u, config.standoff,
                                                    diameter))
    prev_dir = path.dirs[ar, (path.count - 1).clamp_min(0)]
    phi_new = torch.where(first, torch.zeros_like(length), signed_angle(prev_dir, u))
    sharp = torch.zeros_like(mask)
    if config.corridor is not None and link_lengths is not None:
        a_max = link_lengths.max()
        # the corridor beside the new segment: how far the longest link bows following
        # the turn into it, at most the cone's corridor * d_r / 2
        w = torch.minimum(a_max / 2 * torch.tan(phi_new.abs().clamp(max=1.5) / 2),
                          config.corridor * diameter / 2)
        length = _corridor_length(scan, start, u, length, w)
        sharp = mask & heading.ok & (phi_new.abs() > max_turn(diameter, link_lengths,
                                                              config.corridor))
        # a turn too sharp to follow: on straight ahead while the scan shows room (a
        # dead end's cap, or the outer wall of a sharp bend, is approached to the
        # standoff), then the stop
        ahead = torch.minimum(
            torch.full_like(length, config.segment_length),
            _free_length(scan, start, prev_dir, config.standoff, diameter))
        on = sharp & ~first & (ahead >= config.step_length)
        u = torch.where(on[:, None], prev_dir, u)
        length = torch.where(on, ahead, length)
        phi_new = phi_new.masked_fill(on, 0.0)
        sharp = sharp & ~on
    fail = mask & (
        ~heading.ok | (length < config.step_length) | (path.count >= path.lengths.shape[1])
        | sharp
    )
    do = mask & ~fail
    k = path.count.clamp(max=path.lengths.shape[1] - 1)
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
    ), fail, sharp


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


def window(path: Path, size: int) -> Path:
    """The last ``size`` planned segments, as a path whose arcs stay global.

    The arm's joints lie within its reach of the end-effector, so projecting them on
    the last ``ceil(reach / t_s) + 2`` segments gives the same answer as on the whole
    path at a fraction of the cost (the end-effector always tracks the last segment).
    """
    S = path.lengths.shape[1]
    W = min(size, S)
    if W == S:
        return path
    B = path.batch
    dev = path.count.device
    start = (path.count - W).clamp_min(0)
    idx = start[:, None] + torch.arange(W, device=dev)[None, :]  # (B, W)
    idx = idx.clamp(max=S - 1)
    vidx = torch.cat([idx, (idx[:, -1:] + 1).clamp(max=S)], dim=1)
    cum = torch.cumsum(path.lengths, dim=1)
    arc0 = torch.where(start > 0, cum.gather(1, (start - 1).clamp_min(0)[:, None])[:, 0],
                       torch.zeros_like(path.s))
    return replace(
        path,
        vertices=path.vertices.gather(1, vidx[..., None].expand(B, W + 1, 3)),
        dirs=path.dirs.gather(1, idx[..., None].expand(B, W, 3)),
        lengths=path.lengths.gather(1, idx),
        phi=path.phi.gather(1, idx),
        count=path.count - start,
        seg=path.seg - start,
        first=start,
        arc0=arc0,
    )


@dataclass(frozen=True)
class Segments:
    """The per-segment quantities every projection of one step shares (built once a step).

    Attributes:
        v, d: ``(B, S, 3)`` segment starts and unit directions; cum: ``(B, S)`` [m] global
        arc length at each start; lo, hi: ``(B, S)`` [m] the parameter range of each segment
        (the path's first slot extends backward, its last forward); unused: ``(B, S)`` bool,
        slots not planned yet; aug: ``(B, 5, 2S)`` the augmented segment vectors of
        :func:`project`; slot: ``(S,)`` 0..S-1; t_lo, t_hi: ``(B, S, 1)`` the parameter range
        :func:`~hintik.robot.hints.place_behind` searches (none on unused slots); vd6:
        ``(B, S, 6)`` v and d side by side.
    """

    v: torch.Tensor
    d: torch.Tensor
    cum: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor
    aug: torch.Tensor
    unused: torch.Tensor
    slot: torch.Tensor
    t_lo: torch.Tensor
    t_hi: torch.Tensor
    vd6: torch.Tensor

    def block(self, rows: slice, batch: int) -> Segments:
        """The rows ``rows`` of a batch of ``batch`` (fields broadcast over rows stay)."""
        return Segments(**{
            f.name: v[rows] if (v := getattr(self, f.name)).shape[0] == batch and v.ndim > 1
            else v
            for f in fields(self)
        })

    @classmethod
    def of(cls, path: Path) -> Segments:
        S = path.lengths.shape[1]
        v = path.vertices[:, :S]
        d = path.dirs
        L = path.lengths
        idx = torch.arange(S, device=L.device)[None, :]
        count = path.count.clamp_min(1)[:, None]
        slot0 = idx == 0
        if path.first is not None:
            slot0 = slot0 & (path.first == 0)[:, None]
        cum = torch.cumsum(L, dim=1) - L
        if path.arc0 is not None:
            cum = cum + path.arc0[:, None]
        used = idx < count
        vd, vv = (v * d).sum(-1), (v * v).sum(-1)
        zero, one = torch.zeros_like(vd)[:, None, :], torch.ones_like(vd)[:, None, :]
        aug = torch.cat([torch.cat([d.mT, zero, -vd[:, None, :]], dim=1),
                         torch.cat([-2 * v.mT, one, vv[:, None, :]], dim=1)], dim=2)
        return cls(v=v, d=d, cum=cum, lo=torch.where(slot0, -math.inf, 0.0).to(L.dtype),
                   hi=torch.where(idx == count - 1, math.inf, L), aug=aug, unused=~used,
                   slot=idx[0],
                   t_lo=torch.where(slot0, -math.inf, -1e-12).to(L.dtype)[..., None],
                   t_hi=torch.where(used, L + 1e-12, -math.inf)[..., None],
                   vd6=torch.cat([v, d], dim=-1))


_TIE = 1e-12  # [m^2] squared distances this close count as equal in project()


def project(path: Path | Segments, points: torch.Tensor) -> Projection:
    """Project ``points`` ``(B, K, 3)`` onto the segments planned so far (the controller's view).

    ``seg`` indexes ``path``'s own slots (a :func:`window`'s when given one); ``arc`` is global.
    Works on ``(B, K, S)`` arrays only: with ``rel = p - v`` and a unit direction ``d``,
    ``|rel - tc d|^2 = |rel|^2 - 2 tc (rel . d) + tc^2``, so no ``(B, K, S, 3)`` array is made;
    ``rel . d`` and ``|rel|^2`` come out of one batched product of augmented vectors,
    ``[p, |p|^2, 1] . [d, 0, -v.d]`` and ``[p, |p|^2, 1] . [-2 v, 1, |v|^2]``.
    """
    g = path if isinstance(path, Segments) else Segments.of(path)
    B, K, _ = points.shape
    cpu = points.device.type == "cpu"
    blocks = row_blocks(B, K * g.d.shape[1] * points.element_size(), None if cpu else 0)
    if len(blocks) == 1:
        return _project(g, points)
    parts = [_project(g.block(sl, B), points[sl]) for sl in blocks]  # cache-sized blocks
    return Projection(*(torch.cat([getattr(p, f.name) for p in parts]) for f in fields(Projection)))


def _project(g: Segments, points: torch.Tensor) -> Projection:
    B, K, _ = points.shape
    S = g.d.shape[1]
    one = torch.ones_like(points[..., :1])
    aug = torch.cat([points, (points * points).sum(-1, keepdim=True), one], dim=-1)  # (B,K,5)
    both = torch.bmm(aug, g.aug)  # (B, K, 2S): rel . d, then |rel|^2
    t, rel2 = both[..., :S], both[..., S:]
    tc = torch.clamp(t, g.lo[:, None, :], g.hi[:, None, :])
    dist2 = torch.addcmul(rel2, tc, torch.sub(tc, t, alpha=2.0))  # rel2 - 2 tc t + tc^2
    dist2.masked_fill_(g.unused[:, None, :], math.inf)
    # the last segment within _TIE of the nearest: a point at a vertex (equally near two
    # segments) gets the same segment whatever the rounding, in a batch as alone
    dmin2 = dist2.amin(-1, keepdim=True)
    # (a NaN point matches no slot: it gets slot 0, and a NaN distance)
    k = torch.where(dist2 <= dmin2 + _TIE, g.slot, -1).amax(-1).clamp_min(0)  # (B, K)
    dmin2 = dist2.gather(2, k[..., None])[..., 0].clamp_min(0.0)
    tk = tc.gather(2, k[..., None])[..., 0]
    arc = g.cum.gather(1, k) + tk
    kk = k[..., None].expand(B, K, 3)
    dk = g.d.gather(1, kk)
    relk = points - g.v.gather(1, kk)
    side = dk[..., 0] * relk[..., 1] - dk[..., 1] * relk[..., 0]
    return Projection(seg=k, arc=arc, t=tk, side=side, dist=torch.sqrt(dmin2))
