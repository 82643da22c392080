"""Enclosed spaces: wall segments, a diameter, and a tube builder (section 5).

The JSON format (more keys may be present and are ignored)::

    {"name": "bend45", "diameter": 1.0, "walls": [[[x, y], [x, y]], ...],
     "centerline": [[x, y], ...],            # optional, written by the tube builder
     "start_poses": {"planar3": [165, -153, -11]}}   # optional, [deg] per robot

Walls are segments in the x-y plane (a planar arm lives in z = 0); 3-D points
are accepted and their z is kept. ``centerline`` is used only by the evaluation
(depth along the tube); a controller never sees a ``Space``, only its sensor does.
``start_poses`` suggests a start pose [deg] (metres for a prismatic joint) for the
robots the space fits, by robot name (``hintik run`` uses it when ``--theta0`` is
left out).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch

from hintik._io import write_json
from hintik.catalog import bundled_spaces
from hintik.catalog import spaces_dir as _spaces_dir
from hintik.errors import SpaceError, resolve_file, shown, shown_path
from hintik.robot.arm import Arm
from hintik.sim.geometry import closest_points, point_segment_distance
from hintik.sim.spaces.centerline import AlongCenterline, depth_along
from hintik.sim.spaces.drawing import Surfaces
from hintik.sim.spaces.mesh import Mesh
from hintik.sim.spaces.pipe import Pipe
from hintik.sim.spaces.protocol import file_kinds, register_file_key
from hintik.sim.spaces.tube_pose import start_pose as _tube_start_pose
from hintik.sim.world import WallWorld

__all__ = ["AnySpace", "Space", "SpaceBatch", "tube", "turtle_centerline", "bundled_spaces",
           "resolve_space"]


def resolve_space(space: str | Path) -> Path:
    """A bundled space's name or a path to a space file -> the file's path."""
    return resolve_file(space, folder=_spaces_dir(), suffix=".json", kind="space",
                        error=SpaceError,
                        unknown_hint=f"`hintik list` shows the {len(bundled_spaces())} "
                                     "bundled spaces",
                        choices=bundled_spaces())


#: [m] coordinates beyond this are rejected: arithmetic on them would overflow
_FAR = 1e9


def _number(value: Any) -> float | None:
    """A JSON number as a float (``None`` for anything else; huge integers become inf)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf


def _points(value: Any, where: str, what: str, min_points: int) -> np.ndarray:
    if not isinstance(value, list) or len(value) < min_points:
        raise SpaceError(f"{where}: {what} must be a list of at least {min_points} points")
    out = np.zeros((len(value), 3))
    for i, pt in enumerate(value):
        coords = [_number(c) for c in pt] if isinstance(pt, list) else []
        if len(coords) not in (2, 3) or any(c is None for c in coords):
            raise SpaceError(f"{where}: {what}[{i}] must be a 2-D or 3-D point [x, y(, z)]")
        out[i, : len(coords)] = coords
        if not np.all(np.isfinite(out[i])):
            raise SpaceError(f"{where}: {what}[{i}] is not finite")
        if np.abs(out[i]).max() > _FAR:
            raise SpaceError(f"{where}: {what}[{i}] is more than {_FAR:.0e} m from the origin")
    return out


#: the keys a space file's fields come from (the others are kept in ``Space.extra``)
_KEYS = ("name", "diameter", "walls", "centerline", "start_poses")


def _start_poses(value: Any, where: str) -> dict[str, tuple[float, ...]]:
    """The optional ``start_poses`` object: robot name -> a list of numbers [deg]."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise SpaceError(f"{where}: 'start_poses' must be an object {{robot: [deg, ...]}}, "
                         f"got {shown(repr(value), 40)}")
    out = {}
    for robot, pose in value.items():
        key = f"start_poses[{shown(repr(robot), 30)}]"
        nums = [_number(v) for v in pose] if isinstance(pose, list) else []
        if not nums or any(v is None or not math.isfinite(v) for v in nums):
            raise SpaceError(f"{where}: {key} must be a non-empty list of finite numbers "
                             f"[deg], got {shown(repr(pose), 40)}")
        out[str(robot)] = tuple(float(v) for v in nums)  # type: ignore[arg-type]
    return out


@dataclass(frozen=True, eq=False)
class Space(AlongCenterline):
    """An enclosed space known to the simulator and the evaluation, never to a controller.

    Attributes:
        name: a label.
        diameter: d_r of eq. (3) [m].
        walls: ``(W, 2, 3)`` [m] wall segments.
        centerline: ``(P, 3)`` [m] the tube's axis from its mouth, or ``None``.
        extra: the file's other keys, kept for round trips.
        start_poses: suggested start poses by robot name, one value per joint
            [deg; m for a prismatic joint], as the file writes them.
    """

    name: str
    diameter: float
    walls: np.ndarray
    centerline: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    start_poses: dict[str, tuple[float, ...]] = field(default_factory=dict)

    #: the space's kind: ``planar`` (walls) here, ``pipe`` (:class:`hintik.sim.spaces.pipe.Pipe`),
    #: ``mesh`` (:class:`hintik.sim.spaces.mesh.Mesh`)
    kind: ClassVar[str] = "planar"
    #: how a refusal names the kind
    label: ClassVar[str] = "a planar space"

    # -------------------------------------------------------------- I/O
    @classmethod
    def from_dict(cls, data: Any, where: str = "<space>", *,
                  folder: str | Path | None = None) -> Any:
        """Validate a decoded JSON object; raises :class:`SpaceError` naming the field.

        An object with a ``pipe`` key is a round pipe: a :class:`Pipe` comes back; one
        with a ``mesh`` key a triangle mesh (:class:`Mesh`), its file read from
        ``folder`` (the JSON file's folder; ``None``: the current directory) when the
        path is relative; one with a key another kind registered
        (:func:`hintik.sim.spaces.protocol.register_file_key`) that kind's space.
        """
        if not isinstance(data, dict):
            raise SpaceError(f"{where}: a space must be a JSON object")
        keys = [k for k in file_kinds() if k in data]
        if len(keys) > 1:
            a, b = keys[:2]
            raise SpaceError(f"{where}: a space is a {a} or a {b}: remove {a!r} or {b!r}")
        if keys:
            return file_kinds()[keys[0]](data, where, None if folder is None else Path(folder))
        if "walls" not in data:
            raise SpaceError(f"{where}: missing field 'walls'")
        if "diameter" not in data:
            raise SpaceError(f"{where}: missing field 'diameter'")
        d = _number(data["diameter"])
        if d is None or not math.isfinite(d) or d <= 0:
            raise SpaceError(
                f"{where}: 'diameter' must be a finite positive number [m], "
                f"got {shown(repr(data['diameter']), 40)}"
            )
        raw = data["walls"]
        if not isinstance(raw, list) or not raw:
            raise SpaceError(f"{where}: 'walls' must be a non-empty list of [[x, y], [x, y]] pairs")
        walls = np.zeros((len(raw), 2, 3))
        for i, w in enumerate(raw):
            if not isinstance(w, list) or len(w) != 2:
                raise SpaceError(f"{where}: walls[{i}] must be a pair of points [[x, y], [x, y]]")
            walls[i] = _points(w, where, f"walls[{i}]", 2)
            if np.linalg.norm(walls[i, 1] - walls[i, 0]) <= 1e-12:
                raise SpaceError(f"{where}: walls[{i}] has zero length")
        centerline = None
        if "centerline" in data and data["centerline"] is not None:
            centerline = _points(data["centerline"], where, "centerline", 2)
        name = data.get("name", Path(where).stem)
        if not isinstance(name, str):
            raise SpaceError(f"{where}: 'name' must be a string")
        poses = _start_poses(data.get("start_poses"), where)
        extra = {k: v for k, v in data.items() if k not in _KEYS}
        return cls(name=name, diameter=d, walls=walls, centerline=centerline, extra=extra,
                   start_poses=poses)

    @classmethod
    def load(cls, path: str | Path) -> Any:
        """Load a space file, or a bundled space by name (``"bend45"``).

        A round pipe's file (a ``pipe`` key) gives a :class:`Pipe`, a mesh's (a ``mesh``
        key, its file relative to the JSON's folder) a :class:`Mesh` (``kind == "mesh"``).
        """
        p = resolve_space(path)
        where = shown_path(p)
        try:
            text = p.read_bytes().decode("utf-8-sig")
        except OSError as exc:
            raise SpaceError(f"{where}: cannot read ({exc.strerror})") from None
        except UnicodeDecodeError as exc:
            raise SpaceError(f"{where}: not JSON (not UTF-8 text at byte {exc.start})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise SpaceError(f"{where}: not JSON ({exc.msg}, line {exc.lineno})") from None
        except (ValueError, RecursionError) as exc:  # digit limits, nesting too deep
            msg = shown(str(exc).splitlines()[0] if str(exc) else type(exc).__name__, 80)
            raise SpaceError(f"{where}: not JSON ({msg})") from None
        return cls.from_dict(data, where, folder=p.parent)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the file format (2-D points where z = 0)."""

        def pts(a: np.ndarray) -> list:
            planar = bool(np.all(a[..., 2] == 0))
            return np.round(a[..., :2] if planar else a, 12).tolist()

        out: dict[str, Any] = {
            "name": self.name,
            "diameter": self.diameter,
            "walls": pts(self.walls),
        }
        if self.centerline is not None:
            out["centerline"] = pts(self.centerline)
        if self.start_poses:
            out["start_poses"] = {k: list(v) for k, v in self.start_poses.items()}
        out.update(self.extra)
        return out

    def save(self, path: str | Path) -> Path:
        """Write the space as JSON; raises :class:`OutputError` if it cannot."""
        return write_json(path, self.to_dict())

    # -------------------------------------------------------------- geometry
    @classmethod
    def world_batch(cls, spaces: Sequence[Space], dtype: torch.dtype = torch.float64,
                    device: torch.device | str | None = None, *, planar_arm: bool = False
                    ) -> WallWorld:
        """The :class:`~hintik.sim.world.WallWorld` of one space per episode (walls padded);
        ``planar_arm``: the arm moves in z = 0, so walls in z = 0 use the 2-D kernel."""
        sb = SpaceBatch.build(list(spaces), len(spaces), dtype, device)
        planar = planar_arm and bool((sb.walls[..., 2] == 0).all())
        return WallWorld(walls=sb.walls, mask=sb.mask, planar=planar)

    def walls_tensor(
        self, dtype: torch.dtype = torch.float64, device: torch.device | str | None = None
    ) -> torch.Tensor:
        """``(W, 2, 3)`` [m] walls as a tensor."""
        return torch.as_tensor(self.walls, dtype=dtype, device=device)

    def depth_along(self, points: np.ndarray) -> np.ndarray:
        """Arc length [m] along the centerline of the projection of ``points`` ``(..., 3)``.

        Points before the mouth get a negative depth (projection on the first
        segment's backward extension). Needs ``centerline``.
        """
        if self.centerline is None:
            raise SpaceError(f"space {self.name!r} has no centerline")
        return depth_along(self.centerline, points)

    # -------------------------------------------------------------- the space protocol
    @property
    def planar(self) -> bool:
        """True: drawn as the paper's 2-D figure for a planar arm."""
        return True

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` ``(3,)`` [m] the box of the walls' end points."""
        p = self.walls.reshape(-1, 3)
        return p.min(0), p.max(0)

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` [m] the exact distance of ``points`` ``(N, 3)`` to the nearest wall
        segment (walls have no thickness: never negative, 0 on a wall)."""
        x = torch.as_tensor(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        w = self.walls_tensor()
        out = [point_segment_distance(x[k:k + 4096, None], w[None, :, 0], w[None, :, 1])
               .amin(-1) for k in range(0, len(x), 4096)]
        return torch.cat(out).numpy() if out else np.zeros(0)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: off every wall (:meth:`wall_distance` > 0)."""
        return self.wall_distance(points) > 0

    def surfaces(self) -> Surfaces:
        """The walls, drawn as vertical strips a quarter diameter above and below."""
        return Surfaces(walls=self.walls, half_height=0.25 * float(self.diameter))

    def contact_point(self, joints: np.ndarray) -> np.ndarray:
        """``(3,)`` [m] the point of the links (frame origins ``(F, 3)``) nearest a wall."""
        pts = torch.as_tensor(np.asarray(joints, dtype=float))
        walls = torch.as_tensor(np.asarray(self.walls, dtype=float))
        p0, p1 = pts[:-1, None, :], pts[1:, None, :]  # (links, 1, 3)
        dist, _, on_arm, _ = closest_points(p0, p1, walls[None, :, 0], walls[None, :, 1])
        k = int(dist.argmin())
        return on_arm.reshape(-1, 3)[k].numpy()  # type: ignore[no-any-return]

    def start_pose(self, arm: Arm, depth: float | None = None,
                   seed: int | np.random.Generator = 0, **options: Any) -> np.ndarray:
        """``(n,)`` [rad] :func:`hintik.sim.spaces.tube_pose.start_pose` with ``depth``
        (default a quarter diameter before the mouth)."""
        d = -float(self.diameter) / 4 if depth is None else float(depth)
        return _tube_start_pose(arm, self, d, seed, **options)


register_file_key("pipe", lambda data, where, folder: Pipe.from_dict(data, where))
register_file_key("mesh", lambda data, where, folder: Mesh.from_dict(data, where, folder=folder))

#: any kind of space: a planar :class:`Space`, a round :class:`~hintik.sim.spaces.pipe.Pipe`,
#: a triangle :class:`~hintik.sim.spaces.mesh.Mesh` (``kind`` tells them apart)
AnySpace = Space | Pipe | Mesh


def turtle_centerline(
    start: Sequence[float], heading_deg: float, moves: Sequence[tuple[float, float]]
) -> np.ndarray:
    """A polyline from turtle moves: each ``(turn [deg], length [m])`` turns, then goes.

    Returns ``(P, 3)`` [m] points, the start first.
    """
    p = np.array([start[0], start[1], 0.0])
    h = math.radians(heading_deg)
    pts = [p.copy()]
    for turn, length in moves:
        h += math.radians(turn)
        p = p + length * np.array([math.cos(h), math.sin(h), 0.0])
        pts.append(p.copy())
    return np.stack(pts)


def tube(
    centerline: np.ndarray | Sequence[Sequence[float]],
    diameter: float,
    *,
    cap_end: bool = False,
    name: str = "tube",
    extra: dict[str, Any] | None = None,
    start_poses: dict[str, Sequence[float]] | None = None,
) -> Space:
    """A tube of constant diameter around a centerline polyline, open at its first point.

    Each wall is offset by ``diameter / 2`` with mitred corners: at a vertex
    where the axis turns by ``beta`` the offset point lies on the bisector at
    ``(diameter / 2) / cos(beta / 2)``, so both adjacent wall segments stay
    exactly ``diameter / 2`` from their axis segment.

    Args:
        centerline: ``(P, 2|3)`` [m] axis points from the mouth inward.
        diameter: [m].
        cap_end: close the far end with a wall (a dead end).
        extra: more keys of the file.
        start_poses: suggested start poses [deg] by robot name (``Space.start_poses``).
    """
    c = np.asarray(centerline, dtype=np.float64)
    if c.ndim != 2 or c.shape[0] < 2 or c.shape[1] not in (2, 3):
        raise SpaceError("tube: centerline must be (P >= 2, 2 or 3) points")
    if c.shape[1] == 2:
        c = np.concatenate([c, np.zeros((len(c), 1))], axis=1)
    if not (math.isfinite(diameter) and diameter > 0):
        raise SpaceError(f"tube: diameter must be finite and positive, got {diameter}")
    seg = np.diff(c, axis=0)
    L = np.linalg.norm(seg[:, :2], axis=1)
    if np.any(L <= 1e-12):
        raise SpaceError("tube: centerline has a zero-length segment")
    u = seg / L[:, None]
    nrm = np.stack([-u[:, 1], u[:, 0], np.zeros(len(u))], axis=1)  # left normal
    r = diameter / 2.0
    offs = np.zeros_like(c)
    offs[0] = nrm[0] * r
    offs[-1] = nrm[-1] * r
    for k in range(1, len(c) - 1):
        m = nrm[k - 1] + nrm[k]
        cos_half = np.linalg.norm(m) / 2.0
        if cos_half < 0.1:
            raise SpaceError(f"tube: the centerline turns back on itself at point {k}")
        offs[k] = m / np.linalg.norm(m) * (r / cos_half)
    left, right = c + offs, c - offs
    walls = [np.stack([left[k], left[k + 1]]) for k in range(len(c) - 1)]
    walls += [np.stack([right[k], right[k + 1]]) for k in range(len(c) - 1)]
    if cap_end:
        walls.append(np.stack([left[-1], right[-1]]))
    return Space(
        name=name,
        diameter=float(diameter),
        walls=np.stack(walls),
        centerline=c,
        extra=dict(extra or {}),
        start_poses=_start_poses(
            {k: list(v) for k, v in start_poses.items()} if start_poses else None, "tube"),
    )


@dataclass(frozen=True)
class SpaceBatch:
    """Walls of B spaces padded to a common count, as tensors.

    Attributes:
        walls: ``(B, W, 2, 3)`` [m]; padding rows repeat a valid wall and are masked.
        mask: ``(B, W)`` bool, True for real walls.
        diameter: ``(B,)`` [m].
        spaces: the B ``Space`` objects.
    """

    walls: torch.Tensor
    mask: torch.Tensor
    diameter: torch.Tensor
    spaces: tuple[Space, ...]

    @classmethod
    def build(
        cls,
        spaces: Space | Sequence[Space],
        batch: int,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> SpaceBatch:
        """One space for every episode, or one per episode (``len(spaces) == batch``)."""
        if isinstance(spaces, Space):
            spaces = [spaces] * batch
        spaces = tuple(spaces)
        if len(spaces) != batch:
            raise SpaceError(f"got {len(spaces)} spaces for a batch of {batch}")
        W = max(len(s.walls) for s in spaces)
        walls = np.zeros((batch, W, 2, 3))
        mask = np.zeros((batch, W), dtype=bool)
        for b, s in enumerate(spaces):
            k = len(s.walls)
            walls[b, :k] = s.walls
            walls[b, k:] = s.walls[0]
            mask[b, :k] = True
        return cls(
            walls=torch.as_tensor(walls, dtype=dtype, device=device),
            mask=torch.as_tensor(mask, device=device),
            diameter=torch.tensor([s.diameter for s in spaces], dtype=dtype, device=device),
            spaces=spaces,
        )
