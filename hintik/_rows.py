"""The per-episode state container whose rows are cut together."""

from __future__ import annotations

from dataclasses import fields

import torch

__all__ = ["Rows"]


class Rows:
    """A dataclass of per-episode state whose rows are cut together by :meth:`keep`.

    Every field holds one row per episode of the batch: a tensor (its first dimension),
    an object with ``rows(index)`` returning the kept rows (:class:`~hintik.robot.arm.Kinematics`,
    :class:`~hintik.robot.planner.Path`), an object with an in-place ``keep(index)`` (a
    controller, a hint generator, the sensor, a cache), a number that is the same for every
    row, or ``None``. Anything else is an
    error, so a forgotten piece of state cannot silently keep the rows of finished
    episodes.
    """

    def keep(self, index: torch.Tensor) -> None:
        """Keep the rows ``index`` (``(B',)`` long) of every field."""
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if v is None or isinstance(v, (int, float)):  # none, or one for every row
                continue
            if isinstance(v, torch.Tensor):
                setattr(self, f.name, v[index])
            elif hasattr(v, "rows"):
                setattr(self, f.name, v.rows(index))
            elif hasattr(v, "keep"):
                v.keep(index)
            else:
                raise TypeError(f"{type(self).__name__}.{f.name}: cannot cut the rows of a "
                                f"{type(v).__name__}")
