"""Exceptions raised by hintik.

Every error a user can cause derives from :class:`HintikError`; the CLI turns
each into one line on stderr and exit status 2. Messages say what is wrong,
where (file, field, joint) and, where there is a choice, the valid options.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from pathlib import Path

__all__ = [
    "HintikError",
    "RobotError",
    "SpaceError",
    "NoGuideLineError",
    "PoseError",
    "ConfigError",
    "UnknownNameError",
    "OutputError",
    "short_list",
    "did_you_mean",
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


def did_you_mean(name: object, choices: Iterable[object]) -> str:
    """``" (did you mean 'x'?)"`` naming the choices closest to ``name`` (difflib), or ``""``."""
    options = [str(c) for c in choices]
    text = str(name)
    close = [c for c in options if c.casefold() == text.casefold()]  # a slip of case
    close = close or difflib.get_close_matches(text, options, n=2, cutoff=0.6)
    if not close and len(text) >= 3:  # a part of a longer name ("bend45L")
        close = sorted(c for c in options if text.casefold() in c.casefold())[:2]
    if not close:
        return ""
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)"


class HintikError(Exception):
    """Root of every error hintik raises for bad user input."""


class RobotError(HintikError):
    """A URDF that cannot be used: unreadable, malformed, branching, unsupported joints."""


class SpaceError(HintikError):
    """A space file that cannot be used: not JSON, missing or malformed fields."""


class NoGuideLineError(SpaceError, AttributeError):
    """A space without a centre line asked for its mouth or axis (also an
    ``AttributeError``: such a space has no way in, and ``hasattr`` says so)."""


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
            f"unknown {kind} {shown!r}{did_you_mean(name, self.choices)}; choose one of: "
            f"{short_list(self.choices, 10, '; `hintik list` shows them', width=70)}"
        )


class OutputError(HintikError):
    """An output path that cannot be written."""


def shown(text: object, limit: int = 80) -> str:
    """``text`` on one line, cut to ``limit`` characters, for a message."""
    t = " ".join(str(text).split())
    return t if len(t) <= limit else t[: limit - 3] + "..."


def shown_path(path: object, limit: int = 80) -> str:
    """A file's path for a message, at most ``limit`` characters: where it is too long,
    its folders are cut in the middle, never its name (``/tmp/a/.../bad.json``)."""
    t = " ".join(str(path).split())
    if len(t) <= limit:
        return t
    head, sep, name = t.rpartition("/")
    if not sep or len(name) > limit - 8:
        return "..." + t[len(t) - limit + 3:]
    keep = limit - len(name) - 5  # head[:keep] + "/.../" + name
    return f"{head[:keep]}/.../{name}"


def one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line, cut to ``limit`` characters (its type if empty)."""
    return shown(" ".join(str(exc).split()) or type(exc).__name__, limit)


def resolve_file(name: object, *, folder: Path, suffix: str, kind: str,
                 error: type[HintikError], unknown_hint: str,
                 choices: Sequence[str] = ()) -> Path:
    """A bundled resource's name (``folder / name + suffix``) or a path -> the file's path.

    Args:
        name: what the user gave.
        folder: where the bundled files lie; suffix: their extension (``".urdf"``).
        kind: a word for messages (``"URDF"``, ``"space"``).
        error: the :class:`HintikError` subclass to raise.
        unknown_hint: the end of the message for an unknown name (how to list the choices).
        choices: the bundled names, for a "did you mean" of an unknown name.
    """
    if not isinstance(name, (str, Path)):
        raise error(f"a {kind} is a file path or a bundled name, not {type(name).__name__}")
    p = Path(name)
    try:
        if p.suffix.lower() == suffix or p.exists() or len(p.parts) > 1:
            if p.is_dir():
                raise error(f"{shown_path(p)}: is a folder, not a {kind} file")
            if not p.is_file():
                raise error(f"{shown_path(p)}: no such {kind} file")
            return p
    except (OSError, ValueError) as exc:  # a name too long, a NUL byte, ...
        why = getattr(exc, "strerror", None) or exc
        raise error(f"{shown_path(p)}: cannot open ({why})") from None
    candidate = folder / f"{name}{suffix}"
    if candidate.is_file():
        return candidate
    raise error(f"unknown {kind} {shown(name, 40)!r}{did_you_mean(name, choices)}: "
                f"not a file and not bundled; {unknown_hint}")
