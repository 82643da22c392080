"""Tests of hintik.sim.spaces.tube: the tube builder against its geometric definition, the
JSON format, its validation, depth along the axis and the padded batch.

References: numpy point-to-segment distances written here, hand-computed depths.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import independent
import numpy as np
import pytest
import torch

from hintik.errors import SpaceError
from hintik.robot.arm import Arm
from hintik.sim.geometry import cast_rays
from hintik.sim.spaces.tube import Space, SpaceBatch, bundled_spaces, tube, turtle_centerline


# ---------------------------------------------------------------- references
def dist_point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(N,)`` distance from points ``(N, 3)`` to the segment ``[a, b]``."""
    e = b - a
    t = np.clip(((p - a) @ e) / (e @ e), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * e), axis=1)


def dist_point_line(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    e = (b - a) / np.linalg.norm(b - a)
    r = p - a
    return np.linalg.norm(r - (r @ e)[:, None] * e, axis=1)


def dist_to_polyline(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.min([dist_point_segment(p, c[k], c[k + 1]) for k in range(len(c) - 1)], axis=0)


def samples(w: np.ndarray, n: int = 201) -> np.ndarray:
    s = np.linspace(0, 1, n)[:, None]
    return w[0] + s * (w[1] - w[0])


CENTERLINES = {
    "straight": turtle_centerline((0.0, 0.0), 0.0, [(0, 3.0)]),
    "bend45L": turtle_centerline((1.0, 0.5), 0.0, [(0, 0.6), (45, 2.5)]),
    "bend75R": turtle_centerline((0.0, 0.0), 10.0, [(0, 0.8), (-75, 2.0)]),
    "sbend": turtle_centerline((0.0, 0.0), 0.0, [(0, 0.7), (30, 1.0), (-60, 1.0), (30, 1.0)]),
}


# ---------------------------------------------------------------- turtle
def test_turtle_centerline_by_hand() -> None:
    c = turtle_centerline((1.0, 2.0), 90.0, [(0, 1.0), (-90, 2.0), (45, math.sqrt(2))])
    np.testing.assert_allclose(c, [[1, 2, 0], [1, 3, 0], [3, 3, 0], [4, 4, 0]], atol=1e-12)


# ---------------------------------------------------------------- tube
@pytest.mark.parametrize("name", sorted(CENTERLINES))
@pytest.mark.parametrize("d", [0.6, 1.0])
def test_tube_walls_at_half_diameter(name: str, d: float) -> None:
    c = CENTERLINES[name]
    sp = tube(c, d)
    r = d / 2
    S = len(c) - 1
    assert sp.diameter == d
    np.testing.assert_array_equal(sp.centerline, c)
    assert sp.walls.shape == (2 * S, 2, 3)
    # every point of every wall is at least d/2 from the axis polyline
    for w in sp.walls:
        assert dist_to_polyline(samples(w), c).min() >= r - 1e-9
    # every wall runs parallel to one axis segment at exactly d/2 (on its whole length),
    # and every axis segment has one such wall on each side
    sides = {k: [] for k in range(S)}
    for w in sp.walls:
        ew = (w[1] - w[0]) / np.linalg.norm(w[1] - w[0])
        matched = []
        for k in range(S):
            ec = (c[k + 1] - c[k]) / np.linalg.norm(c[k + 1] - c[k])
            mid_t = (w.mean(0) - c[k]) @ ec
            if (ew @ ec > 1 - 1e-12 and 0 < mid_t < np.linalg.norm(c[k + 1] - c[k])
                    and np.abs(dist_point_line(samples(w), c[k], c[k + 1]) - r).max() < 1e-9):
                matched.append(k)
                rel = w.mean(0) - c[k]
                sides[k].append(np.sign(ec[0] * rel[1] - ec[1] * rel[0]))
        assert len(matched) == 1, matched
    for k in range(S):
        assert sorted(sides[k]) == [-1.0, 1.0]
    # in the straight parts (projections well inside an axis segment) the distance to the
    # whole polyline is exactly d/2
    for k in range(S):
        a, b = c[k], c[k + 1]
        ec = (b - a) / np.linalg.norm(b - a)
        L = np.linalg.norm(b - a)
        for w in sp.walls:
            pts = samples(w, 401)
            t = (pts - a) @ ec
            near_line = np.abs(dist_point_line(pts, a, b) - r) < 1e-9
            straight = near_line & (t > r * 2.5) & (t < L - r * 2.5)
            if straight.any():
                np.testing.assert_allclose(dist_to_polyline(pts[straight], c), r, rtol=0,
                                           atol=1e-9)


@pytest.mark.parametrize("name", sorted(CENTERLINES))
def test_tube_walls_form_two_open_polylines(name: str) -> None:
    c = CENTERLINES[name]
    sp = tube(c, 1.0)
    ends = [tuple(np.round(p, 9)) for w in sp.walls for p in w]
    # interior vertices are shared by two walls, the four ends by one
    counts = {p: ends.count(p) for p in ends}
    assert sorted(counts.values()).count(1) == 4
    assert all(v in (1, 2) for v in counts.values())
    # the mouth is open: the four free ends are at the first and last axis points
    free = np.array([p for p, v in counts.items() if v == 1])
    d0 = np.linalg.norm(free[:, :2] - c[0, :2], axis=1)
    d1 = np.linalg.norm(free[:, :2] - c[-1, :2], axis=1)
    assert np.sum(np.abs(d0 - 0.5) < 1e-9) == 2 and np.sum(np.abs(d1 - 0.5) < 1e-9) == 2
    # a ray from the first axis point backwards leaves the tube; forward hits nothing short
    # of the far end on a straight tube
    walls = torch.tensor(sp.walls)[None]
    back = -(c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    o = torch.tensor(c[0] + 1e-3 * (c[1] - c[0]))[None]
    got = cast_rays(o, torch.tensor(back)[None, None], walls, None, 50.0)
    assert got.item() == 50.0


@pytest.mark.parametrize("name", sorted(CENTERLINES))
def test_tube_cap_end(name: str) -> None:
    c = CENTERLINES[name]
    d = 0.8
    open_ = tube(c, d)
    capped = tube(c, d, cap_end=True)
    assert len(capped.walls) == len(open_.walls) + 1
    # the one new wall: across the end, through the last axis point, perpendicular, length d
    extra = [w for w in capped.walls
             if not any(np.allclose(w, v, atol=1e-12) for v in open_.walls)]
    assert len(extra) == 1
    w = extra[0]
    np.testing.assert_allclose(w.mean(0), c[-1], atol=1e-12)
    assert abs(np.linalg.norm(w[1] - w[0]) - d) < 1e-12
    ec = c[-1] - c[-2]
    assert abs((w[1] - w[0]) @ ec) < 1e-12
    # a ray along the last segment now stops at the cap
    u = ec / np.linalg.norm(ec)
    o = c[-1] - 0.3 * u
    got = cast_rays(torch.tensor(o)[None], torch.tensor(u)[None, None],
                    torch.tensor(capped.walls)[None], None, 10.0)
    assert abs(got.item() - 0.3) < 1e-12


def test_tube_rejects_bad_input() -> None:
    with pytest.raises(SpaceError, match="diameter"):
        tube([[0, 0], [1, 0]], 0.0)
    with pytest.raises(SpaceError, match="diameter"):
        tube([[0, 0], [1, 0]], float("nan"))
    with pytest.raises(SpaceError, match="centerline"):
        tube([[0, 0]], 1.0)
    with pytest.raises(SpaceError, match="zero-length"):
        tube([[0, 0], [0, 0], [1, 0]], 1.0)
    with pytest.raises(SpaceError, match="turns back"):
        tube([[0, 0], [1, 0], [0, 0.01]], 1.0)


def test_tube_accepts_2d_points() -> None:
    sp = tube([[0.0, 0.0], [2.0, 0.0]], 1.0)
    np.testing.assert_allclose(sp.centerline, [[0, 0, 0], [2, 0, 0]])
    ys = sorted(set(np.round(sp.walls[..., 1].ravel(), 12)))
    assert ys == [-0.5, 0.5]


def test_bundled_tubes_keep_half_diameter() -> None:
    """Every bundled space with an axis keeps its walls d/2 or more from it."""
    names = [n for n in bundled_spaces() if "-" in n]
    assert len(names) >= 30
    for name in names:
        sp = Space.load(name)
        assert sp.name == name
        if sp.centerline is None:
            continue
        end = sp.centerline[-1]
        for w in sp.walls:
            if dist_point_segment(end[None], w[0], w[1])[0] < 1e-9:
                continue  # a dead end's cap crosses the axis's last point
            assert dist_to_polyline(samples(w, 51), sp.centerline).min() >= sp.diameter / 2 - 1e-9


# ---------------------------------------------------------------- JSON
def test_json_round_trip(tmp_path: Path) -> None:
    c = CENTERLINES["bend45L"]
    sp = tube(c, 0.9, cap_end=True, name="rt", extra={"note": "hello", "level": [1, 2]})
    p = sp.save(tmp_path / "rt.json")
    back = Space.load(p)
    assert back.name == "rt"
    assert back.diameter == 0.9
    np.testing.assert_allclose(back.walls, sp.walls, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.centerline, sp.centerline, rtol=0, atol=1e-12)
    assert back.extra == {"note": "hello", "level": [1, 2]}
    # the file is plain JSON with 2-D points
    raw = json.loads(p.read_text())
    assert raw["note"] == "hello"
    assert len(raw["walls"][0][0]) == 2


def test_json_round_trip_3d_points(tmp_path: Path) -> None:
    data = {"name": "raised", "diameter": 1.5, "walls": [[[0, 0, 0.25], [1, 0, 0.25]]]}
    sp = Space.from_dict(data)
    np.testing.assert_array_equal(sp.walls, [[[0, 0, 0.25], [1, 0, 0.25]]])
    back = Space.load(sp.save(tmp_path / "raised.json"))
    np.testing.assert_array_equal(back.walls, sp.walls)
    assert back.centerline is None


def test_name_defaults_to_file_stem(tmp_path: Path) -> None:
    p = tmp_path / "stemmed.json"
    p.write_text(json.dumps({"diameter": 1, "walls": [[[0, 0], [1, 0]]]}))
    assert Space.load(p).name == "stemmed"


# bad space files: the table of tests/cases.py, run by test_errors.py and test_cli.py


# ---------------------------------------------------------------- depth
def test_depth_along_straight_tube() -> None:
    x0, y0 = 1.25, -0.4
    sp = tube(turtle_centerline((x0, y0), 0.0, [(0, 3.0)]), 1.0)
    xs = np.array([x0 - 0.7, x0 - 0.01, x0, x0 + 0.3, x0 + 2.9])
    ys = np.array([y0, y0 + 0.2, y0 - 0.3, y0 + 0.45, y0])
    pts = np.stack([xs, ys, np.zeros_like(xs)], 1)
    np.testing.assert_allclose(sp.depth_along(pts), xs - x0, rtol=0, atol=1e-12)
    assert sp.depth_along(pts[:2]).max() < 0  # before the mouth
    # batched shape (..., 3) -> (...)
    assert sp.depth_along(pts.reshape(5, 1, 3)).shape == (5, 1)


def test_depth_along_bend_by_hand() -> None:
    # axis (0,0) -> (1,0) -> (1,2): a point beside the second leg at height 0.5 is 1.5 deep
    sp = tube([[0, 0], [1, 0], [1, 2]], 0.5)
    pts = np.array([[1.1, 0.5, 0.0], [0.95, 1.7, 0.0], [0.5, -0.1, 0.0], [1.0, 2.5, 0.0]])
    np.testing.assert_allclose(sp.depth_along(pts), [1.5, 2.7, 0.5, 3.5], atol=1e-12)


def test_depth_along_needs_centerline() -> None:
    sp = Space.from_dict({"name": "nc", "diameter": 1, "walls": [[[0, 0], [1, 0]]]})
    with pytest.raises(SpaceError, match="centerline"):
        sp.depth_along(np.zeros((1, 3)))


# ---------------------------------------------------------------- batch
def test_space_batch_pads_with_mask() -> None:
    spaces = [tube(CENTERLINES["straight"], 1.0), tube(CENTERLINES["sbend"], 0.7, cap_end=True),
              tube(CENTERLINES["bend45L"], 0.9)]
    counts = [len(s.walls) for s in spaces]
    sb = SpaceBatch.build(spaces, 3)
    W = max(counts)
    assert sb.walls.shape == (3, W, 2, 3) and sb.walls.dtype == torch.float64
    assert sb.mask.shape == (3, W) and sb.mask.dtype == torch.bool
    np.testing.assert_array_equal(sb.mask.sum(1).numpy(), counts)
    np.testing.assert_allclose(sb.diameter.numpy(), [1.0, 0.7, 0.9])
    for b, s in enumerate(spaces):
        np.testing.assert_array_equal(sb.walls[b, : counts[b]].numpy(), s.walls)
        assert not sb.mask[b, counts[b]:].any()
        assert sb.spaces[b] is s
    # the masked batch sees what each space alone sees
    rng = np.random.default_rng(0)
    o = torch.tensor(np.concatenate([rng.uniform(0.2, 0.6, (3, 1)), np.zeros((3, 2))], 1))
    ang = torch.tensor(rng.uniform(-math.pi, math.pi, (3, 32)))
    d = torch.stack([torch.cos(ang), torch.sin(ang), torch.zeros_like(ang)], -1)
    got = cast_rays(o, d, sb.walls, sb.mask, 4.0)
    for b, s in enumerate(spaces):
        alone = cast_rays(o[b:b + 1], d[b:b + 1], torch.tensor(s.walls)[None], None, 4.0)
        torch.testing.assert_close(got[b:b + 1], alone, rtol=0, atol=0)


def test_space_batch_shared_and_errors() -> None:
    s = tube(CENTERLINES["straight"], 1.0)
    sb = SpaceBatch.build(s, 4, dtype=torch.float32)
    assert sb.walls.shape == (4, len(s.walls), 2, 3) and sb.walls.dtype == torch.float32
    assert sb.mask.all()
    with pytest.raises(SpaceError, match="2 spaces"):
        SpaceBatch.build([s, s], 3)


# ---------------------------------------------------------------- start poses
def test_start_poses_round_trip_and_unknown_robots(tmp_path: Path) -> None:
    sp = tube([[0.0, 0.0], [2.0, 0.0]], 1.0, name="t",
              start_poses={"planar3": [10, -20, 30], "my-arm": [1.5]})
    assert sp.start_poses == {"planar3": (10.0, -20.0, 30.0), "my-arm": (1.5,)}
    back = Space.load(sp.save(tmp_path / "t.json"))
    assert back.start_poses == sp.start_poses and "start_poses" not in back.extra
    assert Space.from_dict({"diameter": 1.0, "walls": sp.to_dict()["walls"]}).start_poses == {}


def test_every_suggested_start_pose_is_free_and_within_limits() -> None:
    """Each bundled space suggests a pose for its robot; the arm starts inside, off the walls."""
    arms: dict[str, Arm] = {}
    for name in bundled_spaces():
        sp = Space.load(name)
        if not isinstance(sp, Space):  # 3-D spaces: round pipes' poses are checked in
            continue  # test_snake.py, the mesh duct's in test_mesh.py
        assert isinstance(sp, Space) and sp.start_poses, name
        for robot, pose in sp.start_poses.items():
            arm = arms.setdefault(robot, Arm(robot))
            th = torch.tensor(np.radians(pose), dtype=torch.float64)
            lo, hi = arm.limits()
            assert bool(((th >= lo) & (th <= hi)).all()), (name, robot)
            joints = arm.fk(th[None])[0].numpy()
            c = independent.pose_clearance(joints[None], sp.walls)[0]
            assert c > 0.05 + independent.sample_slack(joints[None]), (name, robot, c)
