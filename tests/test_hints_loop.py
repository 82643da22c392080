"""Hint generators and the closed loop's behaviour, against independent references."""

from __future__ import annotations

import math

import independent
import numpy as np
import pytest
import torch

from hintik.errors import ConfigError, UnknownNameError
from hintik.robot.arm import Arm
from hintik.robot.hints import (
    HintContext,
    PathHint,
    inside_from_arc,
    link_angles,
    link_metric,
    make_hint,
    place_behind,
    to_joint_hint,
)
from hintik.robot.planner import new_path, project, window
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.scenarios import START_POSES
from hintik.sim.sensor import SensorConfig
from hintik.sim.spaces.tube import Space

T = torch.float64


def polyline_path(points: list[tuple[float, float]], batch: int = 1):
    """A Path through ``points`` (no sensor: built by hand)."""
    pts = np.array([[x, y, 0.0] for x, y in points])
    S = len(pts) - 1
    path = new_path(batch, S + 2, torch.tensor(pts[:1], dtype=T).expand(batch, 3))
    seg = np.diff(pts, axis=0)
    L = np.linalg.norm(seg, axis=1)
    path.vertices[:, : S + 1] = torch.tensor(pts, dtype=T)
    path.dirs[:, :S] = torch.tensor(seg / L[:, None], dtype=T)
    path.lengths[:, :S] = torch.tensor(L, dtype=T)
    from dataclasses import replace

    return replace(path, count=torch.full((batch,), S), seg=torch.full((batch,), S - 1),
                   s=torch.full((batch,), float(L[-1]), dtype=T),
                   travelled=torch.full((batch,), float(L.sum()), dtype=T))


def dense(points: list[tuple[float, float]], back: float = 3.0, k: int = 20001):
    """Dense samples (xy, arc) of the polyline, extended backward by ``back`` [m]."""
    pts = np.array(points, dtype=float)
    d0 = (pts[1] - pts[0]) / np.linalg.norm(pts[1] - pts[0])
    out, arcs, arc0 = [], [], 0.0
    s = np.linspace(-back, 0, k)
    out.append(pts[0] + s[:, None] * d0)
    arcs.append(s)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        L = np.linalg.norm(b - a)
        t = np.linspace(0, L, k)
        out.append(a + t[:, None] * (b - a) / L)
        arcs.append(arc0 + t)
        arc0 += L
    return np.concatenate(out), np.concatenate(arcs)


# ----------------------------------------------------------------- inside / hysteresis
def test_inside_hysteresis_does_not_flicker_at_the_mouth() -> None:
    h = 0.01
    prev = None
    states = []
    # the tip wobbles around the mouth within +-h/2 after entering: r must not change
    for arc in (-0.05, 0.02, 0.004, -0.004, 0.003, -0.006, 0.03):
        prev = inside_from_arc(torch.tensor([[arc]], dtype=T), prev, h)
        states.append(bool(prev[0, 0]))
    assert states == [False, True, True, True, True, True, True]
    # and it leaves only when clearly back out
    prev = inside_from_arc(torch.tensor([[-0.02]], dtype=T), prev, h)
    assert not bool(prev[0, 0])


def test_inside_is_monotone_along_the_chain() -> None:
    # a link is inside only if every later link is (the chain enters tip first)
    arc = torch.tensor([[0.5, -0.2, 0.7], [0.2, 0.3, 0.9]], dtype=T)
    got = inside_from_arc(arc, None, 0.01)
    assert got.tolist() == [[False, False, True], [True, True, True]]


# ----------------------------------------------------------------- place_behind
BEND = [(0.0, 0.0), (0.8, 0.0), (1.3, 0.5), (1.5, 1.4)]
U_TURN = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.5, 1.0)]  # the circle meets it 3 times


@pytest.mark.parametrize(("pts", "length"), [(BEND, 0.4), (BEND, 1.0), (BEND, 1.7),
                                             (U_TURN, 1.2), (U_TURN, 0.7)])
def test_place_behind_matches_brute_force(pts, length: float) -> None:
    path = polyline_path(pts)
    tip = path.target
    q, arc_q = place_behind(path, tip, path.travelled, torch.tensor([length], dtype=T))
    xy, arcs = dense(pts)
    dist = np.linalg.norm(xy - tip[0, :2].numpy(), axis=1)
    # brute force: the points at distance `length` behind the tip; keep the largest arc
    cand = np.nonzero(np.abs(dist - length) < 2e-4)[0]
    best = cand[np.argmax(arcs[cand])]
    assert np.linalg.norm(q[0, :2].numpy() - xy[best]) < 1e-3
    assert abs(arc_q.item() - arcs[best]) < 1e-3
    assert abs(torch.linalg.vector_norm(q - tip).item() - length) < 1e-12


def test_window_projection_equals_full_projection() -> None:
    pts = [(0.0, 0.0)] + [(0.3 * k, 0.05 * k * k) for k in range(1, 12)]
    path = polyline_path(pts)
    rng = np.random.default_rng(0)
    p = torch.tensor(rng.uniform([2.0, 0.5, 0], [3.3, 6.0, 0], size=(1, 20, 3)), dtype=T)
    full = project(path, p)
    win = project(window(path, 6), p)
    near = full.seg >= path.count - 6  # points whose nearest segment is in the window
    assert bool(near.any())
    assert torch.allclose(full.arc[near], win.arc[near], atol=1e-12)
    assert torch.allclose(full.dist[near], win.dist[near], atol=1e-12)


def test_projection_in_row_blocks_equals_one_block(monkeypatch) -> None:
    """At large B the projection runs on cache-sized blocks of rows; against the same
    batch in one block, and against brute force on dense samples of the polyline."""
    import hintik._chunks as chunks

    pts = [(0.0, 0.0)] + [(0.3 * k, 0.05 * k * k) for k in range(1, 8)]
    B = 700
    rng = np.random.default_rng(1)
    # every episode's path shifted differently, so that a row out of place shows
    off = torch.tensor(rng.uniform(-0.3, 0.3, size=(B, 3)) * [1, 1, 0], dtype=T)
    path = polyline_path(pts, batch=B)
    from dataclasses import replace

    path = replace(path, vertices=path.vertices + off[:, None, :])
    p = torch.tensor(rng.uniform([-0.5, -0.5, 0], [2.5, 3.5, 0], size=(B, 27, 3)), dtype=T)
    assert len(chunks.row_blocks(B, 27 * 9 * 8)) > 1  # this batch is cut into blocks
    blocked = project(path, p)
    monkeypatch.setattr(chunks, "BLOCK_BYTES", 1 << 40)
    whole = project(path, p)
    for f in ("seg", "arc", "t", "side", "dist"):
        assert torch.equal(getattr(blocked, f), getattr(whole, f)), f
    xy, arcs = dense(pts)
    # the last segment extends forward too (the end-effector's segment)
    a, b = np.array(pts[-2]), np.array(pts[-1])
    u = (b - a) / np.linalg.norm(b - a)
    s = np.linspace(0.0, 5.0, 20001)
    xy = np.concatenate([xy, b + s[:, None] * u])
    arcs = np.concatenate([arcs, arcs.max() + s])
    q = (p - off[:, None, :])[::97, :, :2].reshape(-1, 2).numpy()
    d_min, arc_min = np.empty(len(q)), np.empty(len(q))
    for i in range(0, len(q), 8):  # a few points at a time: one (P, 180k) array is slow
        d = np.hypot(q[i : i + 8, None, 0] - xy[None, :, 0], q[i : i + 8, None, 1] - xy[None, :, 1])
        d_min[i : i + 8], arc_min[i : i + 8] = d.min(1), arcs[d.argmin(1)]
    np.testing.assert_allclose(blocked.dist[::97].reshape(-1).numpy(), d_min, atol=2e-4)
    np.testing.assert_allclose(blocked.arc[::97].reshape(-1).numpy(), arc_min, atol=2e-3)


# ----------------------------------------------------------------- the path hint
def test_path_hint_places_inside_joints_on_the_path() -> None:
    """theta_h's FK link directions equal the chords of joints placed on the path."""
    arm = Arm("planar3")
    pts = [(1.0, 0.5), (1.6, 0.5), (2.2, 1.1)]
    path = polyline_path(pts)
    th = torch.tensor(np.radians([[60.0, -60.0, 20.0]]), dtype=T)
    joints = arm.fk(th)[:, arm.joint_frames + [arm.n_frames - 1]]
    ctx = HintContext(theta=th, joints=joints, target=path.target, path=path,
                      inside=torch.ones(1, 3, dtype=torch.bool),
                      link_lengths=torch.tensor(arm.link_lengths, dtype=T),
                      axis_sign=torch.ones(3, dtype=T),
                      psi_max=torch.full((1, 3), math.radians(30), dtype=T))
    target = PathHint().link_targets(ctx)
    # independent placement: walk back from p_d on the dense polyline
    xy, arcs = dense(pts)
    tip, tip_arc = path.target[0, :2].numpy(), arcs.max()
    expect = []
    for a in arm.link_lengths[::-1]:
        d = np.linalg.norm(xy - tip, axis=1)
        cand = np.nonzero((np.abs(d - a) < 2e-4) & (arcs < tip_arc))[0]
        k = cand[np.argmax(arcs[cand])]
        v = tip - xy[k]
        expect.append(math.atan2(v[1], v[0]))
        tip, tip_arc = xy[k], arcs[k]
    np.testing.assert_allclose(target[0].numpy(), expect[::-1], atol=2e-3)
    # and the joint-space conversion gives exactly those absolute link angles
    th_h = to_joint_hint(ctx, target, ctx.inside)
    got = link_angles(arm.fk(th_h)[:, arm.joint_frames + [arm.n_frames - 1]])
    np.testing.assert_allclose(got[0].numpy(), target[0].numpy(), atol=1e-12)


@pytest.mark.parametrize("signs", [(1.0, 1.0, 1.0, 1.0), (1.0, -1.0, 1.0, -1.0)])
def test_link_metric_is_the_gradient_of_the_link_angle_error(signs) -> None:
    """``link_metric(dtheta) = -grad_theta 1/2 |a_h - a(theta)|^2`` at theta, the link
    angles ``a`` from a planar chain's forward kinematics (autograd through atan2 of the
    links' directions, not the code's cumulative sum), with ``a_h = a(theta + dtheta)``."""
    s = torch.tensor(signs, dtype=T)
    a_len = torch.tensor([1.0, 0.7, 0.5, 0.3], dtype=T)

    def angles(th: torch.Tensor) -> torch.Tensor:
        phi = torch.cumsum(s * th, -1)
        d = torch.stack([a_len * torch.cos(phi), a_len * torch.sin(phi)], -1)
        return torch.atan2(d[..., 1], d[..., 0])

    gen = torch.Generator().manual_seed(3)
    th = (torch.rand(5, 4, generator=gen, dtype=T) - 0.5) * 2.0
    dth = (torch.rand(5, 4, generator=gen, dtype=T) - 0.5) * 0.2
    target = angles(th + dth).detach()
    x = th.clone().requires_grad_(True)
    (0.5 * ((target - angles(x)) ** 2).sum()).backward()
    assert x.grad is not None
    torch.testing.assert_close(link_metric(dth, s), -x.grad, rtol=0, atol=1e-12)


def test_the_link_metric_turns_a_folded_start_toward_its_hint() -> None:
    """planar3 from the folded start of random episode 71 (its second link turned back
    onto the first), the end-effector held: the path hint sets only the last link (to the
    way in, 28 deg clockwise of where it is) and the others keep their angles. The
    self-motion of the joint-space error ``theta_h - theta`` turns the last link the other
    way (its angle error grows), the link metric's turns it toward its angle."""
    arm = Arm("planar3")
    th = torch.tensor(np.radians([[-99.7, -174.8, -57.5]]), dtype=T)
    kin = arm.kinematics(th)
    J = kin.jacobian[:, :2]
    N = torch.eye(3, dtype=T) - torch.linalg.pinv(J) @ J
    da = torch.tensor([[0.0, 0.0, math.radians(-28.0)]], dtype=T)  # the last link only
    s = torch.ones(3, dtype=T)
    joint_error = da - torch.cat([torch.zeros(1, 1, dtype=T), da[:, :-1]], 1)  # L^-1 da
    for y, sign in ((joint_error, 1.0), (link_metric(joint_error, s), -1.0)):
        step = (N @ y[..., None])[..., 0]
        d_last = step.sum(-1)  # the last link's angle change: a_3 = th_1 + th_2 + th_3
        # d/dt of 1/2 da_3^2 along the step: -da_3 * d_last; > 0 grows, < 0 shrinks
        assert sign * float(-da[0, 2] * d_last[0]) > 0


def test_unknown_hint_lists_choices() -> None:
    with pytest.raises(UnknownNameError) as e:
        make_hint("fuzzy")
    assert "fuzzy-paper" in str(e.value) and "path" in str(e.value)
    with pytest.raises(ConfigError):
        make_hint("path", approach=-1.0)


# ----------------------------------------------------------------- the loop
@pytest.fixture(scope="module")
def planar3_runs():
    arm = Arm("planar3")
    names = ["planar3-bend60L", "planar3-bend45R", "planar3-narrow"]
    spaces = [Space.load(n) for n in names]
    th0 = np.radians(START_POSES["planar3"])
    out = {}
    for ctrl in ("hint-nn", "pinv"):
        out[ctrl] = simulate(arm, spaces, th0, RunConfig(controller=ctrl), batch=3)
    return out


def test_default_controller_tracks_and_stays_clear(planar3_runs) -> None:
    """Judged by tests/independent.py from the recorded joints, not by hintik.sim.metrics.

    The guard stops a run ``blocked`` rather than let the end-effector leave p_d by more
    than ``tracking_tol`` (1 mm) or a joint move more than ``max_joint_step`` (2 deg), so
    those limits say nothing about the controller; the walls are no part of the guard.
    """
    r = planar3_runs["hint-nn"]
    cfg = RunConfig()
    # every recorded clearance within the judge's bounds, every motion certified clear,
    # the depth by the judge's own projection (tests/independent.py: own kinematics)
    independent.assert_rollout(r)
    for b in range(r.batch):
        ep = r.episode(b)
        # no link touches a wall, at the recorded steps or on the way between them
        c = independent.episode_clearance(ep.joints, r.spaces[b].walls)
        assert c.clear, (b, c)
        assert ep.metrics.min_clearance <= c.value + 1e-9  # a lower bound, as documented
        assert not ep.metrics.collided
        # these tubes are longer than the arm's reach: it stops where the arm or its cone
        # ends, not because the controller failed to track or moved too fast
        assert (ep.status, ep.reason) in {("blocked", "reach"), ("blocked", "cone")}
        err = independent.tracking_error(ep.joints, ep.target)[r.tracking[b, : len(ep.theta)]]
        # the guard allows 1 mm; the network is trained to 0.1 mm (tol) per step, and
        # the median stays below that (measured 17-53 um; 0.6 mm only near the reach)
        assert np.median(err) <= 1e-4
        assert err.max() <= cfg.tracking_tol
        assert ep.metrics.tracking_max == pytest.approx(err.max(), abs=1e-12)
        steps = independent.joint_steps(ep.theta)
        assert steps.max() <= cfg.max_joint_step + 1e-12
        assert ep.metrics.max_joint_step == pytest.approx(steps.max(), abs=1e-12)
        assert ep.metrics.depth > 1.0
        # the network really was trained online: few iterations per step after the first
        assert np.median(ep.iters[2:]) <= 5


def test_plain_pseudoinverse_collides_where_the_default_does_not(planar3_runs) -> None:
    r = planar3_runs["pinv"]
    independent.assert_rollout(r)  # each contact within the judge's slack of a wall
    pinv = [r.episode(b) for b in range(3)]
    assert sum(e.metrics.collided for e in pinv) >= 1
    assert all(e.status == "collided" for e in pinv if e.metrics.collided)
    for b, e in enumerate(pinv):
        # the independent evaluation agrees: within its slack of a wall where the loop
        # saw contact, clear where it did not
        c = independent.episode_clearance(e.joints, r.spaces[b].walls)
        assert c.clear == (not e.metrics.collided), (b, c, e.status)


def test_entrance_aligns_the_last_link_holding_the_end_effector() -> None:
    arm = Arm("planar4")
    space = Space.load("space3")
    th0 = np.radians(START_POSES["planar4"])
    r = simulate(arm, space, th0, RunConfig(max_steps=250))
    assert math.degrees(r.psi_e[0]) == pytest.approx(28.0, abs=1.0)  # eq. (4)
    ee = r.joints[0, :, -1]
    # during the entrance the end-effector stays at the mouth
    first_move = int(np.argmax(r.tracking[0]))
    assert first_move > 5
    assert np.abs(ee[:first_move] - ee[0]).max() < 1e-3
    # and at its end the last link points along the first segment
    v = r.joints[0, first_move, -1] - r.joints[0, first_move, -2]
    u = r.path_vertices[0, 1] - r.path_vertices[0, 0]
    ang = math.degrees(math.acos(np.dot(v, u) / np.linalg.norm(v) / np.linalg.norm(u)))
    assert ang < 1.0


def test_the_entrance_ends_after_the_first_step_within_the_tolerance_of_the_hint() -> None:
    """The entrance ends after the first step whose max |theta_h - theta| is below
    ``entrance_tol`` (the recorded hint of step t is row t + 1, the pose before it row t):
    the arms' records, not the loop's flag. (On the bundled starts the link metric's
    error crosses the tolerance at the same step, its error being the last link's.)"""
    arm = Arm("planar4")
    r = simulate(arm, Space.load("space3"), np.radians(START_POSES["planar4"]),
                 RunConfig(max_steps=250))
    ep = r.episode(0)
    t1 = int(np.argmax(r.tracking[0]))
    assert t1 > 5 and not r.tracking[0, :t1].any()
    gap = np.abs(ep.hint[1 : t1 + 1] - ep.theta[:t1]).max(-1)  # step t: row t
    tol = RunConfig().entrance_tol
    assert gap[-1] < tol and (gap[:-1] >= tol).all()


def test_dead_end_stops_blocked_before_the_cap() -> None:
    arm = Arm("planar3")
    r = simulate(arm, Space.load("planar3-deadend"), np.radians(START_POSES["planar3"]),
                 RunConfig())
    ep = r.episode(0)
    assert (ep.status, ep.reason) == ("blocked", "dead_end")
    assert not ep.metrics.collided
    # it stopped short of the cap (1.2 m deep) by about the planner's standoff
    assert 0.8 < ep.metrics.depth < 1.2


# max_steps: enough for at least two cuts (of 3 rows, one cut each time one finishes);
# the cap ends the rest (uncapped, these episodes end after 226-481 steps; hint-nn's at
# 288, 437 and 481)
# (nullspace in the default run; the others, 15-20 s each, with the slow tests)
@pytest.mark.parametrize(("name", "max_steps"), [
    pytest.param("hint-nn", 450, marks=pytest.mark.slow), ("nullspace", 300),
    pytest.param("distance", 400, marks=pytest.mark.slow)])
def test_finished_rows_cut_out_equal_episodes_run_alone(name: str, max_steps: int) -> None:
    """Episodes that finish at different steps are cut out of the batch (the controller's
    and the sensor's state with them), and only the episodes that replan scan; each
    episode still equals the same episode run alone (B = 1)."""
    from hintik.robot.controllers import make_controller

    base = type(make_controller(name))
    kept: list[int] = []

    class Counting(base):  # type: ignore[misc, valid-type]
        def keep(self, index: torch.Tensor) -> None:
            kept.append(int(index.numel()))
            super().keep(index)

    arm = Arm("planar3")
    names = ["planar3-deadend", "planar3-bend60L", "planar3-narrow"]
    spaces = [Space.load(n) for n in names]
    th0 = np.radians(START_POSES["planar3"])
    # range noise: each episode's scans must follow its own seed and scan count
    cfg = RunConfig(controller=name, max_steps=max_steps, sensor=SensorConfig(noise_std=0.003))
    seeds = [3, 1, 4]
    ctrl = Counting()
    if hasattr(ctrl, "use_arm"):
        ctrl.use_arm(arm)
    r = simulate(arm, spaces, th0, cfg, controller=ctrl, seeds=seeds)
    assert len(set(r.length.tolist())) > 1
    assert len(kept) >= 2 and kept == sorted(kept, reverse=True)  # cut out, more than once
    for b, sp in enumerate(spaces):
        alone = simulate(arm, sp, th0, cfg, seeds=[seeds[b]])
        a, e = r.episode(b), alone.episode(0)
        assert (a.status, a.reason) == (e.status, e.reason)
        assert a.theta.shape == e.theta.shape
        assert r.ended[b] == alone.ended[0] == alone.theta.shape[1] - 1
        for key in ("theta", "joints", "target", "clearance", "iters"):
            np.testing.assert_allclose(getattr(a, key), getattr(e, key), rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.hint, e.hint, rtol=0, atol=1e-9, equal_nan=True)
        T = int(r.length[b])
        assert (r.tracking[b, : T + 1] == alone.tracking[0, : T + 1]).all()
        np.testing.assert_allclose(r.psi_ratio[b, : T + 1], alone.psi_ratio[0, : T + 1],
                                   rtol=0, atol=1e-9, equal_nan=True)
        np.testing.assert_allclose(r.path_vertices[b], alone.path_vertices[0], atol=1e-9)
        assert r.travelled[b] == pytest.approx(alone.travelled[0], abs=1e-9)
        # after the step it ended at (T + 1: a blocked step is not applied), an episode's
        # rows repeat that step's row
        e = min(T + 1, r.theta.shape[1] - 1)
        for arr in (r.theta, r.joints, r.iters, r.tracking, r.clearance):
            assert (arr[b, e:] == arr[b, e]).all()


def test_inference_mode_changes_nothing_but_speed() -> None:
    arm = Arm("planar3")
    space = Space.load("planar3-bend45L")
    th0 = np.radians(START_POSES["planar3"])
    cfg = RunConfig(max_steps=40)
    a = simulate(arm, space, th0, cfg)
    b = simulate(arm, space, th0, cfg, inference=False)
    np.testing.assert_array_equal(a.theta, b.theta)
    np.testing.assert_array_equal(a.iters, b.iters)
