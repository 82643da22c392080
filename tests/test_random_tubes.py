"""Random tubes (hintik.sim.spaces.random_tube): reproducible, valid, with the features they claim,
and a seeded sample of random episodes of the default controller with no contact."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
import torch
from independent import assert_rollout, episode_depth, segment_distance2

from hintik.robot.arm import Arm
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.spaces.random_tube import (
    RandomTubeConfig,
    random_episode,
    random_tube,
    start_pose,
    wall_crossings,
)

N_TUBES = 300


def _seg_dist(p0, p1, q0, q1):
    """2-D distance between segments [p0, p1] and [q0, q1] (plain numpy, brute force)."""
    def pt(x, a, b):
        d = b - a
        t = np.clip(np.dot(x - a, d) / max(np.dot(d, d), 1e-300), 0.0, 1.0)
        return float(np.linalg.norm(x - (a + t * d)))

    u, v, w = p1 - p0, q1 - q0, q0 - p0
    den = u[0] * v[1] - u[1] * v[0]
    if abs(den) > 1e-300:
        t = (w[0] * v[1] - w[1] * v[0]) / den
        s = (w[0] * u[1] - w[1] * u[0]) / den
        if 0 <= t <= 1 and 0 <= s <= 1:
            return 0.0
    return min(pt(p0, q0, q1), pt(p1, q0, q1), pt(q0, p0, p1), pt(q1, p0, p1))


def _arm_clearance(points: np.ndarray, walls: np.ndarray) -> float:
    return min(_seg_dist(points[i, :2], points[i + 1, :2], w[0, :2], w[1, :2])
               for i in range(len(points) - 1) for w in walls)


def _ray(p: np.ndarray, u: np.ndarray, walls: np.ndarray) -> float:
    """Distance along the ray p + t u to the first wall (inf: none)."""
    best = math.inf
    for w in walls:
        q, v = w[0, :2], w[1, :2] - w[0, :2]
        den = u[0] * v[1] - u[1] * v[0]
        if abs(den) < 1e-15:
            continue
        d = q - p
        t = (d[0] * v[1] - d[1] * v[0]) / den
        s = (d[0] * u[1] - d[1] * u[0]) / den
        if t > 0 and 0 <= s <= 1:
            best = min(best, t)
    return best


@pytest.fixture(scope="module")
def tubes():
    return [random_tube(RandomTubeConfig(), s) for s in range(N_TUBES)]


def test_same_seed_same_tube():
    a = random_tube(RandomTubeConfig(), 7)
    b = random_tube(RandomTubeConfig(), np.random.default_rng(7))
    c = random_tube(RandomTubeConfig(), 8)
    assert np.array_equal(a.walls, b.walls) and a.extra == b.extra
    assert a.walls.shape != c.walls.shape or not np.array_equal(a.walls, c.walls)
    arm = Arm("planar3")
    s1, t1 = random_episode(arm, None, 3)
    s2, t2 = random_episode(arm, None, 3)
    assert np.array_equal(s1.walls, s2.walls) and np.array_equal(t1, t2)


def test_walls_well_formed(tubes):
    for sp in tubes:
        L = np.linalg.norm(sp.walls[:, 1] - sp.walls[:, 0], axis=-1)
        assert np.all(L > 1e-9) and np.all(np.isfinite(sp.walls))
        assert wall_crossings(sp.walls) == 0
        # the axis keeps half the tightest diameter from every wall (but at a cap)
        c = sp.centerline
        pts = np.concatenate([c[k] + f * (c[k + 1] - c[k]) for k in range(len(c) - 1)
                              for f in np.linspace(0, 1, 5)[None, :, None]]).reshape(-1, 3)
        if "dead_end" in sp.extra["features"] or "dead_end_after_turn" in sp.extra["features"]:
            pts = pts[np.linalg.norm(pts - c[-1], axis=1) > sp.diameter]
        for p in pts[::3]:
            d = min(_seg_dist(p[:2], p[:2], w[0, :2], w[1, :2]) for w in sp.walls)
            assert d >= sp.diameter / 2 * (1 - 1e-6) - 1e-9


def test_features_present(tubes):
    seen = Counter(f for sp in tubes for f in sp.extra["features"])
    for f in ("bend", "sbend", "sharp", "dead_end", "dead_end_after_turn", "narrowing",
              "widening", "branch_T"):
        assert seen[f] >= 3, (f, seen)
    ys = [random_tube(RandomTubeConfig(p_branch=1.0, p_tee=0.0, p_stretch=0.0), s)
          for s in range(40)]
    assert sum("branch_Y" in sp.extra["features"] for sp in ys) >= 3


def test_dead_end_has_a_cap(tubes):
    capped = [sp for sp in tubes if {"dead_end", "dead_end_after_turn"}
              & set(sp.extra["features"])]
    assert capped
    for sp in capped:
        c = sp.centerline
        u = (c[-1] - c[-2])[:2] / np.linalg.norm((c[-1] - c[-2])[:2])
        p = c[-1, :2] - 0.2 * sp.diameter * u  # inside, just before the end
        assert _ray(p, u, sp.walls) == pytest.approx(0.2 * sp.diameter, abs=1e-9)
    open_ = [sp for sp in tubes if not ({"dead_end", "dead_end_after_turn", "branch_T",
                                         "branch_Y"} & set(sp.extra["features"]))]
    for sp in open_[:50]:
        c = sp.centerline
        u = (c[-1] - c[-2])[:2] / np.linalg.norm((c[-1] - c[-2])[:2])
        assert _ray(c[-2, :2], u, sp.walls) == math.inf


def test_branch_is_open(tubes):
    for sp in [s for s in tubes if "branch_T" in s.extra["features"]][:10]:
        b = np.asarray(sp.extra["branch"])
        u = (b[1] - b[0]) / np.linalg.norm(b[1] - b[0])
        assert _ray(b[0] + 0.01 * u, u, sp.walls) == math.inf  # the way into the branch


def test_covers_ranges(tubes):
    cfg = RandomTubeConfig()
    d = np.array([sp.extra["diameters"][0] for sp in tubes])
    assert d.min() >= cfg.diameter[0] - 1e-12 and d.max() <= cfg.diameter[1] + 1e-12
    assert d.min() < 0.7 and d.max() > 1.3
    turns = []
    for sp in tubes:
        c = sp.centerline
        h = np.degrees(np.arctan2(*np.diff(c, axis=0)[:, 1::-1].T))
        turns += [abs((t + 180) % 360 - 180) for t in np.diff(h) if abs(t) > 1e-6]
    assert min(turns) < 25 and max(turns) > 100 and max(turns) <= cfg.turn[1] + 1e-9


@pytest.mark.parametrize("robot", ["planar3", "planar4", "planar5"])
def test_start_pose_clear(robot):
    arm = Arm(robot)
    starts = Counter()
    for s in range(6):
        sp, th = random_episode(arm, None, s)
        starts[sp.extra["start"]] += 1
        pts = arm.fk(torch.as_tensor(th)[None])[0].numpy()
        assert _arm_clearance(pts, sp.walls) > 0
        c = sp.centerline
        u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
        depth = float(np.dot(pts[-1] - c[0], u))
        assert depth == pytest.approx(sp.extra["start_offset"], abs=1e-6)
    assert set(starts) == {"inside", "outside"}


def test_start_pose_raises_where_none_fits():
    from hintik.errors import PoseError
    arm = Arm("planar3")
    sp = random_tube(RandomTubeConfig(), 0, mouth=(10.0, 0.0))
    with pytest.raises(PoseError):
        start_pose(arm, sp, 0.1, 0, tries=8, iters=20)


def _contacts(robot: str, k: int, episodes: list[int], cfg: RandomTubeConfig | None,
              max_steps: int) -> list[tuple[str, int, list[str], str, float]]:
    """Random episodes ``[k, i]`` of the default controller, one batched rollout, each with
    a contact check of our own: the smallest squared brute-force distance from the
    recorded links to the wall segments."""
    arm = Arm(robot)
    eps = [random_episode(arm, cfg, np.random.default_rng([k, i])) for i in episodes]
    r = simulate(arm, [e[0] for e in eps], np.stack([e[1] for e in eps]),
                 RunConfig(max_steps=max_steps).with_safety(), seeds=episodes)
    out = []
    for b, (sp, _) in enumerate(eps):
        joints = r.joints[b, : int(r.length[b]) + 1, :, :2]
        walls = sp.walls[:, :, :2]
        d2 = segment_distance2(joints[:, :-1, None], joints[:, 1:, None],
                        walls[None, None, :, 0], walls[None, None, :, 1])
        out.append((robot, episodes[b], sp.extra["features"], r.status[b], float(d2.min())))
    return out


#: the seeded sample: 68 random episodes per bundled planar arm, 204 in all
SAMPLE_ARMS = ("planar3", "planar4", "planar5")
SAMPLE_PER_ARM = 68


@pytest.mark.slow  # 1-2 min per arm: CI runs it with the slow tests, the arms in parallel
@pytest.mark.parametrize("robot", SAMPLE_ARMS)
def test_random_episodes_no_contact(robot: str):
    """A seeded sample of random episodes (:data:`SAMPLE_PER_ARM` per bundled planar arm,
    one batched rollout per arm) started just inside or just outside the mouth, with the
    safety settings (``RunConfig.with_safety``): no link touches a wall, by our own
    brute-force check, and no episode is reported ``collided``."""
    assert len(SAMPLE_ARMS) * SAMPLE_PER_ARM >= 200  # issue 12: at least 200 in all
    k = SAMPLE_ARMS.index(robot)
    sample = _contacts(robot, k, list(range(SAMPLE_PER_ARM)), None, 600)
    assert len(sample) == SAMPLE_PER_ARM
    hit = [(r, i, f, status) for r, i, f, status, d2 in sample if d2 <= 0]
    assert hit == []
    assert all(status != "collided" for *_, status, _ in sample)


@pytest.mark.slow
def test_random_episodes_inside_no_contact():
    """Three random episodes started inside the mouth where a link crossed the mouth
    beside it before the start's survey (``sensor.survey``) was kept in the scan memory."""
    sample = _contacts("planar4", 1, [4, 51, 59], None, 400)
    for robot, i, f, status, d2 in sample:  # every contact is reported
        assert (d2 <= 0) == (status == "collided"), (robot, i, f, status, d2)
    assert [row[:3] for row in sample if row[4] <= 0] == []


def test_a_folded_start_goes_in_with_the_backoff():
    """Random episode 192 of planar4 starts outside the mouth with link 3 folded back on
    link 2 (joint 3 at -175 deg, near the singular pose at 180). The entrance's
    self-motion out of it moves the end-effector more than ``tracking_tol`` at a full
    step: without the backoff the episode stops ``tracking`` within a few steps; with it
    (the default) the steps' self-motion is halved where needed and the arm goes in,
    touching nothing (our own brute-force check). Episode 11 runs in the same batch: the
    guard never refuses its steps (it ends ``dead_end``), so the backoff of its neighbour
    leaves it as it was (to the rounding of a batch of another size). The path hint's
    error in joint space (``metric="joint"``), as before its link metric: with the link
    metric (the default) the entrance turns the folded links toward the way in and the arm
    goes in without the backoff too."""
    arm = Arm("planar4")
    eps = [random_episode(arm, None, np.random.default_rng([1, i])) for i in (192, 11)]
    assert abs(abs(math.degrees(eps[0][1][2])) - 180) < 10  # folded
    joint = RunConfig(max_steps=600, hint_options={"metric": "joint"})
    runs = {b: simulate(arm, [e[0] for e in eps], np.stack([e[1] for e in eps]),
                        replace(joint, backoff=b), seeds=[192, 11]) for b in (0, 3)}
    link = simulate(arm, eps[0][0], eps[0][1], RunConfig(max_steps=600, backoff=0),
                    seeds=[192])
    # judged by tests/independent.py (own kinematics, exact wall distances, own depth)
    for r in (link, runs[0], runs[3]):
        assert_rollout(r)
    c = eps[0][0].centerline
    assert episode_depth(c, link.joints[0, :, -1]) > 0.5 and link.status[0] != "collided"
    stuck, went = runs[0].episode(0), runs[3].episode(0)
    assert (stuck.reason, episode_depth(c, stuck.joints[:, -1])) == ("tracking", 0.0)
    assert stuck.metrics.steps < 10
    assert episode_depth(c, went.joints[:, -1]) > 0.5 and went.status != "collided"
    joints = runs[3].joints[0, : int(runs[3].length[0]) + 1, :, :2]
    walls = eps[0][0].walls[:, :, :2]
    d2 = segment_distance2(joints[:, :-1, None], joints[:, 1:, None],
                           walls[None, None, :, 0], walls[None, None, :, 1])
    assert float(d2.min()) > 0
    a, b = runs[0].episode(1), runs[3].episode(1)
    assert (a.status, a.reason, a.metrics.steps) == (b.status, b.reason, b.metrics.steps)
    assert a.reason == "dead_end"
    np.testing.assert_allclose(b.theta, a.theta, rtol=0, atol=1e-9)
