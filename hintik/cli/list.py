"""``hintik list``: the bundled robots and spaces, the controllers and hint generators."""

from __future__ import annotations

import argparse
import json

from hintik.robot.arm import bundled_robots
from hintik.robot.controllers import CONTROLLERS
from hintik.robot.hints import HINTS, make_hint
from hintik.sim.spaces.tube import Space, bundled_spaces

__all__ = ["add_parser"]


def _start_poses() -> dict[str, dict[str, list[float]]]:
    """Every bundled space's suggested start poses: space -> robot -> [deg]."""
    out = {}
    for name in bundled_spaces():
        poses = Space.load(name).start_poses
        if poses:
            out[name] = {robot: list(p) for robot, p in poses.items()}
    return out


def _pose_lines(poses: dict[str, dict[str, list[float]]]) -> list[str]:
    """One line per (robot, pose): the spaces that suggest it."""
    by_pose: dict[tuple[str, str], list[str]] = {}
    for space, per_robot in poses.items():
        for robot, p in per_robot.items():
            by_pose.setdefault((robot, ",".join(f"{v:g}" for v in p)), []).append(space)
    return [f"  {robot} --theta0={p}: {', '.join(spaces)}"
            for (robot, p), spaces in sorted(by_pose.items())]


def _cmd_list(a: argparse.Namespace) -> int:
    make_hint("path")  # registers the fuzzy generators
    info: dict[str, list[str]] = {
        "robots": bundled_robots(),
        "spaces": bundled_spaces(),
        "controllers": sorted(CONTROLLERS),
        "hints": sorted(HINTS),
    }
    poses = _start_poses()
    if a.json:
        print(json.dumps({**info, "start_poses": poses}))
        return 0
    for k, v in info.items():
        print(f"{k}: {', '.join(v)}")
    print("start poses [deg] the spaces suggest (`hintik run ROBOT SPACE` uses them):")
    print("\n".join(_pose_lines(poses)))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``list`` to the ``hintik`` subcommands."""
    ls = sub.add_parser("list", help="bundled robots and spaces, controllers, hints")
    ls.add_argument("--json", action="store_true",
                    help="print everything as one JSON object (start_poses: space -> robot -> deg)")
    ls.set_defaults(func=_cmd_list)
