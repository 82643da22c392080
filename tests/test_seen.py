"""The scan memory's exact near-set test against brute force, and the start's survey."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hintik.robot.seen import SeenMemory, point_link_d2
from hintik.sim.sensor import ExploringSensor, SensorConfig


def _brute_d2(points: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """(B, P) squared point-to-polyline distances, one segment at a time (numpy)."""
    B, P, _ = points.shape
    out = np.full((B, P), np.inf)
    for j in range(joints.shape[1] - 1):
        a, b = joints[:, j, None], joints[:, j + 1, None]
        d = b - a
        t = np.clip(((points - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
        e = points - (a + t[..., None] * d)
        out = np.minimum(out, (e * e).sum(-1))
    return out


def test_point_link_d2_matches_brute_force():
    g = torch.Generator().manual_seed(0)
    pts = torch.randn(5, 40, 3, generator=g, dtype=torch.float64)
    joints = torch.randn(5, 4, 3, generator=g, dtype=torch.float64)
    joints[0, 2] = joints[0, 1]  # a zero-length link
    ref = _brute_d2(pts.numpy(), joints.numpy())
    assert np.allclose(point_link_d2(pts, joints).numpy(), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("quota", "every"), [(1, 25), (8, 5), (40, 3)])
def test_within_equals_the_full_check_along_random_walks(quota, every):
    """The near-set test answers as testing every point would, step after step, through
    new scans (merged into the near set; two before one test; scans overwriting the
    oldest, near points among them), row cuts, slow drifts (set kept) and jumps (set
    renewed)."""
    rng = np.random.default_rng(quota)
    B, K, H, J, c = 6, 3, 50, 4, 0.05
    mem = SeenMemory.empty(B, K, H, J, survey=torch.as_tensor(rng.normal(0, 1, (B, 30, 3))),
                           survey_hit=torch.as_tensor(rng.random((B, 30)) < 0.8), quota=quota)
    joints = rng.normal(0, 0.6, (B, J, 3))
    rows = np.arange(B)
    answers, merged = [], []
    merge = mem._merge
    mem._merge = lambda idx, *a: (merged.append(len(idx)), merge(idx, *a))  # type: ignore
    for step in range(200):
        if step % every == 0:  # a scan for half the rows, for some of them two
            for idx in (rows[step % 2::2], rows[:1] if step % (3 * every) == 0 else rows[:0]):
                p = rng.normal(0, 1, (len(idx), H, 3))
                p[:, : H // 2] = joints[np.searchsorted(rows, idx), 1:2] + rng.normal(
                    0, 0.1, (len(idx), H // 2, 3))  # half of them near the arm
                h = rng.random((len(idx), H)) < 0.7
                mem.remember(torch.as_tensor(p), torch.as_tensor(h),
                             torch.as_tensor(np.searchsorted(rows, idx)))
        if step == 120:  # two episodes end: their rows are cut
            keep = np.array([0, 2, 3, 5])
            mem.keep(torch.as_tensor(keep))
            rows, joints = rows[keep], joints[keep]
        pts_all, mask_all = mem.points.numpy().copy(), mem.mask.numpy().copy()
        jump = step % 40 == 39
        joints = joints + rng.normal(0, 0.3 if jump else 0.01, joints.shape)
        got = mem.within(torch.as_tensor(joints), c).numpy()
        d2 = np.where(mask_all, _brute_d2(pts_all, joints), np.inf)
        assert np.array_equal(got, d2.min(-1) < c ** 2), step
        answers.append(got)
    answers = np.concatenate(answers)
    assert answers.any() and not answers.all()  # both answers were tested
    assert sum(merged) > 10  # the scans were merged, not only renewed


def test_survey_all_round():
    """A survey all round scans each direction once, and sees the walls behind."""
    cfg = SensorConfig(survey=2 * math.pi)
    gz = cfg.survey_gamma_z
    assert gz.numel() == 360 and math.isclose(float(gz[-1] - gz[0]), 2 * math.pi - cfg.step)
    # a sensor facing +x between two walls that end 0.2 m behind it
    walls = torch.tensor([[[[-0.2, 0.3, 0.0], [3.0, 0.3, 0.0]],
                           [[-0.2, -0.3, 0.0], [3.0, -0.3, 0.0]]]], dtype=torch.float64)
    sens = ExploringSensor(cfg)
    sv = sens.survey(torch.zeros(1, 3, dtype=torch.float64),
                     torch.eye(3, dtype=torch.float64)[None], walls)
    hits = sv.points[sv.hit][:, :2]
    assert float(hits[:, 0].min()) == pytest.approx(-0.2, abs=0.01)  # the mouth's wall ends
    # the forward scan never sees behind
    fw = sens.scan(torch.zeros(1, 3, dtype=torch.float64),
                   torch.eye(3, dtype=torch.float64)[None], walls)
    assert float(fw.points[fw.hit][:, 0].min()) > 0


def test_survey_setting_checked():
    from hintik.errors import ConfigError
    with pytest.raises(ConfigError, match="sensor.survey"):
        SensorConfig(survey=7.0)
    with pytest.raises(ConfigError, match="no survey"):
        ExploringSensor(SensorConfig(survey=None)).survey(torch.zeros(1, 3), torch.eye(3)[None],
                                               torch.zeros(1, 1, 2, 3))


def test_a_point_outside_the_near_set_is_caught_when_the_arm_comes_to_it():
    """Q = 1: the near point on one side, the next 0.25 m away on the other. The arm moves
    0.22 m toward the second: farther than the slack (0.25 - c), so the set is renewed
    and the contact is seen (a slack of 0.25 would have missed it)."""
    c = 0.05
    pts = torch.tensor([[[0.0, 0.2, 0.0], [0.0, -0.25, 0.0]]], dtype=torch.float64)
    mem = SeenMemory.empty(1, 1, 2, 2, quota=1)
    mem.remember(pts, torch.ones(1, 2, dtype=torch.bool), torch.tensor([0]))
    arm = torch.tensor([[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], dtype=torch.float64)
    assert not bool(mem.within(arm, c))
    assert float(mem.slack) == pytest.approx(0.25 - c)
    moved = arm + torch.tensor([0.0, -0.22, 0.0], dtype=torch.float64)
    assert bool(mem.within(moved, c))


def test_within_on_row_blocks_equals_brute_force(monkeypatch):
    """With blocks of 64 rows (a tiny cache size), the renewals and the near test run on
    four blocks of 200 rows and answer as brute force does."""
    import hintik._chunks
    monkeypatch.setattr(hintik._chunks, "BLOCK_BYTES", 1)
    rng = np.random.default_rng(5)
    B, K, H, J, c = 200, 2, 40, 4, 0.3
    mem = SeenMemory.empty(B, K, H, J, quota=4)
    mem.remember(torch.as_tensor(rng.normal(0, 1, (B, H, 3))),
                 torch.as_tensor(rng.random((B, H)) < 0.8), torch.arange(B))
    joints = rng.normal(0, 0.6, (B, J, 3))
    answers = []
    for _ in range(6):
        joints = joints + rng.normal(0, 0.2, joints.shape)
        got = mem.within(torch.as_tensor(joints), c).numpy()
        d2 = np.where(mem.mask.numpy(), _brute_d2(mem.points.numpy(), joints), np.inf)
        assert np.array_equal(got, d2.min(-1) < c ** 2)
        answers.append(got)
    answers = np.concatenate(answers)
    assert answers.any() and not answers.all()


@pytest.mark.parametrize("far", [math.inf, 1e200])
def test_a_pose_at_infinity_leaves_the_memory_seeing(far):
    """A candidate with a joint at inf (or so far that the squared distances overflow)
    gives NaN distances; the near set taken there must not be trusted at the next test:
    back at the arm, the point 1 cm off is seen (it was missed before: the slack was inf)."""
    c = 0.05
    mem = SeenMemory.empty(1, 1, 4, 2, quota=1)
    pts = torch.tensor([[[0.0, 0.01, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]],
                       dtype=torch.float64)
    mem.remember(pts, torch.tensor([[True, True, False, False]]), torch.tensor([0]))
    arm = torch.tensor([[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], dtype=torch.float64)
    assert bool(mem.within(arm, c))
    bad = arm.clone()
    bad[0, 1, 0] = far
    mem.within(bad, c)
    assert bool(mem.within(arm, c))


@pytest.mark.parametrize(("dtype", "off"), [(torch.float64, 0.0), (torch.float64, 1.5),
                                           (torch.float32, 1.5)])
def test_the_slack_keeps_a_rounding_margin(dtype, off):
    """Q = 1: the near point 0.2 m above the arm, the next d below; the arm moves by
    exactly its slack toward it. Without a margin for the rounding of the squared
    distances, about half of such moves end with the point computed just within the
    clearance while the near set is kept (and the contact missed); with it, none."""
    rng = np.random.default_rng(1)
    down = torch.tensor([0.0, -1.0, 0.0], dtype=dtype)
    for _ in range(400):
        d, c = float(rng.uniform(0.21, 0.5)), float(rng.uniform(0.01, 0.1))
        pts = torch.tensor([[[off, 0.2, 0.0], [off, -d, 0.0]]], dtype=dtype)
        mem = SeenMemory.empty(1, 1, 2, 2, quota=1, dtype=dtype)
        mem.remember(pts, torch.ones(1, 2, dtype=torch.bool), torch.tensor([0]))
        arm = torch.tensor([[[off - 1.0, 0.0, 0.0], [off + 1.0, 0.0, 0.0]]], dtype=dtype)
        mem.within(arm, c)
        moved = arm + down * mem.slack
        got = bool(mem.within(moved, c))
        assert got == bool(point_link_d2(pts, moved).amin(-1) < c ** 2), (d, c)


def test_a_merged_scan_keeps_the_old_points_bound():
    """Q = 1: the near point 0.2 m on one side, the next 0.25 m on the other (slack
    0.25 - c). The arm moves 0.1 m toward the second, then a scan of far points is
    merged: the points outside the old set may now be 0.15 m away, so the new slack is
    0.15 - c, not the far points' distance. A further 0.12 m (a contact) is caught."""
    c = 0.05
    near = torch.tensor([[[0.0, 0.2, 0.0], [0.0, -0.25, 0.0]]], dtype=torch.float64)
    far = torch.tensor([[[0.0, 5.0, 0.0], [0.0, 6.0, 0.0]]], dtype=torch.float64)
    hit = torch.ones(1, 2, dtype=torch.bool)
    mem = SeenMemory.empty(1, 2, 2, 2, quota=1)
    mem.remember(near, hit, torch.tensor([0]))
    arm = torch.tensor([[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]], dtype=torch.float64)
    down = torch.tensor([0.0, -1.0, 0.0], dtype=torch.float64)
    assert not bool(mem.within(arm, c))
    mem.remember(far, hit, torch.tensor([0]))
    assert not bool(mem.within(arm + 0.1 * down, c))
    assert float(mem.slack) == pytest.approx(0.25 - c - 0.1)
    assert bool(mem.within(arm + 0.22 * down, c))


def test_the_safety_settings_are_the_defaults_and_come_off_together():
    """Issue 12's measures are the defaults: the corridor at the cone margin, the scan
    memory, the survey all round, the located mouth; ``without_safety`` turns every one
    off and ``with_safety`` back on, keeping a survey the user chose."""
    from hintik.robot.config import RunConfig
    on = RunConfig()
    assert on.sensor.survey == pytest.approx(2 * math.pi)
    assert on.planner.corridor == on.cone_margin and on.scan_memory and on.locate_mouth
    off = on.without_safety()
    assert (off.planner.corridor, off.sensor.survey, off.scan_memory, off.locate_mouth) == (
        None, None, False, False)
    assert off.with_safety() == on
    told = RunConfig(sensor=SensorConfig(survey=math.pi)).without_safety().with_safety()
    assert told.sensor.survey == pytest.approx(2 * math.pi) and told.scan_memory
    told = RunConfig(sensor=SensorConfig(survey=math.pi)).with_safety()
    assert told.sensor.survey == pytest.approx(math.pi)
    assert RunConfig(cone_margin=0.8).with_safety().planner.corridor == 0.8


def test_a_survey_of_another_batch_is_one_clear_error():
    import hintik
    from hintik.errors import ConfigError
    from hintik.robot.config import RunConfig
    arm = hintik.Arm("planar3")
    ik = hintik.OnlineIK(arm, RunConfig().with_safety())
    th = torch.tensor([[0.5, -0.5, 0.2]] * 2, dtype=torch.float64)
    walls = torch.tensor([[[[1.0, 0.4, 0.0], [4.0, 0.4, 0.0]],
                           [[1.0, -0.4, 0.0], [4.0, -0.4, 0.0]]]] * 2, dtype=torch.float64)
    sens = ExploringSensor(ik.config.sensor)
    origin, rot = ik.sensor_pose(th)
    scan = sens.scan(origin, rot, walls)
    survey = sens.survey(origin[:1], rot[:1], walls[:1])
    with pytest.raises(ConfigError, match="survey holds 1 episodes, theta0 2"):
        ik.reset(th, 0.8, scan, survey=survey)


def _tube(mouth_x: float, half: float = 0.3) -> torch.Tensor:
    return torch.tensor([[[[mouth_x, half, 0.0], [4.0, half, 0.0]],
                          [[mouth_x, -half, 0.0], [4.0, -half, 0.0]]]], dtype=torch.float64)


@pytest.mark.parametrize("mouth_x", [0.05, 0.2, 0.45])
def test_mouth_arc_outside_is_where_the_rim_is(mouth_x):
    """From a start outside on the axis, the mouth is where the walls begin (to within
    the ray spacing at that range, 1 deg)."""
    from hintik.robot.online import mouth_arc
    sens = ExploringSensor(SensorConfig(survey=2 * math.pi))
    o, R = torch.zeros(1, 3, dtype=torch.float64), torch.eye(3, dtype=torch.float64)[None]
    walls = _tube(mouth_x)
    scans = [sens.scan(o, R, walls), sens.survey(o, R, walls)]
    m = mouth_arc(scans, o, torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64),
                  torch.tensor([0.6], dtype=torch.float64))
    assert mouth_x <= float(m) <= mouth_x + math.hypot(mouth_x, 0.3) * math.radians(1) * 4


def test_mouth_arc_inside_is_the_start_and_without_walls_zero():
    from hintik.robot.online import mouth_arc
    sens = ExploringSensor(SensorConfig(survey=2 * math.pi))
    o, R = torch.zeros(1, 3, dtype=torch.float64), torch.eye(3, dtype=torch.float64)[None]
    way = torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64)
    d = torch.tensor([0.6], dtype=torch.float64)
    walls = _tube(-0.3)
    m = mouth_arc([sens.scan(o, R, walls), sens.survey(o, R, walls)], o, way, d)
    assert 0 < float(m) < 0.01  # the wall beside the start
    far = _tube(3.0) + torch.tensor([0.0, 5.0, 0.0], dtype=torch.float64)  # nothing ahead
    assert float(mouth_arc([sens.survey(o, R, far)], o, way, d)) == 0.0


@pytest.mark.parametrize(("mouth_x", "expect"), [(-0.3, (False, False)), (0.0, (False, False)),
                                              (0.005, (False, False)), (0.015, (True, True)),
                                              (0.05, (True, True)), (0.2, (True, True))])
def test_open_sides_are_those_with_no_wall_beside_the_start(mouth_x, expect):
    """Inside a tube (walls +-0.3 m from -0.3 m behind the start) and at its mouth (the
    walls begin at the start) the survey's rays across X_e hit a wall beside the start on
    both sides, and 5 mm before it (within (d / 2) tan(2 deg) = 10.5 mm); 1.5, 5 and 20 cm
    before the mouth neither side has one (the first hit, the rim, lies farther ahead).
    One wall only: that side. A wall 1 m behind the start (beyond a diameter) is not
    beside it."""
    from hintik.robot.online import open_sides
    sens = ExploringSensor(SensorConfig(survey=2 * math.pi))
    o, R = torch.zeros(1, 3, dtype=torch.float64), torch.eye(3, dtype=torch.float64)[None]
    d = torch.tensor([0.6], dtype=torch.float64)
    walls = _tube(mouth_x)
    got = open_sides(sens.survey(o, R, walls), o, R[:, :, 0], R[:, :, 1], d, sens.config.step)
    assert tuple(got[0].tolist()) == expect
    left_only = walls[:, :1]  # the wall at y = +0.3
    got = open_sides(sens.survey(o, R, left_only), o, R[:, :, 0], R[:, :, 1], d,
                     sens.config.step)
    assert tuple(got[0].tolist()) == (expect[0], True)
    behind = torch.cat([walls, torch.tensor([[[[-1.0, -0.5, 0.0], [-1.0, 0.5, 0.0]]]],
                                            dtype=torch.float64)], 1)
    got = open_sides(sens.survey(o, R, behind), o, R[:, :, 0], R[:, :, 1], d, sens.config.step)
    assert tuple(got[0].tolist()) == expect


def test_a_start_outside_aims_into_the_tube_not_beside_it():
    """planar5, random episode 1 (0.2 m before the mouth of a capped tube 0.57 m wide):
    the first scan's maximum-range rays pass beside the tube, and the bisector planned the
    first segment 98 deg off X_e, into the open space beside it (``cone`` at step 0, depth
    0). With the start's aim (``PlannerConfig.aim``) the first segment follows X_e and
    the arm goes in to the cap, touching nothing (an evaluation of its own)."""
    import sys
    from dataclasses import replace
    from pathlib import Path

    from hintik.robot.arm import Arm
    from hintik.robot.config import RunConfig
    from hintik.sim.loop import simulate
    from hintik.sim.spaces.random_tube import random_episode
    sys.path.insert(0, str(Path(__file__).parent))
    from independent import episode_clearance  # an evaluation of its own
    arm = Arm("planar5")
    sp, th = random_episode(arm, None, np.random.default_rng([2, 1]))
    cfg = RunConfig(max_steps=400)
    bisector = simulate(arm, sp, th, replace(cfg, planner=replace(cfg.planner, aim=False)),
                        seeds=[1])
    aimed = simulate(arm, sp, th, cfg, seeds=[1])
    assert (bisector.status[0], bisector.reason[0], int(bisector.length[0])) == (
        "blocked", "cone", 0)
    ep = aimed.episode(0)
    assert (ep.status, ep.reason) == ("blocked", "dead_end")
    assert ep.summary()["depth_m"] > 0.9
    # the first segment is centred between the walls: along the tube's axis
    seg = ep.path[1] - ep.path[0]
    axis = sp.centerline[1] - sp.centerline[0]
    cos = float(seg @ axis) / (np.linalg.norm(seg) * np.linalg.norm(axis))
    assert cos > math.cos(math.radians(1.0))
    c = episode_clearance(aimed.joints[0, : int(aimed.length[0]) + 1], sp.walls)
    assert c.clear, c


def test_a_start_outside_goes_in_where_the_cone_at_its_start_stopped_it():
    """planar4, random episode 23 (started 0.22 m before the mouth): with the cone at the
    path's start a middle joint swinging level with it beside the tube stopped the
    entrance (``cone``, depth 0); from the located mouth it goes in, touching nothing."""
    import sys
    from dataclasses import replace
    from pathlib import Path

    from hintik.robot.arm import Arm
    from hintik.robot.config import RunConfig
    from hintik.sim.loop import simulate
    from hintik.sim.spaces.random_tube import random_episode
    sys.path.insert(0, str(Path(__file__).parent))
    from independent import episode_clearance  # an evaluation of its own
    arm = Arm("planar4")
    sp, th = random_episode(arm, None, np.random.default_rng([1, 23]))
    safe = RunConfig(max_steps=700).with_safety()
    at_start = simulate(arm, sp, th, replace(safe, locate_mouth=False), seeds=[23])
    located = simulate(arm, sp, th, safe, seeds=[23])
    assert (at_start.status[0], at_start.reason[0]) == ("blocked", "cone")
    assert located.episode(0).summary()["depth_m"] > 1.0
    c = episode_clearance(located.joints[0, : int(located.length[0]) + 1], sp.walls)
    assert c.clear, c


def test_without_a_survey_the_mouth_stays_at_the_paths_start():
    """``locate_mouth`` without ``sensor.survey`` changes nothing: the forward scan's
    first hits beside an inside start lie ahead of it, not at a mouth."""
    from dataclasses import replace

    from hintik.robot.arm import Arm
    from hintik.robot.config import RunConfig
    from hintik.sim.loop import simulate
    from hintik.sim.spaces.random_tube import random_episode
    arm = Arm("planar4")
    sp, th = random_episode(arm, None, np.random.default_rng([1, 23]))
    base = RunConfig(max_steps=60)
    a = simulate(arm, sp, th, replace(base, locate_mouth=True), seeds=[23])
    b = simulate(arm, sp, th, base, seeds=[23])
    assert a.status == b.status and np.array_equal(a.theta, b.theta)


def test_aim_changes_the_first_segment_of_no_bundled_start():
    """Every bundled start (the suite's, the paper's, the 3-D spaces' suggested poses)
    is inside its space or at its mouth: ``PlannerConfig.aim`` leaves its first segment
    (direction, length, start) and its status as they are, bit for bit, so the suite,
    the paper's scenarios and the 3-D suite run as without it."""
    from dataclasses import replace

    from hintik.robot.arm import Arm
    from hintik.robot.config import RunConfig
    from hintik.robot.online import OnlineIK
    from hintik.sim.scenarios import PAPER_SCENARIOS, suite
    from hintik.sim.spaces.tube import Space, bundled_spaces
    from hintik.sim.world import world_of

    starts: dict[str, list[tuple[object, object]]] = {}
    for sc in [*suite(), *PAPER_SCENARIOS.values()]:
        starts.setdefault(sc.robot, []).append((Space.load(sc.space), sc.theta0_deg))
    for name in bundled_spaces():
        sp = Space.load(name)
        if getattr(sp, "kind", "planar") != "planar":
            for robot, pose in sp.start_poses.items():
                starts.setdefault(robot, []).append((sp, pose))
    on = RunConfig()
    off = replace(on, planner=replace(on.planner, aim=False))
    count = 0
    for robot, items in starts.items():
        arm = Arm(robot)
        for sp, pose in items:
            th = torch.tensor(np.radians([pose]), dtype=torch.float64)
            world = world_of([sp], torch.float64, torch.device("cpu"), planar_arm=arm.is_planar)
            kin = arm.kinematics(th)
            firsts = []
            for cfg in (on, off):
                ik = OnlineIK(arm, cfg)
                sens = ExploringSensor(ik.config.sensor)
                pose_s = ik.sensor_pose(kinematics=kin)
                ik.reset(th, sp.diameter, sens.scan(*pose_s, world), kinematics=kin,
                         survey=sens.survey(*pose_s, world))
                p = ik.state.path
                firsts.append((p.dirs[:, 0], p.lengths[:, 0], p.vertices[:, 0],
                               ik.state.status))
            for a, b in zip(*firsts, strict=True):
                assert torch.equal(a, b), (robot, sp.name)
            count += 1
    assert count >= 60
