"""The paper's scenarios and the suite of bundled tubes.

Start poses [deg]: the paper's for the 3- and 4-link arms (section 5), ours for
the 5-link arm (0.75 m links, folded so that its end-effector faces +x).
"""

from __future__ import annotations

from dataclasses import dataclass

from hintik.sim.spaces.tube import bundled_spaces

__all__ = ["START_POSES", "SUITE_ROBOTS", "PAPER_SCENARIOS", "SPATIAL_SCENARIOS", "Scenario",
           "suite"]

START_POSES: dict[str, list[float]] = {
    "planar3": [165.0, -153.0, -11.0],
    "planar4": [120.0, -172.0, 105.0, -81.0],
    "planar5": [160.0, -140.0, -40.0, 30.0, -10.0],
}
SUITE_ROBOTS = ("planar3", "planar4", "planar5")


@dataclass(frozen=True)
class Scenario:
    """A robot, a bundled space and a start pose [deg]."""

    name: str
    robot: str
    space: str
    theta0_deg: tuple[float, ...]


PAPER_SCENARIOS = {
    "fig8": Scenario("fig8", "planar3", "space1", tuple(START_POSES["planar3"])),
    "fig9": Scenario("fig9", "planar3", "space2", tuple(START_POSES["planar3"])),
    "fig10": Scenario("fig10", "planar4", "space3", tuple(START_POSES["planar4"])),
}


#: 3-D scenarios, not in the paper: the snake in out-of-plane bends of round pipes, from
#: each pipe's suggested start pose (``theta0_deg`` empty: the space file's)
SPATIAL_SCENARIOS = {
    "snake_up45": Scenario("snake_up45", "snake", "pipe_up45", ()),
    "snake_sbend3d": Scenario("snake_sbend3d", "snake", "pipe_sbend3d", ()),
    "snake_helix": Scenario("snake_helix", "snake", "pipe_helix", ()),
}


def suite(robots: tuple[str, ...] = SUITE_ROBOTS) -> list[Scenario]:
    """Every suite tube for every robot, from that robot's start pose."""
    out = []
    for name in bundled_spaces():
        robot = name.split("-", 1)[0]
        if "-" in name and robot in robots:
            out.append(Scenario(name, robot, name, tuple(START_POSES[robot])))
    return out

