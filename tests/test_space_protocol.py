"""The space protocol (issue 26 item 2): planar tubes, round pipes and meshes answer the
same questions (bounds, wall distance, inside, mouth and axis, save / load), checked
against references written here: numpy closed forms, brute-force sampling of a pipe's
walls, trimesh's proximity query for meshes."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from independent import point_wall_distance  # noqa: E402
from pipe_reference import free, inside_points, polyline_distance  # noqa: E402

import hintik  # noqa: E402
from hintik.sim.spaces.mesh import mesh_from_pipe  # noqa: E402
from hintik.sim.spaces.protocol import SpaceLike  # noqa: E402
from hintik.sim.spaces.random_pipe import random_pipe  # noqa: E402
from hintik.sim.spaces.random_tube import random_tube  # noqa: E402
from hintik.sim.spaces.tube import Space  # noqa: E402


def _box_points(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, n: int,
                margin: float) -> np.ndarray:
    return rng.uniform(lo - margin, hi + margin, size=(n, 3))


@pytest.mark.parametrize("make", [lambda: random_tube(seed=3), lambda: random_pipe(seed=3),
                                  lambda: mesh_from_pipe(random_pipe(seed=3), sections=12)])
def test_every_kind_is_a_space(make) -> None:
    s = make()
    assert isinstance(s, SpaceLike)
    assert s.kind in ("planar", "pipe", "mesh") and s.planar == (s.kind == "planar")
    assert abs(float(np.linalg.norm(s.axis)) - 1.0) < 1e-12
    # the mouth is the centre of the opening: the nearest wall is half a diameter away
    # (a mesh's inscribed n-gon: r cos(pi / n))
    r = s.diameter / 2
    want = r * math.cos(math.pi / 12) if s.kind == "mesh" else r
    assert abs(float(s.wall_distance(s.mouth[None])[0]) - want) < 1e-9
    assert s.inside((s.mouth + 0.5 * r * s.axis)[None])[0]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planar_wall_distance_is_the_distance_to_the_segments(seed: int) -> None:
    s = random_tube(seed=seed)
    rng = np.random.default_rng(seed)
    lo, hi = s.bounds()
    x = _box_points(rng, lo, hi, 400, 0.5)
    x[:, 2] = rng.normal(size=len(x)) * 0.2
    want = point_wall_distance(x, s.walls)
    assert np.allclose(s.wall_distance(x), want, rtol=0, atol=1e-12)
    on = s.walls[:, 0]  # each wall's first end lies on it
    assert np.all(s.wall_distance(on) < 1e-12) and not s.inside(on).any()
    assert np.array_equal(s.inside(x), want > 0)
    ends = s.walls.reshape(-1, 3)
    assert np.array_equal(lo, ends.min(0)) and np.array_equal(hi, ends.max(0))


def _pipe_walls(c: np.ndarray, r: float, h: float) -> np.ndarray:
    """Points covering the pipe's solid boundary to within about ``h``: each segment's
    cylinder and each vertex's sphere (the parts at least ``r`` from the whole
    centerline, past the bulkhead plane), and the bulkhead's face out to 0.5 m."""
    u0 = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    pts = []
    for a, b in zip(c[:-1], c[1:], strict=True):
        w = (b - a) / np.linalg.norm(b - a)
        n1 = np.cross(w, [0.0, 0.0, 1.0] if abs(w[2]) < 0.9 else [1.0, 0.0, 0.0])
        n1 /= np.linalg.norm(n1)
        n2 = np.cross(w, n1)
        t = np.linspace(0, np.linalg.norm(b - a), int(np.linalg.norm(b - a) / h) + 2)
        phi = np.linspace(0, 2 * np.pi, int(2 * np.pi * r / h) + 2)[:, None, None]
        ring = r * (np.cos(phi) * n1 + np.sin(phi) * n2)
        pts.append((a + t[:, None] * w + ring).reshape(-1, 3))
    m = int(4 * np.pi * r * r / h**2) + 50
    k = np.arange(m) + 0.5
    z = 1 - 2 * k / m
    ang = np.pi * (1 + 5**0.5) * k
    sphere = r * np.stack([np.sqrt(1 - z * z) * np.cos(ang), np.sqrt(1 - z * z) * np.sin(ang),
                           z], 1)
    pts += [v + sphere for v in c[1:]]
    wall = np.concatenate(pts)
    wall = wall[(polyline_distance(wall, c) >= r - 1e-9) & ((wall - c[0]) @ u0 >= 0)]
    n1 = np.cross(u0, [0.0, 0.0, 1.0] if abs(u0[2]) < 0.9 else [1.0, 0.0, 0.0])
    n1 /= np.linalg.norm(n1)
    n2 = np.cross(u0, n1)
    rho = np.arange(r, r + 0.5, h)[:, None]
    disc = []
    for q in rho[:, 0]:
        phi = np.linspace(0, 2 * np.pi, int(2 * np.pi * q / h) + 2)[:, None]
        disc.append(c[0] + q * (np.cos(phi) * n1 + np.sin(phi) * n2))
    return np.concatenate([wall, *disc])


def _nearest(x: np.ndarray, wall: np.ndarray) -> np.ndarray:
    return np.concatenate([np.sqrt(((x[k:k + 64, None] - wall[None]) ** 2).sum(-1)).min(-1)
                           for k in range(0, len(x), 64)])


@pytest.mark.parametrize("seed", [0, 5])
def test_pipe_wall_distance_against_its_sampled_walls(seed: int) -> None:
    """A lower bound of the distance to the sampled walls everywhere in free space, equal
    to it (within the sampling) along the straight runs; positive exactly where the
    issue's free-space test says free."""
    p = random_pipe(seed=seed)
    c, r = p.centerline, p.radius
    h = 0.006
    wall = _pipe_walls(c, r, h)
    rng = np.random.default_rng(seed)
    x = inside_points(rng, c, r, 300)
    lo, hi = p.bounds()
    y = _box_points(rng, lo, hi, 300, 0.1)
    d = p.wall_distance(x)
    assert np.array_equal(p.inside(x), free(x, c, r)) and p.inside(x).all()
    assert np.array_equal(p.inside(y), free(y, c, r))
    assert np.array_equal(p.wall_distance(y) > 0, free(y, c, r))
    brute = _nearest(x, wall)
    assert np.all(d <= brute + 1e-12)
    # straight runs: the nearest centerline point inside a segment, 2 r from its ends
    a, b = c[:-1], c[1:]
    ab = b - a
    L = np.linalg.norm(ab, axis=1)
    t = ((x[:, None] - a) * ab).sum(-1) / L**2
    q = a + np.clip(t, 0, 1)[..., None] * ab
    j = np.linalg.norm(x[:, None] - q, axis=-1).argmin(1)
    tj = t[np.arange(len(x)), j] * L[j]
    straight = (tj > 2 * r) & (tj < L[j] - 2 * r)
    assert straight.sum() > 20
    assert np.all(np.abs(d[straight] - brute[straight]) <= h)
    # the bounds hold the walls (the bulkhead's plane aside) and are reached
    tube = wall[(wall - c[0]) @ p.axis > 1e-9]
    assert np.all(tube >= lo - 1e-12) and np.all(tube <= hi + 1e-12)
    assert np.all(np.abs(tube.min(0) - lo) < h) and np.all(np.abs(tube.max(0) - hi) < h)


@pytest.mark.parametrize("seed", [0, 4])
def test_mesh_wall_distance_is_trimesh_proximity(seed: int) -> None:
    trimesh = pytest.importorskip("trimesh")
    m = mesh_from_pipe(random_pipe(seed=seed), sections=10)
    rng = np.random.default_rng(seed)
    lo, hi = m.bounds()
    x = np.concatenate([_box_points(rng, lo, hi, 300, 0.2),
                        inside_points(rng, m.centerline, m.diameter / 2 * 0.8, 100)])
    tm = trimesh.Trimesh(vertices=m.vertices, faces=m.faces, process=False)
    _, want, _ = trimesh.proximity.closest_point(tm, x)
    # trimesh's points lie on the mesh, so their distance is never below the true one;
    # it is above it by up to 2e-8 m here (its own rounding)
    d = m.wall_distance(x)
    assert np.all(d <= want + 1e-12) and np.all(d >= want - 1e-7)
    assert np.array_equal(m.inside(x), d > 0) and m.inside(x[300:]).all()
    assert np.allclose(lo, tm.bounds[0], atol=0) and np.allclose(hi, tm.bounds[1], atol=0)


def test_a_space_without_a_centerline_has_no_way_in() -> None:
    bare = hintik.mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], 0.2, name="bare")
    assert not hasattr(bare, "mouth") and bare.guide_line() is None
    with pytest.raises(hintik.SpaceError, match="has no centerline"):
        _ = bare.axis


@pytest.mark.parametrize("make", [lambda: random_tube(seed=1), lambda: random_pipe(seed=1),
                                  lambda: mesh_from_pipe(random_pipe(seed=1), sections=8)])
def test_save_and_load_give_the_same_space(tmp_path: Path, make) -> None:
    s = make()
    back = Space.load(s.save(tmp_path / "s.json"))
    assert type(back) is type(s) and back.kind == s.kind
    x = np.random.default_rng(0).uniform(*s.bounds(), size=(50, 3))
    assert np.allclose(back.wall_distance(x), s.wall_distance(x), rtol=0, atol=1e-12)


def test_the_start_pose_check_reads_the_kinds_own_clearance() -> None:
    """The round search's check asks the space's world, which gives the kernels' very
    numbers (start poses stay bit-identical): pipe_clearance, mesh_clearance."""
    import torch

    from hintik.sim.spaces.mesh_geometry import mesh_clearance
    from hintik.sim.spaces.pipe_geometry import pipe_clearance
    from hintik.sim.spaces.start_pose import _wall_clearance

    arm = hintik.Arm("spatial7")
    p = random_pipe(seed=2)
    m = mesh_from_pipe(p, sections=12)
    pts = arm.fk(torch.randn(6, 7, generator=torch.Generator().manual_seed(0),
                             dtype=torch.float64))
    for k in range(len(pts)):
        x = pts[k:k + 1]
        assert _wall_clearance(p, x) == float(
            pipe_clearance(x, torch.as_tensor(p.centerline)[None], None, p.radius)[0])
        assert _wall_clearance(m, x) == float(
            mesh_clearance(x, torch.as_tensor(m.triangles)[None], None)[0])

