"""``hintik list``: the bundled robots (their joints and end link) and spaces (their kind),
the controllers and hint generators, the start poses the spaces suggest.

Read from the files alone (:mod:`hintik.catalog`): the command starts without torch.
"""

from __future__ import annotations

import argparse
import json

from hintik.catalog import (
    KIND_WORDS,
    bundled_robots,
    bundled_spaces,
    robot_info,
    robots_dir,
    space_info,
    spaces_dir,
)
from hintik.cli.names import CONTROLLERS, HINTS

__all__ = ["add_parser"]


def _pose_lines(poses: dict[str, dict[str, list[float]]]) -> list[str]:
    """One line per (robot, pose): the spaces that suggest it."""
    by_pose: dict[tuple[str, str], list[str]] = {}
    for space, per_robot in poses.items():
        for robot, p in per_robot.items():
            by_pose.setdefault((robot, ",".join(f"{v:g}" for v in p)), []).append(space)
    return [f"  {robot} --theta0={p}: {', '.join(spaces)}"
            for (robot, p), spaces in sorted(by_pose.items())]


def _robots() -> dict[str, dict[str, object]]:
    """Every bundled robot: its joints and end link."""
    out: dict[str, dict[str, object]] = {}
    for name in bundled_robots():
        r = robot_info(robots_dir() / f"{name}.urdf")
        out[name] = {"joints": r.joints, "end_link": r.end_link}
    return out


def _cmd_list(a: argparse.Namespace) -> int:
    robots = _robots()
    spaces = {n: space_info(spaces_dir() / f"{n}.json") for n in bundled_spaces()}
    poses = {n: s.start_poses for n, s in spaces.items() if s.start_poses}
    if a.json:
        print(json.dumps({
            "robots": list(robots), "spaces": list(spaces),
            "controllers": list(CONTROLLERS), "hints": list(HINTS),
            "robot_info": robots, "space_kinds": {n: s.kind for n, s in spaces.items()},
            "start_poses": poses,
        }))
        return 0
    print("robots (joints, end link):")
    for name, r in robots.items():
        print(f"  {name}: {r['joints']} joints, end link {r['end_link']}")
    print("spaces, by kind:")
    for kind, word in KIND_WORDS.items():
        of_kind = [n for n, s in spaces.items() if s.kind == kind]
        if of_kind:
            print(f"  {word} ({len(of_kind)}): {', '.join(of_kind)}")
    print(f"controllers: {', '.join(CONTROLLERS)}")
    print(f"hints: {', '.join(HINTS)}")
    print("start poses [deg] the spaces suggest (`hintik run ROBOT SPACE` uses them):")
    print("\n".join(_pose_lines(poses)))
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``list`` to the ``hintik`` subcommands."""
    ls = sub.add_parser("list", help="bundled robots (joints, end link) and spaces (kind), "
                        "controllers, hints")
    ls.add_argument("--json", action="store_true",
                    help="print everything as one JSON object (robot_info: robot -> joints and "
                    "end link; space_kinds: space -> planar, pipe or mesh; start_poses: space -> "
                    "robot -> deg)")
    ls.set_defaults(func=_cmd_list, torch=False)
