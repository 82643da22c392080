"""hintik: online, sensor-guided, collision-free inverse kinematics of redundant arms.

The method of Assal, Watanabe and Izumi (fuzzy hints + an online-trained hint-input
network), batched over episodes. Main entry points: :class:`Arm`, :class:`Space`,
:func:`tube`, :func:`start_pose`, :func:`simulate`, :class:`RunConfig`,
:meth:`Episode.load`.
"""

from __future__ import annotations

from typing import Any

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

_LAZY = {
    "Arm": "hintik.arm",
    "Space": "hintik.space",
    "tube": "hintik.space",
    "turtle_centerline": "hintik.space",
    "Pipe": "hintik.spaces.pipe",
    "pipe": "hintik.spaces.pipe",
    "pipe_from_turns": "hintik.spaces.pipe",
    "turns_centerline": "hintik.spaces.pipe",
    "Mesh": "hintik.spaces.mesh",
    "mesh": "hintik.spaces.mesh",
    "mesh_from_pipe": "hintik.spaces.mesh",
    "simulate": "hintik.loop",
    "OnlineIK": "hintik.online",
    "measured_scan": "hintik.online",
    "RunConfig": "hintik.loop",
    "Rollout": "hintik.loop",
    "SensorConfig": "hintik.sensor",
    "PlannerConfig": "hintik.planner",
    "Episode": "hintik.result",
    "plot_episode": "hintik.plot",
    "plot_episode_3d": "hintik.plot3d",
    "write_html": "hintik.plot3d",
    "make_controller": "hintik.controllers",
    "make_hint": "hintik.hints",
    "CONTROLLERS": "hintik.controllers",
    "HINTS": "hintik.hints",
    "sweep": "hintik.sweeps",
    "random_tube": "hintik.random_tubes",
    "RandomTubeConfig": "hintik.random_tubes",
    "random_episode": "hintik.random_tubes",
    "start_pose": "hintik.spaces.start_pose",
    "random_pipe": "hintik.spaces.random_pipe",
    "RandomPipeConfig": "hintik.spaces.random_pipe",
    "random_pipe_episode": "hintik.spaces.random_pipe",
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
