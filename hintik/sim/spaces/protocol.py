"""The space protocol: what every kind of space offers the simulator, the evaluation,
the figures, start poses and sweeps, so that none of them asks which kind it is.

A kind (a planar tube :class:`hintik.sim.spaces.tube.Space`, a round pipe
:class:`hintik.sim.spaces.pipe.Pipe`, a triangle mesh :class:`hintik.sim.spaces.mesh.Mesh`,
or one of your own) is one class implementing :class:`SpaceLike`; a file format of its
own is one call to :func:`register_file_key` (``Space.load`` then reads it).

Conventions (every kind):

* points are ``(N, 3)`` [m] numpy arrays in the base frame; results numpy;
* **the wall distance** ``wall_distance(x)`` is positive in free space, where it is the
  distance from ``x`` to the nearest solid point or a lower bound of it (the kind says
  which: exact for planar walls and meshes, exact along a pipe's straight runs); it is
  ``0`` on a wall and negative inside a solid that has a volume (a pipe's: minus a bound
  of the depth); a kind whose walls are surfaces of no thickness (planar walls, mesh
  triangles) is never negative;
* ``inside(x)``: ``x`` is in the (open) free space: ``wall_distance(x) > 0``;
* ``mouth`` ``(3,)`` [m] and ``axis`` ``(3,)`` (unit, pointing into the space): the way
  in, where start poses put the end-effector and which way its sensor looks. They are
  properties (as :class:`~hintik.sim.spaces.pipe.Pipe` always had them); a space without
  a centre line has no way in and raises :class:`~hintik.errors.NoGuideLineError`, an
  ``AttributeError``, so ``isinstance(space, SpaceLike)`` is False for it (the figures
  and the simulator do not need a way in).

Who uses what: :func:`hintik.sim.world.world_of` and the loop ``world_batch``, ``name``,
``diameter``; the rollout's depth ``guide_line`` and ``depth_along``;
``hintik.start_pose`` ``start_pose``; :mod:`hintik.plot3d` ``surfaces``,
``contact_point``, ``guide_line``, ``planar``, ``kind``; the CLI and ``reproduce`` choose
the planar figure by ``planar``; the sweeps group episodes by ``kind`` (a batch holds one
kind); refusals name ``label``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

if TYPE_CHECKING:
    import torch

    from hintik.robot.arm import Arm
    from hintik.sim.spaces.drawing import Surfaces
    from hintik.sim.world import World

__all__ = ["SpaceLike", "register_file_key", "file_kinds"]


@runtime_checkable
class SpaceLike(Protocol):
    """One space of any kind (module docstring for the conventions).

    Attributes:
        name: a label. kind: the kind's name (one simulated batch holds one kind).
        label: how a refusal names the kind (``"a round pipe"``).
        diameter: d_r of eq. (3) [m] for the planner and the guard.
        start_poses: suggested start poses by robot name [deg; m for prismatic joints].
    """

    name: str
    kind: str
    label: str
    diameter: float
    start_poses: dict[str, tuple[float, ...]]

    # ------------------------------------------------------------ files
    def save(self, path: str | Path) -> Path:
        """Write the space's file (JSON); ``Space.load`` reads it back."""
        ...

    # ------------------------------------------------------------ the simulator
    @classmethod
    def world_batch(cls, spaces: Sequence[Any], dtype: torch.dtype,
                    device: torch.device | str | None = None, *, planar_arm: bool = False
                    ) -> World:
        """The :class:`~hintik.sim.world.World` of one space of this kind per episode:
        ray lengths (``cast``) and link clearance (``clearance``) of the batch."""
        ...

    # ------------------------------------------------------------ geometry
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lo (3,), hi (3,))`` [m] the box holding the walls (a plane that extends
        without end, as a pipe's bulkhead, is left out)."""
        ...

    def wall_distance(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` [m] the signed distance of ``points`` ``(N, 3)`` to the walls
        (module docstring: positive in free space, 0 on a wall, negative in a solid)."""
        ...

    def inside(self, points: np.ndarray) -> np.ndarray:
        """``(N,)`` bool: ``points`` ``(N, 3)`` lie in the open free space."""
        ...

    @property
    def mouth(self) -> np.ndarray:
        """``(3,)`` [m] the way in: the centre of the opening."""
        ...

    @property
    def axis(self) -> np.ndarray:
        """``(3,)`` the unit direction into the space at the mouth."""
        ...

    def guide_line(self) -> np.ndarray | None:
        """``(P, 3)`` [m] the centre line from the mouth inward, or None."""
        ...

    def depth_along(self, points: np.ndarray) -> np.ndarray:
        """Arc length [m] along :meth:`guide_line` of the projection of ``points``
        ``(..., 3)`` (negative before the mouth); needs a guide line."""
        ...

    # ------------------------------------------------------------ start poses
    def start_pose(self, arm: Arm, depth: float | None = None,
                   seed: int | np.random.Generator = 0, **options: Any) -> np.ndarray:
        """``(n,)`` [rad] a clear start pose of ``arm`` with its end-effector ``depth``
        [m] along :attr:`axis` from :attr:`mouth` (``hintik.start_pose``)."""
        ...

    # ------------------------------------------------------------ figures
    @property
    def planar(self) -> bool:
        """The space is drawn as a 2-D figure (x-y) for a planar arm."""
        ...

    def surfaces(self) -> Surfaces:
        """What the figures draw (:class:`hintik.sim.spaces.drawing.Surfaces`)."""
        ...

    def contact_point(self, joints: np.ndarray) -> np.ndarray | None:
        """``(3,)`` [m] the point of the arm's links (frame origins ``(F, 3)``) nearest
        the walls, or None where the kind does not tell it."""
        ...


#: a file reader: ``(decoded JSON object, where (for messages), folder of the file)``
FileReader = Callable[[dict, str, "Path | None"], Any]
_FILE_KEYS: dict[str, FileReader] = {}


def register_file_key(key: str, reader: FileReader) -> None:
    """Let ``Space.load`` read a kind's files: a JSON object with the top-level ``key``
    is handed to ``reader(data, where, folder)`` (``folder``: the file's folder, for
    files it names), which returns the space or raises :class:`~hintik.errors.SpaceError`.
    A file without any registered key is a planar space (``walls``)."""
    if not isinstance(key, str) or not key:
        raise ValueError("register_file_key: the key must be a non-empty string")
    _FILE_KEYS[key] = reader


def file_kinds() -> dict[str, FileReader]:
    """The registered file keys and their readers, in registration order."""
    return dict(_FILE_KEYS)
