"""Write the bundled spaces: the paper's scenarios I-III and the suite (hintik/data/spaces).

Every tube's mouth is at the end-effector of its arm's start pose (the paper's
start poses for planar3 and planar4, ours for planar5), its first leg runs along
+x, and the rest of the tube is longer than the arm can reach. Each file suggests
that start pose (``start_poses``, [deg]) for its robot. Run:

    python scripts/make_spaces.py
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from hintik.arm import Arm
from hintik.scenarios import START_POSES
from hintik.space import tube, turtle_centerline

OUT = Path(__file__).resolve().parent.parent / "hintik" / "data" / "spaces"

# name: (moves [(turn deg, length m)], diameter m, capped)
SUITE = {
    "bend30L": ([(0, 0.6), (30, 3.0)], 1.0, False),
    "bend30R": ([(0, 0.6), (-30, 3.0)], 1.0, False),
    "bend45L": ([(0, 0.6), (45, 3.0)], 1.0, False),
    "bend45R": ([(0, 0.6), (-45, 3.0)], 1.0, False),
    "bend60L": ([(0, 0.6), (60, 3.0)], 1.0, False),
    "bend60R": ([(0, 0.6), (-60, 3.0)], 1.0, False),
    "bend75L": ([(0, 0.6), (75, 3.0)], 1.0, False),
    "bend75R": ([(0, 0.6), (-75, 3.0)], 1.0, False),
    "sbendLR": ([(0, 0.5), (40, 0.6), (-40, 3.0)], 1.0, False),
    "sbendRL": ([(0, 0.5), (-40, 0.6), (40, 3.0)], 1.0, False),
    "narrow": ([(0, 0.6), (25, 3.0)], 0.7, False),
    "deadend": ([(0, 1.2)], 1.0, True),
}

# the paper's enclosed spaces (figures missing; see docs/interpretation.md)
PAPER = {
    "space1": ("planar3", [(0, 0.5), (40, 3.0)], 1.0),
    "space2": ("planar3", [(0, 0.5), (-40, 3.0)], 1.0),
    "space3": ("planar4", [(0, 0.6), (45, 3.0)], 1.0),
}


def mouth(robot: str) -> np.ndarray:
    arm = Arm(robot)
    th = torch.tensor(np.radians(START_POSES[robot]), dtype=torch.float64)
    return arm.fk(th)[0, -1].numpy()[:2]


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    for f in OUT.glob("*.json"):
        f.unlink()
    for robot in ("planar3", "planar4", "planar5"):
        m = mouth(robot)
        for name, (moves, d, cap) in SUITE.items():
            sp = tube(
                turtle_centerline(m, 0.0, moves),
                d,
                cap_end=cap,
                name=f"{robot}-{name}",
                extra={"robot": robot, "suite": True},
                start_poses={robot: START_POSES[robot]},
            )
            sp.save(OUT / f"{robot}-{name}.json")
    for name, (robot, moves, d) in PAPER.items():
        sp = tube(
            turtle_centerline(mouth(robot), 0.0, moves),
            d,
            name=name,
            extra={"robot": robot, "paper": True},
            start_poses={robot: START_POSES[robot]},
        )
        sp.save(OUT / f"{name}.json")
    print(json.dumps({"written": len(list(OUT.glob("*.json"))), "dir": str(OUT)}))


if __name__ == "__main__":
    main()
