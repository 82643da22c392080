"""Round pipes in the closed loop: the 2-D/3-D consistency, the two-axis scan, the sensor
axis, the 3-D planner's centring, and batches of pipes.

References are independent of the code under test: the planar loop on the equivalent
2-D tube, eq. (1) written out per ray, and the pipe's axis known by construction.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import independent
import numpy as np
import pytest
import torch

import hintik
from hintik.errors import ConfigError, SpaceError
from hintik.robot.planner import PlannerConfig, new_path, plan_segment, turn_axes
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.metrics import swept_clearance
from hintik.sim.nearest import pipe_critical_point
from hintik.sim.scenarios import START_POSES
from hintik.sim.sensor import SPATIAL_ELEVATION, ExploringSensor, SensorConfig
from hintik.sim.spaces.pipe import pipe
from hintik.sim.spaces.pipe_geometry import pipe_free, pipe_point_clearance
from hintik.sim.spaces.tube import Space, tube
from hintik.sim.world import PipeWorld, world_of

MOUTH = np.array([1.012069469601, 0.484183142358, 0.0])  # the suite tubes' mouth
START = np.radians(START_POSES["planar3"])


def _straight_pair(d: float, length: float = 5.0) -> tuple:
    """A straight pipe in z = 0 and its 2-D section: the tube's two walls at +-d/2 and
    the bulkhead's two half-lines beside the opening."""
    c = np.stack([MOUTH, MOUTH + [length, 0.0, 0.0]])
    r = d / 2
    t = tube(c, d)
    bulk = np.array([[[MOUTH[0], MOUTH[1] + r, 0], [MOUTH[0], MOUTH[1] + 50, 0]],
                     [[MOUTH[0], MOUTH[1] - r, 0], [MOUTH[0], MOUTH[1] - 50, 0]]])
    flat = Space(name="section", diameter=d, walls=np.concatenate([t.walls, bulk]),
                 centerline=t.centerline)
    return pipe(c, d, name="straight"), flat


@pytest.mark.parametrize("controller", ["hint-nn", "pinv"])
def test_a_planar_arm_in_a_pipe_runs_the_episode_of_its_2d_section(controller: str) -> None:
    """The issue's consistency test: one gamma_y = 0 plane, the pipe's axis in the arm's
    plane; the same episode as in the equivalent 2-D tube, to 1e-9. The clearance is the
    pipe's certified lower bound: at most the exact 2-D one, and within half the sample
    spacing along a link of it."""
    arm = hintik.Arm("planar3")
    p, flat = _straight_pair(1.0)
    cfg = RunConfig(controller=controller, max_steps=700)
    a = simulate(arm, p, START, cfg)
    b = simulate(arm, flat, START, cfg)
    assert a.status == b.status and a.reason == b.reason
    assert a.theta.shape == b.theta.shape and a.theta.shape[1] > 300
    np.testing.assert_allclose(a.theta, b.theta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.joints, b.joints, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.target, b.target, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.length, b.length)
    h = max(arm.link_lengths) / (PipeWorld.samples - 1)
    assert (a.clearance <= b.clearance + 1e-9).all()
    assert (a.clearance >= b.clearance - h / 2 - 1e-9).all()
    assert a.episode(0).summary()["depth_m"] == pytest.approx(
        b.episode(0).summary()["depth_m"], abs=1e-9)


def test_a_batch_of_pipes_runs_each_episode_as_alone() -> None:
    arm = hintik.Arm("planar3")
    rng = np.random.default_rng(3)
    pipes = []
    for k in range(3):
        turn = math.radians(rng.uniform(-40, 40))
        c = [MOUTH, MOUTH + [0.8 + 0.2 * k, 0, 0]]
        c.append(c[-1] + 3.0 * np.array([math.cos(turn), math.sin(turn), 0.0]))
        pipes.append(pipe(np.stack(c), rng.uniform(0.9, 1.1), name=f"p{k}"))
    cfg = RunConfig(controller="hint-pinv", max_steps=400)
    both = simulate(arm, pipes, np.stack([START] * 3), cfg)
    for k, p in enumerate(pipes):
        one = simulate(arm, p, START, cfg)
        ep, alone = both.episode(k), one.episode(0)
        assert ep.status == alone.status and ep.reason == alone.reason
        np.testing.assert_allclose(ep.theta, alone.theta, rtol=0, atol=1e-12)
        np.testing.assert_allclose(ep.clearance, alone.clearance, rtol=0, atol=1e-12)


def test_a_batch_of_planar_spaces_and_pipes_is_refused() -> None:
    p, flat = _straight_pair(1.0)
    with pytest.raises(SpaceError, match="one batch holds spaces of one kind"):
        world_of([p, flat])


def _eq1(gy: float, gz: float) -> np.ndarray:
    """Eq. (1) written out: R_z(gz) R_y(gy) [1, 0, 0]."""
    Rz = np.array([[math.cos(gz), -math.sin(gz), 0], [math.sin(gz), math.cos(gz), 0],
                   [0, 0, 1]])
    Ry = np.array([[math.cos(gy), 0, math.sin(gy)], [0, 1, 0],
                   [-math.sin(gy), 0, math.cos(gy)]])
    return Rz @ Ry @ np.array([1.0, 0.0, 0.0])


@pytest.mark.parametrize("axis", ["x", "y", "z", "-x", "-y", "-z"])
def test_the_sensor_frame_looks_along_its_axis_and_is_a_rotation(axis: str) -> None:
    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = torch.tensor(q * np.sign(np.linalg.det(q)))[None]
    S = SensorConfig(axis=axis).frame(R)[0].numpy()
    sign, name = (-1.0, axis[1]) if axis.startswith("-") else (1.0, axis)
    np.testing.assert_allclose(S[:, 0], sign * R[0, :, "xyz".index(name)].numpy(), atol=1e-15)
    np.testing.assert_allclose(S.T @ S, np.eye(3), atol=1e-14)
    assert np.linalg.det(S) == pytest.approx(1.0, abs=1e-14)


def test_an_unknown_sensor_axis_is_one_clear_error() -> None:
    with pytest.raises(ConfigError, match="sensor.axis must be one of x, y, z, -x, -y, -z"):
        SensorConfig(axis="w")


def test_the_two_axis_scan_follows_eq_1_in_the_sensor_frame() -> None:
    """Every ray of a two-axis scan is eq. (1)'s direction turned by the sensor frame,
    and its range is where that ray leaves a pipe (checked by bisection on the pipe's
    free-space test, independent of the analytic ray caster)."""
    cfg = SensorConfig.two_axis(planes=5, spread=math.radians(80), sweep=math.radians(60),
                                step=math.radians(15), axis="z")
    c = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.7], [0.5, 0.2, 1.3]])
    world = world_of([pipe(c, 0.3)])
    rng = np.random.default_rng(8)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R = torch.tensor(q * np.sign(np.linalg.det(q)))[None]
    o = torch.tensor([[0.02, -0.03, 0.2]], dtype=torch.float64)
    scan = ExploringSensor(cfg).scan(o, cfg.frame(R), world)
    S = cfg.frame(R)[0].numpy()
    cl = torch.tensor(c)[None]
    for i, gy in enumerate(cfg.gamma_y.tolist()):
        for k, gz in enumerate(cfg.gamma_z.tolist()):
            u = S @ _eq1(gy, gz)
            np.testing.assert_allclose(scan.directions[0, i, k].numpy(), u, atol=1e-15)
            t = float(scan.ranges[0, i, k])
            if t >= cfg.max_range:
                continue
            pts = o.numpy()[0] + np.array([t - 1e-6, t + 1e-6])[:, None] * u
            free = pipe_free(torch.tensor(pts)[None], cl, None, 0.15)[0].tolist()
            assert free == [True, False]


def test_a_spatial_arm_gets_the_two_axis_scan_by_default() -> None:
    spatial = hintik.OnlineIK(hintik.Arm("spatial7"), RunConfig(controller="pinv"))
    assert spatial.config.sensor.elevation == SPATIAL_ELEVATION
    assert hintik.OnlineIK(hintik.Arm("planar3")).config.sensor.elevation == (0.0,)
    assert SensorConfig.two_axis(3, math.radians(40)).elevation == pytest.approx(
        (-math.radians(20), 0.0, math.radians(20)))


@pytest.mark.parametrize("seed", range(6))
def test_the_3d_planner_centres_the_segment_in_a_round_pipe(seed: int) -> None:
    """From a point off the axis of a straight pipe, heading along it, the centred
    segment's end lies near the axis in both directions across it; a single scan plane
    can only centre within its plane."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    r = 0.15
    c = np.stack([-0.5 * axis, 3.0 * axis])
    world = world_of([pipe(c, 2 * r)])
    off = np.cross(axis, rng.normal(size=3))
    off *= rng.uniform(0.03, 0.07) / np.linalg.norm(off)
    x_s = axis
    y_s = np.cross([0.0, 0.0, 1.0], x_s)
    y_s /= np.linalg.norm(y_s)
    R = torch.tensor(np.stack([x_s, y_s, np.cross(x_s, y_s)], axis=1))[None]
    o = torch.tensor(off)[None]
    errs = {}
    for planes in (1, 25):
        cfg = SensorConfig.two_axis(planes, math.radians(120))
        sensor = ExploringSensor(cfg)
        scan = sensor.scan(o, R, world)
        head = sensor.heading(scan, R, needed=0.35)
        pcfg = PlannerConfig(segment_length=0.25, lookahead=0.1)
        path, fail, _ = plan_segment(new_path(1, 4, o), pcfg, head, scan, torch.tensor([2 * r]),
                                     torch.ones(1, dtype=torch.bool))
        assert not bool(fail[0])
        end = (path.vertices[0, 0] + path.lengths[0, 0] * path.dirs[0, 0]).numpy()
        across = end - (end @ axis) * axis
        errs[planes] = float(np.linalg.norm(across))
    start = float(np.linalg.norm(off))
    assert errs[25] < 0.25 * start  # centred in both directions
    assert errs[25] < 0.5 * errs[1]  # one plane centres only within itself


def test_the_turn_axes_are_the_planes_of_eq_2_between_3d_segments() -> None:
    """Each turn's axis is normal to both segments, and turning the earlier direction by
    |phi_i| about it gives the later one (Rodrigues' formula)."""
    rng = np.random.default_rng(2)
    B, S = 3, 5
    dirs = rng.normal(size=(B, S, 3))
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    path = new_path(B, S, torch.zeros(B, 3, dtype=torch.float64))
    path = replace(path, dirs=torch.tensor(dirs), count=torch.tensor([5, 3, 1]))
    ax = turn_axes(path).numpy()
    for b, cnt in enumerate([5, 3, 1]):
        assert np.all(ax[b, 0] == 0) and np.all(ax[b, cnt:] == 0)
        for i in range(1, cnt):
            u, v, k = dirs[b, i - 1], dirs[b, i], ax[b, i]
            phi = math.acos(np.clip(u @ v, -1, 1))
            rot = (u * math.cos(phi) + np.cross(k, u) * math.sin(phi)
                   + k * (k @ u) * (1 - math.cos(phi)))
            np.testing.assert_allclose(rot, v, atol=1e-12)
            assert abs(k @ u) < 1e-12 and abs(k @ v) < 1e-12


@pytest.mark.parametrize("robot", ["spatial7", "planar4"])
def test_the_point_jacobian_of_a_point_on_a_link_equals_autograd(robot: str) -> None:
    arm = hintik.Arm(robot)
    rng = np.random.default_rng(4)
    th = torch.tensor(rng.uniform(-1.5, 1.5, size=(3, arm.dof)))
    F = arm.n_frames
    seg = torch.tensor([1, F // 2, F - 2])
    u = torch.tensor([0.3, 0.7, 0.5], dtype=torch.float64)

    def point(t: torch.Tensor) -> torch.Tensor:
        p = arm.fk(t)
        ar = torch.arange(3)
        return (p[ar, seg] + u[:, None] * (p[ar, seg + 1] - p[ar, seg])).sum(0)

    ref = torch.autograd.functional.jacobian(point, th).permute(1, 0, 2)  # (B, 3, n)
    T = arm.transforms(th)
    ar = torch.arange(3)
    pts = T[:, :, :3, 3]
    x = pts[ar, seg] + u[:, None] * (pts[ar, seg + 1] - pts[ar, seg])
    np.testing.assert_allclose(arm.point_jacobian(T, x, seg).numpy(), ref.numpy(), atol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_the_critical_point_in_a_straight_pipe_is_the_nearest_solid_point(seed: int) -> None:
    """In a straight pipe the distance of each sample to the solid is known exactly (the
    point clearance is exact there, on both sides of the bulkhead): the critical point
    is the sample of least clearance, its wall point lies on the solid's boundary at that
    distance, and its normal points from the wall into free space."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    r = 0.12
    c = torch.tensor(np.stack([np.zeros(3), 2.0 * axis]))[None].expand(6, -1, -1)
    # six random 4-frame chains near the mouth, on both sides of the bulkhead
    base = axis * rng.uniform(-0.3, 0.6, size=(6, 1))
    pts = base[:, None, :] + np.cumsum(rng.normal(size=(6, 4, 3)) * 0.03, axis=1)
    pts = torch.tensor(pts)
    radius = torch.full((6,), r, dtype=torch.float64)
    cp = pipe_critical_point(pts, c, None, radius, samples=9)
    s = torch.linspace(0, 1, 9, dtype=torch.float64)
    x = (pts[:, :-1, None] + s[:, None] * (pts[:, 1:, None] - pts[:, :-1, None])).reshape(6, -1, 3)
    ref = pipe_point_clearance(x, c, None, r).abs()
    np.testing.assert_allclose(cp.distance.numpy(), ref.amin(-1).numpy(), atol=1e-12)
    np.testing.assert_allclose(torch.linalg.vector_norm(cp.point - cp.wall_point, dim=-1),
                               cp.distance, atol=1e-12)
    free = pipe_free(torch.stack([cp.wall_point + 1e-6 * cp.normal,
                                  cp.wall_point - 1e-6 * cp.normal], 1), c, None, r)
    inside = pipe_free(cp.point[:, None], c, None, r)[:, 0]
    assert bool((free[inside, 0] & ~free[inside, 1]).all())


@pytest.mark.parametrize("kind", ["pipe", "mesh"])
def test_the_certified_check_between_steps_in_3d(kind: str) -> None:
    """In a pipe and in a mesh duct, random joint-space motions of spatial7 from the
    pipe's start pose: the swept bound is at most the clearance of 200 configurations
    sampled densely along each motion, judged apart from hintik (tests/independent.py),
    and a motion that swings a link through the wall while both its ends are clear is
    found (bound <= 0)."""
    arm = hintik.Arm("spatial7")
    space = Space.load("pipe_bend90" if kind == "pipe" else "mesh_duct")
    th0 = torch.tensor(np.radians(space.start_poses["spatial7"]))
    rng = np.random.default_rng(1)
    a = th0 + torch.tensor(rng.normal(size=(16, 7)) * 0.03)
    b = a + torch.tensor(rng.normal(size=(16, 7)) * 0.3)
    w = world_of([space] * 16)
    radius = torch.tensor(arm.sweep_radius)
    ca, cb = w.clearance(arm.fk(a)), w.clearance(arm.fk(b))
    sw = swept_clearance(arm.fk, a, b, ca, cb, radius, w)
    # the reference, apart from hintik: its own kinematics of 200 configurations along
    # each motion, 101 samples per link, the pipe's definition or trimesh's distance;
    # each sample's value is at least the true minimum, and so at least the bound
    s = np.linspace(0, 1, 200)
    mids = a.numpy()[:, None] + s[None, :, None] * (b - a).numpy()[:, None]
    chain = independent.urdf_chain(Path(arm.source).read_text(), arm.frame_names)
    poses = independent.chain_points(chain, mids.reshape(-1, 7))  # (16 * 200, F, 3)
    # (trimesh's query takes some 4,000 points a second: a mesh gets 5 configurations
    # a motion and 11 samples a link, still upper bounds of the minimum)
    every, per_link = (1, 100) if kind == "pipe" else (40, 10)
    judge = independent.judges_for(space, per_link=per_link)
    some = poses.reshape(16, 200, -1, 3)[:, ::every].reshape(-1, poses.shape[1], 3)
    dense = np.concatenate([judge["clearance_of"](some[k:k + 400])
                            for k in range(0, len(some), 400)]).reshape(16, -1)
    assert bool((sw.lower.numpy() <= dense.min(1).clip(0) + 1e-12).all())
    # through the wall: both ends clear, a sample of the middle in the solid (pipe) or a
    # link through a triangle (trimesh's ray test): the bound finds it
    if kind == "pipe":
        inside = (dense <= 0).any(1)
    else:
        inside = independent.mesh_links_cross(poses, space.vertices, space.faces)
        inside = inside.reshape(16, 200).any(1)
    through = (ca > 0).numpy() & (cb > 0).numpy() & inside
    assert bool(through.any()) and bool((sw.lower.numpy()[through] <= 0).all())
