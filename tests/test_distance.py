"""Tests of the map-aware reference controller ``distance`` against independent references.

References written here: densely sampled segment pairs (brute force), a Python loop
over every link-wall pair, central finite differences of a point's position through
the arm's forward kinematics, and the pseudoinverse step of eq. (8).
"""

from __future__ import annotations

import math

import independent
import numpy as np
import pytest
import torch

from hintik.errors import ConfigError
from hintik.robot.arm import Arm
from hintik.robot.controllers import CONTROLLERS, StepInput, make_controller
from hintik.sim.distance import (
    Distance,
    closest_points,
    critical_point,
    point_jacobian,
)
from hintik.sim.geometry import segment_distance

F64 = torch.float64


def brute_segment_distance(p0, p1, q0, q1, k: int = 801) -> float:
    """min |a(s) - b(t)| over a k x k grid of both segments (numpy)."""
    s = np.linspace(0, 1, k)[:, None]
    a = p0 + s * (p1 - p0)
    b = q0 + s * (q1 - q0)
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return float(np.sqrt(d2.min()))


def _segments(rng: np.random.Generator, B: int) -> np.ndarray:
    seg = rng.normal(size=(B, 4, 3))
    seg[0, 1] = seg[0, 0]  # a degenerate (point) segment
    seg[1, 3] = seg[1, 2] + 2 * (seg[1, 1] - seg[1, 0])  # parallel segments
    seg[2, 2:] = seg[2, :2] + np.array([0.3, 0.0, 0.0])  # parallel, overlapping
    seg[3, :, 2] = 0.0  # crossing in a plane likely
    seg[3, 2:] = seg[3, :2][::-1] + np.array([[0.1, 0.4, 0.0], [-0.2, -0.5, 0.0]])
    return seg


def test_closest_points_match_brute_force_and_lie_on_the_segments() -> None:
    rng = np.random.default_rng(0)
    seg = _segments(rng, 24)
    t = torch.as_tensor(seg, dtype=F64)
    d, u, pc, qc = closest_points(t[:, 0], t[:, 1], t[:, 2], t[:, 3])
    for b in range(len(seg)):
        ref = brute_segment_distance(*seg[b])
        # the grid overestimates by at most half a grid step times the segments' lengths
        slack = sum(np.linalg.norm(seg[b, 2 * i + 1] - seg[b, 2 * i]) for i in (0, 1)) / 800
        assert float(d[b]) <= ref + 1e-12
        assert float(d[b]) >= ref - slack - 1e-12
    torch.testing.assert_close(torch.linalg.vector_norm(pc - qc, dim=-1), d)
    assert bool(((u >= 0) & (u <= 1)).all())
    torch.testing.assert_close(pc, t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]))
    # qc on [q0, q1]: collinear with the end points, between them
    q0, q1 = t[:, 2], t[:, 3]
    lq = torch.linalg.vector_norm(q1 - q0, dim=-1)
    along = torch.linalg.vector_norm(qc - q0, dim=-1) + torch.linalg.vector_norm(qc - q1, dim=-1)
    torch.testing.assert_close(along, lq)
    # the project's evaluation computes the same distance by another route
    torch.testing.assert_close(d, segment_distance(t[:, 0], t[:, 1], t[:, 2], t[:, 3]))


def _random_scene(B: int, seed: int):
    g = torch.Generator().manual_seed(seed)
    arm = Arm("planar4")
    theta = (torch.rand(B, 4, generator=g, dtype=F64) - 0.5) * 2 * math.pi
    points = arm.fk(theta)
    W = 6
    walls = torch.zeros(B, W, 2, 3, dtype=F64)
    walls[..., :2] = (torch.rand(B, W, 2, 2, generator=g, dtype=F64) - 0.5) * 8
    mask = torch.rand(B, W, generator=g) > 0.25
    mask[:, 0] = True
    # a masked wall through the base: it must be ignored
    walls[:, -1] = torch.tensor([[-1.0, -1.0, 0.0], [1.0, 1.0, 0.0]], dtype=F64)
    mask[:, -1] = False
    return arm, theta, points, walls, mask


@pytest.mark.parametrize("B", [1, 3, 7])
def test_critical_point_matches_loop_over_pairs(B: int) -> None:
    _, _, points, walls, mask = _random_scene(B, seed=B)
    cp = critical_point(points, walls, mask)
    for b in range(B):
        best, arg = math.inf, None
        for s in range(points.shape[1] - 1):
            for w in range(walls.shape[1]):
                if not bool(mask[b, w]):
                    continue
                p = points[b, s : s + 2].numpy()
                q = walls[b, w].numpy()
                d = brute_segment_distance(p[0], p[1], q[0], q[1], k=401)
                if d < best:
                    best, arg = d, (s, w)
        assert arg is not None
        assert float(cp.distance[b]) == pytest.approx(best, abs=2e-2)
        assert float(cp.distance[b]) <= best + 1e-12
        s = int(cp.segment[b])
        on_link = points[b, s] + cp.u[b] * (points[b, s + 1] - points[b, s])
        torch.testing.assert_close(cp.point[b], on_link)
        assert float(torch.linalg.vector_norm(cp.point[b] - cp.wall_point[b])) == pytest.approx(
            float(cp.distance[b]), abs=1e-12
        )
        if float(cp.distance[b]) > 1e-9:  # crossing: no normal
            torch.testing.assert_close(
                cp.normal[b], (cp.point[b] - cp.wall_point[b]) / cp.distance[b]
            )


def test_critical_point_without_walls_is_infinite() -> None:
    _, _, points, walls, mask = _random_scene(3, seed=0)
    cp = critical_point(points, walls, torch.zeros_like(mask))
    assert bool(torch.isinf(cp.distance).all())


_URDF_ODD = b"""<?xml version="1.0"?>
<robot name="odd">
  <link name="base"/><link name="a"/><link name="mid"/><link name="b"/>
  <link name="c"/><link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0"/><axis xyz="0 0 1"/><limit lower="-7" upper="7"/></joint>
  <joint name="fix" type="fixed"><parent link="a"/><child link="mid"/>
    <origin xyz="0.4 0.1 0"/></joint>
  <joint name="j2" type="revolute"><parent link="mid"/><child link="b"/>
    <origin xyz="0.5 0 0"/><axis xyz="0 0 -1"/><limit lower="-7" upper="7"/></joint>
  <joint name="j3" type="revolute"><parent link="b"/><child link="c"/>
    <origin xyz="0.8 0 0"/><axis xyz="0 0 1"/><limit lower="-7" upper="7"/></joint>
  <joint name="t" type="fixed"><parent link="c"/><child link="tool"/>
    <origin xyz="0.6 0 0"/></joint>
</robot>
"""


@pytest.mark.parametrize("robot", ["planar3", "planar5", "odd"])
def test_point_jacobian_matches_finite_differences(robot: str) -> None:
    arm = Arm(_URDF_ODD) if robot == "odd" else Arm(robot)
    ctrl = Distance.for_arm(arm)
    frames = torch.tensor(ctrl.joint_frames_opt)
    signs = torch.tensor(ctrl.axis_sign_opt, dtype=F64)
    g = torch.Generator().manual_seed(1)
    B, F = 6, arm.n_frames
    theta = (torch.rand(B, arm.dof, generator=g, dtype=F64) - 0.5) * 2 * math.pi
    seg = torch.randint(0, F - 1, (B,), generator=g)
    u = torch.rand(B, generator=g, dtype=F64)
    ar = torch.arange(B)

    def point(th: torch.Tensor) -> torch.Tensor:
        pts = arm.fk(th)
        return pts[ar, seg] + u[:, None] * (pts[ar, seg + 1] - pts[ar, seg])

    Jc = point_jacobian(arm.fk(theta), point(theta), seg, frames, signs)
    h = 1e-6
    fd = torch.zeros(B, 3, arm.dof, dtype=F64)
    for j in range(arm.dof):
        e = torch.zeros(arm.dof, dtype=F64)
        e[j] = h
        fd[:, :, j] = (point(theta + e) - point(theta - e)) / (2 * h)
    torch.testing.assert_close(Jc, fd, atol=1e-8, rtol=1e-7)


def _step(ctrl: Distance, arm: Arm, theta: torch.Tensor, dp: torch.Tensor, walls, mask):
    kin = arm.kinematics(theta)
    B = theta.shape[0]
    ctrl.reset(batch=B, n=arm.dof, m=2, theta0=theta, seed=0, walls=(walls, mask))
    inp = StepInput(
        theta=theta,
        jacobian=kin.jacobian[:, :2],
        dp=dp,
        dtheta_h=None,
        points=kin.points,
        active=torch.ones(B, dtype=torch.bool),
        max_step=math.radians(2.0),
    )
    return ctrl.step(inp), inp


def _far_walls(B: int):
    walls = torch.tensor([[[100.0, -5.0, 0.0], [100.0, 5.0, 0.0]]], dtype=F64)
    return walls.expand(B, 1, 2, 3).clone(), torch.ones(B, 1, dtype=torch.bool)


@pytest.mark.parametrize("mode", ["normal", "full"])
def test_far_from_walls_it_is_pinv(mode: str) -> None:
    arm = Arm("planar4")
    B = 4
    theta = torch.tensor([[2.1, -3.0, 1.8, -1.4]], dtype=F64).expand(B, -1).clone()
    theta = theta + 0.1 * torch.arange(B, dtype=F64)[:, None]
    dp = torch.tensor([[0.004, -0.002]], dtype=F64).expand(B, -1)
    walls, mask = _far_walls(B)
    out, inp = _step(Distance(mode=mode), arm, theta, dp, walls, mask)
    ref = (torch.linalg.pinv(inp.jacobian) @ dp[..., None])[..., 0]
    torch.testing.assert_close(out.dtheta, ref)
    assert out.iters.tolist() == [0] * B
    assert not bool(out.diverged.any())


def _near_wall_scene():
    """planar3 folded, a wall 0.1 m above the middle of link 2, in its normal direction."""
    arm = Arm("planar3")
    theta = torch.tensor([[0.3, -0.6, 0.5], [0.2, -0.4, 0.4], [0.35, -0.7, 0.6]], dtype=F64)
    pts = arm.fk(theta)
    mid = 0.5 * (pts[:, 2] + pts[:, 3])
    v = pts[:, 3] - pts[:, 2]
    nrm = torch.stack([-v[:, 1], v[:, 0], torch.zeros_like(v[:, 0])], -1)
    nrm = nrm / torch.linalg.vector_norm(nrm, dim=-1, keepdim=True)
    c = mid + 0.1 * nrm
    walls = torch.stack([c - 0.2 * v, c + 0.2 * v], 1)[:, None]  # parallel to link 2
    return arm, theta, walls, torch.ones(3, 1, dtype=torch.bool)


@pytest.mark.parametrize("mode", ["normal", "full"])
def test_near_a_wall_the_link_moves_away_and_the_task_is_kept(mode: str) -> None:
    arm, theta, walls, mask = _near_wall_scene()
    dp = torch.zeros(3, 2, dtype=F64)
    out, inp = _step(Distance(mode=mode), arm, theta, dp, walls, mask)
    assert bool((out.dtheta.abs().amax(-1) > 1e-5).all())
    # in the null space of the task: the end-effector does not move (first order)
    torch.testing.assert_close(
        inp.jacobian @ out.dtheta[..., None], dp[..., None], atol=1e-12, rtol=0
    )
    before = critical_point(inp.points, walls, mask).distance
    after = critical_point(arm.fk(theta + out.dtheta), walls, mask).distance
    assert bool((after > before).all())
    assert bool((out.dtheta.abs() <= math.radians(2.0) + 1e-12).all())


def test_velocity_damper_stops_the_approach_below_d_safe() -> None:
    """A task that drives the end-effector straight at a wall 5 mm away: refused."""
    arm = Arm("planar3")
    theta = torch.tensor([[0.4, -0.8, 0.9]], dtype=F64)
    ee = arm.fk(theta)[:, -1]
    wx = float(ee[0, 0]) + 0.005
    walls = torch.tensor([[[[wx, -5.0, 0.0], [wx, 5.0, 0.0]]]], dtype=F64)
    mask = torch.ones(1, 1, dtype=torch.bool)
    dp = torch.tensor([[0.004, 0.0]], dtype=F64)
    ctrl = Distance(d_safe=0.01)
    out, inp = _step(ctrl, arm, theta, dp, walls, mask)
    cp = critical_point(inp.points, walls, mask)
    Jn = (
        cp.normal[:, None, :2]
        @ point_jacobian(inp.points, cp.point, cp.segment, ctrl.joint_frames, ctrl.axis_sign)[:, :2]
    )
    assert float((Jn @ out.dtheta[..., None]).squeeze()) >= -1e-12
    # the task is given up (the loop's tracking guard will stop the episode)
    assert (
        float(torch.linalg.vector_norm(inp.jacobian @ out.dtheta[..., None] - dp[..., None])) > 1e-3
    )


def test_batched_equals_per_episode() -> None:
    arm, theta, walls, mask = _near_wall_scene()
    dp = torch.tensor([[0.003, 0.001], [-0.002, 0.004], [0.0, -0.003]], dtype=F64)
    out, _ = _step(Distance(), arm, theta, dp, walls, mask)
    for b in range(3):
        one, _ = _step(
            Distance(), arm, theta[b : b + 1], dp[b : b + 1], walls[b : b + 1], mask[b : b + 1]
        )
        torch.testing.assert_close(one.dtheta[0], out.dtheta[b])


def test_default_layout_is_checked_against_the_jacobian() -> None:
    arm = Arm(_URDF_ODD)
    theta = torch.tensor([[0.3, 0.5, -0.4]], dtype=F64)
    walls, mask = _far_walls(1)
    with pytest.raises(ConfigError, match="for_arm"):
        _step(Distance(), arm, theta, torch.zeros(1, 2, dtype=F64), walls, mask)
    out, _ = _step(Distance.for_arm(arm), arm, theta, torch.zeros(1, 2, dtype=F64), walls, mask)
    assert bool(torch.isfinite(out.dtheta).all())


def test_registered_map_aware_and_validated() -> None:
    assert CONTROLLERS["distance"] is Distance
    with pytest.raises(ConfigError):
        make_controller("distance", d0=-1)
    with pytest.raises(ConfigError):
        make_controller("distance", mode="sideways")
    # a spatial task needs the arm (its joint axes give the critical point's Jacobian)
    with pytest.raises(ConfigError, match="needs the arm: build it with Distance.for_arm"):
        Distance().reset(batch=1, n=7, m=3, theta0=torch.zeros(1, 7), seed=0, walls=None)
    with pytest.raises(ConfigError, match="needs the walls"):
        Distance.for_arm(Arm("spatial7")).reset(batch=1, n=7, m=3, theta0=torch.zeros(1, 7),
                                                seed=0, walls=None)


def test_in_the_loop_no_collision_and_tracking_kept() -> None:
    from hintik.sim.loop import RunConfig, simulate
    from hintik.sim.scenarios import START_POSES
    from hintik.sim.spaces.tube import Space

    arm = Arm("planar3")
    spaces = [Space.load(n) for n in ("planar3-bend45L", "planar3-bend60R")]
    r = simulate(
        arm,
        spaces,
        np.radians(START_POSES["planar3"]),
        RunConfig(controller="distance", max_steps=200),
    )
    independent.assert_rollout(r)  # every clearance, the contacts and the depths
    for b, ep in enumerate(r.episodes()):
        # judged from the recorded joints by tests/independent.py; the guard's own limit
        # (tracking <= tracking_tol, 1 mm) would stop the run blocked, so it proves nothing
        c = independent.episode_clearance(ep.joints, spaces[b].walls)
        assert c.clear, (b, c)
        assert not ep.metrics.collided
        assert ep.reason != "tracking"
        err = independent.tracking_error(ep.joints, ep.target)[r.tracking[b, : len(ep.theta)]]
        assert np.median(err) <= 1e-4  # measured about 20 um
        assert independent.episode_depth(spaces[b].centerline, ep.joints[:, -1]) > 0.3
