"""Independent references for the round-pipe kernels: numpy point tests and a ray marcher."""

from __future__ import annotations

import numpy as np

from hintik.sim.spaces.pipe import turns_centerline


def polyline_distance(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """``(N,)`` distance of points ``(N, 3)`` to the polyline ``(P, 3)``."""
    a, b = c[:-1], c[1:]
    ab = b - a
    t = np.clip(((x[:, None] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0, 1)
    return np.linalg.norm(x[:, None] - (a + t[..., None] * ab), axis=-1).min(-1)


def free(x: np.ndarray, c: np.ndarray, r: float) -> np.ndarray:
    """``(N,)`` bool: in the pipe's free space (the issue's definition)."""
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    s = (x - c[0]) @ u
    disc = (s == 0) & (np.linalg.norm(x - c[0], axis=-1) < r)
    return (s < 0) | disc | ((s > 0) & (polyline_distance(x, c) < r))


def march(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: float, max_range: float,
          step: float = 5e-4, iters: int = 60) -> float:
    """The first solid point along ``o + t d`` by dense sampling, refined by bisection."""
    t = np.arange(0.0, max_range + step, step)
    ok = free(o + t[:, None] * d, c, r)
    bad = np.flatnonzero(~ok)
    if len(bad) == 0:
        return max_range
    i = bad[0]
    if i == 0:
        return 0.0
    lo, hi = t[i - 1], t[i]
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        if free((o + mid * d)[None], c, r)[0]:
            lo = mid
        else:
            hi = mid
    return min(hi, max_range)


def random_centerline(rng: np.random.Generator, segments: int) -> np.ndarray:
    """A random 3-D polyline from the origin along +x: bends of 20-90 deg about y or z, rolls."""
    moves = [("z", 0.0, float(rng.uniform(0.4, 0.8)))]
    for _ in range(segments - 1):
        moves.append(("x", float(rng.uniform(-180, 180)), 0.0))
        moves.append((str(rng.choice(["y", "z"])), float(rng.uniform(20, 90)) * rng.choice([-1, 1]),
                      float(rng.uniform(0.3, 0.9))))
    return turns_centerline([0.0, 0.0, 0.0], moves)


def inside_points(rng: np.random.Generator, c: np.ndarray, r: float, n: int) -> np.ndarray:
    """``n`` random points strictly inside the capsule chain, past the bulkhead."""
    out: list[np.ndarray] = []
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    while len(out) < n:
        k = rng.integers(len(c) - 1)
        p = c[k] + rng.uniform() * (c[k + 1] - c[k]) + rng.normal(size=3) * r * 0.5
        if (p - c[0]) @ u > 1e-3 and polyline_distance(p[None], c)[0] < 0.95 * r:
            out.append(p)
    return np.stack(out)
