"""Depth along a space's centerline (the evaluation's depth, planar and 3-D alike), and
the way in that a centerline gives (:class:`AlongCenterline`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from hintik.errors import NoGuideLineError

__all__ = ["depth_along", "AlongCenterline"]


class AlongCenterline:
    """The space protocol's ``guide_line``, ``mouth`` and ``axis`` of a space with a
    ``centerline`` ``(P, 3)`` [m] attribute (or None) and a ``name``: the centerline, its
    first point and its first direction. Without a centerline there is no way in:
    :class:`~hintik.errors.NoGuideLineError` (an ``AttributeError`` too)."""

    def guide_line(self) -> Any:
        """``(P, 3)`` [m] the centerline, or None."""
        return self.centerline  # type: ignore[attr-defined]

    def _way_in(self) -> np.ndarray:
        c = self.guide_line()
        if c is None:
            name = self.name  # type: ignore[attr-defined]
            raise NoGuideLineError(f"space {name!r} has no centerline (its first point is "
                                   "the mouth: add \"centerline\" to its file)")
        return c  # type: ignore[no-any-return]

    @property
    def mouth(self) -> np.ndarray:
        """``(3,)`` [m] the way in: the centerline's first point (a pipe's: the centre of
        the bulkhead's opening)."""
        return self._way_in()[0]

    @property
    def axis(self) -> np.ndarray:
        """``(3,)`` the centerline's first direction (unit), into the space (a pipe's: the
        bulkhead's normal)."""
        c = self._way_in()
        e = c[1] - c[0]
        return e / np.linalg.norm(e)  # type: ignore[no-any-return]


def depth_along(centerline: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Arc length [m] along ``centerline`` ``(P, 3)`` of the projection of ``points``
    ``(..., 3)`` on it; points before the mouth (on the first segment's backward
    extension) get a negative depth, points past the end a depth beyond its length."""
    c = np.asarray(centerline, dtype=np.float64)
    seg = np.diff(c, axis=0)
    L = np.linalg.norm(seg, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(L)])
    p = np.asarray(points)[..., None, :]
    t = ((p - c[:-1]) * seg).sum(-1) / np.maximum(L**2, 1e-24)
    t_lo = np.where(np.arange(len(L)) == 0, -np.inf, 0.0)
    t_hi = np.where(np.arange(len(L)) == len(L) - 1, np.inf, 1.0)
    tc = np.clip(t, t_lo, t_hi)
    dist = np.linalg.norm(p - (c[:-1] + tc[..., None] * seg), axis=-1)
    k = dist.argmin(-1)
    tk = np.take_along_axis(tc, k[..., None], -1)[..., 0]
    return cum[k] + tk * L[k]
