"""The safety settings live in one frozen dataclass, ``RunConfig.safety``; each can still
be given and read by its own name."""

from __future__ import annotations

import dataclasses
import math

import pytest

import hintik
from hintik.errors import ConfigError
from hintik.robot.config import RunConfig, Safety

SEVEN = {"guard", "max_joint_step", "tracking_tol", "cone_margin", "scan_memory",
         "locate_mouth", "backoff"}


def test_the_seven_settings_are_grouped_and_nowhere_else():
    assert {f.name for f in dataclasses.fields(Safety)} == SEVEN
    assert not SEVEN & {f.name for f in dataclasses.fields(RunConfig)}
    assert dataclasses.is_dataclass(Safety) and Safety.__dataclass_params__.frozen
    with pytest.raises(dataclasses.FrozenInstanceError):
        Safety().guard = False  # type: ignore[misc]
    assert hintik.Safety is Safety


def test_by_name_is_the_same_as_by_group():
    by_name = RunConfig(guard=False, backoff=0,  # type: ignore[call-arg]
                        max_joint_step=math.radians(1.0))
    by_group = RunConfig(safety=Safety(guard=False, backoff=0,
                                       max_joint_step=math.radians(1.0)))
    assert by_name == by_group
    assert (by_name.guard, by_name.backoff, by_name.tracking_tol) == (False, 0, 1e-3)
    again = dataclasses.replace(by_name, guard=True, max_steps=7)  # type: ignore[call-arg]
    assert again.safety == Safety(backoff=0, max_joint_step=math.radians(1.0))
    assert again.max_steps == 7


def test_without_and_with_safety():
    off = RunConfig().without_safety()
    assert off.safety == Safety(scan_memory=False, locate_mouth=False, backoff=0)
    assert off.planner.corridor is None and off.sensor.survey is None
    assert off.with_safety().safety == Safety()
    assert RunConfig(backoff=5).without_safety().with_safety().backoff == 3  # type: ignore[call-arg]


@pytest.mark.parametrize("name, bad", [("backoff", -1), ("backoff", True), ("backoff", 31),
                                       ("max_joint_step", 0.0), ("tracking_tol", math.nan),
                                       ("cone_margin", -0.5)])
def test_bad_values_are_refused_naming_the_setting(name, bad):
    with pytest.raises(ConfigError, match=name):
        Safety(**{name: bad})
    with pytest.raises(ConfigError, match=name):
        RunConfig(**{name: bad})


def test_the_group_must_be_a_safety():
    with pytest.raises(ConfigError, match="safety must be"):
        RunConfig(safety={"guard": False})  # type: ignore[arg-type]
