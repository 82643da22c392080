"""Exceptions raised by hintik.

Every error a user can cause derives from :class:`HintikError`; the CLI turns
each into one line on stderr and exit status 2. Messages say what is wrong,
where (file, field, joint) and, where there is a choice, the valid options.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

__all__ = [
    "HintikError",
    "RobotError",
    "SpaceError",
    "PoseError",
    "ConfigError",
    "UnknownNameError",
    "OutputError",
    "short_list",
    "shown",
    "one_line",
    "resolve_file",
]


def short_list(names: Iterable[object], limit: int = 8, more: str = "", width: int = 90) -> str:
    """``names`` joined by commas, cut after ``limit`` names or ``width`` characters.

    Keeps error messages to one short line however many choices there are: the
    cut list ends with a count of the rest, and ``more`` (e.g. "; `hintik list`
    shows them").
    """
    shown = [str(n) for n in names]
    kept: list[str] = []
    for n in shown:
        if len(kept) == limit or (kept and len(", ".join([*kept, n])) > width):
            break
        kept.append(n)
    if len(kept) == len(shown):
        return ", ".join(shown)
    return f"{', '.join(kept)}, ... ({len(shown) - len(kept)} more{more})"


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

    def __init__(self, kind: str, name: object, choices: list[str] | tuple[str, ...]) -> None:
        self.kind = kind
        self.name = name = str(name)
        self.choices = sorted(choices)
        shown = name if len(name) <= 30 else name[:27] + "..."
        super().__init__(
            f"unknown {kind} {shown!r}; choose one of: "
            f"{short_list(self.choices, 10, '; `hintik list` shows them', width=70)}"
        )


class OutputError(HintikError):
    """An output path that cannot be written."""


def shown(text: object, limit: int = 80) -> str:
    """``text`` on one line, cut to ``limit`` characters, for a message."""
    t = " ".join(str(text).split())
    return t if len(t) <= limit else t[: limit - 3] + "..."


def one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line, cut to ``limit`` characters (its type if empty)."""
    return shown(" ".join(str(exc).split()) or type(exc).__name__, limit)


def resolve_file(name: object, *, folder: Path, suffix: str, kind: str,
                 error: type[HintikError], unknown_hint: str) -> Path:
    """A bundled resource's name (``folder / name + suffix``) or a path -> the file's path.

    Args:
        name: what the user gave.
        folder: where the bundled files lie; suffix: their extension (``".urdf"``).
        kind: a word for messages (``"URDF"``, ``"space"``).
        error: the :class:`HintikError` subclass to raise.
        unknown_hint: the end of the message for an unknown name (how to list the choices).
    """
    if not isinstance(name, (str, Path)):
        raise error(f"a {kind} is a file path or a bundled name, not {type(name).__name__}")
    p = Path(name)
    try:
        if p.suffix.lower() == suffix or p.exists() or len(p.parts) > 1:
            if p.is_dir():
                raise error(f"{shown(p)}: is a folder, not a {kind} file")
            if not p.is_file():
                raise error(f"{shown(p)}: no such {kind} file")
            return p
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte, ...
        why = getattr(exc, "strerror", None) or exc
        raise error(f"{shown(p)}: cannot open ({why})") from None
    candidate = folder / f"{name}{suffix}"
    if candidate.is_file():
        return candidate
    raise error(f"unknown {kind} {shown(name, 40)!r}: not a file and not bundled; {unknown_hint}")
