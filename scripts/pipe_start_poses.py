"""Write suggested start poses of the spatial arms into the bundled pipes' files.

For every bundled round pipe (``hintik/data/spaces/pipe_*.json``) and every bundled
spatial arm (``snake``, ``spatial7``), :func:`hintik.sim.spaces.start_pose.pipe_start_pose`
finds a pose outside the bulkhead with the end-effector 3 cm before the mouth on the
pipe's axis, its x axis into the pipe; the file's ``start_poses`` gets it in degrees
(rounded to 1e-6 deg). Pipes whose mouth, axis and radius agree get the same pose.
Run (about a minute):

    python scripts/pipe_start_poses.py
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from hintik.robot.arm import Arm
from hintik.sim.spaces.pipe import Pipe
from hintik.sim.spaces.start_pose import pipe_start_pose
from hintik.sim.spaces.tube import Space

SPACES = Path(__file__).resolve().parent.parent / "hintik" / "data" / "spaces"
ROBOTS = ("snake", "spatial7")


def main() -> None:
    arms = {name: Arm(name) for name in ROBOTS}
    cache: dict[tuple, list[float]] = {}
    written = {}
    for path in sorted(SPACES.glob("pipe_*.json")):
        sp = Space.load(path)
        assert isinstance(sp, Pipe)
        poses = dict(sp.start_poses)
        for name, arm in arms.items():
            key = (name, *np.round(sp.mouth, 9), *np.round(sp.axis, 9), sp.radius)
            if key not in cache:
                cache[key] = [round(float(v), 6) for v in pipe_start_pose(arm, sp)]
            poses[name] = tuple(cache[key])
        replace(sp, start_poses=poses).save(path)
        written[path.name] = sorted(poses)
    print(json.dumps(written))


if __name__ == "__main__":
    main()
