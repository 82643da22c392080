"""Random planar tubes nobody designed, and collision-free start poses for an arm in them.

:func:`random_tube` draws one tube from a :class:`RandomTubeConfig` and a seed (an int or
a ``numpy.random.Generator``): the same seed gives the same tube. Lengths are in link
lengths (``config.link``, [m]), so one config serves arms of any size. A tube has
one to ``max_bends`` bends of ``turn`` degrees either way (sharper than an arm can
follow at the top of the range), or none; S-bends (alternating turns); dead ends
(capped, straight or after a turn); a narrowing or a widening (a stretch of another
diameter between tapers); a side branch (a T or a Y junction: the way on is the
planner's choice). Features are drawn independently; the tube's ``extra["features"]``
lists those it has. A draw whose walls cross themselves (a sharp turn after a short leg
in a wide tube) or reaches behind the mouth (where the arm stands) is thrown away and
drawn again from the same generator, so the result
is still a function of the seed.

:func:`start_pose` finds a start pose for an arm and a tube: the end-effector on the
tube's axis a given depth inside (> 0) or outside (< 0) the mouth, facing into it, the
arm clear of the walls. It solves the arm's own kinematics from many seeded starts and
keeps the clearest pose (the simulator's side: it knows the walls).

:func:`random_episode` draws both for an arm: the tube's mouth where the arm's bundled
start pose puts its end-effector (or ahead of the base), the start just in or out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from hintik.errors import ConfigError, PoseError
from hintik.robot.arm import Arm
from hintik.sim.scenarios import START_POSES
from hintik.sim.spaces.tube import Space
from hintik.sim.spaces.tube_pose import _rng, start_pose

__all__ = ["RandomTubeConfig", "random_tube", "start_pose", "random_episode",
           "wall_crossings", "FEATURES"]

FEATURES = ("bend", "sbend", "sharp", "dead_end", "dead_end_after_turn", "narrowing",
            "widening", "branch_T", "branch_Y")

Range = tuple[float, float]


@dataclass(frozen=True)
class RandomTubeConfig:
    """How random tubes are drawn. Lengths are in link lengths of ``link`` [m].

    Attributes:
        link: [m] the link length every length below is a multiple of.
        diameter: d_r range; 0.6 (tight: eq. (3) gives psi_max = 17 deg) to 1.4 (wide).
        bends: inclusive range of the number of bends.
        turn: [deg] range of each bend's magnitude; 120 deg is beyond what a link can
            follow inside its cone (psi_max <= 44 deg for d_r <= 1.4 links).
        leg: range of the straight legs between bends.
        p_sbend: probability that the bends alternate in sign (S-bends).
        p_dead_end: probability of a capped end; p_after_turn: of it being after a turn.
        dead_end_depth: range of the cap's depth along the axis (0.5-1.6 links: within
            the reach of every bundled arm).
        p_stretch: probability of a narrowing or widening; stretch_factor: its diameter
            over the tube's (clipped to ``diameter``); stretch_length: its length.
        p_branch: probability of a side branch; p_tee: of it being a T (else a Y, at
            ``y_angle`` [deg]); branch_factor: its diameter over the tube's.
        beyond: the open end (and a branch) runs this far past the arm's reach.
        reach: [m] the arm's reach (sets the length of open tubes); default 4 links.
        p_inside: probability that the start is inside the mouth; start_offset: range of
            the end-effector's distance from the mouth along the axis.
        tries: draws before giving up on walls that cross.
    """

    link: float = 1.0
    diameter: Range = (0.6, 1.4)
    bends: tuple[int, int] = (0, 3)
    turn: Range = (15.0, 120.0)
    leg: Range = (0.4, 1.2)
    p_sbend: float = 0.3
    p_dead_end: float = 0.25
    p_after_turn: float = 0.5
    dead_end_depth: Range = (0.5, 1.6)
    p_stretch: float = 0.25
    stretch_factor: Range = (0.7, 1.4)
    stretch_length: Range = (0.3, 0.8)
    p_branch: float = 0.2
    p_tee: float = 0.5
    y_angle: Range = (30.0, 60.0)
    branch_factor: Range = (0.8, 1.2)
    beyond: float = 1.0
    reach: float | None = None
    p_inside: float = 0.5
    start_offset: Range = (0.02, 0.3)
    tries: int = 100

    def __post_init__(self) -> None:
        lo, hi = self.diameter
        if not (0 < lo <= hi):
            raise ConfigError(f"random tubes: diameter range must be 0 < lo <= hi, got "
                              f"{self.diameter}")
        if not (0 <= self.bends[0] <= self.bends[1]):
            raise ConfigError(f"random tubes: bends must be 0 <= lo <= hi, got {self.bends}")
        if not (0 <= self.turn[0] <= self.turn[1] < 165):
            raise ConfigError(f"random tubes: turn must lie in [0, 165) deg, got {self.turn}")
        if self.link <= 0:
            raise ConfigError(f"random tubes: link must be positive, got {self.link}")

    @property
    def length(self) -> float:
        """[m] how far past the mouth an open tube runs."""
        reach = self.reach if self.reach is not None else 4 * self.link
        return reach + self.beyond * self.link


def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1]))


def random_tube(config: RandomTubeConfig | None = None, seed: int | np.random.Generator = 0,
                *, mouth: Any = (0.0, 0.0), heading_deg: float = 0.0,
                name: str = "random") -> Space:
    """One random tube, its mouth at ``mouth`` [m] heading ``heading_deg``.

    Raises :class:`~hintik.errors.ConfigError` if ``config.tries`` draws all cross.
    """
    cfg = config or RandomTubeConfig()
    rng = _rng(seed)
    for _ in range(cfg.tries):
        m = np.asarray(mouth, dtype=float)[:2]
        sp = _draw(cfg, rng, m, heading_deg, name)
        if sp is not None and _in_front(sp.walls, m, heading_deg) and (
                wall_crossings(sp.walls) == 0):
            return sp
    raise ConfigError(f"random tubes: no valid tube in {cfg.tries} draws")


def _in_front(walls: np.ndarray, mouth: np.ndarray, heading_deg: float) -> bool:
    """Every wall ahead of the mouth's plane: behind it is where the arm stands."""
    h = math.radians(heading_deg)
    axial = (walls[..., :2] - mouth) @ np.array([math.cos(h), math.sin(h)])
    return bool(axial.min() >= -1e-9)


@dataclass
class _Plan:
    """A drawn tube before it is built: axis legs, then the features along it."""

    d: float
    turns: list[float]
    legs: list[float]
    features: list[str] = field(default_factory=list)
    cap: float | None = None


def _draw_axis(cfg: RandomTubeConfig, rng: np.random.Generator) -> _Plan:
    L = cfg.link
    d = _u(rng, cfg.diameter) * L
    nb = int(rng.integers(cfg.bends[0], cfg.bends[1] + 1))
    sbend = nb >= 2 and rng.random() < cfg.p_sbend
    sign = 1.0 if rng.random() < 0.5 else -1.0
    turns = [0.0]
    for _ in range(nb):
        turns.append(sign * _u(rng, cfg.turn))
        sign = -sign if sbend else (1.0 if rng.random() < 0.5 else -1.0)
    legs = [_u(rng, cfg.leg) * L for _ in turns]
    plan = _Plan(d=d, turns=turns, legs=legs)
    if nb:
        plan.features.append("bend")
    if sbend:
        plan.features.append("sbend")
    if any(abs(t) >= 90 for t in turns):
        plan.features.append("sharp")
    # the last leg runs on past the arm's reach
    plan.legs[-1] = max(plan.legs[-1], cfg.length - sum(plan.legs[:-1]))
    if rng.random() < cfg.p_dead_end:
        depth = _u(rng, cfg.dead_end_depth) * L
        if nb and rng.random() < cfg.p_after_turn:  # the cap on the leg after the first turn
            plan.legs[0] = min(plan.legs[0], 0.6 * depth)
            plan.cap = depth
            plan.features.append("dead_end_after_turn")
        else:
            plan.legs[0] = max(plan.legs[0], depth + 0.1 * L)
            plan.cap = depth
            plan.features.append("dead_end")
    return plan


def _draw(cfg: RandomTubeConfig, rng: np.random.Generator, mouth: np.ndarray,
          heading: float, name: str) -> Space | None:
    plan = _draw_axis(cfg, rng)
    c = _centerline(mouth, heading, plan.turns, plan.legs)
    if plan.cap is not None:
        c = _truncate(c, plan.cap)
    r = np.full(len(c), plan.d / 2)
    stretch = None
    if rng.random() < cfg.p_stretch:
        stretch = _draw_stretch(cfg, rng, plan)
    branch = None
    if rng.random() < cfg.p_branch:
        branch = _draw_branch(cfg, rng, plan)
    c, r, ok = _place_stretch(c, r, stretch, plan)
    if not ok:
        return None
    return _build(c, r, plan, branch, cfg, name)


def _centerline(mouth: np.ndarray, heading: float, turns: list[float], legs: list[float]
                ) -> np.ndarray:
    p = np.array([mouth[0], mouth[1], 0.0])
    h = math.radians(heading)
    pts = [p.copy()]
    for t, length in zip(turns, legs, strict=True):
        h += math.radians(t)
        p = p + length * np.array([math.cos(h), math.sin(h), 0.0])
        pts.append(p.copy())
    return np.stack(pts)


def _arc(c: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])


def _truncate(c: np.ndarray, depth: float) -> np.ndarray:
    """The centerline cut at arc length ``depth``."""
    s = _arc(c)
    k = int(np.searchsorted(s, depth, side="right"))
    if k >= len(c):
        return c
    f = (depth - s[k - 1]) / (s[k] - s[k - 1])
    return np.concatenate([c[:k], (c[k - 1] + f * (c[k] - c[k - 1]))[None]])


def _insert(c: np.ndarray, r: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Insert an axis vertex at arc length ``s`` (radius interpolated); its index."""
    arc = _arc(c)
    k = int(np.searchsorted(arc, s))
    if k < len(c) and abs(arc[k] - s) < 1e-9:
        return c, r, k
    f = (s - arc[k - 1]) / (arc[k] - arc[k - 1])
    p = c[k - 1] + f * (c[k] - c[k - 1])
    rk = r[k - 1] + f * (r[k] - r[k - 1])
    return np.insert(c, k, p, axis=0), np.insert(r, k, rk), k


def _straight_run(plan: _Plan, c_arc_end: float, need: float, margin: float,
                  rng: np.random.Generator) -> float | None:
    """The arc position of a random interval of length ``need`` inside one straight leg,
    ``margin`` from its bends (and the cap), or None."""
    starts = np.concatenate([[0.0], np.cumsum(plan.legs)])
    options = []
    for k, leg in enumerate(plan.legs):
        lo = starts[k] + (margin if k > 0 else 0.3 * margin)
        hi = min(starts[k] + leg - (margin if k < len(plan.legs) - 1 else 0.0),
                 c_arc_end - margin) - need
        if hi > lo:
            options.append((lo, hi))
    if not options:
        return None
    lo, hi = options[int(rng.integers(len(options)))]
    return float(rng.uniform(lo, hi))


@dataclass(frozen=True)
class _Stretch:
    d: float
    length: float
    taper: float
    u: float  # a uniform draw: where along the straight legs


def _draw_stretch(cfg: RandomTubeConfig, rng: np.random.Generator, plan: _Plan) -> _Stretch:
    lo, hi = cfg.diameter[0] * cfg.link, cfg.diameter[1] * cfg.link
    d = float(np.clip(plan.d * _u(rng, cfg.stretch_factor), lo, hi))
    length = _u(rng, cfg.stretch_length) * cfg.link
    return _Stretch(d=d, length=length, taper=max(abs(d - plan.d), 0.05 * cfg.link),
                    u=float(rng.random()))


def _place_stretch(c: np.ndarray, r: np.ndarray, st: _Stretch | None, plan: _Plan
                   ) -> tuple[np.ndarray, np.ndarray, bool]:
    if st is None or abs(st.d - plan.d) < 0.05 * plan.d:
        return c, r, True
    need = st.length + 2 * st.taper
    end = float(_arc(c)[-1])
    margin = max(plan.d, st.d)
    s0 = _straight_run(plan, end, need, margin, np.random.default_rng(int(st.u * 2**31)))
    if s0 is None:
        return c, r, True  # no room: the tube has no stretch
    marks = [s0, s0 + st.taper, s0 + st.taper + st.length, s0 + need]
    idx = []
    for s in marks:
        c, r, k = _insert(c, r, s)
        idx.append(k)
    idx = [int(np.searchsorted(_arc(c), s - 1e-9)) for s in marks]
    r[idx[1]: idx[2] + 1] = st.d / 2
    plan.features.append("narrowing" if st.d < plan.d else "widening")
    return c, r, True


@dataclass(frozen=True)
class _Branch:
    angle: float  # [deg] from the axis, toward ``side``
    side: float  # +1 left, -1 right
    d: float
    u: float


def _draw_branch(cfg: RandomTubeConfig, rng: np.random.Generator, plan: _Plan) -> _Branch:
    tee = rng.random() < cfg.p_tee
    angle = 90.0 if tee else _u(rng, cfg.y_angle)
    side = 1.0 if rng.random() < 0.5 else -1.0
    lo, hi = cfg.diameter[0] * cfg.link, cfg.diameter[1] * cfg.link
    d = float(np.clip(plan.d * _u(rng, cfg.branch_factor), lo, hi))
    return _Branch(angle=angle, side=side, d=d, u=float(rng.random()))


def _line_hit(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray) -> float:
    """Parameter t of p + t u where it meets the line q + s v (2-D)."""
    den = u[0] * v[1] - u[1] * v[0]
    w = q - p
    return float((w[0] * v[1] - w[1] * v[0]) / den)


def _build(c: np.ndarray, r: np.ndarray, plan: _Plan, br: _Branch | None,
           cfg: RandomTubeConfig, name: str) -> Space | None:
    """The walls of the axis ``c`` with radii ``r``, a cap and a branch as drawn."""
    extra: dict[str, Any] = {"random": True, "features": plan.features}
    gap = None
    branch_walls: list[np.ndarray] = []
    if br is not None:
        placed = _place_branch(c, r, plan, br, cfg)
        if placed is not None:
            c, r, gap, branch_walls, axis = placed
            plan.features.append("branch_T" if br.angle == 90.0 else "branch_Y")
            extra["branch"] = np.round(axis[:, :2], 12).tolist()
    left, right = _offsets(c, r)
    if left is None or right is None:
        return None
    walls = []
    for k in range(len(c) - 1):
        if gap is None or not (gap[0] == "L" and k == gap[1]):
            walls.append(np.stack([left[k], left[k + 1]]))
        if gap is None or not (gap[0] == "R" and k == gap[1]):
            walls.append(np.stack([right[k], right[k + 1]]))
    if plan.cap is not None:
        walls.append(np.stack([left[-1], right[-1]]))
    walls += branch_walls
    diameters = sorted({round(float(2 * x), 12) for x in r}
                       | ({round(br.d, 12)} if "branch" in extra and br is not None else set()))
    extra["diameters"] = diameters
    # d_r as the robot is told it: the tightest diameter it has to pass
    return Space(name=name, diameter=diameters[0], walls=np.stack(walls), centerline=c,
                 extra=extra)


def _offsets(c: np.ndarray, r: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Left and right wall points of the axis ``c`` with vertex radii ``r`` (mitred)."""
    seg = np.diff(c, axis=0)
    L = np.linalg.norm(seg[:, :2], axis=1)
    if np.any(L <= 1e-9):
        return None, None
    u = seg / L[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0], np.zeros(len(u))], axis=1)
    offs = np.zeros_like(c)
    offs[0], offs[-1] = nrm[0] * r[0], nrm[-1] * r[-1]
    for k in range(1, len(c) - 1):
        m = nrm[k - 1] + nrm[k]
        cos_half = np.linalg.norm(m) / 2.0
        if cos_half < 0.1:
            return None, None
        offs[k] = m / np.linalg.norm(m) * (r[k] / cos_half)
    return c + offs, c - offs


def _place_branch(c: np.ndarray, r: np.ndarray, plan: _Plan, br: _Branch,
                  cfg: RandomTubeConfig) -> tuple[Any, ...] | None:
    """Insert the branch's gap into one side wall; its two walls and its axis."""
    a = math.radians(br.angle)
    rm, rb = plan.d / 2, br.d / 2
    # the gap's extent along the axis, with room either side
    need = 2 * rb / math.sin(a) + 2 * rm / math.tan(a) + 0.1 * cfg.link
    end = float(_arc(c)[-1])
    s_mid = _straight_run(plan, end, need, 1.5 * max(rm, rb),
                          np.random.default_rng(int(br.u * 2**31)))
    if s_mid is None or np.any(np.abs(r - rm) > 1e-12):
        return None  # no straight room, or a stretch already changes the radius
    s_mid += need / 2
    arc = _arc(c)
    k = int(np.searchsorted(arc, s_mid)) - 1
    u = (c[k + 1] - c[k])[:2] / np.linalg.norm((c[k + 1] - c[k])[:2])
    n = np.array([-u[1], u[0]])
    o = (c[k] + (s_mid - arc[k]) * np.append(u, 0.0))[:2]
    w = math.cos(a) * u + br.side * math.sin(a) * n
    nw = np.array([-w[1], w[0]])
    wall_p = o + br.side * rm * n
    t_hits = []
    for sgn in (1.0, -1.0):  # each branch wall meets the main wall line
        q = o + sgn * rb * nw
        t = _line_hit(q, w, wall_p, u)
        t_hits.append((q, t))
    s_hit = sorted(float(np.dot(q + t * w - o, u)) + s_mid for q, t in t_hits)
    c, r, _ = _insert(c, r, s_hit[0])
    c, r, _ = _insert(c, r, s_hit[1])
    k0 = int(np.searchsorted(_arc(c), s_hit[0] - 1e-9))
    length = cfg.length
    walls = [np.stack([np.append(q + t * w, 0.0), np.append(q + (t + length) * w, 0.0)])
             for q, t in t_hits]
    axis = np.stack([np.append(o, 0.0), np.append(o + (length + 1.0) * w, 0.0)])
    return c, r, ("L" if br.side > 0 else "R", k0), walls, axis


def wall_crossings(walls: np.ndarray, tol: float = 1e-9) -> int:
    """How many pairs of walls ``(W, 2, 3)`` cross (touching at a shared end is not)."""
    p, q = walls[:, 0, :2], walls[:, 1, :2]
    d = q - p
    W = len(walls)
    count = 0
    for i in range(W):
        for j in range(i + 1, W):
            if _cross(p[i], d[i], p[j], d[j], tol):
                count += 1
    return count


def _cross(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray, tol: float) -> bool:
    den = u[0] * v[1] - u[1] * v[0]
    if abs(den) < 1e-15:
        return False
    w = q - p
    t = (w[0] * v[1] - w[1] * v[0]) / den
    s = (w[0] * u[1] - w[1] * u[0]) / den
    return bool(tol < t < 1 - tol and tol < s < 1 - tol)


def random_episode(arm: Arm, config: RandomTubeConfig | None = None,
                   seed: int | np.random.Generator = 0, *, name: str = "random"
                   ) -> tuple[Space, np.ndarray]:
    """A random tube for ``arm`` and a start pose in or just outside it.

    Link lengths and reach are the arm's (``config.link``, ``config.reach`` are set from
    it). The mouth is where the arm's bundled start pose (``START_POSES``) puts its
    end-effector, heading along its X_e; for another arm, 0.6 of the reach ahead of
    the base along +x. The start is ``start_offset`` link lengths inside (``p_inside``)
    or outside the mouth.
    """
    rng = _rng(seed)
    link = float(np.mean(arm.link_lengths))
    cfg = config or RandomTubeConfig()
    cfg = RandomTubeConfig(**{**cfg.__dict__, "link": link, "reach": float(arm.reach)})
    guess = None
    if arm.name in START_POSES:
        guess = np.radians(START_POSES[arm.name])
        kin = arm.kinematics(torch.as_tensor(guess)[None])
        mouth = kin.ee[0, :2].numpy()
        x = kin.rotation[0, :2, 0].numpy()
        heading = math.degrees(math.atan2(x[1], x[0]))
    else:
        mouth, heading = np.array([0.6 * arm.reach, 0.0]), 0.0
    inside = rng.random() < cfg.p_inside
    offset = _u(rng, cfg.start_offset) * link * (1.0 if inside else -1.0)
    for _ in range(cfg.tries):
        sp = random_tube(cfg, rng, mouth=mouth, heading_deg=heading, name=name)
        try:
            th = start_pose(arm, sp, offset, rng, guess=guess)
        except PoseError:
            continue
        sp.extra["start"] = "inside" if inside else "outside"
        sp.extra["start_offset"] = offset
        return sp, th
    raise ConfigError(f"random tubes: no tube with a clear start pose for {arm.name}")
