"""``hintik show ROBOT``: the arm's chain, joints and bodies (the capsules that contain
each link's collision geometry, :mod:`hintik.robot.bodies`)."""

from __future__ import annotations

import argparse
import json

__all__ = ["add_parser"]


def _cmd_show(a: argparse.Namespace) -> int:
    from hintik.robot.arm import Arm
    from hintik.robot.bodies import arm_bodies, self_pairs

    arm = Arm(a.robot, end_link=a.end_link)
    bodies = arm_bodies(arm, radius=a.radius, search_path=a.search_path or (),
                        missing="default" if a.missing_default else "error")
    pairs = self_pairs(arm, bodies)
    rows = [{"link": bodies.link[k], "frame": arm.frame_names[int(bodies.frame[k])],
             "a_m": [round(float(x), 6) for x in bodies.a[k]],
             "b_m": [round(float(x), 6) for x in bodies.b[k]],
             "radius_m": round(float(bodies.radius[k]), 6)} for k in range(len(bodies))]
    if a.json:
        print(json.dumps({"robot": arm.name, "source": arm.source, "joints": arm.joint_names,
                          "end_link": arm.end_link, "bodies": rows,
                          "without_geometry": list(bodies.without),
                          "self_collision_pairs": len(pairs)}))
        return 0
    print(f"{arm.name}: {arm.dof} joints ({', '.join(arm.joint_names)}), "
          f"{arm.root_link} -> {arm.end_link}")
    print("bodies (capsules in their link's frame: ends a, b [m], radius [m]):")
    for r in rows:
        print(f"  {r['link']:<24} a={r['a_m']} b={r['b_m']} r={r['radius_m']}")
    if bodies.without:
        print(f"links without collision geometry (their line, radius {a.radius or 0} m): "
              f"{', '.join(bodies.without)}")
    print(f"{len(pairs)} pairs of bodies checked against each other (not adjacent)")
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``show`` to the ``hintik`` subcommands."""
    r = sub.add_parser("show", help="a robot's chain, joints and bodies",
                       description="The chain, joints and bodies of ROBOT: each link's "
                       "collision geometry as the capsules that contain it.")
    r.add_argument("robot", help="a bundled robot's name (planar3, ...) or a URDF file")
    r.add_argument("--end-link", help="the end link, where the URDF has several leaves")
    r.add_argument("--radius", type=float, default=None,
                   help="[m] the radius of links without collision geometry (default: 0)")
    r.add_argument("--search-path", action="append",
                   help="a folder where mesh files are looked for (repeatable)")
    r.add_argument("--missing-default", action="store_true",
                   help="a mesh file found nowhere: the link gets the default radius "
                   "(a warning) instead of an error")
    r.add_argument("--json", action="store_true", help="print one JSON line")
    r.set_defaults(func=_cmd_show)
