"""hintik: online, sensor-guided, collision-free inverse kinematics of redundant arms.

The method of Assal, Watanabe and Izumi (fuzzy hints + an online-trained hint-input
network), batched over episodes. Main entry points: :class:`Arm`, :class:`Space`,
:func:`tube`, :func:`start_pose`, :func:`simulate`, :class:`RunConfig`,
:meth:`Episode.load`.
"""

from __future__ import annotations

from typing import Any

from hintik import _moved
from hintik.errors import (
    ConfigError,
    HintikError,
    OutputError,
    PoseError,
    RobotError,
    SpaceError,
    UnknownNameError,
)

__version__ = "0.1.0"

# the modules' old top-level names (hintik.online, hintik.space, ...) for one release
_moved.install()

_LAZY = {
    "Arm": "hintik.robot.arm",
    "Space": "hintik.sim.spaces.tube",
    "tube": "hintik.sim.spaces.tube",
    "turtle_centerline": "hintik.sim.spaces.tube",
    "Pipe": "hintik.sim.spaces.pipe",
    "pipe": "hintik.sim.spaces.pipe",
    "pipe_from_turns": "hintik.sim.spaces.pipe",
    "turns_centerline": "hintik.sim.spaces.pipe",
    "Mesh": "hintik.sim.spaces.mesh",
    "mesh": "hintik.sim.spaces.mesh",
    "mesh_from_pipe": "hintik.sim.spaces.mesh",
    "SpaceLike": "hintik.sim.spaces.protocol",
    "register_file_key": "hintik.sim.spaces.protocol",
    "simulate": "hintik.sim.loop",
    "OnlineIK": "hintik.robot.online",
    "Limit": "hintik.robot.guard",
    "Candidate": "hintik.robot.guard",
    "measured_scan": "hintik.robot.online",
    "RunConfig": "hintik.robot.config",
    "Safety": "hintik.robot.config",
    "Rollout": "hintik.sim.loop",
    "SensorConfig": "hintik.robot.scan",
    "PlannerConfig": "hintik.robot.planner",
    "Episode": "hintik.sim.result",
    "plot_episode": "hintik.plot",
    "plot_episode_3d": "hintik.plot3d",
    "write_html": "hintik.plot3d",
    "make_controller": "hintik.robot.controllers",
    "make_hint": "hintik.robot.hints",
    "CONTROLLERS": "hintik.robot.controllers",
    "HINTS": "hintik.robot.hints",
    "sweep": "hintik.sweeps",
    "random_tube": "hintik.sim.spaces.random_tube",
    "RandomTubeConfig": "hintik.sim.spaces.random_tube",
    "random_episode": "hintik.sim.spaces.random_tube",
    "start_pose": "hintik.sim.spaces.start_pose",
    "random_pipe": "hintik.sim.spaces.random_pipe",
    "RandomPipeConfig": "hintik.sim.spaces.random_pipe",
    "random_pipe_episode": "hintik.sim.spaces.random_pipe",
}

__all__ = [
    "HintikError",
    "RobotError",
    "SpaceError",
    "PoseError",
    "ConfigError",
    "UnknownNameError",
    "OutputError",
    "__version__",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    # lazy: `import hintik` stays fast; torch and the kinematics load on first use
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'hintik' has no attribute {name!r}")


def __dir__() -> list[str]:
    # the lazy names too, so that dir(hintik) and tab completion show Arm, simulate, ...
    return sorted({*globals(), *_LAZY})
