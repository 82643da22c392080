"""Controllers and hint generators declare the arms they serve (``arms``); OnlineIK picks
and refuses by that, in one line, never by their names."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from hintik.errors import ConfigError
from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig
from hintik.robot.controllers import CONTROLLERS, register
from hintik.robot.controllers.classical import Pinv
from hintik.robot.hints import HINTS, HintGenerator, register_hint
from hintik.robot.online import OnlineIK


@pytest.fixture
def registries():
    """Leaves the registries as they were (the test registers its own components)."""
    before_c, before_h = list(CONTROLLERS), dict(HINTS)
    yield
    for name in list(CONTROLLERS):
        if name not in before_c:
            del CONTROLLERS[name]
    HINTS.clear()
    HINTS.update(before_h)


def test_the_paper_variant_is_refused_on_a_spatial_arm_in_one_line():
    with pytest.raises(ConfigError, match=r"^controller 'hint-nn-paper' is for planar arms \(.*\) "
                                          r"and snake is spatial: use 'hint-nn'$"):
        OnlineIK(Arm("snake"), RunConfig(controller="hint-nn-paper"))
    OnlineIK(Arm("planar3"), RunConfig(controller="hint-nn-paper", hint="fuzzy-paper"))


def test_the_cli_refuses_it_with_exit_status_2_and_no_traceback():
    out = subprocess.run([sys.executable, "-m", "hintik.cli", "run", "snake", "pipe_helix",
                          "--controller", "hint-nn-paper"], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 2
    lines = [x for x in out.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "hint-nn-paper" in lines[0] and "spatial" in lines[0]
    assert "Traceback" not in out.stderr


def test_a_users_components_are_chosen_by_what_they_declare(registries):
    @register
    class PlanarOnly(Pinv):
        name = "test-planar-only"
        arms = "planar"
        arms_note = "a test's"

    class Flat(HintGenerator):
        name = "test-flat"
        arms = "planar"
        other_arms = "test-any"

        def link_targets(self, ctx):
            return torch.zeros_like(ctx.theta)

    class AnyChain(Flat):
        name = "test-any"
        arms = "any"
        other_arms = ""
        takes_arm = True

        def __init__(self, arm):
            self.arm = arm

    class SpatialOnly(Flat):
        name = "test-spatial-only"
        arms = "spatial"
        other_arms = ""

    for cls in (Flat, AnyChain, SpatialOnly):
        register_hint(cls)
    snake, planar = Arm("snake"), Arm("planar3")
    with pytest.raises(ConfigError, match="'test-planar-only' is for planar arms \\(a test's\\)"):
        OnlineIK(snake, RunConfig(controller="test-planar-only"))
    assert OnlineIK(planar, RunConfig(controller="test-planar-only")).controller.arms == "planar"
    # a planar-only hint gives way to its other form on a spatial arm, which takes the arm
    ik = OnlineIK(snake, RunConfig(hint="test-flat"))
    assert type(ik.hints).__name__ == "AnyChain" and ik.hints.arm is snake
    assert type(OnlineIK(planar, RunConfig(hint="test-flat")).hints).__name__ == "Flat"
    with pytest.raises(ConfigError, match="'test-spatial-only' is for spatial arms and planar3 is "
                                          "planar"):
        OnlineIK(planar, RunConfig(hint="test-spatial-only"))


def test_the_arms_kind():
    assert Arm("planar3").kind == "planar" and Arm("spatial7").kind == "spatial"
    assert Arm("planar3").served_by("any") and not Arm("planar3").served_by("spatial")
