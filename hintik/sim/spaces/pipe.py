"""Round pipes: a centerline polyline, a diameter, a bulkhead at the mouth.

The JSON format (more keys may be present and are kept in ``Pipe.extra``)::

    {"name": "elbow", "diameter": 0.25,
     "pipe": {"centerline": [[0.65, 0, 0], [1.0, 0, 0], [1.6, 0, 1.04]]}}

Meaning, exactly: the mouth is ``centerline[0]``; the bulkhead is the plane through
the mouth normal to the first segment, a solid wall with a circular opening of
radius ``diameter / 2`` around the mouth. Past the bulkhead the free space is the
set of points within ``diameter / 2`` of the centerline polyline (a chain of
capsules: corners are rounded on the outside); everything else past the bulkhead
is solid. The pipe ends where the centerline ends (a dead end). On the arm's side
of the bulkhead the space is free.

``Space.load`` returns a :class:`Pipe` for such a file; ``space.kind`` (``"pipe"`` here,
``"planar"`` for a :class:`hintik.sim.spaces.tube.Space`, ``"mesh"``) tells them apart.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from hintik._io import write_json
from hintik.errors import SpaceError, shown
from hintik.robot.arm import Arm
from hintik.sim.spaces.centerline import AlongCenterline, depth_along
from hintik.sim.spaces.drawing import Surfaces, bulkhead_surface, tube_surface
from hintik.sim.spaces.pipe_geometry import pipe_free, pipe_point_clearance
from hintik.sim.spaces.start_pose import round_start_pose
from hintik.sim.world import PipeWorld

__all__ = ["Pipe", "PipeBatch", "pipe", "pipe_from_turns", "turns_centerline"]

#: [m] coordinates beyond this are rejected (as in hintik.sim.spaces.tube)
_FAR = 1e9
#: the keys a pipe file's fields come from (the others are kept in ``Pipe.extra``)
_KEYS = ("name", "diameter", "pipe", "start_poses")


def _finite(value: Any) -> float | None:
    """A JSON number as a finite float, else ``None``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        v = float(value)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


def _centerline(value: Any, where: str) -> np.ndarray:
    """``pipe.centerline``: at least 2 distinct 3-D points [m], no zero-length segment."""
    key = "pipe.centerline"
    if not isinstance(value, list) or len(value) < 2:
        raise SpaceError(f"{where}: '{key}' must be a list of at least 2 points [x, y, z]")
    out = np.zeros((len(value), 3))
    for i, pt in enumerate(value):
        coords = [_finite(c) for c in pt] if isinstance(pt, list) else []
        if len(coords) != 3 or any(c is None for c in coords):
            raise SpaceError(f"{where}: {key}[{i}] must be a 3-D point [x, y, z] of finite "
                             f"numbers, got {shown(repr(pt), 40)}")
        out[i] = coords
        if np.abs(out[i]).max() > _FAR:
            raise SpaceError(f"{where}: {key}[{i}] is more than {_FAR:.0e} m from the origin")
    seg = np.linalg.norm(np.diff(out, axis=0), axis=1)
    if np.any(seg <= 1e-12):
        i = int(np.argmax(seg <= 1e-12))
        raise SpaceError(f"{where}: {key}[{i}] and [{i + 1}] coincide (a zero-length segment)")
    return out


def _diameter(data: dict, where: str) -> float:
    if "diameter" not in data:
        raise SpaceError(f"{where}: missing field 'diameter'")
    d = _finite(data["diameter"])
    if d is None or d <= 0:
        raise SpaceError(f"{where}: 'diameter' must be a finite positive number [m], "
                         f"got {shown(repr(data['diameter']), 40)}")
    return d


def _start_poses(value: Any, where: str) -> dict[str, tuple[float, ...]]:
    """The optional ``start_poses`` object: robot name -> a list of numbers [deg]."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SpaceError(f"{where}: 'start_poses' must be an object {{robot: [deg, ...]}}")
    out = {}
    for robot, pose in value.items():
        nums = [_finite(v) for v in pose] if isinstance(pose, list) else []
        if not nums or any(v is None for v in nums):
            raise SpaceError(f"{where}: start_poses[{shown(repr(robot), 30)}] must be a "
                             "non-empty list of finite numbers [deg]")
        out[str(robot)] = tuple(float(v) for v in nums)  # type: ignore[arg-type]
    return out


@dataclass(frozen=True, eq=False)
class Pipe(AlongCenterline):
    """A round pipe known to the simulator and the evaluation, never to a controller.

    Attributes:
        name: a label.
        diameter: [m]; the radius is ``diameter / 2``.
        centerline: ``(P, 3)`` [m] the axis from the mouth (``centerline[0]``) inward.
        extra: the file's other keys, kept for round trips.
        start_poses: suggested start poses by robot name [deg], as the file writes them.
    """

    name: str
    diameter: float
    centerline: np.ndarray
    extra: dict[str, Any] = field(default_factory=dict)
    start_poses: dict[str, tuple[float, ...]] = field(default_factory=dict)

    kind: ClassVar[str] = "pipe"
    #: how a refusal names the kind
    label: ClassVar[str] = "a round pipe"

    @property
    def radius(self) -> float:
        """[m] ``diameter / 2``."""
        return self.diameter / 2.0

    def length(self) -> float:
        """[m] the centerline's arc length."""
        return float(np.linalg.norm(np.diff(self.centerline, axis=0), axis=1).sum())

    # -------------------------------------------------------------- I/O
    @classmethod
    def from_dict(cls, data: Any, where: str = "<space>") -> Pipe:
        """Validate a decoded JSON object; raises :class:`SpaceError` naming the field."""
        if not isinstance(data, dict):
            raise SpaceError(f"{where}: a space must be a JSON object")
        d = _diameter(data, where)
        body = data.get("pipe")
        if not isinstance(body, dict):
            raise SpaceError(f"{where}: 'pipe' must be an object "
                             "{\"centerline\": [[x, y, z], ...]}")
        if "centerline" not in body:
            raise SpaceError(f"{where}: missing field 'pipe.centerline'")
        c = _centerline(body["centerline"], where)
        name = data.get("name", Path(where).stem)
        if not isinstance(name, str):
            raise SpaceError(f"{where}: 'name' must be a string")
        extra = {k: v for k, v in data.items() if k not in _KEYS}
        more = {k: v for k, v in body.items() if k != "centerline"}
        if more:
            extra["pipe_extra"] = more
        return cls(name=name, diameter=d, centerline=c, extra=extra,
                   start_poses=_start_poses(data.get("start_poses"), where))

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the file format."""
        extra = dict(self.extra)
        body: dict[str, Any] = {"centerline": np.round(self.centerline, 12).tolist()}
        body.update(extra.pop("pipe_extra", {}))
        out: dict[str, Any] = {"name": self.name, "diameter": self.diameter, "pipe": body}
        if self.start_poses:
            out["start_poses"] = {k: list(v) for k, v in self.start_poses.items()}
        out.update(extra)
        return out

    def save(self, path: str | Path) -> Path:
        """Write the pipe as JSON; raises :class:`OutputError` if it cannot."""
        return write_json(path, self.to_dict())

    @classmethod
    def world_batch(cls, pipes: Sequence[Pipe], dtype: torch.dtype = torch.float64,
                    device: torch.device | str | None = None, *, planar_arm: bool = False
                    ) -> PipeWorld:
        """The :class:`~hintik.sim.world.PipeWorld` of one pipe per episode."""
        pb = PipeBatch.build(list(pipes), len(pipes), dtype, device)
        return PipeWorld(centerline=pb.centerline, mask=pb.mask, radius=pb.radius)

    def depth_along(self, points: np.ndarray) -> np.ndarray:
        """Arc length [m] along the centerline of the projection of ``points`` ``(..., 3)``
        (negative before the mouth), as :meth:`hintik.Space.depth_along`."""
        return depth_along(self.centerline, points)

    # -------------------------------------------------------------- the space protocol
    @property
    def planar(self) -> bool:
        """False: drawn in 3-D."""
        return False

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` ``(3,)`` [m] the box of the round wall past the bulkhead (the
        bulkhead's plane, which has no end, left out): the spheres about the centerline's
        points but the mouth, and the opening's circle (its half-width along axis e is
        ``r sqrt(1 - (axis . e)^2)``)."""
        c, r = self.centerline, self.radius
        rim = r * np.sqrt(np.clip(1.0 - self.axis**2, 0.0, 1.0))
        return (np.minimum(c[1:].min(0) - r, c[0] - rim),
                np.maximum(c[1:].max(0) + r, c[0] + rim))

    def _tensors(self, points: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.as_tensor(np.asarray(points, dtype=np.float64).reshape(-1, 3))[None]
        return x, torch.as_tensor(np.asarray(self.centerline, dtype=float))[None]

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` [m] a lower bound of the distance of ``points`` ``(N, 3)`` to the solid,
        negative inside it (:func:`~hintik.sim.spaces.pipe_geometry.pipe_point_clearance`:
        exact along the straight runs; on the inside of a bend the true distance may be
        larger)."""
        x, c = self._tensors(points)
        return pipe_point_clearance(x, c, None, float(self.radius))[0].numpy()

    def inside(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: in the open free space (before the bulkhead, through its
        opening, or within the radius of the centerline past it)."""
        x, c = self._tensors(points)
        return pipe_free(x, c, None, float(self.radius))[0].numpy()

    def surfaces(self) -> Surfaces:
        """The round wall, the bulkhead (out to 2.5 radii) and the centerline."""
        c = np.asarray(self.centerline, dtype=float)
        r = float(self.radius)
        return Surfaces(tube=tube_surface(c, r), bulkhead=bulkhead_surface(c[0], c[1] - c[0], r),
                        axis_line=c)

    def contact_point(self, joints: np.ndarray) -> np.ndarray:
        """``(3,)`` [m] of 65 points a link, the one of least :meth:`wall_distance`."""
        pts = np.asarray(joints, dtype=float)
        s = np.linspace(0.0, 1.0, 65)[:, None, None]
        samples = (pts[:-1] + s * (pts[1:] - pts[:-1])).reshape(-1, 3)
        return samples[int(self.wall_distance(samples).argmin())]  # type: ignore[no-any-return]

    def start_pose(self, arm: Arm, depth: float | None = None, seed: Any = 0,
                   **options: Any) -> np.ndarray:
        """``(n,)`` [rad] :func:`hintik.sim.spaces.start_pose.round_start_pose`: the arm
        behind the bulkhead, ``-depth`` (default 0.03 m) before the mouth."""
        return round_start_pose(arm, self, depth, seed, options)


def pipe(
    centerline: np.ndarray | Sequence[Sequence[float]],
    diameter: float,
    *,
    name: str = "pipe",
    extra: dict[str, Any] | None = None,
    start_poses: dict[str, Sequence[float]] | None = None,
) -> Pipe:
    """A round pipe of constant diameter around a 3-D centerline, open at its first point.

    Args:
        centerline: ``(P >= 2, 3)`` [m] axis points from the mouth inward
            (``(P, 2)`` points get z = 0).
        diameter: [m].
        extra: more keys of the file.
        start_poses: suggested start poses [deg] by robot name.
    """
    c = np.asarray(centerline, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 2 or c.shape[1] not in (2, 3):
        raise SpaceError("pipe: centerline must be (P >= 2, 3) points")
    if c.shape[1] == 2:
        c = np.concatenate([c, np.zeros((len(c), 1))], axis=1)
    data = {"name": name, "diameter": diameter, "pipe": {"centerline": c.tolist()}}
    if start_poses:
        data["start_poses"] = {k: list(v) for k, v in start_poses.items()}
    p = Pipe.from_dict(data, "pipe")
    return Pipe(name=p.name, diameter=p.diameter, centerline=c, extra=dict(extra or {}),
                start_poses=p.start_poses)


def _rotation(axis: str, deg: float) -> np.ndarray:
    """The rotation by ``deg`` about the unit axis ``x``, ``y`` or ``z``."""
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    i = "xyz".index(axis)
    j, k = (i + 1) % 3, (i + 2) % 3
    R = np.eye(3)
    R[j, j], R[j, k], R[k, j], R[k, k] = c, -s, s, c
    return R


def turns_centerline(
    start: Sequence[float],
    moves: Sequence[tuple[str, float, float]],
    frame: np.ndarray | None = None,
) -> np.ndarray:
    """A 3-D polyline from turtle moves: each ``(axis, turn [deg], length [m])``.

    The turtle carries a frame (default: the base frame, heading along +x); each
    move first rotates it by ``turn`` about its own (local) ``axis`` (``"z"``: a
    left turn in the local x-y plane, ``"y"``: a pitch, ``"x"``: a roll, which only
    changes the plane of later turns), then goes ``length`` along its local x.
    ``hintik.turtle_centerline``'s ``(turn, length)`` is ``("z", turn, length)``.

    Returns ``(P, 3)`` [m] points, the start first.
    """
    R = np.eye(3) if frame is None else np.asarray(frame, dtype=np.float64).copy()
    p = np.asarray(start, dtype=np.float64).reshape(3).copy()
    pts = [p.copy()]
    for axis, turn, length in moves:
        if axis not in ("x", "y", "z"):
            raise SpaceError(f"turns: the axis must be 'x', 'y' or 'z', got {axis!r}")
        R = R @ _rotation(axis, turn)
        if length:
            p = p + length * R[:, 0]
            pts.append(p.copy())
    return np.stack(pts)


def pipe_from_turns(
    start: Sequence[float],
    moves: Sequence[tuple[str, float, float]],
    diameter: float,
    *,
    name: str = "pipe",
    frame: np.ndarray | None = None,
    extra: dict[str, Any] | None = None,
) -> Pipe:
    """:func:`pipe` around :func:`turns_centerline` ``(start, moves, frame)``."""
    return pipe(turns_centerline(start, moves, frame), diameter, name=name, extra=extra)


@dataclass(frozen=True)
class PipeBatch:
    """The centerlines of B pipes padded to a common segment count, as tensors.

    Attributes:
        centerline: ``(B, S + 1, 3)`` [m]; padding points repeat the last point.
        mask: ``(B, S)`` bool, True for real segments.
        radius: ``(B,)`` [m].
        pipes: the B ``Pipe`` objects.
    """

    centerline: torch.Tensor
    mask: torch.Tensor
    radius: torch.Tensor
    pipes: tuple[Pipe, ...]

    @classmethod
    def build(cls, pipes: Pipe | Sequence[Pipe], batch: int, dtype: torch.dtype = torch.float64,
              device: torch.device | str | None = None) -> PipeBatch:
        """One pipe for every episode, or one per episode (``len(pipes) == batch``)."""
        if isinstance(pipes, Pipe):
            pipes = [pipes] * batch
        pipes = tuple(pipes)
        if len(pipes) != batch:
            raise SpaceError(f"got {len(pipes)} pipes for a batch of {batch}")
        P = max(len(p.centerline) for p in pipes)
        c = np.zeros((batch, P, 3))
        mask = np.zeros((batch, P - 1), dtype=bool)
        for b, p in enumerate(pipes):
            k = len(p.centerline)
            c[b, :k] = p.centerline
            c[b, k:] = p.centerline[-1]
            mask[b, : k - 1] = True
        return cls(centerline=torch.as_tensor(c, dtype=dtype, device=device),
                   mask=torch.as_tensor(mask, device=device),
                   radius=torch.tensor([p.radius for p in pipes], dtype=dtype, device=device),
                   pipes=pipes)
