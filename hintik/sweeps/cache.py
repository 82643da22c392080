"""What a sweep builds once per process: arms, the FK of start poses, loaded spaces."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hintik.errors import ConfigError
from hintik.robot.arm import Arm, bundled_robots
from hintik.sim.spaces.random_pipe import random_pipe_episode
from hintik.sim.spaces.random_tube import random_episode
from hintik.sim.spaces.tube import Space

__all__: list[str] = []


class _Cache:
    """Arms, FK of start poses, loaded spaces: built once per process."""

    def __init__(self, base_dir: Path) -> None:
        self.base_dir = base_dir
        self.arms: dict[str, Any] = {}
        self.mouths: dict[tuple, np.ndarray] = {}
        self.files: dict[str, Any] = {}
        self.randoms: dict[tuple[str, int], tuple[Any, np.ndarray]] = {}

    def robot_source(self, robot: str) -> str | bytes:
        """A bundled name stays a name; a file (relative to the sweep file) is read as bytes."""
        if robot in bundled_robots():
            return robot
        p = Path(robot)
        p = p if p.is_absolute() else self.base_dir / p
        if not p.is_file():
            raise ConfigError(
                f"robot {robot!r}: not a bundled robot ({', '.join(bundled_robots())}) "
                f"and no file {p}"
            )
        return p.read_bytes()

    def arm(self, robot: str) -> Any:
        if robot not in self.arms:
            self.arms[robot] = Arm(self.robot_source(robot))
        return self.arms[robot]

    def mouth(self, robot: str, theta0_deg: Sequence[float]) -> np.ndarray:
        key = (robot, tuple(theta0_deg))
        if key not in self.mouths:
            th = torch.tensor(np.radians(theta0_deg), dtype=torch.float64)[None]
            self.mouths[key] = self.arm(robot).fk(th)[0, -1].numpy()
        return self.mouths[key]

    def random_episode(self, robot: str, seed: int) -> tuple[Any, np.ndarray]:
        """The random tube and start pose [deg] of
        :func:`~hintik.sim.spaces.random_tube.random_episode` for a planar ``robot`` from
        ``seed`` (the tube named ``random-<seed>``), or for a spatial one the random pipe of
        :func:`~hintik.sim.spaces.random_pipe.random_pipe_episode`."""
        key = (robot, int(seed))
        if key not in self.randoms:
            arm = self.arm(robot)
            draw = random_episode if arm.is_planar else random_pipe_episode
            sp, th = draw(arm, seed=int(seed), name=f"random-{seed}")
            self.randoms[key] = (sp, np.degrees(th))
        return self.randoms[key]

    def space_file(self, name: str) -> Any:
        if name not in self.files:
            p = Path(name)
            local = p if p.is_absolute() else self.base_dir / p
            self.files[name] = Space.load(local if local.is_file() else name)
        return self.files[name]
