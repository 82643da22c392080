"""A user's limits (``hintik.Limit``): added to the guard by ``simulate(..., limits=)`` and
``OnlineIK(..., limits=)``, an episode they stop ends ``blocked`` with their reason; the
motion is judged here by a segment-box test written apart from the limit (slabs)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import hintik
from hintik.errors import ConfigError
from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig
from hintik.robot.guard import Limit
from hintik.robot.online import OnlineIK
from hintik.sim.loop import simulate
from hintik.sim.spaces.tube import Space

START = np.radians([165.0, -153.0, -11.0])


class KeepOut(Limit):
    """No link enters the box lo..hi (points along every link, as the README's)."""

    reason = "keep_out"

    def __init__(self, lo, hi):
        self.lo, self.hi = torch.tensor(lo), torch.tensor(hi)

    def violated(self, c):
        a, b = c.joints[:, :-1, None], c.joints[:, 1:, None]
        s = torch.linspace(0, 1, 33, dtype=a.dtype, device=a.device)[:, None]
        p = a + s * (b - a)
        lo, hi = self.lo.to(p), self.hi.to(p)
        return ((p >= lo) & (p <= hi)).all(-1).flatten(1).any(-1)


def segment_meets_box(a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether the segment a-b meets the closed box lo..hi (the slab method)."""
    t0, t1 = 0.0, 1.0
    d = b - a
    for k in range(3):
        if abs(d[k]) < 1e-15:
            if not lo[k] <= a[k] <= hi[k]:
                return False
            continue
        u, v = sorted(((lo[k] - a[k]) / d[k], (hi[k] - a[k]) / d[k]))
        t0, t1 = max(t0, u), min(t1, v)
        if t0 > t1:
            return False
    return True


def first_entry(joints: np.ndarray, length: int, lo, hi) -> int | None:
    """The first recorded pose (0..length) with a link meeting the box, or None."""
    for t in range(length + 1):
        p = joints[t]
        if any(segment_meets_box(p[j], p[j + 1], np.asarray(lo), np.asarray(hi))
               for j in range(len(p) - 1)):
            return t
    return None


def test_slab_test_agrees_with_dense_sampling():
    rng = np.random.default_rng(3)
    lo, hi = np.array([-0.1, -0.2, -0.05]), np.array([0.2, 0.1, 0.3])
    for _ in range(300):
        a, b = rng.uniform(-0.5, 0.5, 3), rng.uniform(-0.5, 0.5, 3)
        s = np.linspace(0, 1, 20001)[:, None]
        pts = a + s * (b - a)
        sampled = bool(((pts >= lo) & (pts <= hi)).all(-1).any())
        exact = segment_meets_box(a, b, lo, hi)
        assert exact or not sampled  # sampling finds a subset of the true meets
        if exact and not sampled:  # only a graze thinner than the sampling step
            assert min(np.abs(pts - np.clip(pts, lo, hi)).max(-1)) < 1e-4


@pytest.fixture(scope="module")
def box_on_the_way():
    """A run without the limit, and a box around where its end-effector is after 150
    steps (the arm, the space, the settings, the run, the box's corners)."""
    arm, space = Arm("planar3"), Space.load("planar3-bend45L")
    cfg = RunConfig(max_steps=200)
    free = simulate(arm, space, START, cfg)
    c = free.joints[0, 150, -1]
    lo, hi = (c - [0.02, 0.02, 0.05]).tolist(), (c + [0.02, 0.02, 0.05]).tolist()
    return arm, space, cfg, free, lo, hi


def test_a_users_limit_stops_the_episode_with_its_own_reason(box_on_the_way):
    arm, space, cfg, free, lo, hi = box_on_the_way
    entered = first_entry(free.joints[0], int(free.length[0]), lo, hi)
    assert entered is not None and entered <= 150  # without the limit the arm goes in
    kept = simulate(arm, space, START, cfg, limits=[KeepOut(lo, hi)])
    assert (kept.status[0], kept.reason[0]) == ("blocked", "keep_out")
    assert first_entry(kept.joints[0], int(kept.length[0]), lo, hi) is None
    # it ran as without the limit until its steps came near the box
    T = min(int(kept.length[0]), entered) - 5
    np.testing.assert_array_equal(kept.theta[0, :T], free.theta[0, :T])


def test_a_limit_applies_in_a_batch_and_without_the_guard(box_on_the_way):
    arm, space, cfg, free, lo, hi = box_on_the_way
    far = (np.array(lo) + 5.0).tolist(), (np.array(hi) + 5.0).tolist()  # nowhere near
    both = simulate(arm, [space, space], np.stack([START, START]), cfg,
                    limits=[KeepOut(lo, hi)])
    assert both.reason == ["keep_out", "keep_out"]
    unguarded = simulate(arm, space, START, RunConfig(max_steps=200, guard=False),
                         limits=[KeepOut(lo, hi)])
    assert (unguarded.status[0], unguarded.reason[0]) == ("blocked", "keep_out")
    none = simulate(arm, space, START, cfg, limits=[KeepOut(*far)])
    np.testing.assert_array_equal(none.theta, free.theta)
    assert none.status == free.status and none.reason == free.reason


def test_online_ik_takes_limits_and_refuses_unusable_ones():
    arm = Arm("planar3")
    ik = OnlineIK(arm, RunConfig(), limits=[KeepOut([0, 0, 0], [1, 1, 1])])
    assert [type(x).__name__ for x in ik.limits] == ["KeepOut"]
    with pytest.raises(ConfigError, match=r"limits\[0\] must be an instance"):
        OnlineIK(arm, limits=[lambda c: c.theta[:, 0] > 0])
    with pytest.raises(ConfigError, match="list of hintik.Limit"):
        OnlineIK(arm, limits=KeepOut([0, 0, 0], [1, 1, 1]))

    class Unnamed(KeepOut):
        reason = "keep out!"

    class Status(KeepOut):
        reason = "collided"

    for cls in (Unnamed, Status):
        with pytest.raises(ConfigError, match="reason must be a name"):
            OnlineIK(arm, limits=[cls([0, 0, 0], [1, 1, 1])])


def test_a_limit_answering_the_wrong_shape_is_one_clear_error():
    class Scalar(Limit):
        reason = "scalar"

        def violated(self, c):
            return (c.theta > 9).any()  # () instead of (B,)

    space = Space.load("planar3-bend45L")
    with pytest.raises(ConfigError, match=r"Scalar \('scalar'\): violated\(\) must return "
                                          r"a \(1,\) bool tensor, got a torch.bool tensor of "
                                          r"shape \(\)"):
        simulate(Arm("planar3"), space, START, RunConfig(max_steps=3), limits=[Scalar()])


def test_the_limit_is_public_at_the_top_level():
    assert hintik.Limit is Limit
    assert "violated" in Limit.__abstractmethods__
