"""The loop's state: one ``keep`` cuts every per-episode field, and refuses what it
cannot cut."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import torch

import hintik
from hintik.robot.arm import Kinematics
from hintik.robot.online import Rows
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.scenarios import START_POSES, suite
from hintik.sim.spaces.tube import Space


class Counter:
    def __init__(self, b: int) -> None:
        self.ids = torch.arange(b)

    def keep(self, index: torch.Tensor) -> None:
        self.ids = self.ids[index]


@dataclass
class State(Rows):
    x: torch.Tensor
    kin: Kinematics
    maybe: torch.Tensor | None
    counter: Counter


def test_keep_cuts_every_field_alike():
    B = 5
    kin = Kinematics(points=torch.arange(B * 2 * 3.0).reshape(B, 2, 3),
                     jacobian=torch.arange(B * 3 * 2.0).reshape(B, 3, 2),
                     rotation=torch.arange(B * 9.0).reshape(B, 3, 3))
    s = State(x=torch.arange(B) * 10, kin=kin, maybe=None, counter=Counter(B))
    idx = torch.tensor([4, 1])
    s.keep(idx)
    assert s.x.tolist() == [40, 10]
    assert s.counter.ids.tolist() == [4, 1]
    assert s.maybe is None
    assert torch.equal(s.kin.points, kin.points[idx])
    assert torch.equal(s.kin.jacobian, kin.jacobian[idx])
    assert torch.equal(s.kin.rotation, kin.rotation[idx])


@dataclass
class Bad(Rows):
    x: torch.Tensor
    note: list


def test_keep_refuses_state_it_cannot_cut():
    s = Bad(x=torch.zeros(3), note=[1, 2, 3])
    with pytest.raises(TypeError, match="Bad.note"):
        s.keep(torch.tensor([0]))


@pytest.mark.parametrize("controller", ["nullspace", "pinv"])
def test_the_deferred_check_cuts_each_episode_at_its_first_contact(controller: str) -> None:
    """Certifying K steps at once (``eval_block``) gives the step-by-step check's episodes
    exactly: the same statuses, steps, clearances and bookkeeping, on the planar3 suite
    tubes, where these controllers collide in about half of them."""
    arm = hintik.Arm("planar3")
    spaces = [Space.load(s.space) for s in suite(("planar3",))]
    th = np.stack([np.radians(START_POSES["planar3"])] * len(spaces))
    runs = {K: simulate(arm, spaces, th, RunConfig(controller=controller, max_steps=1500,
                                                   eval_block=K)) for K in (1, 7)}
    a, b = runs[1], runs[7]
    assert 3 <= a.status.count("collided") <= 9
    assert a.status == b.status and a.reason == b.reason
    for key in ("theta", "joints", "clearance", "length", "path_count", "ended", "travelled"):
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)
