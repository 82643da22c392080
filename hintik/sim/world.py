"""What the simulator knows of a batch of spaces: ray casting and clearance, one kind each.

A :class:`World` is the simulator's (and the evaluation's) view of B spaces; no
controller, planner or hint generator ever holds one. Every kind answers the same two
questions, batched over its B rows:

* :meth:`World.cast`: the range along each ray to the first surface (the exploring
  sensor's measurement, eqs. 41-42, before the sensor's maximum range clamps it);
* :meth:`World.clearance`: a lower bound of the distance between the arm's link
  segments and the solid, ``<= 0`` where a link touches or crosses it. The certified
  check between steps (:func:`hintik.sim.metrics.swept_clearance`) needs nothing more.

Kinds:

* :class:`WallWorld`: the planar spaces (wall segments extruded along z), exact.
* :class:`PipeWorld`: round pipes (:mod:`hintik.sim.spaces.pipe`), analytic ray casting,
  clearance sampled along each link with the Lipschitz margin (a lower bound).
* ``MeshWorld`` (:mod:`hintik.sim.spaces.mesh`): triangle meshes.

:func:`world_of` builds the world of a batch of spaces; one batch holds one kind.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import torch

from hintik.errors import ConfigError, SpaceError
from hintik.sim.geometry import cast_rays, segment_distance, segment_distance2_2d
from hintik.sim.metrics import clearance
from hintik.sim.nearest import CriticalPoint, critical_point, pipe_critical_point
from hintik.sim.spaces.pipe_geometry import cast_rays_pipe, pipe_clearance, pipe_frames

__all__ = ["World", "WallWorld", "PipeWorld", "world_of"]


class World:
    """The batched geometry of B spaces (the simulator's side); see the module docstring.

    Subclasses are frozen dataclasses whose tensor fields have one row per episode;
    :meth:`rows` cuts them (other fields are shared by every row).
    """

    kind: ClassVar[str] = ""

    @property
    def batch(self) -> int:
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, torch.Tensor):
                return v.shape[0]
        raise TypeError(f"{type(self).__name__} has no per-episode tensor")

    def rows(self, index: torch.Tensor) -> World:
        """The world of the episodes ``index`` (``(B',)`` long)."""
        return replace(self, **{  # type: ignore[type-var]
            f.name: v[index] for f in fields(self)  # type: ignore[arg-type]
            if isinstance(v := getattr(self, f.name), torch.Tensor)
        })

    def cast(self, origin: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        """Range along each ray to the first surface.

        Args:
            origin: ``(B, 3)`` [m] ray origins (the sensor, in free space).
            direction: ``(B, R, 3)`` unit directions.

        Returns:
            ``(B, R)`` [m], ``inf`` where the ray meets nothing.
        """
        raise NotImplementedError

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        """``(B,)`` [m] a lower bound of the distance between the link segments of
        ``points`` ``(B, F, 3)`` (consecutive frame origins) and the solid; ``<= 0`` where
        a link touches or crosses it."""
        raise NotImplementedError

    def critical_point(self, points: torch.Tensor) -> CriticalPoint:
        """The point of the links of ``points`` ``(B, F, 3)`` nearest the solid, and its
        nearest solid point (for the map-aware ``distance`` controller, which cheats)."""
        raise ConfigError(f"the map-aware 'distance' controller has no {self.kind} "
                          "spaces yet")

    def clearance_many(self, points: torch.Tensor) -> torch.Tensor:
        """``(B, K)`` [m] :meth:`clearance` of K configurations per episode, ``points``
        ``(B, K, F, 3)`` (the default: one call per configuration)."""
        return torch.stack([self.clearance(points[:, k]) for k in range(points.shape[1])], 1)

    def repeat(self, times: int) -> World:
        """This world's B episodes ``times`` times over, as ``times * B`` rows (row
        ``k * B + b`` is episode b), without copying them."""
        return self if times == 1 else Repeated(self, times)


@dataclass(frozen=True)
class WallWorld(World):
    """Planar spaces: wall segments ``(B, W, 2, 3)`` extruded along z.

    Attributes:
        walls: ``(B, W, 2, 3)`` [m]; mask: ``(B, W)`` bool (False: padding) or None.
        planar: every link lies in z = 0 with the walls (the 2-D clearance kernel).
    """

    walls: torch.Tensor
    mask: torch.Tensor | None
    planar: bool = False

    kind: ClassVar[str] = "planar"

    def cast(self, origin: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        # the walls are vertical: cast_rays' parameter is already the length along the
        # (unit) 3-D ray; a vertical ray never meets one
        r = cast_rays(origin, direction, self.walls, self.mask, math.inf)
        across = torch.linalg.vector_norm(direction[..., :2], dim=-1)
        return torch.where(across > 1e-9, r, torch.full_like(r, math.inf))

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        return clearance(points, self.walls, self.mask, planar=self.planar)

    def critical_point(self, points: torch.Tensor) -> CriticalPoint:
        return critical_point(points, self.walls, self.mask)

    def clearance_many(self, points: torch.Tensor) -> torch.Tensor:
        # :func:`hintik.sim.metrics.clearance`'s arithmetic, the walls broadcast over the K
        # configurations: the links of one are F - 1 consecutive pairs of the K F points,
        # the pair joining two configurations is dropped
        B, K, F, _ = points.shape
        flat = points.reshape(B, K * F, 3)
        p0, p1 = flat[:, :-1, None, :], flat[:, 1:, None, :]
        q0, q1 = self.walls[:, None, :, 0, :], self.walls[:, None, :, 1, :]
        d = (segment_distance2_2d(p0, p1, q0, q1) if self.planar
             else segment_distance(p0, p1, q0, q1))  # (B, K F - 1, W), squared if planar
        if self.mask is not None:
            d = d.masked_fill(~self.mask[:, None, :], math.inf)
        d = torch.cat([d, d[:, :1]], dim=1).reshape(B, K, F, -1)[:, :, :-1]
        m = d.flatten(2).amin(-1)
        return torch.sqrt(m) if self.planar else m


@dataclass(frozen=True)
class PipeWorld(World):
    """Round pipes (:class:`hintik.sim.spaces.pipe.Pipe`), analytic.

    Attributes:
        centerline: ``(B, S + 1, 3)`` [m]; mask: ``(B, S)`` bool (False: padding).
        radius: ``(B,)`` [m].
        samples: points per link for the clearance (both ends included); the result
            subtracts half their spacing, so it is a lower bound over the whole link.
    """

    centerline: torch.Tensor
    mask: torch.Tensor | None
    radius: torch.Tensor
    samples: int = 33
    frames: torch.Tensor | None = None  # pipe_frames(centerline): built once, cut with rows

    kind: ClassVar[str] = "pipe"

    def __post_init__(self) -> None:
        if self.frames is None:
            object.__setattr__(self, "frames", pipe_frames(self.centerline))

    def cast(self, origin: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        return cast_rays_pipe(origin, direction, self.centerline, self.mask, self.radius,
                              math.inf, frames=self.frames)

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        return pipe_clearance(points, self.centerline, self.mask, self.radius,
                              samples=self.samples, frames=self.frames)

    def clearance_many(self, points: torch.Tensor) -> torch.Tensor:
        # one call over the B K configurations (each row its episode's pipe): the same
        # values as one call per configuration, and the links are pruned across all K
        B, K = points.shape[:2]
        idx = torch.arange(B, device=points.device).repeat_interleave(K)
        return self.rows(idx).clearance(points.reshape(B * K, *points.shape[2:])).view(B, K)

    def critical_point(self, points: torch.Tensor) -> CriticalPoint:
        return pipe_critical_point(points, self.centerline, self.mask, self.radius,
                                   self.samples)


def _kind(space: Any) -> str:
    return str(getattr(space, "kind", "planar"))


def world_of(spaces: Sequence[Any], dtype: torch.dtype = torch.float64,
             device: torch.device | str | None = None, *, planar_arm: bool = False) -> World:
    """The :class:`World` of B spaces, one per episode, all of one kind.

    Each space type builds its own batch (``world_batch``): ``Space`` a
    :class:`WallWorld`, ``Pipe`` a :class:`PipeWorld`, ``Mesh`` a ``MeshWorld``.

    Args:
        spaces: ``Space``, ``Pipe`` or ``Mesh`` objects, one per episode.
        planar_arm: the arm moves in z = 0 (walls in z = 0 then use the 2-D kernel).
    """
    spaces = list(spaces)
    if not spaces:
        raise SpaceError("no spaces given")
    kinds = sorted({_kind(s) for s in spaces})
    if len(kinds) > 1:
        names = ", ".join(f"{k} ({next(s.name for s in spaces if _kind(s) == k)!r})"
                          for k in kinds)
        raise SpaceError(f"one batch holds spaces of one kind; got {names}: simulate "
                         "them in separate calls")
    return type(spaces[0]).world_batch(spaces, dtype, device, planar_arm=planar_arm)


@dataclass(frozen=True)
class Repeated(World):
    """A world's B episodes ``times`` times over (:meth:`World.repeat`): ``times * B`` rows,
    row ``k * B + b`` episode b's, for checking K configurations per episode at once."""

    base: World
    times: int

    @property
    def kind(self) -> str:  # type: ignore[override]
        return self.base.kind

    @property
    def batch(self) -> int:
        return self.base.batch * self.times

    def rows(self, index: torch.Tensor) -> World:
        return self.base.rows(index % self.base.batch)

    def cast(self, origin: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError("a repeated world checks clearances only")

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        B = self.base.batch
        many = points.reshape(self.times, B, *points.shape[1:]).transpose(0, 1)
        return self.base.clearance_many(many).transpose(0, 1).reshape(-1)
