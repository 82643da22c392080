"""Tests of hintik.sim.geometry against brute force.

References: ray marching (dense samples along each ray, the first one within
``eps`` of a wall, and a sign-change crossing test for arbitrary walls) and
dense sampling of segments, all in plain numpy. Sampling gives rigorous
brackets: a minimum over samples h apart is at most h/2 above the true one.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hintik.sim.geometry import (
    cast_rays,
    point_segment_distance,
    segment_distance,
    segments_intersect,
)

T = torch.float64


# ---------------------------------------------------------------- numpy references
def np_point_seg(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``(..., 3)`` to one segment ``[a, b]``, by brute sampling of the
    segment (``samples`` points) -- a rigorous upper bound within h/2 of the truth."""
    s = np.linspace(0.0, 1.0, 2001)
    q = a[None, :] + s[:, None] * (b - a)[None, :]  # (S, 3)
    return np.linalg.norm(p[..., None, :] - q, axis=-1).min(-1)


def np_dist_to_walls_xy(p: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """Exact planar distance from points ``(N, 2)`` to walls ``(W, 2, 2)`` (projection clamp)."""
    a = walls[None, :, 0]
    e = walls[None, :, 1] - a
    r = p[:, None] - a
    t = np.clip((r * e).sum(-1) / (e * e).sum(-1), 0, 1)
    return np.linalg.norm(r - t[..., None] * e, axis=-1).min(-1)


def march_first_within(o: np.ndarray, d: np.ndarray, walls: np.ndarray, max_range: float,
                       h: float, eps: float) -> float:
    """First sample t = k h (up to max_range) with a planar wall distance <= eps; inf if none."""
    t = np.arange(0.0, max_range + h, h)
    pts = o[None, :2] + t[:, None] * d[None, :2]
    dist = np_dist_to_walls_xy(pts, walls[:, :, :2])
    k = np.nonzero(dist <= eps)[0]
    return float(t[k[0]]) if len(k) else math.inf


def march_crossing(o: np.ndarray, d: np.ndarray, walls: np.ndarray, max_range: float,
                   h: float) -> tuple[float, float] | None | str:
    """Bracket ``(t_j, t_j+1)`` of the first sign change of the side of a wall between samples.

    A crossing counts when the ray's samples on both sides project inside the wall;
    samples that project inside on one side only are ambiguous (within h of an end):
    ``"ambiguous"``. ``None``: no crossing before ``max_range``.
    """
    t = np.arange(0.0, max_range + 2 * h, h)
    pts = o[None, :2] + t[:, None] * d[None, :2]
    a = walls[None, :, 0, :2]
    e = walls[None, :, 1, :2] - a
    r = pts[:, None] - a
    side = e[..., 0] * r[..., 1] - e[..., 1] * r[..., 0]  # (S, W)
    u = (r * e).sum(-1) / (e * e).sum(-1)
    inside = (u >= 0) & (u <= 1)
    flip = np.sign(side[:-1]) != np.sign(side[1:])
    sure = flip & inside[:-1] & inside[1:]
    unsure = flip & (inside[:-1] ^ inside[1:])
    events = np.nonzero(sure.any(-1) | unsure.any(-1))[0]
    if len(events) == 0:
        return None
    j = events[0]
    if unsure[j].any():
        return "ambiguous"
    return (float(t[j]), float(t[j + 1]))


def _walls3(w2: np.ndarray) -> np.ndarray:
    out = np.zeros(w2.shape[:-1] + (3,))
    out[..., :2] = w2
    return out


def _room(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, float]:
    """Closed walls around the origin: an axis-aligned box or a random convex polygon.

    Returns the walls ``(W, 2, 3)`` and the smallest distance from the origin to a wall line.
    """
    if kind == "box":
        x0, x1 = -rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0)
        y0, y1 = -rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0)
        v = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    else:
        k = int(rng.integers(5, 9))
        ang = np.sort(rng.uniform(0, 2 * math.pi, k))
        # keep gaps below pi so that the origin stays inside
        ang = np.sort(np.concatenate([ang, np.linspace(0, 2 * math.pi, 5)[:-1]]))
        rad = rng.uniform(1.0, 2.0)
        v = rad * np.stack([np.cos(ang), np.sin(ang)], 1)
        v = v @ np.diag([1.0, rng.uniform(0.6, 1.0)])
    walls = np.stack([v, np.roll(v, -1, axis=0)], axis=1)
    e = walls[:, 1] - walls[:, 0]
    line_d = np.abs(e[:, 0] * (-walls[:, 0, 1]) - e[:, 1] * (-walls[:, 0, 0])) / np.linalg.norm(
        e, axis=1)
    return _walls3(walls), float(line_d.min())


# ---------------------------------------------------------------- cast_rays
def test_cast_rays_in_rooms_vs_ray_marching() -> None:
    rng = np.random.default_rng(11)
    B, R = 6, 24
    rooms = [_room(rng, "box" if b % 2 == 0 else "poly") for b in range(B)]
    W = max(len(w) for w, _ in rooms)
    walls = np.zeros((B, W, 2, 3))
    mask = np.zeros((B, W), dtype=bool)
    for b, (w, _) in enumerate(rooms):
        walls[b, : len(w)] = w
        # padding: a wall straight across every ray, just in front of the origin
        walls[b, len(w):] = [[-0.05, -5.0, 0.0], [-0.05, 5.0, 0.0]] if b % 3 else \
            [[0.05, -5.0, 0.0], [0.05, 5.0, 0.0]]
        mask[b, : len(w)] = True
    ang = rng.uniform(-math.pi, math.pi, size=(B, R))
    ang[:, 0] = 0.0
    ang[:, 1] = math.pi / 2
    ang[:, 2] = math.pi
    ang[:, 3] = -math.pi / 2
    dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)
    origin = np.zeros((B, 3))
    max_range = rng.uniform(0.8, 2.5, size=B)  # some rays miss, some hit
    got = cast_rays(torch.tensor(origin), torch.tensor(dirs), torch.tensor(walls),
                    torch.tensor(mask), torch.tensor(max_range)).numpy()
    assert got.shape == (B, R)
    h, eps = 2e-4, 2e-4
    n_hit = n_miss = 0
    for b, (w, margin) in enumerate(rooms):
        # convex room: along the ray the distance to any wall line falls from >= margin at
        # t = 0 to <= eps by t <= max_range, so at a rate >= (margin - eps) / max_range; the
        # first sample within eps is thus at most eps * max_range / (margin - eps) + h early
        for r in range(R):
            ref = march_first_within(origin[b], dirs[b, r], w, max_range[b], h, eps)
            if ref == math.inf:
                assert got[b, r] == max_range[b]
                n_miss += 1
                continue
            tol = h + eps * max_range[b] / (margin - eps) + 1e-12
            assert ref - eps - 1e-12 <= got[b, r] <= ref + tol, (b, r, got[b, r], ref)
            if got[b, r] < max_range[b]:
                n_hit += 1
                p = origin[b, :2] + got[b, r] * dirs[b, r, :2]
                assert np_dist_to_walls_xy(p[None], w[:, :, :2])[0] < 1e-9
    assert n_hit > 20 and n_miss > 10  # the sample covers both cases


def test_cast_rays_random_walls_vs_crossings() -> None:
    rng = np.random.default_rng(5)
    B, W, R = 7, 6, 16
    a = rng.uniform(-2, 2, size=(B, W, 2))
    b = a + rng.uniform(-1.5, 1.5, size=(B, W, 2))
    b[:, 0, 0] = a[:, 0, 0]  # a vertical wall
    b[:, 1, 1] = a[:, 1, 1]  # a horizontal wall
    walls = _walls3(np.stack([a, b], axis=2))
    mask = np.ones((B, W), dtype=bool)
    mask[:, -1] = rng.random(B) < 0.5
    origin = np.concatenate([rng.uniform(-1, 1, size=(B, 2)), np.zeros((B, 1))], 1)
    ang = rng.uniform(-math.pi, math.pi, size=(B, R))
    ang[:, :4] = [0.0, math.pi / 2, math.pi, -math.pi / 2]  # axis-aligned rays as well
    dirs = np.stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)], -1)
    max_range = 2.0
    got = cast_rays(torch.tensor(origin), torch.tensor(dirs), torch.tensor(walls),
                    torch.tensor(mask), max_range).numpy()
    h = 1e-4
    checked = hits = 0
    for bb in range(B):
        for r in range(R):
            ref = march_crossing(origin[bb], dirs[bb, r], walls[bb][mask[bb]], max_range, h)
            if ref == "ambiguous":
                continue
            checked += 1
            if ref is None or ref[0] >= max_range:
                assert got[bb, r] == max_range, (bb, r, got[bb, r], ref)
            else:
                hits += 1
                lo, hi = ref
                assert lo - 1e-12 <= got[bb, r] <= min(hi, max_range) + 1e-12, (bb, r)
    assert checked >= 0.9 * B * R and hits > 10


def test_cast_rays_misses_and_mask() -> None:
    # one ray along +x from the origin, several walls it must not see
    walls = np.array([[
        [[-1.0, -1.0, 0], [-1.0, 1.0, 0]],   # behind the origin
        [[-1e-3, -1.0, 0], [-1e-3, 1.0, 0]],  # just behind the origin
        [[0.5, 0.2, 0], [3.0, 0.2, 0]],      # parallel, beside the ray
        [[0.5, 0.0, 0], [1.5, 0.0, 0]],      # collinear with the ray (parallel: no crossing)
        [[5.0, -1.0, 0], [5.0, 1.0, 0]],     # beyond max range
        [[1.0, 0.1, 0], [1.0, 0.6, 0]],      # the ray passes below its end
        [[0.7, -1.0, 0], [0.7, 1.0, 0]],     # in front, but masked out
    ]])
    mask = np.array([[True, True, True, False, True, True, False]])
    o = torch.zeros(1, 3, dtype=T)
    d = torch.tensor([[[1.0, 0.0, 0.0]]], dtype=T)
    got = cast_rays(o, d, torch.tensor(walls), torch.tensor(mask), 2.0)
    assert got.item() == 2.0
    mask[0, 6] = True
    got = cast_rays(o, d, torch.tensor(walls), torch.tensor(mask), 2.0)
    assert abs(got.item() - 0.7) < 1e-15
    # no mask: every wall counts
    got = cast_rays(o, d, torch.tensor(walls), None, torch.tensor([2.0], dtype=T))
    assert abs(got.item() - 0.7) < 1e-15


def test_cast_rays_tilted_ray_length_is_3d() -> None:
    # walls are vertical: a ray rising at elevation e reaches x = 1 after 1 / cos(e)
    walls = torch.tensor([[[[1.0, -1.0, 0.0], [1.0, 1.0, 0.0]]]], dtype=T)
    o = torch.tensor([[0.0, 0.0, 0.3]], dtype=T)
    e = torch.tensor([0.0, 0.2, -0.5, 1.0], dtype=T)
    d = torch.stack([torch.cos(e), torch.zeros_like(e), torch.sin(e)], -1)[None]
    got = cast_rays(o, d, walls, None, 10.0)[0]
    # brute force in 3-D: march the unit ray, first point with x >= 1 (|y| <= 1 holds)
    h = 1e-5
    s = torch.arange(0, 3, h, dtype=T)
    for k in range(len(e)):
        x = s * d[0, k, 0]
        first = s[torch.nonzero(x >= 1.0)[0, 0]]
        assert first - h - 1e-12 <= got[k] <= first + 1e-12


def test_cast_rays_horizontal_and_vertical_walls_exact() -> None:
    # hand-computed: walls x = 2 and y = -3 seen from (0.5, 0.5) along 45 deg and -90 deg
    walls = torch.tensor([[[[2.0, -5, 0], [2.0, 5, 0]], [[-5, -3.0, 0], [5, -3.0, 0]]]], dtype=T)
    o = torch.tensor([[0.5, 0.5, 0.0]], dtype=T)
    s = math.sqrt(0.5)
    d = torch.tensor([[[s, s, 0.0], [0.0, -1.0, 0.0], [-s, -s, 0.0]]], dtype=T)
    got = cast_rays(o, d, walls, None, 100.0)[0]
    np.testing.assert_allclose(got.numpy(), [1.5 * math.sqrt(2), 3.5, 3.5 * math.sqrt(2)],
                               rtol=0, atol=1e-12)


# ---------------------------------------------------------------- segment distances
def brute_segment_distance(p0, p1, q0, q1, n: int = 801) -> tuple[float, float]:
    """``(min over an n x n grid of samples, slack)``: the true distance lies in
    ``[grid - slack, grid]``."""
    s = np.linspace(0, 1, n)
    P = p0[None] + s[:, None] * (p1 - p0)[None]
    Q = q0[None] + s[:, None] * (q1 - q0)[None]
    d = np.linalg.norm(P[:, None] - Q[None], axis=-1).min()
    slack = 0.5 * (np.linalg.norm(p1 - p0) + np.linalg.norm(q1 - q0)) / (n - 1)
    return float(d), float(slack)


def _check_pair(p0, p1, q0, q1) -> None:
    got = segment_distance(*(torch.tensor(np.asarray(v, dtype=float)) for v in (p0, p1, q0, q1)))
    ref, slack = brute_segment_distance(*(np.asarray(v, dtype=float) for v in (p0, p1, q0, q1)))
    assert ref - slack - 1e-12 <= got.item() <= ref + 1e-12, (got.item(), ref, slack)
    # symmetric in the two segments and in their orientation
    sw = segment_distance(*(torch.tensor(np.asarray(v, dtype=float)) for v in (q1, q0, p1, p0)))
    assert abs(sw.item() - got.item()) < 1e-12


def test_segment_distance_random_3d_batched() -> None:
    rng = np.random.default_rng(2)
    N = 40
    p0, p1, q0, q1 = (rng.uniform(-1, 1, size=(N, 3)) for _ in range(4))
    got = segment_distance(*(torch.tensor(v) for v in (p0, p1, q0, q1))).numpy()
    assert got.shape == (N,)
    for i in range(N):
        ref, slack = brute_segment_distance(p0[i], p1[i], q0[i], q1[i])
        assert ref - slack - 1e-12 <= got[i] <= ref + 1e-12, i


@pytest.mark.parametrize("case", [
    # parallel, offset, overlapping in projection -> the offset
    ([0, 0, 0], [2, 0, 0], [0.5, 0.3, 0.4], [1.5, 0.3, 0.4]),
    # parallel, not overlapping -> end to end
    ([0, 0, 0], [1, 0, 0], [2, 1, 0], [3, 1, 0]),
    # anti-parallel 3-D
    ([0, 0, 0], [1, 1, 1], [1.5, 1.0, 0.5], [0.5, 0.0, -0.5]),
    # collinear, overlapping -> 0; collinear, apart -> gap
    ([0, 0, 0], [2, 0, 0], [1, 0, 0], [3, 0, 0]),
    ([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [3, 0, 0]),
    # nearly parallel, skew
    ([0, 0, 0], [1, 0, 0], [0, 1e-7, 0.2], [1, -1e-7, 0.2]),
    # degenerate: one or both of zero length
    ([0.3, 0.3, 0.3], [0.3, 0.3, 0.3], [0, 0, 0], [1, 0, 0]),
    ([0, 0, 0], [1, 0, 0], [2, 2, 2], [2, 2, 2]),
    ([1, 2, 3], [1, 2, 3], [0, 0, 0], [0, 0, 0]),
    # skew lines, closest points interior
    ([-1, 0, 0], [1, 0, 0], [0, -1, 0.5], [0, 1, 0.5]),
    # touching at an end point
    ([0, 0, 0], [1, 0, 0], [1, 0, 0], [1, 1, 1]),
])
def test_segment_distance_special_cases(case) -> None:
    _check_pair(*case)


def test_segment_distance_exact_values() -> None:
    def sd(*v):
        return segment_distance(*(torch.tensor(x, dtype=T) for x in v)).item()

    assert abs(sd([-1, 0, 0], [1, 0, 0], [0, -1, 0.5], [0, 1, 0.5]) - 0.5) < 1e-15
    assert abs(sd([0, 0, 0], [2, 0, 0], [0.5, 0.3, 0.4], [1.5, 0.3, 0.4]) - 0.5) < 1e-15
    assert abs(sd([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [3, 0, 0]) - 0.5) < 1e-15
    assert abs(sd([1, 2, 3], [1, 2, 3], [0, 0, 0], [0, 0, 0]) - math.sqrt(14)) < 1e-14


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(x=st.lists(st.floats(-2, 2), min_size=3, max_size=3),
       u=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
           lambda v: np.linalg.norm(v) > 1e-3),
       v=st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
           lambda v: np.linalg.norm(v) > 1e-3),
       s=st.tuples(st.floats(0.05, 1.0), st.floats(0.05, 1.0), st.floats(0.05, 1.0),
                   st.floats(0.05, 1.0)))
def test_intersecting_segments_have_zero_distance(x, u, v, s) -> None:
    X, U, V = (np.asarray(a, dtype=float) for a in (x, u, v))
    p0, p1 = X - s[0] * U, X + s[1] * U
    q0, q1 = X - s[2] * V, X + s[3] * V
    got = segment_distance(*(torch.tensor(a) for a in (p0, p1, q0, q1))).item()
    assert got <= 1e-9


@settings(max_examples=20, deadline=None)
@given(pts=st.lists(st.lists(st.floats(-2, 2), min_size=3, max_size=3), min_size=4,
                    max_size=4))
def test_segment_distance_hypothesis_vs_brute_force(pts) -> None:
    _check_pair(*pts)


def test_point_segment_distance_vs_brute_force() -> None:
    rng = np.random.default_rng(9)
    N = 30
    p = rng.uniform(-2, 2, size=(N, 3))
    a = rng.uniform(-1, 1, size=(N, 3))
    b = a + rng.uniform(-1, 1, size=(N, 3))
    b[0] = a[0]  # zero length
    b[1] = a[1] + [1.0, 0, 0]
    p[1] = a[1] + [0.5, 0.0, 0.7]  # foot in the interior: exactly 0.7
    p[2] = a[2]  # on the segment
    got = point_segment_distance(torch.tensor(p), torch.tensor(a), torch.tensor(b)).numpy()
    for i in range(N):
        ref = np_point_seg(p[i], a[i], b[i])
        slack = 0.5 * np.linalg.norm(b[i] - a[i]) / 2000
        assert ref - slack - 1e-12 <= got[i] <= ref + 1e-12, i
    assert abs(got[0] - np.linalg.norm(p[0] - a[0])) < 1e-15
    assert abs(got[1] - 0.7) < 1e-15
    assert got[2] == 0.0


def test_point_segment_distance_broadcasts() -> None:
    # points (K, 1, 3) against segments (1, W, 3) -> (K, W)
    rng = np.random.default_rng(4)
    p = rng.uniform(-1, 1, size=(5, 1, 3))
    a = rng.uniform(-1, 1, size=(1, 7, 3))
    b = rng.uniform(-1, 1, size=(1, 7, 3))
    got = point_segment_distance(torch.tensor(p), torch.tensor(a), torch.tensor(b)).numpy()
    assert got.shape == (5, 7)
    for i in range(5):
        for j in range(7):
            ref = np_point_seg(p[i, 0], a[0, j], b[0, j])
            slack = 0.5 * np.linalg.norm(b[0, j] - a[0, j]) / 2000
            assert ref - slack - 1e-12 <= got[i, j] <= ref + 1e-12


def test_segments_intersect_for_crossing_segments() -> None:
    """Crossing segments touch: ``segments_intersect`` (tol 0 by default) must say so; a
    rounding residue of ~1e-16 in their distance must not hide the crossing."""
    cases = [
        ([0, 0, 0], [1, 1, 0], [0, 1, 0], [1, 0, 0]),
        ([0, 0, 0], [3, 1, 0], [0.1, 1, 0], [2.9, 0, 0]),
        ([0, 0, 0], [2.3198, 1.9022, 0], [1.01206947, 0.98418314, 0], [1.40496269, 0.98418314, 0]),
    ]
    for c in cases:
        p0, p1, q0, q1 = (torch.tensor(v, dtype=T) for v in c)
        assert segment_distance(p0, p1, q0, q1).item() < 1e-15, c
        assert bool(segments_intersect(p0, p1, q0, q1)), c
    # and apart segments do not
    assert not bool(segments_intersect(*(torch.tensor(v, dtype=T) for v in (
        [0, 0, 0], [1, 0, 0], [0, 0.1, 0], [1, 0.1, 0]))))


def test_planar_segment_distance_equals_the_3d_kernel() -> None:
    """The 2-D kernel (crossing test + end points) against the general 3-D one, including
    crossing, touching, collinear (overlapping and apart) and degenerate segments."""
    from hintik.sim.geometry import segment_distance_2d

    rng = np.random.default_rng(3)
    p = rng.uniform(-1, 1, size=(400, 4, 2))
    special = np.array([
        [[0, 0], [2, 0], [1, -1], [1, 1]],      # crossing
        [[0, 0], [2, 0], [1, 0], [1, 1]],       # touching (T)
        [[0, 0], [2, 0], [1, 0], [3, 0]],       # collinear, overlapping
        [[0, 0], [1, 0], [2, 0], [3, 0]],       # collinear, apart
        [[0, 0], [0, 0], [1, 1], [2, 1]],       # degenerate point
        [[0, 0], [1, 1], [0, 1e-9], [1, 1 + 1e-9]],  # almost on top, parallel
    ], dtype=float)
    p = np.concatenate([p, special])
    z = np.zeros(p.shape[:-1] + (1,))
    p3 = torch.tensor(np.concatenate([p, z], axis=-1))
    got = segment_distance_2d(p3[:, 0], p3[:, 1], p3[:, 2], p3[:, 3])
    ref = segment_distance(p3[:, 0], p3[:, 1], p3[:, 2], p3[:, 3])
    np.testing.assert_allclose(got.numpy(), ref.numpy(), atol=1e-12)
    assert got[-6].item() == 0.0  # a crossing is exactly 0
