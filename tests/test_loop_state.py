"""The loop's state: one ``keep`` cuts every per-episode field, and refuses what it
cannot cut."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
import torch

from hintik.arm import Kinematics
from hintik.online import Rows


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
