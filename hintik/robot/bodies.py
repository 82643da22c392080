"""The arm's bodies: capsules fixed to the chain's frames that contain each link's
collision geometry (the URDF's ``<collision>`` elements).

A capsule is a segment ``a``-``b`` in one frame of the chain and a radius: the points
within ``radius`` of the segment. Each collision element becomes one capsule that
**contains** it, so a body clear of a wall by its capsule is clear by its geometry:

* a sphere: the capsule of zero length at its centre, of its radius (exact);
* a cylinder (along its frame's z): the segment of its axis, of its radius (the capsule
  adds the two hemispherical caps);
* a box: the segment along its longest side through its centre, of the radius of its
  cross-section's half diagonal;
* a mesh (STL, OBJ, DAE, ... read by trimesh, scaled): the segment along the vertices'
  principal axis, spanning their projections, of the radius of the farthest vertex from
  that axis. Every vertex lies within the radius (its projection falls on the segment),
  and a capsule is convex, so the mesh's hull is inside. Fitted once per file and scale.

A chain link with no collision geometry gets the default ``radius`` (0 by default: the
line between its frame's origin and the next joint's, as hintik has always judged
links). Mesh files are found from ``package://PKG/rest`` (a folder ``PKG`` beside or
above the URDF's folder, or under a folder of ``search_path``), ``file://`` and relative
paths (against the URDF's folder, then ``search_path``).
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import torch

from hintik.errors import ConfigError, RobotError
from hintik.robot.arm import Arm
from hintik.robot.guard import Candidate, Limit
from hintik.robot.segments import segment_distance

__all__ = ["Capsules", "arm_bodies", "fit_capsule", "self_pairs", "srdf_disabled",
           "SelfCollision"]


@dataclass(frozen=True)
class Capsules:
    """K capsules fixed to the chain's frames.

    Attributes:
        frame: ``(K,)`` the index of the chain frame each is fixed to (:attr:`Arm.frame_names`).
        a, b: ``(K, 3)`` [m] the segment's ends in that frame.
        radius: ``(K,)`` [m].
        link: ``(K,)`` the link each belongs to.
        without: the chain's links that have no collision geometry (they got the default
            radius about their line).
    """

    frame: np.ndarray
    a: np.ndarray
    b: np.ndarray
    radius: np.ndarray
    link: tuple[str, ...]
    without: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.link)

    def place(self, transforms: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The segments' ends in base coordinates, ``(B, K, 3)`` each, from the chain's
        frames ``(B, F, 4, 4)`` (:meth:`Arm.transforms`)."""
        dt, dev = transforms.dtype, transforms.device
        T = transforms[:, torch.as_tensor(self.frame, device=dev)]  # (B, K, 4, 4)
        R, t = T[..., :3, :3], T[..., :3, 3]
        a = torch.as_tensor(self.a, dtype=dt, device=dev)
        b = torch.as_tensor(self.b, dtype=dt, device=dev)
        return ((R @ a[..., None])[..., 0] + t, (R @ b[..., None])[..., 0] + t)


def fit_capsule(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule ``(a, b, radius)`` containing the points ``(N, 3)`` (module docstring)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    if v.shape[0] == 0 or not np.isfinite(v).all():
        raise ValueError("a capsule needs at least one finite point")
    c = v.mean(0)
    p = v - c
    u = np.linalg.svd(p, full_matrices=False)[2][0] if v.shape[0] > 1 else np.array([1.0, 0, 0])
    s = p @ u
    radial = np.linalg.norm(p - s[:, None] * u, axis=1)
    return c + s.min() * u, c + s.max() * u, float(radial.max())


@functools.lru_cache(maxsize=64)
def _mesh_capsule(path: str, scale: tuple[float, float, float]
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    import trimesh

    loaded = trimesh.load(path, force="mesh", process=False)
    v = np.asarray(loaded.vertices, dtype=np.float64) * np.asarray(scale)
    return fit_capsule(v)


def _primitive(geom: Any) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The containing capsule of a primitive in its own frame; None for a mesh."""
    if geom.sphere is not None:
        z = np.zeros(3)
        return z, z.copy(), float(geom.sphere.radius)
    if geom.cylinder is not None:
        h = 0.5 * float(geom.cylinder.length)
        return np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, h]), float(geom.cylinder.radius)
    if geom.box is not None:
        half = 0.5 * np.abs(np.asarray(geom.box.size, dtype=np.float64))
        k = int(half.argmax())
        e = np.zeros(3)
        e[k] = half[k]
        rest = np.delete(half, k)
        return -e, e, float(np.hypot(*rest))
    return None


def _find_mesh(name: str, urdf_dir: Path | None, search: Sequence[Path]) -> Path | None:
    """The file a URDF mesh ``filename`` names, or None where it is found nowhere."""
    tries: list[Path] = []
    roots = ([urdf_dir] if urdf_dir is not None else []) + list(search)
    if name.startswith("package://"):
        pkg, _, rest = name[len("package://"):].partition("/")
        for root in roots:
            tries += [up / pkg / rest for up in (root, *root.parents)] + [root / rest]
    elif name.startswith("file://"):
        tries.append(Path(name[len("file://"):]))
    else:
        tries += [Path(name)] if Path(name).is_absolute() else [r / name for r in roots]
    return next((p for p in tries if p.is_file()), None)


def _element(arm: Arm, link: str, col: Any, urdf_dir: Path | None, search: Sequence[Path],
             missing: str, default: float) -> tuple[np.ndarray, np.ndarray, float] | None:
    """The capsule of one collision element in its link's frame (None: left out)."""
    geom = col.geometry
    cap = _primitive(geom)
    if cap is None:
        mesh = geom.mesh
        if mesh is None:
            return None
        found = _find_mesh(mesh.filename, urdf_dir, search)
        if found is None:
            msg = f"{arm.source}: link {link!r}: collision mesh {mesh.filename!r} not found"
            if missing == "error":
                raise RobotError(msg + " (give search_path=, or missing='default')")
            warnings.warn(msg + f"; the link gets the default radius {default} m", stacklevel=3)
            return None
        scale = mesh.scale if mesh.scale is not None else 1.0
        s3 = tuple(float(x) for x in np.broadcast_to(np.asarray(scale, dtype=float), (3,)))
        cap = _mesh_capsule(str(found.resolve()), s3)  # type: ignore[arg-type]
    T = np.eye(4) if col.origin is None else np.asarray(col.origin, dtype=np.float64)
    a, b, r = cap
    return T[:3, :3] @ a + T[:3, 3], T[:3, :3] @ b + T[:3, 3], r


def arm_bodies(arm: Arm, *, radius: float | Mapping[str, float] | None = None,
               search_path: Sequence[str | Path] = (), missing: str = "error") -> Capsules:
    """The capsules of the arm's chain links (module docstring).

    Args:
        arm: the arm (its URDF's ``<collision>`` elements of the links on its chain).
        radius: the default radius [m] of a link without collision geometry (0: its line),
            or ``{link: radius}``: those links get a capsule about their line of that
            radius in place of their geometry (the others as without).
        search_path: folders where mesh files are looked for after the URDF's folder.
        missing: a mesh file found nowhere: ``"error"`` (one :class:`RobotError` naming
            the link and the path) or ``"default"`` (a warning; the link gets the default
            radius).
    """
    if missing not in ("error", "default"):
        raise ConfigError(f"missing must be 'error' or 'default', got {missing!r}")
    per_link = dict(radius) if isinstance(radius, Mapping) else {}
    default = 0.0 if radius is None or isinstance(radius, Mapping) else float(radius)
    if not all(np.isfinite(r) and r >= 0 for r in [default, *per_link.values()]):
        raise ConfigError(f"radius must be finite and >= 0, got {radius!r}")
    src = Path(arm.source)
    urdf_dir = src.parent if src.is_file() else None
    search = [Path(p) for p in search_path]
    rows: list[tuple[int, np.ndarray, np.ndarray, float, str]] = []
    without: list[str] = []
    for f, name in enumerate(arm.frame_names):
        caps = []
        if name not in per_link:
            for col in getattr(arm._links.get(name), "collisions", None) or []:
                cap = _element(arm, name, col, urdf_dir, search, missing, default)
                if cap is not None:
                    caps.append(cap)
        if not caps:
            without += [] if name in per_link else [name]
            tip = arm._origins[f][:3, 3] if f < len(arm._origins) else np.zeros(3)
            caps = [(np.zeros(3), tip.copy(), per_link.get(name, default))]
        rows += [(f, a, b, r, name) for a, b, r in caps]
    return Capsules(frame=np.array([r[0] for r in rows]), a=np.stack([r[1] for r in rows]),
                    b=np.stack([r[2] for r in rows]), radius=np.array([r[3] for r in rows]),
                    link=tuple(r[4] for r in rows), without=tuple(without))


def srdf_disabled(srdf: str | Path) -> set[frozenset[str]]:
    """The link pairs an SRDF's ``<disable_collisions link1= link2=/>`` allow to touch."""
    try:
        root = ElementTree.fromstring(Path(srdf).read_text() if Path(str(srdf)).is_file()
                                      else str(srdf))
    except (OSError, ElementTree.ParseError) as exc:
        raise RobotError(f"{srdf}: not a readable SRDF ({exc})") from None
    return {frozenset((e.get("link1", ""), e.get("link2", "")))
            for e in root.iter("disable_collisions")}


def self_pairs(arm: Arm, bodies: Capsules, allowed: set[frozenset[str]] = frozenset()
               ) -> np.ndarray:
    """``(P, 2)`` the capsule pairs that must not touch: not of one link, not adjacent,
    not ``allowed`` (an SRDF's :func:`srdf_disabled`).

    Adjacent: the frames of a parent and its child, and frames that only zero-length links
    separate (a spherical wrist's three joints meet at one point: its links touch there by
    construction)."""
    seg = np.asarray(arm.segment_lengths, dtype=np.float64)  # frame f to f + 1
    gap = np.concatenate([[0.0], np.cumsum(seg)])  # distance along the chain to each frame
    out = []
    for i in range(len(bodies)):
        for j in range(i + 1, len(bodies)):
            fi, fj = sorted((int(bodies.frame[i]), int(bodies.frame[j])))
            if fj - fi <= 1 or gap[fj] - gap[fi + 1] <= 1e-12:
                continue
            if frozenset((bodies.link[i], bodies.link[j])) in allowed:
                continue
            out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


class SelfCollision(Limit):
    """No two bodies of the arm come within ``margin`` [m] of each other (the pairs of
    :func:`self_pairs`). Reported as ``self_collision``.

    Args:
        arm: the arm; bodies: its capsules (default :func:`arm_bodies` of the arm).
        margin: [m] the least distance between two bodies' surfaces.
        srdf: an SRDF (path or text) whose ``disable_collisions`` pairs may touch.
    """

    reason = "self_collision"

    def __init__(self, arm: Arm, bodies: Capsules | None = None, margin: float = 0.0,
                 srdf: str | Path | None = None) -> None:
        if not (np.isfinite(margin) and margin >= 0):
            raise ConfigError(f"SelfCollision: margin must be >= 0, got {margin!r}")
        self.arm, self.margin = arm, float(margin)
        self.bodies = bodies if bodies is not None else arm_bodies(arm)
        allowed = srdf_disabled(srdf) if srdf is not None else set()
        self.pairs = self_pairs(arm, self.bodies, allowed)

    def __repr__(self) -> str:
        return f"SelfCollision({self.arm.name!r}, pairs={len(self.pairs)}, margin={self.margin})"

    def distances(self, transforms: torch.Tensor) -> torch.Tensor:
        """``(B, P)`` [m] the distance between the surfaces of each pair's bodies, from
        the chain's frames ``(B, F, 4, 4)``."""
        a, b = self.bodies.place(transforms)
        i = torch.as_tensor(self.pairs[:, 0], device=a.device)
        j = torch.as_tensor(self.pairs[:, 1], device=a.device)
        r = torch.as_tensor(self.bodies.radius, dtype=a.dtype, device=a.device)
        return segment_distance(a[:, i], b[:, i], a[:, j], b[:, j]) - r[i] - r[j]

    def violated(self, c: Candidate) -> torch.Tensor:
        if self.pairs.shape[0] == 0:
            return torch.zeros(c.theta.shape[0], dtype=torch.bool, device=c.theta.device)
        return (self.distances(self.arm.transforms(c.theta)) < self.margin).any(-1)
