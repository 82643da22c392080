"""``hintik.start_pose``: one call for planar tubes, round pipes and meshes.

Every pose found is judged by geometry written here in numpy from the frame origins
(the arm's forward kinematics) and the space's own description (walls, centerline and
radius, triangles): never by the package's clearance code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from independent import link_samples, point_wall_distance

import hintik
from hintik.errors import PoseError
from hintik.sim.spaces.mesh import mesh_from_pipe
from hintik.sim.spaces.random_pipe import random_pipe
from hintik.sim.spaces.random_tube import random_episode
from hintik.sim.spaces.random_tube import start_pose as tube_start_pose


def _frames(arm: hintik.Arm, theta: np.ndarray) -> np.ndarray:
    """``(F, 3)`` [m] the frame origins at ``theta`` [rad]."""
    import torch

    return arm.fk(torch.as_tensor(theta, dtype=torch.float64)[None])[0].numpy()


def _last_link(pts: np.ndarray) -> np.ndarray:
    """The unit direction of the last link of non-zero length."""
    d = np.diff(pts, axis=0)
    d = d[np.linalg.norm(d, axis=1) > 1e-9][-1]
    return d / np.linalg.norm(d)


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """``(P,)`` [m] the distance of each point to the polyline ``line`` ``(K, 3)``."""
    a, d = line[:-1], np.diff(line, axis=0)
    rel = points[:, None] - a[None]
    t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * d, axis=-1).min(-1)


def _point_triangle_distance(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``(P,)`` [m] each point's distance to the nearest triangle ``(T, 3, 3)``: the foot
    on the plane where it falls inside, else the nearest of the three edges."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    h = ((p[:, None] - a[None]) * n[None]).sum(-1)  # (P, T)
    foot = p[:, None] - h[..., None] * n[None]
    inside = np.ones(h.shape, dtype=bool)
    edges = []
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, foot - u[None]) * n[None]).sum(-1) >= 0.0
        rel, d = p[:, None] - u[None], (v - u)[None]
        t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
        edges.append(np.linalg.norm(rel - t[..., None] * d, axis=-1))
    dist = np.where(inside, np.abs(h), np.minimum.reduce(edges))
    return dist.min(-1)


def _segment_hits_triangle(p0: np.ndarray, p1: np.ndarray, tri: np.ndarray) -> bool:
    """Whether the segment p0-p1 meets any triangle (Moller-Trumbore)."""
    a, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = p1 - p0
    q = np.cross(d[None], e2)
    det = (e1 * q).sum(-1)
    ok = np.abs(det) > 1e-15
    det = np.where(ok, det, 1.0)
    s = p0[None] - a
    u = (s * q).sum(-1) / det
    r = np.cross(s, e1)
    v = (d[None] * r).sum(-1) / det
    t = (e2 * r).sum(-1) / det
    return bool((ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)).any())


# ---------------------------------------------------------------- planar tubes
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planar_start_pose_is_the_tube_one_and_sits_where_asked(seed: int) -> None:
    arm = hintik.Arm("planar3")
    tube, _ = random_episode(arm, seed=seed)
    depth = float(tube.extra["start_offset"])
    theta = hintik.start_pose(arm, tube, depth, seed + 10, tries=48)
    # the planar behaviour as it was: the same pose, bit for bit
    assert np.array_equal(theta, tube_start_pose(arm, tube, depth, seed + 10, tries=48))
    pts = _frames(arm, theta)
    c = np.asarray(tube.centerline, dtype=float)
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    assert np.linalg.norm(pts[-1] - (c[0] + depth * u)) < 1e-6
    tol = math.asin(min(1.0, tube.diameter / (2 * float(arm.link_lengths[-1])))) \
        if depth > 0 else math.radians(45.0)
    assert float(_last_link(pts) @ u) > math.cos(tol) - 1e-9
    # sampled distances are >= the true ones, so this is a necessary condition
    walls = np.asarray(tube.walls, dtype=float)
    assert point_wall_distance(link_samples(pts, 200), walls).min() >= tube.diameter / 10 - 1e-9


def test_planar_default_depth_is_a_quarter_diameter_outside() -> None:
    arm = hintik.Arm("planar3")
    tube = hintik.Space.load("planar3-bend60L")
    theta = hintik.start_pose(arm, tube, tries=48)
    c = np.asarray(tube.centerline, dtype=float)
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    pts = _frames(arm, theta)
    assert np.linalg.norm(pts[-1] - (c[0] - tube.diameter / 4 * u)) < 1e-6
    walls = np.asarray(tube.walls, dtype=float)
    assert point_wall_distance(link_samples(pts, 200), walls).min() >= tube.diameter / 10 - 1e-9


# ---------------------------------------------------------------- pipes and meshes
def _check_in_front(arm: hintik.Arm, space, theta: np.ndarray, standoff: float) -> np.ndarray:
    """The pose's geometry in front of a duct around ``space.centerline``: the tool
    ``standoff`` before the mouth, on the axis and along it; every point past the
    bulkhead plane within the duct (a 2 cm margin); every link crossing the plane
    through the opening; the arm's points behind the plane off the bulkhead by 2 cm.
    Returns the link samples."""
    c = np.asarray(space.centerline, dtype=float)
    r = space.diameter / 2
    mouth, u = c[0], (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    pts = _frames(arm, theta)
    assert np.linalg.norm(pts[-1] - (mouth - standoff * u)) < 1e-3
    assert float(_last_link(pts) @ u) > math.cos(math.radians(1.0))
    x = link_samples(pts, 100)
    s = (x - mouth) @ u
    past = s > 0
    if past.any():
        assert _polyline_distance(x[past], c).max() <= r - 0.02
    radial = np.linalg.norm((x - mouth) - s[:, None] * u, axis=1)
    off = ~past & (radial >= r - 0.02)
    assert (s[off] <= -0.02).all()
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        sa, sb = float((a - mouth) @ u), float((b - mouth) @ u)
        if sa < 0 < sb:
            hit = a + sa / (sa - sb) * (b - a)
            assert np.linalg.norm(hit - mouth) <= r - 0.02
    return x


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_pipe_start_pose_is_in_front_of_random_pipes(seed: int) -> None:
    arm = hintik.Arm("spatial7")
    p = random_pipe(seed=seed)
    theta = hintik.start_pose(arm, p, guesses=2, max_iter=100)
    _check_in_front(arm, p, theta, 0.03)
    theta = hintik.start_pose(arm, p, -0.06, seed=1, guesses=2, max_iter=100)
    _check_in_front(arm, p, theta, 0.06)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2])
def test_mesh_start_pose_is_clear_of_the_triangles(seed: int) -> None:
    arm = hintik.Arm("spatial7")
    m = mesh_from_pipe(random_pipe(seed=seed), sections=16)
    theta = hintik.start_pose(arm, m, guesses=2, max_iter=100)
    x = _check_in_front(arm, m, theta, 0.03)
    tri = np.asarray(m.triangles, dtype=float)
    assert _point_triangle_distance(x, tri).min() >= 0.02
    pts = _frames(arm, theta)
    assert not any(_segment_hits_triangle(a, b, tri) for a, b in zip(pts[:-1], pts[1:],
                                                                      strict=True))


def test_point_triangle_distance_of_the_test_is_right() -> None:
    tri = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]])
    p = np.array([[0.2, 0.2, 0.5], [2.0, 0.0, 0.0], [-1.0, -1.0, 0.0], [0.5, 0.5, -1.0]])
    want = [0.5, 1.0, math.sqrt(2), math.sqrt(1 + 0.0)]
    assert _point_triangle_distance(p, tri) == pytest.approx(want)
    assert _segment_hits_triangle(np.array([0.2, 0.2, -1]), np.array([0.2, 0.2, 1]), tri)
    assert not _segment_hits_triangle(np.array([0.8, 0.8, -1]), np.array([0.8, 0.8, 1]), tri)


def test_start_pose_says_what_it_cannot_do() -> None:
    arm = hintik.Arm("spatial7")
    m = mesh_from_pipe(hintik.Space.load("pipe_bend60"), sections=8)
    bare = hintik.mesh(m.vertices, m.faces, m.diameter, name="bare")
    with pytest.raises(PoseError, match="mesh 'bare' has no centerline"):
        hintik.start_pose(arm, bare)
    with pytest.raises(PoseError, match="seed must be an integer"):
        hintik.start_pose(arm, m, seed=np.random.default_rng(0))
    with pytest.raises(PoseError, match="a planar space, a pipe or a mesh, got str"):
        hintik.start_pose(arm, "pipe_bend60")
