"""What a figure draws of a space, and the surfaces of round pipes and planar walls.

A space kind tells the figures what to draw by :meth:`surfaces`, a :class:`Surfaces`
record of roles (a round wall as rings, a bulkhead, a dotted axis, triangles, planar
wall segments); :mod:`hintik.plot3d` draws each role it finds, whatever the kind. The
surface builders here (:func:`tube_surface`, :func:`bulkhead_surface`,
:func:`wall_quads`) are plain numpy (no plotting library).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Surfaces", "tube_surface", "bulkhead_surface", "wall_quads"]

#: points around each ring of the tube surface
_AROUND = 32
#: [deg] largest turn between two rings of a rounded corner or of the end cap
_ARC_STEP = 10.0
#: the bulkhead is drawn out to this many pipe radii from the mouth
_BULKHEAD = 2.5


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _normal_to(t: np.ndarray) -> np.ndarray:
    """A unit vector normal to the unit vector ``t``."""
    a = np.array([0.0, 0.0, 1.0]) if abs(t[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    return _unit(np.cross(t, a))


def _turn(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """``v`` turned by ``angle`` [rad] about the unit ``axis`` (Rodrigues' formula)."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1.0 - c)


def _ring(centre: np.ndarray, t: np.ndarray, n: np.ndarray, radius: float) -> np.ndarray:
    """``(_AROUND + 1, 3)`` points of the circle of ``radius`` about ``centre`` normal to
    ``t`` (``n`` a unit normal of ``t``); the first point is repeated at the end."""
    phi = np.linspace(0.0, 2.0 * np.pi, _AROUND + 1)[:, None]
    return centre + radius * (np.cos(phi) * n + np.sin(phi) * np.cross(t, n))


def _corner(c: np.ndarray, ta: np.ndarray, tb: np.ndarray, n: np.ndarray, radius: float,
            room: float) -> tuple[np.ndarray, np.ndarray]:
    """The rings of the boundary at a corner ``c`` from the direction ``ta`` to ``tb``
    (``n`` the ring normal on arrival) and the ring normal on leaving.

    A generator on the outside of the turn goes round the sphere of ``radius`` about
    ``c``; one on the inside stops at the crease where the two cylinders meet (in the
    plane through ``c`` normal to ``ta + tb``, at most ``room`` back along ``ta``).
    """
    cross = np.cross(ta, tb)
    angle = math.atan2(float(np.linalg.norm(cross)), float(ta @ tb))
    if angle < 1e-9:
        return _ring(c, ta, n, radius)[None], n
    axis = _unit(cross) if np.linalg.norm(cross) > 1e-12 else _normal_to(ta)
    steps = max(1, math.ceil(math.degrees(angle) / _ARC_STEP))
    rings = np.stack([_ring(c, _turn(ta, axis, angle * k / steps),
                            _turn(n, axis, angle * k / steps), radius)
                      for k in range(steps + 1)])
    d0 = (rings[0] - c) / radius  # (A + 1, 3) unit directions on arrival
    inner = d0 @ np.cross(axis, ta) > 0.0  # toward the turn
    back = -radius * (d0 @ tb) / max(1.0 + float(ta @ tb), 1e-9)
    crease = c + radius * d0 + np.maximum(back, -room)[:, None] * ta
    rings[:, inner] = crease[inner]
    return rings, _turn(n, axis, angle)


def tube_surface(centerline: np.ndarray, radius: float) -> np.ndarray:
    """``(R, A + 1, 3)`` [m] rings of the boundary of a pipe's free space.

    The free space is the set of points within ``radius`` of the polyline ``centerline``
    ``(P, 3)`` (a chain of capsules), so its boundary is the set at distance exactly
    ``radius``: each segment a cylinder, each corner the sphere about the corner point
    on the outside of the turn (rings every <= 10 deg of it) and the crease where the
    two cylinders meet on the inside, the far end a hemispherical cap; the mouth is left
    open. Ring frames are carried along by parallel transport (no twist), so that
    consecutive rings join into one smooth surface (matplotlib's ``plot_surface``,
    plotly's ``Surface``).
    """
    c = np.asarray(centerline, dtype=float)
    seg = np.diff(c, axis=0)
    length = np.linalg.norm(seg, axis=1)
    t = seg / length[:, None]
    n = _normal_to(t[0])
    rings = [_ring(c[0], t[0], n, radius)[None]]
    for i in range(1, len(t)):
        corner, n = _corner(c[i], t[i - 1], t[i], n, radius, min(length[i - 1], length[i]))
        rings.append(corner)
    end = math.ceil(90.0 / _ARC_STEP)
    for k in range(end + 1):  # the cap: k = 0 is the last segment's end ring
        b = 0.5 * math.pi * k / end
        rings.append(_ring(c[-1] + radius * math.sin(b) * t[-1], t[-1], n,
                           radius * math.cos(b))[None])
    return np.concatenate(rings)


def bulkhead_surface(mouth: np.ndarray, axis: np.ndarray, radius: float,
                     outer: float | None = None) -> np.ndarray:
    """``(2, A + 1, 3)`` [m] the bulkhead drawn as an annulus: its inner ring is the
    opening (``radius`` about ``mouth``, normal to ``axis``), its outer ring ``outer``
    (default 2.5 radii)."""
    t = _unit(np.asarray(axis, dtype=float))
    n = _normal_to(t)
    m = np.asarray(mouth, dtype=float)
    return np.stack([_ring(m, t, n, radius), _ring(m, t, n, outer or _BULKHEAD * radius)])


def wall_quads(walls: np.ndarray, half_height: float) -> np.ndarray:
    """``(W, 4, 3)`` [m] each planar wall segment ``(W, 2, 3)`` as a vertical strip
    from ``z - half_height`` to ``z + half_height``."""
    w = np.asarray(walls, dtype=float)
    up = np.array([0.0, 0.0, half_height])
    return np.stack([w[:, 0] - up, w[:, 1] - up, w[:, 1] + up, w[:, 0] + up], axis=1)


@dataclass(frozen=True)
class Surfaces:
    """What the figures draw of a space, by role; a kind fills the roles it has.

    Attributes:
        tube: ``(R, A + 1, 3)`` [m] a round wall as rings (:func:`tube_surface`), drawn
            as a see-through surface (projected: its generators).
        bulkhead: ``(2, A + 1, 3)`` [m] an annulus, its inner and outer ring
            (:func:`bulkhead_surface`).
        axis_line: ``(P, 3)`` [m] a centre line drawn dotted with the round wall.
        vertices, faces: ``(V, 3)`` [m] and ``(F, 3)`` vertex indices: wall triangles.
        walls: ``(W, 2, 3)`` [m] planar wall segments, drawn as vertical strips
            ``half_height`` [m] above and below them.
    """

    tube: np.ndarray | None = None
    bulkhead: np.ndarray | None = None
    axis_line: np.ndarray | None = None
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None
    walls: np.ndarray | None = None
    half_height: float = 0.0

    @property
    def triangles(self) -> np.ndarray | None:
        """``(F, 3, 3)`` [m] the wall triangles' corners, or None."""
        if self.vertices is None or self.faces is None:
            return None
        return np.asarray(self.vertices, dtype=float)[np.asarray(self.faces, dtype=int)]

    def points(self) -> np.ndarray:
        """``(N, 3)`` [m] points that bound what is drawn (the round wall's rings, the
        bulkhead's outer ring, the triangles' corners, the wall strips' corners)."""
        parts = []
        if self.tube is not None:
            parts.append(self.tube.reshape(-1, 3))
        if self.bulkhead is not None:
            parts.append(self.bulkhead[-1])
        if self.vertices is not None:
            parts.append(np.asarray(self.vertices, dtype=float).reshape(-1, 3))
        if self.walls is not None:
            parts.append(wall_quads(self.walls, self.half_height).reshape(-1, 3))
        return np.concatenate(parts) if parts else np.zeros((0, 3))
