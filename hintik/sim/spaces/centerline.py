"""Depth along a space's centerline (the evaluation's depth, planar and 3-D alike)."""

from __future__ import annotations

import numpy as np

__all__ = ["depth_along"]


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
