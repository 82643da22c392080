"""Write the bundled spaces: the paper's scenarios I-III and the suite (hintik/data/spaces).

Every tube's mouth is at the end-effector of its arm's start pose (the paper's
start poses for planar3 and planar4, ours for planar5), its first leg runs along
+x, and the rest of the tube is longer than the arm can reach. Each file suggests
that start pose (``start_poses``, [deg]) for its robot.

The round pipes (``pipe_*``, issue 13) have their mouths in front of spatial7
(base at the origin, reach 1.32 m) and the snake (mounted 0.4 m before it) at
``PIPE_MOUTH``, their first leg along +x; their start poses for the spatial arms
are computed by ``scripts/pipe_start_poses.py`` and kept when the pipes are rewritten.
The mesh duct (``mesh_duct``: a JSON file and its binary STL) is
:func:`hintik.sim.spaces.mesh.mesh_from_pipe` around a pipe with the same mouth and a
round 90 deg bend, its bulkhead a disc of 2 m about the mouth (wider than spatial7
can reach around) and its far end closed. Run:

    python scripts/make_spaces.py
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import trimesh

from hintik.robot.arm import Arm
from hintik.sim.scenarios import START_POSES
from hintik.sim.spaces.mesh import mesh_from_pipe
from hintik.sim.spaces.pipe import Pipe, pipe, pipe_from_turns
from hintik.sim.spaces.tube import Space, tube, turtle_centerline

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

#: [m] the round pipes' mouth
PIPE_MOUTH = (0.6, 0.0, 0.6)
_HELIX = [("z", 0.0, 0.3)] + [("x", 30.0, 0.0), ("z", 35.0, 0.3)] * 7

# name: (moves [(local axis, turn deg, length m)], diameter m); "z": in the base's
# x-y plane, "y": out of it (a negative turn pitches up), "x": a roll
PIPES = {
    "pipe_bend30": ([("z", 0.0, 0.4), ("z", 30.0, 1.6)], 0.25),
    "pipe_bend60": ([("z", 0.0, 0.4), ("z", 60.0, 1.6)], 0.25),
    "pipe_bend90": ([("z", 0.0, 0.4), ("z", 90.0, 1.6)], 0.25),
    "pipe_up45": ([("z", 0.0, 0.4), ("y", -45.0, 1.6)], 0.25),
    "pipe_down90": ([("z", 0.0, 0.4), ("y", 90.0, 1.6)], 0.25),
    "pipe_sbend": ([("z", 0.0, 0.35), ("z", 40.0, 0.4), ("z", -40.0, 1.4)], 0.25),
    "pipe_sbend3d": ([("z", 0.0, 0.35), ("z", 40.0, 0.4), ("x", 90.0, 0.0),
                      ("z", -50.0, 1.4)], 0.25),
    "pipe_helix": (_HELIX, 0.25),
    "pipe_deadend": ([("z", 0.0, 0.5)], 0.25),
    "pipe_narrow": ([("z", 0.0, 0.4), ("y", -30.0, 1.6)], 0.15),
}


def pipe_start_poses() -> dict[str, dict[str, tuple[float, ...]]]:
    """The start poses the bundled pipes' files suggest now, by pipe name
    (``scripts/pipe_start_poses.py`` computes them; rewriting the pipes keeps them)."""
    out = {}
    for f in OUT.glob("pipe_*.json"):
        sp = Space.load(f)
        if isinstance(sp, Pipe) and sp.start_poses:
            out[sp.name] = sp.start_poses
    return out


def write_pipes(poses: dict[str, dict[str, tuple[float, ...]]]) -> None:
    """The round pipes, and the issue's example elbow as it is written there, each with
    its start poses from ``poses`` (by name)."""
    pipes = [pipe_from_turns(PIPE_MOUTH, moves, d, name=name) for name, (moves, d) in PIPES.items()]
    pipes.append(pipe([[0.65, 0, 0], [1.0, 0, 0], [1.6, 0, 1.04]], 0.25, name="pipe_elbow"))
    for sp in pipes:
        replace(sp, start_poses=poses.get(sp.name, {})).save(OUT / f"{sp.name}.json")


#: the mesh duct: 0.4 m straight, a 90 deg left bend of radius 0.3 m in six 15 deg
#: chords, 1.2 m straight, closed; 32 sides (608 triangles)
_CHORD = 2 * 0.3 * float(np.sin(np.radians(7.5)))
DUCT = ([("z", 0.0, 0.4), ("z", 7.5, _CHORD)] + [("z", 15.0, _CHORD)] * 5
        + [("z", 7.5, 1.2)])


def write_meshes(poses: dict[str, dict[str, tuple[float, ...]]]) -> None:
    """The mesh duct: its JSON file and the binary STL it names (float32 vertices). Its
    mouth and first 0.4 m are pipe_bend90's, and so are its start poses."""
    duct = mesh_from_pipe(pipe_from_turns(PIPE_MOUTH, DUCT, 0.25), sections=32,
                          bulkhead=2.0, cap_end=True, name="mesh_duct")
    duct = replace(duct, start_poses=poses.get("pipe_bend90", {}))
    trimesh.Trimesh(duct.vertices, duct.faces, process=False).export(OUT / "mesh_duct.stl")
    (OUT / "mesh_duct.json").write_text(json.dumps(duct.to_dict("mesh_duct.stl"), indent=1)
                                        + "\n")


def mouth(robot: str) -> np.ndarray:
    arm = Arm(robot)
    th = torch.tensor(np.radians(START_POSES[robot]), dtype=torch.float64)
    return arm.fk(th)[0, -1].numpy()[:2]


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    poses = pipe_start_poses()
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
    write_pipes(poses)
    write_meshes(poses)
    print(json.dumps({"written": len(list(OUT.glob("*.json"))), "dir": str(OUT)}))


if __name__ == "__main__":
    main()
