"""Random 3-D pipes: seeded, well formed, the features drawn, never near themselves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hintik.errors import ConfigError
from hintik.sim.spaces.random_pipe import RandomPipeConfig, _segment_distance, random_pipe


def _brute_distance(p0, p1, q0, q1, k=400):
    s = np.linspace(0, 1, k)[:, None]
    a = p0 + s * (p1 - p0)
    b = q0 + s * (q1 - q0)
    return float(np.sqrt(((a[:, None] - b[None]) ** 2).sum(-1)).min())


def test_segment_distance_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(50):
        p0, p1, q0, q1 = rng.normal(size=(4, 3))
        exact = _segment_distance(p0, p1, q0, q1)
        assert exact <= _brute_distance(p0, p1, q0, q1) + 1e-12
        assert exact == pytest.approx(_brute_distance(p0, p1, q0, q1), abs=1e-2)
    # parallel segments
    x = np.array([1.0, 0, 0])
    assert _segment_distance(0 * x, x, np.array([0.5, 0.3, 0]), np.array([2, 0.3, 0])) \
        == pytest.approx(0.3)


@pytest.fixture(scope="module")
def pipes():
    return [random_pipe(seed=s) for s in range(300)]


def test_same_seed_same_pipe():
    a, b = random_pipe(seed=7), random_pipe(seed=7)
    assert np.array_equal(a.centerline, b.centerline) and a.diameter == b.diameter
    assert not np.array_equal(random_pipe(seed=8).centerline, a.centerline)


def test_pipes_well_formed(pipes):
    cfg = RandomPipeConfig()
    for p in pipes:
        c = p.centerline
        assert np.allclose(c[0], (0.6, 0.0, 0.6))
        assert cfg.diameter[0] <= p.diameter <= cfg.diameter[1]
        legs = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert (legs > 0).all()
        length = legs.sum()
        if any(f.startswith("dead_end") for f in p.extra["features"]):
            assert cfg.dead_end_depth[0] - 1e-9 <= length <= cfg.dead_end_depth[1] + 1e-9
        else:
            assert length == pytest.approx(cfg.length)
        # the first leg along the mouth's heading (+x), the bulkhead's normal
        assert np.allclose((c[1] - c[0]) / legs[0], (1, 0, 0))
        # never back within one diameter of itself (brute force over sampled segments)
        for i in range(len(c) - 1):
            for j in range(i + 2, len(c) - 1):
                assert _brute_distance(c[i], c[i + 1], c[j], c[j + 1]) >= p.diameter - 1e-9


def test_features_present(pipes):
    seen = {f for p in pipes for f in p.extra["features"]} | {
        "straight" for p in pipes if not p.extra["features"]}
    assert seen == {"bend", "sbend", "dead_end", "dead_end_after_turn", "straight"}


def test_bends_leave_the_plane_and_keep_their_turns(pipes):
    cfg = RandomPipeConfig()
    out_of_plane = 0
    for p in pipes:
        c = p.centerline
        u = np.diff(c, axis=0)
        u /= np.linalg.norm(u, axis=1)[:, None]
        turns = np.degrees(np.arccos(np.clip((u[:-1] * u[1:]).sum(-1), -1, 1)))
        assert ((turns >= cfg.turn[0] - 1e-6) & (turns <= cfg.turn[1] + 1e-6)).all()
        out_of_plane += bool(np.abs(c[:, 1]).max() > 1e-6 and np.abs(c[:, 2] - 0.6).max() > 1e-6)
    assert out_of_plane > len(pipes) // 4


def test_settings_checked():
    with pytest.raises(ConfigError, match="diameter"):
        RandomPipeConfig(diameter=(0.3, 0.1))
    with pytest.raises(ConfigError, match="turn"):
        RandomPipeConfig(turn=(10.0, 170.0))
    with pytest.raises(ConfigError, match="length"):
        RandomPipeConfig(length=math.nan)


def _pipe_contact(points: np.ndarray, p) -> bool:
    """Whether sampled link points ``(T, F, 3)`` leave the pipe's free space: past the
    bulkhead (the plane through the mouth normal to the first leg) a point must lie
    within the radius of the centerline (numpy, no hintik geometry)."""
    c = p.centerline
    n = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    s = np.linspace(0, 1, 9)[:, None, None, None]
    seg = points[:, :-1][None] + s * (points[:, 1:] - points[:, :-1])[None]
    x = seg.reshape(-1, 3)
    past = (x - c[0]) @ n > 0
    d = np.full(len(x), np.inf)
    for a, b in zip(c[:-1], c[1:], strict=True):
        u = b - a
        t = np.clip(((x - a) @ u) / (u @ u), 0, 1)
        d = np.minimum(d, np.linalg.norm(x - (a + t[:, None] * u), axis=1))
    return bool((past & (d >= p.radius)).any())


@pytest.mark.slow  # start poses by L-BFGS: about a minute on two cores
def test_random_pipe_episodes_touch_nothing():
    import hintik
    from hintik.sim.loop import RunConfig, simulate
    from hintik.sim.spaces.random_pipe import random_pipe_episode
    arm = hintik.Arm("spatial7")
    eps = [random_pipe_episode(arm, seed=s) for s in range(3)]
    r = simulate(arm, [e[0] for e in eps], np.stack([e[1] for e in eps]),
                 RunConfig(max_steps=400).with_safety())
    for b, (p, _) in enumerate(eps):
        joints = r.joints[b, : int(r.length[b]) + 1]
        assert not _pipe_contact(joints, p), (b, p.extra, r.status[b])
        assert r.status[b] != "collided"
