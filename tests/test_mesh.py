"""Triangle-mesh spaces (issue 13): the loader, ray casting and clearance.

References, each independent of hintik's kernels:

* ray casting: a numpy brute force of another algorithm (the ray's crossing of each
  triangle's plane, inside by the signs of three edge cross products), trimesh's own
  ray queries (its pure-python and its embree intersectors, to 1e-9 m), and the
  closed form of a straight n-gon duct (the exit of a ray from a convex prism
  through its faces' half-spaces), to 1e-12 m;
* clearance: coal (GJK of a zero-radius capsule against a one-triangle BVH, its
  tolerance 1e-8 m) and trimesh's exact closest point on a triangle over dense
  samples of the segment (a bracket of the segment's distance), and the closed form
  of the straight duct.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import coal
import numpy as np
import pytest
import torch
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector

from hintik import cli
from hintik.errors import SpaceError
from hintik.robot.arm import Arm
from hintik.sim.geometry import segment_distance
from hintik.sim.spaces import mesh as mesh_module
from hintik.sim.spaces import mesh_geometry
from hintik.sim.spaces.mesh import Mesh, MeshWorld, mesh, mesh_from_pipe
from hintik.sim.spaces.mesh_geometry import (
    cast_rays_mesh,
    mesh_clearance,
    point_triangle_distance,
    segment_triangle_distance,
)
from hintik.sim.spaces.pipe import pipe
from hintik.sim.spaces.tube import Space, bundled_spaces
from hintik.sim.world import PipeWorld, world_of

F64 = torch.float64


def _t(a: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.array(a), dtype=F64)


def _unit(rng: np.random.Generator, *shape: int) -> np.ndarray:
    d = rng.normal(size=(*shape, 3))
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _soup(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n, 3, 3)`` random triangles in the unit cube, of all sizes and shapes."""
    c = rng.uniform(-1, 1, size=(n, 1, 3))
    return c + rng.uniform(0.05, 0.6, size=(n, 1, 1)) * rng.normal(size=(n, 3, 3))


# ---------------------------------------------------------------- references
def brute_cast(o: np.ndarray, d: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``(R,)`` nearest hit of rays ``o + t d`` on triangles ``(T, 3, 3)``: plane crossing,
    then inside by the signs of the edge cross products against the normal."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    out = np.full(len(d), np.inf)
    for r, dr in enumerate(d):
        den = n @ dr
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("tk,tk->t", a - o, n) / den
        p = o + t[:, None] * dr
        inside = np.ones(len(tri), bool)
        for x, y in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("tk,tk->t", np.cross(y - x, p - x), n) >= 0
        ok = inside & (t >= 0) & (np.abs(den) > 1e-12 * np.linalg.norm(n, axis=1))
        if ok.any():
            out[r] = t[ok].min()
    return out


def coal_distance(p0: np.ndarray, p1: np.ndarray, tri: np.ndarray) -> float:
    """Segment-triangle distance by coal (a zero-radius capsule against a one-triangle
    BVH); 0 where they meet (coal reports a penetration depth there)."""
    m = coal.BVHModelOBBRSS()
    m.beginModel(1, 3)
    m.addTriangle(*tri)
    m.endModel()
    L = np.linalg.norm(p1 - p0)
    z = (p1 - p0) / L
    x = np.cross(z, [1.0, 0, 0] if abs(z[0]) < 0.9 else [0, 1.0, 0])
    x /= np.linalg.norm(x)
    tf = coal.Transform3s(np.stack([x, np.cross(z, x), z], 1), (p0 + p1) / 2)
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-12
    d = coal.distance(m, coal.Transform3s(), coal.Capsule(0.0, L), tf, req, coal.DistanceResult())
    return max(float(d), 0.0)


def prism(n: int, r: float) -> tuple[np.ndarray, float]:
    """The outward unit normals ``(n, 2)`` of the faces of the n-gon inscribed in the
    circle of radius r with a corner at angle 0, and its apothem."""
    a = 2 * np.pi * (np.arange(n) + 0.5) / n
    return np.stack([np.cos(a), np.sin(a)], 1), r * math.cos(math.pi / n)


# a straight duct along +x: mouth at x = 0, 1 m long, closed, 12 sides
R_DUCT, N_DUCT, L_DUCT = 0.2, 12, 1.0
STRAIGHT = pipe([[0.0, 0, 0], [L_DUCT, 0, 0]], 2 * R_DUCT, name="straight")


@pytest.fixture(scope="module")
def straight() -> Mesh:
    m = mesh_from_pipe(STRAIGHT, sections=N_DUCT, bulkhead=1.0)
    # the frame mesh_from_pipe chose at the mouth: align the closed form's n-gon with it
    return m


def _duct_frame(m: Mesh) -> np.ndarray:
    """The angle [rad] of the mouth ring's first corner in the y-z plane."""
    v = m.vertices[0]
    return math.atan2(v[2], v[1])


def closed_form_cast(m: Mesh, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Range of rays from ``o`` inside the straight duct: its faces, its end, its mouth."""
    nrm, h = prism(N_DUCT, R_DUCT)
    a0 = _duct_frame(m)
    rot = np.array([[math.cos(a0), -math.sin(a0)], [math.sin(a0), math.cos(a0)]])
    nrm = nrm @ rot.T  # (n, 2) in (y, z)
    dn = d[:, 1:] @ nrm.T  # (R, n)
    gap = h - o[1:] @ nrm.T  # (n,)
    with np.errstate(divide="ignore"):
        side = np.where(dn > 0, gap / dn, np.inf).min(-1)
        end = np.where(d[:, 0] > 0, (L_DUCT - o[0]) / d[:, 0], np.inf)
        mouth = np.where(d[:, 0] < 0, -o[0] / d[:, 0], np.inf)
    return np.where(side <= mouth, np.minimum(side, end), np.inf)


def closed_form_clearance(m: Mesh, pts: np.ndarray) -> float:
    """Clearance of links with ends inside the straight duct: the least over the ends of
    their distance to the faces' planes and to the end (a concave function of the
    point: its least over a link is at an end)."""
    nrm, h = prism(N_DUCT, R_DUCT)
    a0 = _duct_frame(m)
    rot = np.array([[math.cos(a0), -math.sin(a0)], [math.sin(a0), math.cos(a0)]])
    gap = h - pts[:, 1:] @ (nrm @ rot.T).T
    return float(min(gap.min(), (L_DUCT - pts[:, 0]).min()))


def _inside_points(rng: np.random.Generator, n: int) -> np.ndarray:
    rad = 0.8 * R_DUCT * np.sqrt(rng.uniform(size=n))
    a = rng.uniform(0, 2 * np.pi, n)
    x = rng.uniform(0.02, 0.98 * L_DUCT, n)
    return np.stack([x, rad * np.cos(a), rad * np.sin(a)], 1)


# ---------------------------------------------------------------- ray casting
def test_cast_matches_brute_force_on_random_soups_with_padding() -> None:
    """Three episodes of 60, 25 and 120 random triangles (padded to 120) against 64
    random rays each: the numpy brute force's ranges to 1e-12 m, misses as inf."""
    rng = np.random.default_rng(7)
    soups = [_soup(rng, n) for n in (60, 25, 120)]
    world = world_of([mesh(s.reshape(-1, 3), np.arange(3 * len(s)).reshape(-1, 3), 0.2)
                      for s in soups])
    o = rng.uniform(-0.5, 0.5, size=(3, 3))
    d = _unit(rng, 3, 64)
    got = world.cast(_t(o), _t(d)).numpy()
    assert np.isfinite(got).sum() > 60
    for b, s in enumerate(soups):
        ref = brute_cast(o[b], d[b], s)
        assert np.array_equal(np.isinf(got[b]), np.isinf(ref)), b
        hit = np.isfinite(ref)
        np.testing.assert_allclose(got[b][hit], ref[hit], rtol=0, atol=1e-12)
        alone = world.rows(torch.tensor([b])).cast(_t(o[b : b + 1]), _t(d[b : b + 1]))
        assert torch.equal(alone[0], torch.as_tensor(got[b]))


@pytest.mark.parametrize("engine", ["python", "embree"])
def test_cast_matches_trimesh_ray_queries(engine: str) -> None:
    """Rays from inside a closed random blob and the bundled duct: trimesh's first hit.

    Both to 1e-9 m: trimesh's pure-python intersector works in float64, and its embree
    wrapper finds the triangle in float32 but recomputes the location on it in float64.
    Near a shared edge a float32 ray may slip between two triangles: with embree, 1 ray
    in 500 may disagree on hitting at all (none did in 20,000 here).
    """
    if engine == "embree":
        pytest.importorskip("embreex")
    rng = np.random.default_rng(3)
    blob = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    blob.vertices *= rng.uniform(0.8, 1.2, size=(len(blob.vertices), 1))
    duct = Space.load("mesh_duct")
    assert isinstance(duct, Mesh)
    cases = [(blob.vertices, blob.faces, np.zeros(3)), (duct.vertices, duct.faces,
                                                         np.array([0.8, 0.01, 0.62]))]
    for v, f, o in cases:
        tm = trimesh.Trimesh(v, f, process=False)
        ray = RayMeshIntersector(tm) if engine == "python" else tm.ray
        assert engine == "python" or type(ray).__module__.endswith("ray_pyembree")
        d = _unit(rng, 500)
        got = cast_rays_mesh(_t(o[None]), _t(d[None]), _t(tm.triangles[None]), None)[0].numpy()
        loc, idx, _ = ray.intersects_location(np.repeat(o[None], len(d), 0), d,
                                              multiple_hits=False)
        ref = np.full(len(d), np.inf)
        ref[idx] = np.linalg.norm(loc - o, axis=1)
        both = np.isfinite(got) & np.isfinite(ref)
        assert both.sum() > 400
        np.testing.assert_allclose(got[both], ref[both], rtol=0, atol=1e-9)
        assert (np.isfinite(got) != np.isfinite(ref)).sum() <= (0 if engine == "python" else 1)


def test_straight_duct_cast_closed_form_and_the_round_pipe(straight: Mesh) -> None:
    """A straight 12-sided duct: the prism's closed form to 1e-12 m; against the round
    pipe of the same axis (PipeWorld), the mesh's wall is met first and its hit lies
    between the n-gon's apothem and the circle."""
    rng = np.random.default_rng(11)
    o = _inside_points(rng, 8)
    d = _unit(rng, 8, 200)
    got = world_of([straight] * 8).cast(_t(o), _t(d)).numpy()
    for b in range(8):
        np.testing.assert_allclose(got[b], closed_form_cast(straight, o[b], d[b]),
                                   rtol=0, atol=1e-12)
    pw = world_of([STRAIGHT] * 8)
    assert isinstance(pw, PipeWorld)
    ref = pw.cast(_t(o), _t(d)).numpy()
    hit = o[:, None, :] + got[..., None] * d
    side = np.isfinite(got) & (hit[..., 0] > 1e-9) & (hit[..., 0] < L_DUCT - 1e-9)
    assert side.sum() > 1000
    assert np.all(got[side] <= ref[side] + 1e-12)
    rad = np.linalg.norm(hit[..., 1:], axis=-1)[side]
    assert np.all(rad >= R_DUCT * math.cos(math.pi / N_DUCT) - 1e-12)
    assert np.all(rad <= R_DUCT + 1e-12)


# ---------------------------------------------------------------- clearance
def _pairs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random segments and triangles; every fourth segment passes through its triangle."""
    tri = _soup(rng, n)
    p0 = rng.uniform(-1.5, 1.5, size=(n, 3))
    p1 = p0 + rng.uniform(0.05, 1.0, size=(n, 1)) * _unit(rng, n)
    w = rng.dirichlet(np.ones(3), size=n)
    through = np.einsum("nk,nkj->nj", w, tri)
    cross = np.arange(n) % 4 == 0
    s, step = rng.uniform(0.1, 0.9, size=(n, 1)), p1 - p0
    p0[cross] = (through - s * step)[cross]
    p1[cross] = (through + (1 - s) * step)[cross]
    return p0, p1, tri


def test_segment_triangle_distance_matches_coal() -> None:
    rng = np.random.default_rng(5)
    p0, p1, tri = _pairs(rng, 400)
    got = segment_triangle_distance(_t(p0), _t(p1), _t(tri)).numpy()
    ref = np.array([coal_distance(a, b, t) for a, b, t in zip(p0, p1, tri, strict=True)])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-8)
    assert np.all(got[::4] == 0.0)  # crossing exactly gives 0
    assert (got > 0.05).sum() > 100


def test_segment_triangle_distance_is_the_composition_of_the_exact_distances() -> None:
    """Off a crossing, the component-wise kernel is the least of
    hintik.sim.geometry.segment_distance to the edges and point_triangle_distance of the
    ends (to 1e-14 m), on 20,000 pairs; the segments built through their triangle cross."""
    rng = np.random.default_rng(12)
    p0, p1, tri = (_t(x) for x in _pairs(rng, 20000))
    got = segment_triangle_distance(p0, p1, tri)
    ref = torch.minimum(point_triangle_distance(p0, tri), point_triangle_distance(p1, tri))
    for i, j in ((0, 1), (1, 2), (2, 0)):
        ref = torch.minimum(ref, segment_distance(p0, p1, tri[:, i], tri[:, j]))
    cross = got == 0
    assert bool(cross[::4].all()) and int(cross.sum()) < 5100
    assert float((got - ref)[~cross].abs().max()) < 1e-14


def test_point_and_segment_distance_match_trimesh_closest_points() -> None:
    """Point-triangle against trimesh's closest point (exact: 1e-12 m); segment-triangle
    bracketed by trimesh over 2001 samples of the segment: min - h/2 <= d <= min."""
    rng = np.random.default_rng(9)
    p0, p1, tri = _pairs(rng, 200)
    for p in (p0, p1):
        near = trimesh.triangles.closest_point(tri, p)
        np.testing.assert_allclose(point_triangle_distance(_t(p), _t(tri)).numpy(),
                                   np.linalg.norm(near - p, axis=1), rtol=0, atol=1e-12)
    got = segment_triangle_distance(_t(p0), _t(p1), _t(tri)).numpy()
    s = np.linspace(0, 1, 2001)
    for k in range(0, 200, 7):
        x = p0[k] + s[:, None] * (p1[k] - p0[k])
        near = trimesh.triangles.closest_point(np.repeat(tri[k][None], len(s), 0), x)
        sampled = np.linalg.norm(near - x, axis=1).min()
        h = np.linalg.norm(p1[k] - p0[k]) / (len(s) - 1)
        assert sampled - h / 2 - 1e-12 <= got[k] <= sampled + 1e-12, k


def test_mesh_clearance_mixed_batch_equals_every_pair_and_coal() -> None:
    """Mixed meshes (soups of 30, 120 and 5 triangles, the bundled duct) padded to one
    batch, random 4-link arms: the least exact distance over every link-triangle pair,
    the same for each episode alone, and coal's minimum."""
    rng = np.random.default_rng(2)
    duct = Space.load("mesh_duct")
    assert isinstance(duct, Mesh)
    tris = [_soup(rng, n) for n in (30, 120, 5)] + [duct.triangles]
    meshes = [mesh(t.reshape(-1, 3), np.arange(3 * len(t)).reshape(-1, 3), 0.2) for t in tris]
    meshes[3] = duct
    pts = rng.uniform(-1, 1, size=(4, 5, 3))
    pts[3] = np.array([0.3, 0, 0.6]) + np.cumsum(rng.normal(0, 0.08, size=(5, 3)), 0)
    world = world_of(meshes)
    assert isinstance(world, MeshWorld) and world.triangles.shape[1] == len(duct.faces)
    got = world.clearance(_t(pts))
    for probe in (1, 50):  # the upper bound's probes change the work, not the minimum
        assert torch.equal(mesh_clearance(_t(pts), world.triangles, world.mask, probe=probe),
                           got)
    for b, t in enumerate(tris):
        every = segment_triangle_distance(_t(pts[b, :-1, None]), _t(pts[b, 1:, None]),
                                          _t(t[None])).min()
        assert float(got[b]) == float(every), b
        alone = world.rows(torch.tensor([b])).clearance(_t(pts[b : b + 1]))
        assert float(alone[0]) == float(got[b])
        ref = min(coal_distance(pts[b, k], pts[b, k + 1], x) for k in range(4) for x in t)
        assert abs(float(got[b]) - ref) <= 1e-8, b


def test_straight_duct_clearance_closed_form(straight: Mesh) -> None:
    rng = np.random.default_rng(4)
    pts = _inside_points(rng, 4 * 64).reshape(64, 4, 3)
    got = world_of([straight] * 64).clearance(_t(pts)).numpy()
    ref = np.array([closed_form_clearance(straight, p) for p in pts])
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    # a link through the wall: 0; a link from before the bulkhead through the opening,
    # nearest the wall at its inner end (the opening's edge is farther from it)
    through = np.array([[[0.5, 0, 0], [0.5, 0, 0.5]], [[-0.3, 0, 0], [0.5, 0.02, 0]]])
    c = world_of([straight] * 2).clearance(_t(through)).numpy()
    inner = closed_form_clearance(straight, through[1, 1:])
    assert c[0] == 0.0 and c[1] == pytest.approx(inner, abs=1e-12) and inner < 0.19


def test_large_batches_are_blocked_and_equal_small_ones() -> None:
    """B = 300 episodes of a 600-triangle duct: the blocks (rows and triangles) give what
    each episode gives alone."""
    duct = Space.load("mesh_duct")
    rng = np.random.default_rng(8)
    w = world_of([duct] * 300)
    assert w.triangles.stride(0) == 0  # one mesh: a broadcast view, not 300 copies
    o = np.array([0.8, 0.0, 0.6]) + rng.normal(0, 0.03, size=(300, 3))
    d = _unit(rng, 300, 50)
    pts = o[:, None, :] + np.cumsum(rng.normal(0, 0.05, size=(300, 4, 3)), 1)
    r, c = w.cast(_t(o), _t(d)), w.clearance(_t(pts))
    for b in (0, 137, 299):
        one = w.rows(torch.tensor([b]))
        assert torch.equal(one.cast(_t(o[b : b + 1]), _t(d[b : b + 1]))[0], r[b])
        assert float(one.clearance(_t(pts[b : b + 1]))[0]) == float(c[b])
    assert mesh_clearance(_t(pts[:, :1]), w.triangles, w.mask).isinf().all()  # no link


# ---------------------------------------------------------------- the file format
TRI_OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
PLY_HEAD = (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
            b"property float y\nproperty float z\nelement face 1\n"
            b"property list uchar int vertex_indices\nend_header\n")
GOOD = {"name": "t", "diameter": 0.25, "mesh": "duct.obj"}

# (id, JSON object, mesh file name and bytes or None, words of the message)
MESH_CASES = [
    ("missing file", {**GOOD, "mesh": "nope.stl"}, None, ("'mesh'", "nope.stl", "no such file")),
    ("not a mesh suffix", {**GOOD, "mesh": "duct.step"}, ("duct.step", b"x"),
     ("'mesh'", "STL, OBJ or PLY", "duct.step")),
    ("mesh a number", {**GOOD, "mesh": 3}, None, ("'mesh'", "path")),
    ("mesh empty", {**GOOD, "mesh": " "}, None, ("'mesh'", "path")),
    ("a folder", {**GOOD, "mesh": "sub.stl"}, ("sub.stl/", b""), ("sub.stl", "no such file")),
    ("garbage STL", {**GOOD, "mesh": "g.stl"}, ("g.stl", b"garbage\x00\x01"),
     ("g.stl", "no triangles")),
    ("empty STL", {**GOOD, "mesh": "e.stl"}, ("e.stl", b""), ("e.stl", "no triangles")),
    ("STL text cut", {**GOOD, "mesh": "c.stl"},
     ("c.stl", b"solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 x\nendloop\nendfacet\n"
               b"endsolid\n"),
     ("c.stl", "cannot read")),
    ("PLY cut short", {**GOOD, "mesh": "c.ply"}, ("c.ply", PLY_HEAD + b"\x00\x01"),
     ("c.ply", "cannot read")),
    ("PLY of points", {**GOOD, "mesh": "p.ply"},
     ("p.ply", b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
      b"property float z\nend_header\n0 0 0\n1 0 0\n"), ("p.ply", "no triangles")),
    ("OBJ face out of range", GOOD, ("duct.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 7\n"),
     ("duct.obj", "cannot read")),
    ("vertex NaN", GOOD, ("duct.obj", b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"),
     ("duct.obj", "vertex 2", "not finite")),
    ("vertex far", GOOD, ("duct.obj", b"v 0 0 0\nv 1 0 0\nv 1e12 1 0\nf 1 2 3\n"),
     ("duct.obj", "1e+09 m")),
    ("every triangle degenerate", GOOD, ("duct.obj", b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"),
     ("duct.obj", "degenerate")),
    ("no diameter", {"mesh": "duct.obj"}, ("duct.obj", TRI_OBJ), ("'diameter'",)),
    ("diameter zero", {**GOOD, "diameter": 0}, ("duct.obj", TRI_OBJ), ("'diameter'",)),
    ("name not text", {**GOOD, "name": 1}, ("duct.obj", TRI_OBJ), ("'name'",)),
    ("centerline of one point", {**GOOD, "centerline": [[0, 0, 0]]}, ("duct.obj", TRI_OBJ),
     ("'centerline'",)),
    ("centerline 2-D", {**GOOD, "centerline": [[0, 0, 0], [1, 0]]}, ("duct.obj", TRI_OBJ),
     ("centerline[1]",)),
    ("start_poses a list", {**GOOD, "start_poses": [1]}, ("duct.obj", TRI_OBJ),
     ("'start_poses'",)),
    ("pipe and mesh", {**GOOD, "pipe": {"centerline": [[0, 0, 0], [1, 0, 0]]}},
     ("duct.obj", TRI_OBJ), ("'pipe'", "'mesh'")),
]


def _write_case(tmp_path: Path, data: dict, file: tuple[str, bytes] | None) -> Path:
    if file is not None:
        name, content = file
        if name.endswith("/"):
            (tmp_path / name).mkdir()
        else:
            (tmp_path / name).write_bytes(content)
    p = tmp_path / "bad_mesh.json"
    p.write_text(json.dumps(data))
    return p


@pytest.mark.parametrize(("data", "file", "needles"),
                         [pytest.param(d, f, n, id=i) for i, d, f, n in MESH_CASES])
def test_bad_mesh_files_name_file_and_field(tmp_path: Path, data: dict, file, needles) -> None:
    """Each case: one short line naming the JSON file and the field (or the mesh file)."""
    p = _write_case(tmp_path, data, file)
    with pytest.raises(SpaceError) as exc:
        Space.load(p)
    msg = str(exc.value)
    assert "\n" not in msg and len(msg.replace(str(tmp_path), "")) <= 200, msg
    for n in ("bad_mesh.json", *needles):
        assert n in msg, (n, msg)


def test_bad_mesh_on_the_command_line_is_one_line(tmp_path: Path, capsys) -> None:
    p = _write_case(tmp_path, {**GOOD, "mesh": "nope.stl"}, None)
    rc = cli.main(["run", "planar3", str(p), "--theta0=165,-153,-11"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "nope.stl" in err[0] and "no such file" in err[0]


def test_no_trimesh_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = _write_case(tmp_path, GOOD, ("duct.obj", TRI_OBJ))
    monkeypatch.setattr(mesh_module, "_trimesh", lambda: None)
    with pytest.raises(SpaceError, match=r"bad_mesh.json: 'mesh': reading a mesh needs trimesh"):
        Space.load(p)


def test_degenerate_triangles_are_dropped_and_paths_resolve(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    """Relative to the JSON's folder (not the working directory); absolute as written;
    a zero-area triangle beside a real one is dropped, the STL's corners merged."""
    (tmp_path / "sub").mkdir()
    obj = TRI_OBJ + b"v 2 0 0\nf 1 2 4\n"
    (tmp_path / "sub" / "duct.obj").write_bytes(obj)
    p = tmp_path / "sub" / "d.json"
    p.write_text(json.dumps({**GOOD, "centerline": [[0, 0, 0], [1, 0, 0]]}))
    monkeypatch.chdir(tmp_path)
    m = Space.load(p)
    assert isinstance(m, Mesh) and m.source == "duct.obj"
    assert m.triangles.tolist() == [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]]
    assert m.name == "t" and m.diameter == 0.25 and m.kind == "mesh"
    absolute = Space.from_dict({**GOOD, "mesh": str(tmp_path / "sub" / "duct.obj")})
    assert isinstance(absolute, Mesh) and np.array_equal(absolute.triangles, m.triangles)
    with pytest.raises(SpaceError, match="no such file"):
        Space.from_dict(GOOD)  # relative to the working directory without a folder
    stl = trimesh.Trimesh(m.vertices, m.faces).export(file_type="stl")
    (tmp_path / "sub" / "duct.stl").write_bytes(stl)
    s = Space.from_dict({**GOOD, "mesh": "duct.stl"}, "x.json", folder=tmp_path / "sub")
    assert isinstance(s, Mesh) and len(s.vertices) == 3 and np.array_equal(s.triangles,
                                                                           m.triangles)


def test_save_round_trip_and_depth(tmp_path: Path) -> None:
    """save() writes the JSON and an exact float64 PLY beside it; loading gives the same
    triangles, centerline, poses and extra keys; depth needs a centerline."""
    rng = np.random.default_rng(1)
    m = mesh_from_pipe(pipe([[0.6, 0, 0.6], [1.0, 0, 0.6], [1.3, 0.4, 0.6]], 0.25),
                       sections=9, name="elbow")
    m = Mesh(name=m.name, diameter=m.diameter, vertices=m.vertices + rng.normal(0, 1e-3, (
        len(m.vertices), 3)), faces=m.faces, centerline=m.centerline,
        extra={"note": "x"}, start_poses={"spatial7": (0.0, 30.0)})
    p = m.save(tmp_path / "elbow.json")
    back = Space.load(p)
    assert isinstance(back, Mesh) and back.source == "elbow.ply"
    assert np.array_equal(back.triangles, m.triangles)  # exact: repr of float64
    assert np.array_equal(back.centerline, np.round(m.centerline, 12))
    assert back.extra == {"note": "x"} and back.start_poses == m.start_poses
    assert back.depth_along(np.array([0.8, 0.0, 0.6])) == pytest.approx(0.2, abs=1e-12)
    with pytest.raises(SpaceError, match="built in memory"):
        mesh(m.vertices, m.faces, 0.25).to_dict()
    bare = mesh(m.vertices, m.faces, 0.25, name="bare")
    with pytest.raises(SpaceError, match=r"mesh 'bare' has no centerline \(the depth needs"):
        bare.depth_along(np.zeros(3))


# ---------------------------------------------------------------- the bundled duct
def test_bundled_duct_is_a_sealed_duct() -> None:
    """mesh_duct: a few hundred triangles; from the arm's side every ray toward the
    bulkhead plane within spatial7's reach (1.32 m from the base) meets the bulkhead
    at that plane, unless it passes through the opening; the duct past it is closed
    (every ray from past the bend, out of sight of the mouth, meets a wall within 2.5 m)."""
    duct = Space.load("mesh_duct")
    assert isinstance(duct, Mesh) and "mesh_duct" in bundled_spaces()
    assert 300 <= len(duct.faces) <= 2000 and duct.diameter == 0.25
    assert np.allclose(duct.centerline[0], [0.6, 0, 0.6])
    rng = np.random.default_rng(6)
    world = world_of([duct])
    y, z = rng.uniform(-1.2, 1.2, size=(2, 4000))
    target = np.stack([np.full(4000, 0.6), y, z + 0.0], 1)
    target = target[np.linalg.norm(target, axis=1) <= 1.32]
    d = target / np.linalg.norm(target, axis=1, keepdims=True)
    r = world.cast(_t(np.zeros((1, 3))), _t(d[None]))[0].numpy()
    rho = np.hypot(target[:, 1], target[:, 2] - 0.6)  # the opening: a 32-gon in r = 0.125
    wall, opening = rho > 0.125 + 1e-6, rho < 0.9 * 0.125 * math.cos(math.pi / 32)
    assert opening.sum() > 5 and wall.sum() > 1000
    dist = np.linalg.norm(target, axis=1)
    np.testing.assert_allclose(r[wall], dist[wall], rtol=0, atol=1e-6)  # float32 vertices
    assert np.all(r[opening] > dist[opening] + 1e-3)
    inside = np.array([[1.3, 0.6, 0.6], [1.3, 1.0, 0.62], [1.35, 1.5, 0.55]])  # past the bend
    rr = world_of([duct] * 3).cast(_t(inside), _t(_unit(rng, 3, 300)))
    assert bool((rr < 2.5).all())
    assert duct.depth_along(np.array([1.3, 1.0, 0.6])) > 1.0
    # its start poses (pipe_bend90's: the same mouth and first leg) clear the walls
    assert {"snake", "spatial7"} <= set(duct.start_poses)
    for robot, pose in duct.start_poses.items():
        pts = Arm(robot).fk(torch.tensor(np.radians(pose), dtype=F64)[None])
        assert float(world.clearance(pts)[0]) >= 0.025, robot


def test_world_of_dispatch_and_refusals() -> None:
    duct = Space.load("mesh_duct")
    w = world_of([duct, duct])
    assert isinstance(w, MeshWorld) and w.batch == 2 and w.kind == "mesh"
    assert w.rows(torch.tensor([1])).batch == 1
    with pytest.raises(SpaceError, match="one kind"):
        world_of([duct, STRAIGHT])



def test_hintik_run_takes_a_mesh_as_a_pipe(capsys, tmp_path: Path) -> None:
    """`hintik run spatial7 mesh_duct` runs (the start pose its file suggests) without
    touching a wall, as judged from its .npz by tests/independent.py (own kinematics,
    trimesh's distances), not by the metrics it prints."""
    import independent

    npz = tmp_path / "r.npz"
    rc = cli.main(["run", "spatial7", "mesh_duct", "--max-steps", "40", "--json",
                   "--out", str(npz)])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert rc == 0 and out["space"] == "mesh_duct" and not out["collided"]
    z = np.load(npz)
    metrics = SimpleNamespace(min_clearance=out["min_clearance_m"], collided=out["collided"],
                              depth=out["depth_m"])
    ep = SimpleNamespace(theta=z["theta"], joints=z["joints"], clearance=z["clearance"],
                         frame_names=[str(n) for n in z["frame_names"]],
                         status=str(z["status"]), metrics=metrics)
    duct = Space.load("mesh_duct")
    j = independent.assert_judged(ep, Path(Arm("spatial7").source).read_text(),
                                  **independent.judges_for(duct, per_link=20), substeps=1)
    # clear by more than 5 cm, deeper than the start, by the judge's own numbers
    assert j.lower.min() > 0.05 and independent.assert_depth(ep, duct.centerline) > 0.0


@pytest.mark.parametrize("device", ["cpu", "cuda"])
def test_blocks_cover_every_row_and_triangle_once(device: str) -> None:
    """The cast's blocks tile (rows x triangles) exactly, within the device's budget."""
    for B, R, T in ((1, 121, 608), (4096, 121, 608), (300, 7, 5000), (70, 1, 3)):
        seen = np.zeros((B, T), int)
        for rs, ts in mesh_geometry._blocks(B, R, 4, T, torch.device(device)):
            seen[rs, ts] += 1
            n = rs.stop - rs.start
            assert n * R * 4 * (ts.stop - ts.start) <= max(
                mesh_geometry._budget(torch.device(device)), 64 * R * 4)
        assert (seen == 1).all()


@pytest.mark.skipif(not trimesh.ray.has_embree, reason="Embree (embreex) is not installed")
def test_embree_scans_give_the_torch_kernels_ranges() -> None:
    """A batch of two meshes, sensors inside their ducts and before their mouths: the
    world's Embree path (trimesh's, hits recomputed in float64) and the torch
    Moller-Trumbore kernel agree on every ray, hit or miss, to 1e-12 m."""
    duct = Space.load("mesh_duct")
    other = mesh_from_pipe(pipe([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.9, 0.4, 0.3]], 0.2))
    world = Mesh.world_batch([duct, other, duct, other])
    assert world.rays is not None and world.mesh_id.tolist() == [0, 1, 0, 1]
    rng = np.random.default_rng(3)
    mouths = np.array([duct.centerline[0], other.centerline[0]] * 2)
    axes = np.array([[1.0, 0, 0]] * 4)
    o = torch.tensor(mouths + axes * rng.uniform(-0.2, 0.3, (4, 1)) + rng.normal(size=(4, 3))
                     * 0.02)
    d = torch.tensor(rng.normal(size=(4, 500, 3)) + 2 * axes[:, None])
    d = d / torch.linalg.vector_norm(d, dim=-1, keepdim=True)
    fast = world.cast(o, d)
    ref = replace(world, rays=None).cast(o, d)
    assert torch.equal(torch.isfinite(fast), torch.isfinite(ref))
    hit = torch.isfinite(ref)
    assert int(hit.sum()) > 1000
    assert float((fast[hit] - ref[hit]).abs().max()) < 1e-12


def test_the_critical_point_in_a_mesh_is_the_nearest_point_of_the_links_samples() -> None:
    """The map-aware reference's critical point in a mesh: its distance is the smallest
    of the samples' distances to the triangles by this module's own point-triangle
    kernel (trimesh's query finds the same), its wall point lies on the mesh."""
    duct = Space.load("mesh_duct")
    world = Mesh.world_batch([duct] * 3)
    arm = Arm("spatial7")
    th = torch.tensor(np.radians(duct.start_poses["spatial7"]))[None].repeat(3, 1)
    th[1:] += torch.tensor(np.random.default_rng(2).normal(size=(2, 7)) * 0.05)
    pts = arm.fk(th)
    cp = world.critical_point(pts, samples=9)
    s = torch.linspace(0, 1, 9, dtype=torch.float64)
    x = (pts[:, :-1, None] + s[:, None] * (pts[:, 1:, None] - pts[:, :-1, None])).reshape(3, -1, 3)
    tri = torch.as_tensor(duct.triangles)
    d = point_triangle_distance(x[:, :, None, :], tri[None, None]).amin(-1)  # (3, N)
    np.testing.assert_allclose(cp.distance.numpy(), d.amin(-1).numpy(), atol=1e-9)
    on = point_triangle_distance(cp.wall_point[:, None, :], tri[None]).amin(-1)
    assert float(on.max()) < 1e-9
    np.testing.assert_allclose(torch.linalg.vector_norm(cp.point - cp.wall_point, dim=-1),
                               cp.distance, atol=1e-12)
