"""Random round pipes in 3-D nobody designed, for the spatial arms.

A pipe is a centerline polyline and a diameter (:class:`~hintik.sim.spaces.pipe.Pipe`):
past the bulkhead at its mouth the free space is the chain of capsules around the
centerline, closed where it ends. :func:`random_pipe` draws one from a seed: a first
leg along the mouth's heading, then 0-3 bends of 15-90 deg, each in a plane turned at
random about the way so far (the pipe leaves the plane of the arm), S-bends (a bend
and its opposite in the same plane), straight legs between, and either an end past the
arm's reach or, one time in five, a dead end within it (straight, or after a turn).
Diameters run from tight to wide. Every length is in metres; the defaults suit the
bundled spatial arms (``spatial7``, the ``snake``: their pipes are 0.15-0.25 m wide).
The pipe never comes back within one diameter of itself. Round pipes keep one
diameter and do not branch: narrowings and T or Y junctions are the planar tubes'
(:mod:`hintik.sim.spaces.random_tube`).

:func:`random_pipe_episode` adds a start pose in front of the mouth
(:func:`~hintik.sim.spaces.start_pose.pipe_start_pose`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hintik.errors import ConfigError, PoseError
from hintik.robot.arm import Arm
from hintik.sim.spaces.pipe import Pipe, pipe, turns_centerline

__all__ = ["RandomPipeConfig", "random_pipe", "random_pipe_episode"]

Range = tuple[float, float]


@dataclass(frozen=True)
class RandomPipeConfig:
    """How random pipes are drawn (lengths [m], angles [deg]).

    Attributes:
        diameter: range of the diameter.
        bends: inclusive range of the number of bends.
        turn: range of each bend's magnitude.
        leg: range of the straight legs (the first one included).
        p_sbend: probability that a bend is followed by its opposite in the same plane.
        length: how far along the centerline an open pipe runs from the mouth (past
            the reach of the bundled spatial arms in front of it).
        p_dead_end: probability of a pipe that ends within reach; p_after_turn: of that
            end coming after a bend; dead_end_depth: its length along the centerline.
        tries: draws before giving up on pipes that come back near themselves.
    """

    diameter: Range = (0.15, 0.3)
    bends: tuple[int, int] = (0, 3)
    turn: Range = (15.0, 90.0)
    leg: Range = (0.2, 0.6)
    p_sbend: float = 0.3
    length: float = 2.0
    p_dead_end: float = 0.2
    p_after_turn: float = 0.5
    dead_end_depth: Range = (0.2, 0.8)
    tries: int = 100

    def __post_init__(self) -> None:
        for name in ("diameter", "leg", "dead_end_depth", "turn"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ConfigError(f"random pipes: {name} must be a range 0 < lo <= hi, got "
                                  f"{(lo, hi)}")
        if self.turn[1] > 150:
            raise ConfigError(f"random pipes: turn must be at most 150 deg, got {self.turn}")
        if not (0 <= self.bends[0] <= self.bends[1]):
            raise ConfigError(f"random pipes: bends must be 0 <= lo <= hi, got {self.bends}")
        if not (math.isfinite(self.length) and self.length > 0):
            raise ConfigError(f"random pipes: length must be positive, got {self.length}")


def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1]))


def _moves(cfg: RandomPipeConfig, rng: np.random.Generator
           ) -> tuple[list[tuple[str, float, float]], list[str]]:
    """Turtle moves (:func:`~hintik.sim.spaces.pipe.turns_centerline`) and the features."""
    features: list[str] = []
    n = int(rng.integers(cfg.bends[0], cfg.bends[1] + 1))
    turns: list[tuple[float, float]] = []  # (roll, turn) [deg]
    while len(turns) < n:
        roll, turn = float(rng.uniform(0.0, 360.0)), _u(rng, cfg.turn)
        turns.append((roll, turn))
        if len(turns) < n and rng.random() < cfg.p_sbend:
            turns.append((0.0, -turn))  # the same plane, the other way
            features.append("sbend")
    if turns:
        features.insert(0, "bend")
    dead = rng.random() < cfg.p_dead_end
    total = _u(rng, cfg.dead_end_depth) if dead else cfg.length
    if dead:
        features.append("dead_end_after_turn" if turns and rng.random() < cfg.p_after_turn
                        else "dead_end")
        if features[-1] == "dead_end":
            turns = []  # a straight dead end
    moves: list[tuple[str, float, float]] = []
    left = total
    legs = [_u(rng, cfg.leg) for _ in turns] + [math.inf]
    for (roll, turn), leg in zip([(0.0, 0.0)] + turns, legs, strict=True):
        if left <= 0:
            break
        if turn:
            moves += [("x", roll, 0.0), ("z", turn, 0.0)]
        step = min(leg, left)
        moves.append(("z", 0.0, step))
        left -= step
    return moves, features


def _comes_back(c: np.ndarray, gap: float) -> bool:
    """Whether two centerline segments that are not neighbours come within ``gap``."""
    segs = len(c) - 1
    for i in range(segs):
        for j in range(i + 2, segs):
            if _segment_distance(c[i], c[i + 1], c[j], c[j + 1]) < gap:
                return True
    return False


def _segment_distance(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                      ) -> float:
    """The distance between 3-D segments (closed form, clamped)."""
    u, v, w = p1 - p0, q1 - q0, p0 - q0
    a, b, c, d, e = u @ u, u @ v, v @ v, u @ w, v @ w
    den = a * c - b * b
    s = np.clip((b * e - c * d) / den, 0.0, 1.0) if den > 1e-18 * a * c else 0.0
    t = np.clip((b * s + e) / c, 0.0, 1.0)
    s = np.clip((b * t - d) / a, 0.0, 1.0)
    return float(np.linalg.norm(w + s * u - t * v))


def random_pipe(config: RandomPipeConfig | None = None, seed: int | np.random.Generator = 0,
                *, mouth: Sequence[float] = (0.6, 0.0, 0.6), frame: Any = None,
                name: str = "random-pipe") -> Pipe:
    """A random pipe whose mouth is at ``mouth`` [m], heading along ``frame``'s x axis
    (default the base's +x, the bundled pipes' heading), drawn from ``seed``.

    ``Pipe.extra`` records ``random: True`` and the ``features`` drawn.
    """
    cfg = config or RandomPipeConfig()
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    for _ in range(cfg.tries):
        d = _u(rng, cfg.diameter)
        moves, features = _moves(cfg, rng)
        c = turns_centerline(mouth, moves, None if frame is None else np.asarray(frame))
        if not _comes_back(c, d):
            return pipe(c, d, name=name, extra={"random": True, "features": features})
    raise ConfigError(f"random pipes: no pipe in {cfg.tries} draws kept clear of itself")


def random_pipe_episode(arm: Arm, config: RandomPipeConfig | None = None,
                        seed: int | np.random.Generator = 0, *,
                        mouth: Sequence[float] = (0.6, 0.0, 0.6), sensor_axis: str = "x",
                        name: str = "random-pipe", tries: int = 10
                        ) -> tuple[Pipe, np.ndarray]:
    """A random pipe and a start pose ``(n,)`` [rad] of ``arm`` in front of its mouth
    (:func:`~hintik.sim.spaces.start_pose.pipe_start_pose`); pipes the arm cannot be put in
    front of are drawn again, ``tries`` times at most."""
    from hintik.sim.spaces.start_pose import pipe_start_pose

    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    for _ in range(tries):
        p = random_pipe(config, rng, mouth=mouth, name=name)
        try:
            deg = pipe_start_pose(arm, p, sensor_axis=sensor_axis,
                                  seed=int(rng.integers(0, 2**31)))
        except PoseError:
            continue
        return p, np.radians(deg)
    raise ConfigError(f"random pipes: no pipe with a start pose for {arm.name} in {tries} "
                      "draws")
