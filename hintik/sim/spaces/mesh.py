"""Triangle-mesh spaces: a duct brought from CAD as STL, OBJ or PLY.

The JSON format (more keys may be present and are kept in ``Mesh.extra``)::

    {"name": "duct", "diameter": 0.25, "mesh": "duct.stl",
     "centerline": [[0.6, 0, 0.6], [1.0, 0, 0.6], ...],   # optional: the depth's axis
     "start_poses": {"spatial7": [0, 30, 0, -60, 0, 30, 0]}}  # optional, [deg]

``mesh`` is the mesh file's path, relative to the JSON file's folder (or absolute),
read with trimesh. Meaning, exactly: **the walls are the triangles**, both faces
alike; the mesh need not be closed or oriented, and a point is never "inside" it:
the clearance of a link is its unsigned distance to the nearest triangle, 0 where
it touches or crosses one, as for the planar walls. So the free space is what the
walls enclose around the arm: a duct whose mouth is cut in a bulkhead large enough
that the arm cannot reach around it, and whose far end is closed or out of reach
(the bundled ``mesh_duct`` is such a duct; :func:`mesh_from_pipe` builds them).
``diameter`` is d_r of eq. (3) for the planner and the guard, as in the other kinds.
``centerline`` is used by the evaluation only (the depth along the duct).

Validation (one line naming the file and the field): the mesh file must exist, be
an STL, OBJ or PLY file trimesh reads, hold at least one triangle, and have finite
vertices within 1e9 m of the origin. Degenerate triangles (zero area: a segment or a
point, which bound nothing a neighbouring triangle does not) are **dropped**; a mesh
with none left is refused.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar
from typing import cast as as_type

import numpy as np
import torch

from hintik._io import write_json
from hintik.errors import OutputError, SpaceError, one_line, shown, shown_path
from hintik.robot.arm import Arm
from hintik.sim.nearest import CriticalPoint, link_samples, nearest_sample
from hintik.sim.spaces.centerline import AlongCenterline, depth_along
from hintik.sim.spaces.drawing import Surfaces
from hintik.sim.spaces.mesh_geometry import (
    cast_rays_mesh,
    mesh_clearance,
    point_triangle_distance,
    triangle_bounds,
)
from hintik.sim.spaces.pipe import Pipe, _diameter, _finite, _start_poses
from hintik.sim.spaces.start_pose import round_start_pose
from hintik.sim.world import World

__all__ = ["Mesh", "MeshWorld", "mesh", "mesh_from_pipe", "read_triangles", "MESH_SUFFIXES"]

#: the mesh files trimesh reads for hintik
MESH_SUFFIXES = (".stl", ".obj", ".ply")
#: [m] coordinates beyond this are rejected (as in hintik.sim.spaces.tube)
_FAR = 1e9
#: the keys a mesh file's fields come from (the others are kept in ``Mesh.extra``)
_KEYS = ("name", "diameter", "mesh", "centerline", "start_poses")


@dataclass(frozen=True)
class MeshWorld(World):
    """Triangle meshes (:class:`Mesh`): the walls are the triangles, either face.

    Attributes:
        triangles: ``(B, T, 3, 3)`` [m]; padding rows repeat a real triangle of their
            row (so that no kernel needs the mask: a copy changes no minimum).
        mask: ``(B, T)`` bool, True for real triangles.
        planes, offsets: ``(B, T, 4, 3)``, ``(B, T, 4)`` each triangle's supporting
            planes, for the clearance's broad phase
            (:func:`~hintik.sim.spaces.mesh_geometry.triangle_bounds`).
        mesh_id: ``(B,)`` long, which of ``rays`` each row's mesh is, or None.
        rays: trimesh's embree ray intersectors of the distinct meshes (shared by the
            rows), or None: :meth:`cast` then uses the torch kernel. With Embree (the
            ``embreex`` package trimesh uses) a scan on the CPU is 30 times faster, and
            trimesh recomputes each hit in float64: the ranges agree with the torch
            kernel's to about 1e-15 m (tested).
        shapes: the distinct meshes as trimesh objects (for the map-aware ``distance``
            controller's critical point, by trimesh's closest-point query), or None.
    """

    triangles: torch.Tensor
    mask: torch.Tensor
    planes: torch.Tensor
    offsets: torch.Tensor
    mesh_id: torch.Tensor | None = None
    rays: tuple[Any, ...] | None = None
    shapes: tuple[Any, ...] | None = None

    kind: ClassVar[str] = "mesh"

    @classmethod
    def of(cls, triangles: torch.Tensor, mask: torch.Tensor) -> MeshWorld:
        """The world of padded ``triangles`` ``(B, T, 3, 3)`` (padding: copies of a real
        triangle of the row) and their ``mask`` ``(B, T)``."""
        planes, offsets = triangle_bounds(triangles)
        return cls(triangles=triangles, mask=mask, planes=planes, offsets=offsets)

    def cast(self, origin: torch.Tensor, direction: torch.Tensor) -> torch.Tensor:
        if self.rays is None or self.mesh_id is None or origin.device.type != "cpu":
            return cast_rays_mesh(origin, direction, self.triangles, None, math.inf)
        return _cast_embree(self.rays, self.mesh_id, origin, direction)

    def critical_point(self, points: torch.Tensor, samples: int = 33) -> CriticalPoint:
        """The critical point among ``samples`` points per link (both ends included): the
        sample nearest a triangle, and its nearest point on the mesh (trimesh's
        closest-point query, one call per distinct mesh; CPU)."""
        if self.shapes is None or self.mesh_id is None:
            return super().critical_point(points)
        x, s = link_samples(points, samples)
        xs = x.detach().double().numpy()
        wall = np.empty_like(xs)
        ids = self.mesh_id.numpy()
        for u in np.unique(ids):
            rows = np.flatnonzero(ids == u)
            q, _, _ = _trimesh().proximity.closest_point(self.shapes[int(u)],
                                                         xs[rows].reshape(-1, 3))
            wall[rows] = q.reshape(len(rows), -1, 3)
        return nearest_sample(x, torch.as_tensor(wall, dtype=points.dtype), s)

    def clearance(self, points: torch.Tensor) -> torch.Tensor:
        """``(B,)`` [m] the exact unsigned distance of the links to the triangles."""
        return mesh_clearance(points, self.triangles, None,
                              bounds=(self.planes, self.offsets))


def _cast_embree(rays: tuple[Any, ...], mesh_id: torch.Tensor, origin: torch.Tensor,
                 direction: torch.Tensor) -> torch.Tensor:
    """``(B, R)`` ranges by trimesh's embree intersectors, one call per distinct mesh."""
    B, R, _ = direction.shape
    out = np.full((B, R), np.inf)
    o = origin.detach().double().numpy()
    d = direction.detach().double().numpy()
    ids = mesh_id.numpy()
    for u in np.unique(ids):
        rows = np.flatnonzero(ids == u)
        oo = np.repeat(o[rows], R, axis=0)
        loc, ray, _ = rays[int(u)].intersects_location(oo, d[rows].reshape(-1, 3),
                                                       multiple_hits=False)
        t = np.full(len(oo), np.inf)
        t[ray] = np.linalg.norm(loc - oo[ray], axis=1)
        out[rows] = t.reshape(len(rows), R)
    return torch.as_tensor(out, dtype=direction.dtype)


def _shapes(meshes: list[Mesh]) -> tuple[Any, ...] | None:
    """``meshes`` as trimesh objects, or None without trimesh."""
    trimesh = _trimesh()
    if trimesh is None:
        return None
    return tuple(trimesh.Trimesh(vertices=m.vertices, faces=m.faces, process=False)
                 for m in meshes)


def _intersectors(shapes: tuple[Any, ...] | None) -> tuple[Any, ...] | None:
    """Embree ray intersectors of the trimesh ``shapes``, or None without Embree."""
    trimesh = _trimesh()
    if shapes is None or trimesh is None or not getattr(trimesh.ray, "has_embree", False):
        return None
    return tuple(s.ray for s in shapes)


def _trimesh() -> Any:
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh is a dependency
        return None
    return trimesh


def _drop_degenerate(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The faces of nonzero area (relative to their longest edge: 1e-12)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    edge = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1).max(-1)
    return faces[np.linalg.norm(n, axis=-1) > 1e-12 * edge**2]


def _checked(vertices: np.ndarray, faces: np.ndarray, where: str, what: str
             ) -> tuple[np.ndarray, np.ndarray]:
    """Validated ``(vertices (V, 3) float64, faces (F, 3) int64)``, degenerate faces dropped."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise SpaceError(f"{where}: {what} holds no triangles")
    if not np.issubdtype(f.dtype, np.integer) or f.min() < 0 or f.max() >= len(v):
        raise SpaceError(f"{where}: {what}: faces must index its {len(v)} vertices")
    used = np.unique(f)
    bad = ~np.isfinite(v[used]).all(-1)
    if bad.any():
        raise SpaceError(f"{where}: {what}: vertex {int(used[bad.argmax()])} (from 0) is not "
                         "finite")
    if np.abs(v[used]).max() > _FAR:
        raise SpaceError(f"{where}: {what}: a vertex is more than {_FAR:.0e} m from the origin")
    kept = _drop_degenerate(v, f.astype(np.int64))
    if len(kept) == 0:
        raise SpaceError(f"{where}: {what}: every triangle is degenerate (zero area)")
    return v, kept


def read_triangles(file: Path, where: str, written: str | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Read a mesh file with trimesh: ``(vertices (V, 3), faces (F, 3))``, validated.

    Raises :class:`SpaceError` with one line naming ``where`` and the file (as
    ``written`` in the JSON, default its name): no trimesh, no such file, not an
    STL/OBJ/PLY file, unreadable, no triangles, non-finite vertices; degenerate
    triangles are dropped.
    """
    what = "'mesh'"
    label = f"{what} {shown(written if written is not None else file.name, 60)!r}"
    if file.suffix.lower() not in MESH_SUFFIXES:
        raise SpaceError(f"{where}: {what} must be an STL, OBJ or PLY file, got "
                         f"{shown(file.name, 40)!r}")
    tm = _trimesh()
    if tm is None:
        raise SpaceError(f"{where}: {what}: reading a mesh needs trimesh "
                         "(pip install 'trimesh>=4')")
    if not file.is_file():
        raise SpaceError(f"{where}: {label}: no such file (in {shown_path(file.parent, 80)})")
    try:
        m = tm.load(str(file), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many kinds for a bad file
        raise SpaceError(f"{where}: {label}: cannot read ({one_line(exc, 80)})") from None
    v, f = getattr(m, "vertices", None), getattr(m, "faces", None)
    if v is None or f is None or len(f) == 0:
        raise SpaceError(f"{where}: {label} holds no triangles (is it an STL, OBJ or PLY mesh?)")
    v, f = _checked(np.asarray(v), np.asarray(f), where, label)
    # an STL repeats each corner per triangle: merge exactly equal vertices
    v, inverse = np.unique(v, axis=0, return_inverse=True)
    return v, inverse.reshape(-1)[f]


def _centerline(value: Any, where: str) -> np.ndarray | None:
    """The optional ``centerline``: at least 2 finite 3-D points [m]."""
    if value is None:
        return None
    if not isinstance(value, list) or len(value) < 2:
        raise SpaceError(f"{where}: 'centerline' must be a list of at least 2 points [x, y, z]")
    out = np.zeros((len(value), 3))
    for i, pt in enumerate(value):
        coords = [_finite(c) for c in pt] if isinstance(pt, list) else []
        if len(coords) != 3 or any(c is None for c in coords):
            raise SpaceError(f"{where}: centerline[{i}] must be a 3-D point [x, y, z] of "
                             f"finite numbers [m], got {shown(repr(pt), 40)}")
        out[i] = coords
        if np.abs(out[i]).max() > _FAR:
            raise SpaceError(f"{where}: centerline[{i}] is more than {_FAR:.0e} m from the "
                             "origin")
    return out


def _write_ply(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """An ASCII PLY file of float64 vertices written exactly (``repr``), for round trips
    (trimesh's own exporters round to float32 or to a number of decimals)."""
    head = ["ply", "format ascii 1.0", "comment written by hintik",
            f"element vertex {len(vertices)}", "property double x", "property double y",
            "property double z", f"element face {len(faces)}",
            "property list uchar int vertex_indices", "end_header"]
    rows = [" ".join(repr(float(c)) for c in v) for v in vertices]
    rows += [f"3 {a} {b} {c}" for a, b, c in faces.tolist()]
    try:
        path.write_text("\n".join(head + rows) + "\n")
    except OSError as exc:
        raise OutputError(f"{path}: cannot write ({exc.strerror})") from None


@dataclass(frozen=True, eq=False)
class Mesh(AlongCenterline):
    """A triangle-mesh space known to the simulator and the evaluation, never to a
    controller. See the module docstring for what the triangles mean.

    Attributes:
        name: a label.
        diameter: d_r of eq. (3) [m] (the duct's diameter, for the planner and the guard).
        vertices: ``(V, 3)`` [m]; faces: ``(F, 3)`` vertex indices, no degenerate one.
        source: the mesh file as the JSON file names it (relative to its folder), or
            ``None`` for a mesh built in memory.
        centerline: ``(P, 3)`` [m] the duct's axis from the mouth, or ``None``: only the
            evaluation's depth (:meth:`depth_along`) needs it.
        extra: the file's other keys, kept for round trips.
        start_poses: suggested start poses by robot name [deg], as the file writes them.
    """

    name: str
    diameter: float
    vertices: np.ndarray
    faces: np.ndarray
    source: str | None = None
    centerline: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    start_poses: dict[str, tuple[float, ...]] = field(default_factory=dict)

    #: not a round pipe (``kind`` is ``"mesh"``); a 3-D space all the same, taken where a
    #: pipe is (through its :class:`MeshWorld`) and refused where a pipe is
    kind: ClassVar[str] = "mesh"
    #: how a refusal names the kind
    label: ClassVar[str] = "a triangle mesh"

    @property
    def triangles(self) -> np.ndarray:
        """``(F, 3, 3)`` [m] the corners of every triangle."""
        return self.vertices[self.faces]

    # -------------------------------------------------------------- I/O
    @classmethod
    def from_dict(cls, data: Any, where: str = "<space>", *,
                  folder: str | Path | None = None) -> Mesh:
        """Validate a decoded JSON object and read its mesh file; raises
        :class:`SpaceError` naming the field.

        Args:
            where: the JSON file, for messages.
            folder: the JSON file's folder, against which a relative ``mesh`` path is
                resolved (``None``: the current directory).
        """
        if not isinstance(data, dict):
            raise SpaceError(f"{where}: a space must be a JSON object")
        d = _diameter(data, where)
        src = data.get("mesh")
        if not isinstance(src, str) or not src.strip():
            raise SpaceError(f"{where}: 'mesh' must be the path of an STL, OBJ or PLY file, "
                             f"got {shown(repr(src), 40)}")
        file = Path(src)
        if not file.is_absolute():
            file = Path(folder if folder is not None else ".") / file
        name = data.get("name", Path(where).stem)
        if not isinstance(name, str):
            raise SpaceError(f"{where}: 'name' must be a string")
        centerline = _centerline(data.get("centerline"), where)
        poses = _start_poses(data.get("start_poses"), where)
        v, f = read_triangles(file, where, src)
        extra = {k: val for k, val in data.items() if k not in _KEYS}
        return cls(name=name, diameter=d, vertices=v, faces=f, source=src,
                   centerline=centerline, extra=extra, start_poses=poses)

    def to_dict(self, mesh_file: str | None = None) -> dict[str, Any]:
        """The JSON object of the file format; ``mesh`` is ``mesh_file`` (default: the
        file it was read from, :attr:`source`)."""
        src = mesh_file if mesh_file is not None else self.source
        if src is None:
            raise SpaceError(f"mesh {self.name!r}: built in memory, it has no mesh file: "
                             "give mesh_file, or save() it")
        out: dict[str, Any] = {"name": self.name, "diameter": self.diameter, "mesh": src}
        if self.centerline is not None:
            out["centerline"] = np.round(self.centerline, 12).tolist()
        if self.start_poses:
            out["start_poses"] = {k: list(v) for k, v in self.start_poses.items()}
        out.update(self.extra)
        return out

    def save(self, path: str | Path) -> Path:
        """Write the space as JSON at ``path`` and its triangles beside it, as the PLY file
        ``<stem>.ply`` (ASCII, float64 written exactly); returns the JSON's path.
        Raises :class:`OutputError` if either cannot be written."""
        p = Path(path)
        ply = p.with_suffix(".ply")
        _write_ply(ply, self.vertices, self.faces)
        return write_json(p, self.to_dict(ply.name))

    # -------------------------------------------------------------- geometry
    @classmethod
    def world_batch(cls, meshes: Sequence[Mesh], dtype: torch.dtype = torch.float64,
                    device: torch.device | str | None = None, *, planar_arm: bool = False
                    ) -> MeshWorld:
        """The :class:`MeshWorld` of one mesh per episode (triangles padded to the
        largest count by repeating a real one, masked). Each distinct mesh is built
        once; a batch of one mesh is a broadcast view of it (no copy per episode)."""
        meshes = list(meshes)
        first: dict[int, int] = {}
        for m in meshes:
            first.setdefault(id(m), len(first))
        uniq = list({id(m): m for m in meshes}.values())
        T = max(len(m.faces) for m in uniq)
        tri = np.zeros((len(uniq), T, 3, 3))
        mask = np.zeros((len(uniq), T), dtype=bool)
        for u, m in enumerate(uniq):
            t = m.triangles
            tri[u, : len(t)] = t
            tri[u, len(t):] = t[0]
            mask[u, : len(t)] = True
        world = MeshWorld.of(torch.as_tensor(tri, dtype=dtype, device=device),
                             torch.as_tensor(mask, device=device))
        index = torch.tensor([first[id(m)] for m in meshes], device=world.mask.device)
        if len(uniq) == 1:
            wide: dict[str, Any] = {f.name: v.expand(len(meshes), *v.shape[1:])
                                    for f in fields(world)
                                    if isinstance(v := getattr(world, f.name), torch.Tensor)}
            world = replace(world, **wide)
        else:
            world = as_type(MeshWorld, world.rows(index))
        on_cpu = world.mask.device.type == "cpu"
        shapes = _shapes(uniq) if on_cpu else None
        return replace(world, mesh_id=index.cpu() if on_cpu else None,
                       rays=_intersectors(shapes), shapes=shapes)

    def depth_along(self, points: np.ndarray) -> np.ndarray:
        """Arc length [m] along the centerline of the projection of ``points`` ``(..., 3)``
        (negative before the mouth), as :meth:`hintik.Space.depth_along`. Needs
        ``centerline``."""
        if self.centerline is None:
            raise SpaceError(f"mesh {self.name!r} has no centerline (the depth needs one: "
                             "add \"centerline\": [[x, y, z], ...] to its file)")
        return depth_along(self.centerline, points)

    # -------------------------------------------------------------- the space protocol
    @property
    def planar(self) -> bool:
        """False: drawn in 3-D."""
        return False

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` ``(3,)`` [m] the box of the triangles' corners."""
        p = self.vertices[np.unique(self.faces)]
        return p.min(0), p.max(0)

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` [m] the exact distance of ``points`` ``(N, 3)`` to the nearest triangle
        (the triangles have no thickness: never negative, 0 on one)."""
        x = torch.as_tensor(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        tri = torch.as_tensor(self.triangles)
        step = max(1, 2**22 // max(1, len(tri)))
        out = [point_triangle_distance(x[k:k + step, None], tri[None]).amin(-1)
               for k in range(0, len(x), step)]
        return torch.cat(out).numpy() if out else np.zeros(0)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: off every triangle (:meth:`wall_distance` > 0)."""
        return self.wall_distance(points) > 0

    def surfaces(self) -> Surfaces:
        """The triangles."""
        return Surfaces(vertices=self.vertices, faces=self.faces)

    def contact_point(self, joints: np.ndarray) -> None:
        """None: the figures mark no contact point on a mesh."""
        return None

    def start_pose(self, arm: Arm, depth: float | None = None, seed: Any = 0,
                   **options: Any) -> np.ndarray:
        """``(n,)`` [rad] :func:`hintik.sim.spaces.start_pose.round_start_pose` on the
        round pipe of the mesh's diameter about its centerline, checked against the
        triangles."""
        return round_start_pose(arm, self, depth, seed, options)


def mesh(
    vertices: np.ndarray | Sequence[Sequence[float]],
    faces: np.ndarray | Sequence[Sequence[int]],
    diameter: float,
    *,
    name: str = "mesh",
    centerline: np.ndarray | Sequence[Sequence[float]] | None = None,
    extra: dict[str, Any] | None = None,
    start_poses: dict[str, Sequence[float]] | None = None,
) -> Mesh:
    """A mesh space from vertices ``(V, 3)`` [m] and faces ``(F, 3)``, validated as a
    file's (degenerate triangles dropped)."""
    data: dict[str, Any] = {"diameter": diameter}
    d = _diameter(data, name)
    v, f = _checked(np.asarray(vertices, dtype=np.float64), np.asarray(faces), name,
                    "the mesh")
    c = None if centerline is None else _centerline(np.asarray(centerline, dtype=np.float64)
                                                    .tolist(), name)
    poses = _start_poses({k: list(p) for k, p in start_poses.items()} if start_poses
                         else None, name)
    return Mesh(name=name, diameter=d, vertices=v, faces=f, centerline=c,
                extra=dict(extra or {}), start_poses=poses)


def _rotation_onto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation about ``a x b`` that takes the unit vector ``a`` to the unit ``b``."""
    k = np.cross(a, b)
    s, c = np.linalg.norm(k), float(np.dot(a, b))
    if s < 1e-15:
        return np.eye(3)
    k = k / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def _rings(c: np.ndarray, r: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(P, n, 3)`` mitred rings of radius ``r`` about the polyline ``c`` ``(P, 3)``, and
    the mouth's in-plane frame ``(2, 3)``.

    Ring k lies in the plane through ``c[k]`` normal to the bisector of its two
    segments, on both segments' cylinders (the plane is their mirror); its corners are
    at the same angles in the frame carried from segment to segment by the rotation
    between them, so that the quads between two rings are flat and lie on the
    segment's cylinder (an inscribed n-gon prism).
    """
    u = np.diff(c, axis=0)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    helper = np.eye(3)[np.argmin(np.abs(u[0]))]
    e1 = np.cross(u[0], helper)
    e1 /= np.linalg.norm(e1)
    frame = np.stack([e1, np.cross(u[0], e1)])
    mouth_frame = frame.copy()
    a = 2 * np.pi * np.arange(n) / n
    rings = []
    for k in range(len(c)):
        u_in = u[max(k - 1, 0)]
        e = r * (np.cos(a)[:, None] * frame[0] + np.sin(a)[:, None] * frame[1])  # (n, 3)
        if 0 < k < len(c) - 1:
            m = u_in + u[k]
            if np.linalg.norm(m) < 0.2:
                raise SpaceError(f"mesh_from_pipe: the centerline turns back on itself at "
                                 f"point {k}")
            m /= np.linalg.norm(m)
            e = e - (e @ m / np.dot(u_in, m))[:, None] * u_in
            frame = frame @ _rotation_onto(u_in, u[k]).T
        rings.append(c[k] + e)
    return np.stack(rings), mouth_frame


def mesh_from_pipe(pipe: Pipe, *, sections: int = 32, bulkhead: float = 2.0,
                   cap_end: bool = True, name: str | None = None) -> Mesh:
    """A mesh duct around a round pipe's centerline: its walls as an inscribed
    ``sections``-gon prism per segment, mitred at the corners.

    The bulkhead is an annulus in the pipe's bulkhead plane from the mouth's ring out to
    radius ``bulkhead`` [m] (make it wider than the arm can reach around); ``cap_end``
    closes the far end with a flat disc (a dead end). The flat faces lie within
    ``r (1 - cos(pi / sections))`` inside the pipe's round wall; at a corner the pipe's
    free space is rounded on the outside where the mesh's is mitred, so the two agree
    exactly only along straight runs (as n-gon and circle). The pipe's centerline
    becomes the mesh's, for the depth.
    """
    if sections < 3:
        raise SpaceError(f"mesh_from_pipe: sections must be >= 3, got {sections}")
    c = pipe.centerline
    n, P = sections, len(pipe.centerline)
    rings, frame = _rings(c, pipe.radius, n)
    a = 2 * np.pi * np.arange(n) / n
    outer = c[0] + bulkhead * (np.cos(a)[:, None] * frame[0] + np.sin(a)[:, None] * frame[1])
    verts = [rings.reshape(-1, 3), outer, c[-1:]]
    i = np.arange(n)
    j = (i + 1) % n
    faces = []
    for k in range(P - 1):  # two triangles per quad between rings k and k + 1
        lo, hi = k * n, (k + 1) * n
        faces += [np.stack([lo + i, lo + j, hi + j], 1), np.stack([lo + i, hi + j, hi + i], 1)]
    o = P * n  # the bulkhead: ring 0 to the outer circle
    faces += [np.stack([i, o + i, o + j], 1), np.stack([i, o + j, j], 1)]
    if cap_end:
        last, centre = (P - 1) * n, P * n + n
        faces.append(np.stack([last + j, last + i, np.full(n, centre)], 1))
    return mesh(np.concatenate(verts), np.concatenate(faces), pipe.diameter,
                name=name or pipe.name, centerline=c)
