"""Exceptions raised by hintik.

Every error a user can cause derives from :class:`HintikError`; the CLI turns
each into one line on stderr and exit status 2. Messages say what is wrong,
where (file, field, joint) and, where there is a choice, the valid options.
"""

from __future__ import annotations

__all__ = [
    "HintikError",
    "RobotError",
    "SpaceError",
    "PoseError",
    "ConfigError",
    "UnknownNameError",
    "OutputError",
]


class HintikError(Exception):
    """Root of every error hintik raises for bad user input."""


class RobotError(HintikError):
    """A URDF that cannot be used: unreadable, malformed, branching, unsupported joints."""


class SpaceError(HintikError):
    """A space file that cannot be used: not JSON, missing or malformed fields."""


class PoseError(HintikError):
    """A start pose of the wrong length, not finite, outside the limits, or in collision."""


class ConfigError(HintikError):
    """A run or sweep configuration with an unknown key, wrong type or empty grid."""


class UnknownNameError(ConfigError):
    """A controller, hint generator, planner or robot name that is not registered."""

    def __init__(self, kind: str, name: str, choices: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name
        self.choices = sorted(choices)
        super().__init__(f"unknown {kind} {name!r}; choose one of: {', '.join(self.choices)}")


class OutputError(HintikError):
    """An output path that cannot be written."""
