"""Round pipes (issue 13): the space, its file, analytic ray casting and clearance.

References: a brute-force ray marcher over an independent numpy free-space test
(tests/pipe_reference.py), and trimesh's own ray and closest-point queries on a
mesh of the same pipe (a capsule, or a manifold union of capsules, with the mouth's
half-ball cut off, plus a flat annulus for the bulkhead). The fast kernels are also
held to the plain formulation they replaced (tests/pipe_frozen.py) to rounding.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pipe_frozen
import pytest
import torch
from pipe_reference import free, inside_points, march, random_centerline

import hintik
from hintik.cli import main
from hintik.errors import SpaceError
from hintik.sim.spaces import pipe_geometry
from hintik.sim.spaces.pipe import Pipe, PipeBatch, pipe, pipe_from_turns, turns_centerline
from hintik.sim.spaces.pipe_geometry import (
    cast_rays_pipe,
    pipe_clearance,
    pipe_frames,
    pipe_free,
    pipe_point_clearance,
)
from hintik.sim.spaces.tube import Space, bundled_spaces
from hintik.sweeps.cache import _Cache

T = torch.float64


def _t(a: np.ndarray) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a), dtype=T)


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    d = rng.normal(size=(n, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _cast(o: np.ndarray, d: np.ndarray, c: np.ndarray, r: float, mr: float = 5.0) -> np.ndarray:
    return cast_rays_pipe(_t(o[None]), _t(d[None]), _t(c[None]), None, r, mr)[0].numpy()


# ---------------------------------------------------------------- the space and its file
def test_issue_example_loads_as_a_pipe(tmp_path: Path) -> None:
    p = tmp_path / "elbow.json"
    p.write_text(json.dumps({"name": "elbow", "diameter": 0.25,
                             "pipe": {"centerline": [[0.65, 0, 0], [1.0, 0, 0], [1.6, 0, 1.04]]}}))
    sp = Space.load(p)
    assert isinstance(sp, Pipe) and sp.kind == "pipe"
    assert Space.load("space1").kind == "planar"
    assert sp.name == "elbow" and sp.radius == 0.125
    np.testing.assert_array_equal(sp.mouth, [0.65, 0, 0])
    np.testing.assert_allclose(sp.axis, [1, 0, 0])
    back = Space.load(sp.save(tmp_path / "again.json"))
    assert isinstance(back, Pipe)
    np.testing.assert_array_equal(back.centerline, sp.centerline)
    assert back.to_dict() == sp.to_dict()


@pytest.mark.parametrize("data, field", [
    ({"pipe": {"centerline": [[0, 0, 0], [1, 0, 0]]}}, "'diameter'"),
    ({"diameter": -1, "pipe": {"centerline": [[0, 0, 0], [1, 0, 0]]}}, "'diameter'"),
    ({"diameter": 0.2, "pipe": [[0, 0, 0], [1, 0, 0]]}, "'pipe'"),
    ({"diameter": 0.2, "pipe": {}}, "'pipe.centerline'"),
    ({"diameter": 0.2, "pipe": {"centerline": [[0, 0, 0]]}}, "'pipe.centerline'"),
    ({"diameter": 0.2, "pipe": {"centerline": [[0, 0, 0], [1, 0]]}}, r"pipe.centerline\[1\]"),
    ({"diameter": 0.2, "pipe": {"centerline": [[0, 0, 0], [1, 0, "x"]]}}, r"pipe.centerline\[1\]"),
    ({"diameter": 0.2, "pipe": {"centerline": [[0, 0, 0], [0, 0, 0]]}}, "zero-length"),
    ({"diameter": 0.2, "name": 3, "pipe": {"centerline": [[0, 0, 0], [1, 0, 0]]}}, "'name'"),
])
def test_bad_pipe_files_name_the_file_and_the_field(tmp_path: Path, data: dict, field: str) -> None:
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(data))
    with pytest.raises(SpaceError, match=field) as exc:
        Space.load(p)
    msg = str(exc.value)
    assert msg.startswith(str(p)) and "\n" not in msg


def test_builders_and_turns() -> None:
    c = turns_centerline([0, 0, 0], [("z", 0, 1.0), ("y", -60, 1.0), ("x", 90, 0), ("y", 30, 0.5)])
    assert c.shape == (4, 3)
    e = np.diff(c, axis=0)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    np.testing.assert_allclose(e[1], [0.5, 0, np.sqrt(3) / 2], atol=1e-15)  # pitched up 60 deg
    assert np.degrees(np.arccos(e[1] @ e[2])) == pytest.approx(30)
    assert abs(np.cross(e[0], e[1]) @ e[2]) > 0.1  # the roll took the last bend out of plane
    sp = pipe_from_turns([1, 2, 3], [("z", 0, 1.0), ("z", 45, 1.0)], 0.3, name="t")
    assert isinstance(sp, Pipe) and sp.name == "t" and sp.length() == pytest.approx(2.0)
    assert hintik.pipe is pipe and hintik.Pipe is Pipe
    with pytest.raises(SpaceError, match="zero-length"):
        pipe([[0, 0, 0], [0, 0, 0]], 0.2)
    with pytest.raises(SpaceError, match="axis"):
        turns_centerline([0, 0, 0], [("w", 10, 1.0)])


def test_bundled_pipes_load_by_name_and_are_listed(capsys) -> None:
    names = [n for n in bundled_spaces() if isinstance(Space.load(n), Pipe)]
    assert len(names) >= 6
    out_of_plane = 0
    for n in names:
        sp = Space.load(n)
        assert isinstance(sp, Pipe) and sp.name == n and sp.diameter > 0
        e = np.diff(sp.centerline, axis=0)
        e /= np.linalg.norm(e, axis=1, keepdims=True)
        bends = np.degrees(np.arccos(np.clip((e[:-1] * e[1:]).sum(-1), -1, 1)))
        assert ((bends >= 30 - 1e-9) & (bends <= 90 + 1e-9)).all() or n == "pipe_helix", n
        out_of_plane += bool(np.ptp(sp.centerline[:, 2]) > 1e-9)
    assert out_of_plane >= 4
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert all(n in out for n in names)


def test_run_bench_and_sweeps_take_a_pipe(capsys, tmp_path: Path) -> None:
    """A pipe is a space like any other: ``run`` and ``bench`` simulate it (a planar arm in
    a pipe in its plane here), and without a start pose for the robot they say so in
    one line."""
    mouth = [1.012069469601, 0.484183142358, 0.0]
    pipe([mouth, [2.0, 0.484, 0.0], [3.5, 1.0, 0.0]], 1.0, name="flat").save(
        tmp_path / "flat.json")
    f = str(tmp_path / "flat.json")
    for cmd, steps in (("run", "--max-steps"), ("bench", "--steps")):
        assert main([cmd, "planar3", f, "--theta0=165,-153,-11", steps, "40"]) == 0
        assert main([cmd, "planar3", "pipe_bend30"]) == 2
        err = capsys.readouterr().err.strip()
        assert "--theta0 is needed: space 'pipe_bend30'" in err and len(err.splitlines()) == 1
    assert _Cache(tmp_path).space_file("pipe_up45").kind == "pipe"


# ---------------------------------------------------------------- ray casting
def test_rays_match_a_brute_force_marcher_on_random_pipes() -> None:
    """Random 3-D bends, origins inside and on the arm's side, random directions: 1e-6 m."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for trial in range(40):
        c = random_centerline(rng, int(rng.integers(1, 5)))
        r = float(rng.uniform(0.08, 0.25))
        d = _unit(rng, 12)
        o = inside_points(rng, c, r, 1)[0]
        if trial % 4 == 0:  # before the bulkhead, looking into it
            u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
            o = c[0] - u * rng.uniform(0.01, 0.3) + rng.normal(size=3) * 0.05
            d = d + 2 * u
            d /= np.linalg.norm(d, axis=1, keepdims=True)
        got = _cast(o, d, c, r)
        ref = np.array([march(o, di, c, r, 5.0) for di in d])
        worst = max(worst, float(np.abs(got - ref).max()))
    assert worst < 1e-6


def test_rays_in_a_straight_pipe_by_hand() -> None:
    """Along the axis (the parallel case), across it (the flat slab case), through the
    opening both ways, into the bulkhead, and a padded (masked) segment."""
    c = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    s = 1 / np.sqrt(1 + 0.3**2)
    o = np.array([0.5, 0, 0])
    d = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, -1]])
    np.testing.assert_allclose(_cast(o, d, c, 0.1, 9.0), [0.6, 9.0, 0.1, 0.1], atol=1e-15)
    o = np.array([-0.5, 0, 0])
    d = np.array([[1.0, 0, 0], [s, 0.3 * s, 0], [-1, 0, 0], [0, 1, 0]])
    np.testing.assert_allclose(_cast(o, d, c, 0.1, 9.0), [1.6, 0.5 / s, 9.0, 9.0], atol=1e-15)
    assert _cast(np.array([-0.5, 0.2, 0]), d[:1], c, 0.1, 9.0)[0] == pytest.approx(0.5)
    padded = _t(np.concatenate([c, c[-1:]])[None])  # (1, 3, 3): one zero-length segment
    got = cast_rays_pipe(_t(o[None]), _t(d[None]), padded, torch.tensor([[True, False]]), 0.1, 9.0)
    np.testing.assert_allclose(got[0].numpy(), [1.6, 0.5 / s, 9.0, 9.0], atol=1e-15)
    got = cast_rays_pipe(_t(o[None]), _t(d[None]), padded, None, 0.1, 9.0)  # no mask: the same
    np.testing.assert_allclose(got[0].numpy(), [1.6, 0.5 / s, 9.0, 9.0], atol=1e-15)


def test_rays_in_single_precision() -> None:
    """float32 against float64 on random pipes and origins on both sides: a few um."""
    rng = np.random.default_rng(1)
    pipes = [pipe(random_centerline(rng, int(rng.integers(1, 6))), float(rng.uniform(0.08, 0.25)))
             for _ in range(64)]
    o = np.stack([inside_points(rng, p.centerline, p.radius, 1)[0] for p in pipes])
    o[::2] = [p.mouth - 0.1 * p.axis for p in pipes[::2]]
    d = np.stack([_unit(rng, 32) + 3 * p.axis * (b % 2 == 0) for b, p in enumerate(pipes)])
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    out = []
    for dt in (torch.float64, torch.float32):
        pb = PipeBatch.build(pipes, 64, dtype=dt)
        out.append(cast_rays_pipe(torch.tensor(o, dtype=dt), torch.tensor(d, dtype=dt),
                                  pb.centerline, pb.mask, pb.radius, 5.0).double())
    assert (out[0] - out[1]).abs().max() < 2e-5


def test_batched_rays_equal_one_pipe_at_a_time() -> None:
    """Pipes of different segment counts padded in one batch; arm-side rays that never cross."""
    rng = np.random.default_rng(3)
    pipes = [pipe(random_centerline(rng, k), float(rng.uniform(0.1, 0.2))) for k in (1, 3, 5)]
    pb = PipeBatch.build(pipes, 3)
    assert pb.centerline.shape == (3, 6, 3) and pb.mask.sum(-1).tolist() == [1, 3, 5]
    o = np.stack([inside_points(rng, p.centerline, p.radius, 1)[0] for p in pipes])
    o[0] = pipes[0].mouth - 0.2 * pipes[0].axis
    d = np.stack([_unit(rng, 32) for _ in pipes])
    d[0, 0] = -pipes[0].axis
    got = cast_rays_pipe(_t(o), _t(d), pb.centerline, pb.mask, pb.radius, _t([3.0, 4.0, 5.0]))
    for b, p in enumerate(pipes):
        one = _cast(o[b], d[b], p.centerline, p.radius, [3.0, 4.0, 5.0][b])
        np.testing.assert_array_equal(got[b].numpy(), one)
    assert got[0, 0] == 3.0  # away from the bulkhead: free up to the range


def _annulus(r: float, R: float, n: int = 256):
    import trimesh

    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), 0 * a], 1)
    v = np.concatenate([r * ring, R * ring])
    i = np.arange(n)
    j = (i + 1) % n
    f = np.concatenate([np.stack([i, j, n + i], 1), np.stack([j, n + j, n + i], 1)])
    return trimesh.Trimesh(v, f, process=False)


def _pipe_mesh(c: np.ndarray, r: float):
    """The pipe's walls as triangles: the capsules' union, the mouth's half-ball cut, a bulkhead."""
    trimesh = pytest.importorskip("trimesh")
    from trimesh.geometry import align_vectors

    caps = []
    for a, b in zip(c[:-1], c[1:], strict=True):
        L = float(np.linalg.norm(b - a))
        m = trimesh.creation.capsule(height=L, radius=r, count=[192, 96])
        m.apply_translation([0, 0, L / 2])
        m.apply_transform(align_vectors([0, 0, 1], (b - a) / L))
        m.apply_translation(a)
        caps.append(m)
    solid = caps[0] if len(caps) == 1 else trimesh.boolean.union(caps, engine="manifold")
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    s = (solid.vertices[solid.faces] - c[0]) @ u
    solid.update_faces(~(s < -1e-9).any(1))
    wall = _annulus(r, 50 * r)
    wall.apply_transform(align_vectors([0, 0, 1], u))
    wall.apply_translation(c[0])
    return trimesh.util.concatenate([solid, wall])


#: the mesh's faceting (192 around, 96 along a half-ball): ~r (1 - cos(pi / 96)) ~ 1e-4 m
_FACETS = 4e-4


@pytest.mark.parametrize("moves", [[("z", 0, 1.2)], [("z", 0, 0.8), ("y", 50, 0.9)]],
                         ids=["straight", "bend50"])
def test_rays_match_trimesh_on_a_mesh_of_the_pipe(moves: list) -> None:
    pytest.importorskip("trimesh")
    from trimesh.ray.ray_triangle import RayMeshIntersector

    r = 0.15
    c = turns_centerline([0.3, -0.1, 0.2], moves)
    mesh = _pipe_mesh(c, r)
    rng = np.random.default_rng(5)
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    origins = [inside_points(rng, c, r, 1)[0], c[0] - 0.3 * u + 0.05 * rng.normal(size=3)]
    for o in origins:
        d = _unit(rng, 300)
        loc, ray, _ = RayMeshIntersector(mesh).intersects_location(
            np.repeat(o[None], len(d), 0), d, multiple_hits=False)
        ref = np.full(len(d), np.inf)
        ref[ray] = np.linalg.norm(loc - o, axis=1)
        got = _cast(o, d, c, r, np.inf)
        far = ref > 40 * r  # past the bulkhead mesh's edge (the plane is infinite)
        assert np.array_equal(np.isfinite(got[~far]), np.isfinite(ref[~far]))
        hit = np.isfinite(ref) & ~far
        assert hit.sum() > 100
        # faceting: an inscribed mesh is hit a little early, more so at grazing incidence
        assert np.abs(got[hit] - ref[hit]).max() < _FACETS * max(1.0, float(ref[hit].max()) / r)
        assert np.median(np.abs(got[hit] - ref[hit])) < _FACETS / 4


# ---------------------------------------------------------------- free space and clearance
def test_free_space_matches_the_reference_test() -> None:
    rng = np.random.default_rng(7)
    c = random_centerline(rng, 4)
    x = c.mean(0) + rng.normal(size=(4000, 3)) * 0.6
    got = pipe_free(_t(x[None]), _t(c[None]), None, 0.2)[0].numpy()
    assert np.array_equal(got, free(x, c, 0.2))
    cl = pipe_point_clearance(_t(x[None]), _t(c[None]), None, 0.2)[0].numpy()
    assert np.array_equal(cl > 0, got)


@pytest.mark.parametrize("moves", [[("z", 0, 1.2)], [("z", 0, 0.8), ("y", 50, 0.9)]],
                         ids=["straight", "bend50"])
def test_point_clearance_against_trimesh_closest_points(moves: list) -> None:
    """A lower bound everywhere; exact (to the faceting) in and before a straight pipe."""
    trimesh = pytest.importorskip("trimesh")
    r = 0.15
    c = turns_centerline([0.3, -0.1, 0.2], moves)
    mesh = _pipe_mesh(c, r)
    rng = np.random.default_rng(11)
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    behind = c[0] - u * rng.uniform(0.0, 0.3, size=(200, 1)) + rng.normal(size=(200, 3)) * 0.15
    behind = behind[(behind - c[0]) @ u < -1e-3]  # the arm's side of the bulkhead
    x = np.concatenate([inside_points(rng, c, r, 300), behind])
    _, ref, _ = trimesh.proximity.closest_point(mesh, x)
    got = pipe_point_clearance(_t(x[None]), _t(c[None]), None, r)[0].numpy()
    assert (got > 0).all()
    assert (got <= ref + _FACETS).all()  # a lower bound of the distance to the walls
    if len(c) == 2:  # exact in a straight pipe, on both sides of the bulkhead
        assert np.abs(got - ref).max() < _FACETS


def test_link_clearance_is_a_certified_lower_bound() -> None:
    rng = np.random.default_rng(13)
    c = random_centerline(rng, 3)
    r = 0.2
    pts = np.stack([inside_points(rng, c, r, 4) for _ in range(8)])  # (8, 4, 3): 3 links each
    pts[0, 1] = c[0] - 0.5 * (c[1] - c[0])  # a link through the bulkhead's opening, or its wall
    cl = pipe_clearance(_t(pts), _t(c[None].repeat(8, 0)), None, r).numpy()
    dense = np.linspace(0, 1, 4001)
    x = pts[:, :-1, None] + dense[:, None] * (pts[:, 1:, None] - pts[:, :-1, None])
    fine = pipe_point_clearance(_t(x.reshape(8, -1, 3)), _t(c[None].repeat(8, 0)), None, r)
    true = fine.numpy().min(-1)
    assert (cl <= true + 1e-12).all()
    L = np.linalg.norm(np.diff(pts, axis=1), axis=-1).max()
    assert (true - cl <= L / 32 + 1e-9).all()  # h / 2 plus the sampling gap, at most h
    assert ((cl > 0) <= (true > 0)).all()
    out = pts.copy()
    out[:, -1] = c[-1] + 2 * r * (c[-1] - c[-2]) / np.linalg.norm(c[-1] - c[-2])  # past the end
    assert (pipe_clearance(_t(out), _t(c[None].repeat(8, 0)), None, r) <= 0).all()


# ---------------------------------------------------------------- the fast kernels
def _random_batch(rng: np.random.Generator, B: int, R: int, dt: torch.dtype = T):
    """B random pipes of 1-5 segments (padded), origins inside (and a third on the arm's
    side, looking in), R rays each: random, along and across the first axis exactly,
    and from the mouth itself."""
    pipes = [pipe(random_centerline(rng, int(rng.integers(1, 6))), float(rng.uniform(0.08, 0.25)))
             for _ in range(B)]
    o = np.stack([inside_points(rng, p.centerline, p.radius, 1)[0] for p in pipes])
    o[::3] = [p.mouth - rng.uniform(0.01, 0.3) * p.axis + 0.05 * rng.normal(size=3)
              for p in pipes[::3]]
    o[1] = pipes[1].mouth  # on the bulkhead plane
    for b in range(2, B, 3):  # within 1e-7 m of the wall, beside a random centerline point
        c = pipes[b].centerline
        k = int(rng.integers(1, len(c)))
        u = np.cross(c[k] - c[k - 1], rng.normal(size=3))
        o[b] = c[k] + (pipes[b].radius - 1e-7) * u / np.linalg.norm(u)
    d = rng.normal(size=(B, R, 3))
    d[::2] += 2 * np.stack([p.axis for p in pipes[::2]])[:, None]
    for b, p in enumerate(pipes):
        e = np.diff(p.centerline, axis=0)
        d[b, :2] = [p.axis, -p.axis]  # exactly parallel to the first segment
        for j, ej in enumerate(e[:R - 2]):  # normal to each segment
            d[b, 2 + j] = np.cross(ej, rng.normal(size=3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    pb = PipeBatch.build(pipes, B, dtype=dt)
    return pb, torch.tensor(o, dtype=dt), torch.tensor(d, dtype=dt)


def _close(got: torch.Tensor, ref: torch.Tensor, rel: float) -> None:
    assert torch.equal(torch.isfinite(got), torch.isfinite(ref))
    fin = torch.isfinite(ref)
    err = (got - ref).abs()[fin] / ref.abs()[fin].clamp_min(1.0)
    assert err.max() <= rel, float(err.max())


@pytest.mark.parametrize("block", [None, 64, 2000], ids=["one block", "rays cut", "rows cut"])
def test_fast_rays_equal_the_plain_formulation(monkeypatch, block: int | None) -> None:
    """Random padded batches, both sides of the bulkhead, exactly parallel and normal
    rays, a range cap per row, and a mask with a hole: the frozen kernel's ranges to
    1e-12 (and cut into blocks of rows and of rays: the same)."""
    if block is not None:
        monkeypatch.setattr(pipe_geometry, "_BLOCK", block)
    rng = np.random.default_rng(17)
    pb, o, d = _random_batch(rng, 24, 40)
    mr = torch.tensor(rng.uniform(0.5, 3.0, size=24))
    hole = pb.mask.clone()
    hole[pb.mask.sum(-1) >= 3, 1] = False
    for mask, cap in ((pb.mask, mr), (None, math.inf), (hole, 2.0)):
        ref = pipe_frozen.cast_rays_pipe(o, d, pb.centerline, mask, pb.radius, cap)
        _close(cast_rays_pipe(o, d, pb.centerline, mask, pb.radius, cap), ref, 1e-12)
    assert (ref < 2.0).float().mean() > 0.5  # the rays hit walls, not only the cap


def test_fast_clearance_equals_the_plain_formulation(monkeypatch) -> None:
    """Points and links everywhere around random pipes (inside, in the walls, before the
    bulkhead), certified or not, any sample count: the frozen kernel's values to 1e-12."""
    rng = np.random.default_rng(19)
    pb, _, _ = _random_batch(rng, 16, 3)
    c = pb.centerline.numpy()
    x = torch.tensor(c.mean(1)[:, None] + rng.normal(size=(16, 200, 3)) * 0.5)
    for mask in (pb.mask, None):
        for fn in ("pipe_point_clearance", "pipe_free"):
            ref = getattr(pipe_frozen, fn)(x, pb.centerline, mask, pb.radius)
            got = getattr(pipe_geometry, fn)(x, pb.centerline, mask, pb.radius)
            if fn == "pipe_free":
                assert torch.equal(got, ref) and 0.1 < got.float().mean() < 0.9
            else:
                assert (got - ref).abs().max() < 1e-12
        for samples, certified in ((33, True), (2, False), (7, True)):
            pts = x[:, :9]
            ref = pipe_frozen.pipe_clearance(pts, pb.centerline, mask, pb.radius,
                                             samples=samples, certified=certified)
            for block in (None, 64):
                if block is not None:
                    monkeypatch.setattr(pipe_geometry, "_BLOCK", block)
                got = pipe_clearance(pts, pb.centerline, mask, pb.radius, samples=samples,
                                     certified=certified)
                assert (got - ref).abs().max() < 1e-12
            monkeypatch.undo()


def test_fast_kernels_in_single_precision() -> None:
    """float32 in and out, against the frozen kernel in float32: within its own rounding."""
    rng = np.random.default_rng(23)
    pb, o, d = _random_batch(rng, 12, 30, torch.float32)
    got = cast_rays_pipe(o, d, pb.centerline, pb.mask, pb.radius, 5.0)
    assert got.dtype == torch.float32
    ref = pipe_frozen.cast_rays_pipe(o, d, pb.centerline, pb.mask, pb.radius, 5.0)
    assert (got - ref).abs().max() < 1e-4
    pts = o[:, None] + torch.tensor(rng.normal(size=(12, 8, 3)) * 0.2, dtype=torch.float32)
    got = pipe_clearance(pts, pb.centerline, pb.mask, pb.radius)
    assert got.dtype == torch.float32
    ref = pipe_frozen.pipe_clearance(pts, pb.centerline, pb.mask, pb.radius)
    assert (got - ref).abs().max() < 1e-5


def test_pipe_frames_are_orthonormal_and_kept_frames_change_nothing() -> None:
    rng = np.random.default_rng(29)
    pb, o, d = _random_batch(rng, 6, 20)
    f = pipe_frames(pb.centerline).numpy()  # (B, 3 S, 5)
    S = pb.mask.shape[1]
    w, n1, n2 = f[:, :S, :3], f[:, S:2 * S, :3], f[:, 2 * S:, :3]
    c = pb.centerline.numpy()
    e = c[:, 1:] - c[:, :-1]
    L = np.linalg.norm(e, axis=-1)
    real = L > 0
    np.testing.assert_allclose(w[real], (e / np.where(real, L, 1)[..., None])[real], atol=1e-15)
    np.testing.assert_array_equal(w[~real], np.broadcast_to([1.0, 0, 0], w[~real].shape))
    np.testing.assert_allclose(np.cross(w, n1), n2, atol=1e-15)  # right-handed
    for u, v in ((w, n1), (w, n2), (n1, n2)):
        assert np.abs((u * v).sum(-1)).max() < 1e-15
    for u in (n1, n2):
        np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(f[:, :S, 3], (c[:, :-1] * w).sum(-1), atol=1e-15)
    np.testing.assert_allclose(f[:, :S, 4], L, atol=1e-15)
    kept = torch.as_tensor(f)
    args = (pb.centerline, pb.mask, pb.radius)
    assert torch.equal(cast_rays_pipe(o, d, *args, 5.0, frames=kept),
                       cast_rays_pipe(o, d, *args, 5.0))
    pts = o[:, None] + 0.1 * d[:, :5]
    assert torch.equal(pipe_clearance(pts, *args, frames=kept), pipe_clearance(pts, *args))
    with pytest.raises(ValueError, match=r"pipe_frames\(centerline\)"):
        pipe_clearance(pts, *args, frames=kept[:, :3])


def test_pruned_link_clearance_is_the_full_minimum_to_the_bit(monkeypatch) -> None:
    """Arms reaching from before the bulkhead into random pipes: sampling only the links
    whose lower bound (checked against dense samples of the frozen point clearance) can
    hold the minimum gives exactly the minimum over all links' samples."""
    rng = np.random.default_rng(31)
    pb, _, _ = _random_batch(rng, 40, 3)
    arms = []
    for p in pb.pipes:
        start = p.mouth - 0.3 * p.axis + 0.05 * rng.normal(size=3)
        near = p.mouth + 0.01 * rng.normal(size=(1, 3))
        deep = inside_points(rng, p.centerline, p.radius, 5)
        arms.append(np.concatenate([start[None], near, deep]))
    pts = torch.tensor(np.stack(arms))  # (40, 7, 3): 6 links
    args = (pb.centerline, pb.mask, pb.radius)
    fr = pipe_geometry._frames(pb.centerline, None)
    Pf = pipe_geometry._project(pts, fr)
    bound = pipe_geometry._link_bounds(Pf, fr.length, pb.mask, pb.radius)
    dense = torch.linspace(0, 1, 801, dtype=T)[:, None]
    x = pts[:, :-1, None] + dense * (pts[:, 1:, None] - pts[:, :-1, None])  # (40, 6, 801, 3)
    fine = pipe_frozen.pipe_point_clearance(x.flatten(1, 2), *args).view(40, 6, -1).amin(-1)
    assert (bound <= fine + 1e-12).all()
    for samples, certified in ((33, True), (5, False)):
        out = []
        for at in (10**9, 0):  # never prune, always prune
            monkeypatch.setattr(pipe_geometry, "_PRUNE_AT", at)
            out.append(pipe_clearance(pts, *args, samples=samples, certified=certified))
        assert torch.equal(out[0], out[1])
        ref = pipe_frozen.pipe_clearance(pts, *args, samples=samples, certified=certified)
        assert (out[1] - ref).abs().max() < 1e-12
        assert 0.1 < (ref > 0).float().mean() < 0.9


def test_clearance_gradients_equal_the_plain_formulation(monkeypatch) -> None:
    """The start-pose search differentiates the point clearance: the same gradients as
    the frozen kernel's (finite on the axis and on the centerline, where a distance is
    0), pruned or not; ray casting runs backward too."""
    rng = np.random.default_rng(37)
    pb, o, d = _random_batch(rng, 12, 30)
    c = pb.centerline
    x = o[:, None] + torch.tensor(rng.normal(size=(12, 40, 3)) * 0.2)
    x[:, 0] = c[:, 0] - 0.1 * (c[:, 1] - c[:, 0])  # on the axis, before the bulkhead
    x[:, 1] = 0.5 * (c[:, 0] + c[:, 1])  # on the centerline
    args = (c, pb.mask, pb.radius)

    def grad(fn, pts: torch.Tensor) -> torch.Tensor:
        p = pts.clone().requires_grad_(True)
        fn(p, *args).sum().backward()
        assert p.grad is not None
        return p.grad

    ref = grad(pipe_frozen.pipe_point_clearance, x)
    got = grad(pipe_point_clearance, x)
    assert torch.isfinite(got).all() and (got - ref).abs().max() < 1e-12
    ref = grad(pipe_frozen.pipe_clearance, x[:, :8])
    for at in (10**9, 0):
        monkeypatch.setattr(pipe_geometry, "_PRUNE_AT", at)
        assert (grad(pipe_clearance, x[:, :8]) - ref).abs().max() < 1e-12
    dd = d.clone().requires_grad_(True)
    cast_rays_pipe(o, dd, *args, 5.0).clamp_max(5.0).sum().backward()
    assert dd.grad is not None
