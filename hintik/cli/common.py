"""What the ``hintik`` commands share: the argument parser, ``--theta0``, error handling.

Bad input gets one line on stderr and exit status 2; an episode that ran exits
0 whatever its outcome (its status says how it ended).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import TYPE_CHECKING, NoReturn, TypeVar

from hintik.errors import ConfigError, HintikError, PoseError, UnknownNameError, one_line

if TYPE_CHECKING:  # torch and the kinematics load only in the commands that need them
    from hintik.robot.arm import Arm
    from hintik.sim.spaces.tube import AnySpace

__all__ = ["Parser", "theta0", "suggested_theta0", "option_help", "dispatch", "with_flags",
           "NAME_FLAGS"]

T = TypeVar("T")

#: the flag that gives each kind of registered name (for the errors of unknown names)
NAME_FLAGS = {"controller": "--controller", "hint generator": "--hint", "planner": "--planner"}


class Parser(argparse.ArgumentParser):
    """argparse, with usage errors in two short lines rather than the whole usage."""

    def error(self, message: str) -> NoReturn:
        if "--theta0" in message and "expected one argument" in message:
            message += " (write --theta0=-10,20,30 when the first angle is negative)"
        self.exit(2, f"{self.prog}: error: {message}\n(`{self.prog} -h` for help)\n")


def theta0(text: str, n: int) -> list[float]:
    """``--theta0`` text -> ``n`` finite numbers, as written (degrees; metres if prismatic).

    Values are separated by commas or spaces. Raises :class:`PoseError` naming the value.
    """
    parts = re.split(r"[,\s]+", text.strip()) if text.strip() else []
    if not parts:
        raise PoseError(f"--theta0 is empty; give {n} values, one per joint [deg]")
    out = []
    for i, q in enumerate(parts):
        shown = q if len(q) <= 20 else q[:17] + "..."
        try:
            v = float(q)
        except ValueError:
            what = "is empty" if not q else f"({shown!r}) is not a number"
            raise PoseError(f"--theta0: value {i + 1} {what}") from None
        if not math.isfinite(v):
            raise PoseError(f"--theta0: value {i + 1} ({shown!r}) is not finite")
        out.append(v)
    if len(out) != n:
        raise PoseError(f"--theta0: expected {n} values [deg], one per joint, got {len(out)}")
    return out


def option_help(what: str, choices: Iterable[str], default: str) -> str:
    """An option's help naming every registered choice (from the registry, not by hand)."""
    return f"{what}: {', '.join(sorted(choices))} (default: {default})"


def suggested_theta0(arm: Arm, space: AnySpace) -> str:
    """The space's suggested start pose for ``arm`` as ``--theta0`` text [deg].

    Raises :class:`PoseError` saying which robots the space has poses for.
    """
    pose = space.start_poses.get(arm.name)
    if pose is not None:
        return ",".join(repr(v) for v in pose)
    has = (f"suggests start poses only for {', '.join(sorted(space.start_poses))}"
           if space.start_poses else "suggests no start pose")
    raise PoseError(f"--theta0 is needed: space {space.name!r} {has}, not for {arm.name!r}")


def with_flags(build: Callable[[], T], flags: Mapping[str, str]) -> T:
    """``build()``, its :class:`ConfigError` worded with the command's flag names.

    ``flags`` maps a setting's name in the Python API (``max_steps``,
    ``sensor.noise_std``) to its flag (``--max-steps``, ``--noise``): a message that
    starts with the setting's name starts with the flag instead. An unknown name
    (controller, hint, planner) gets its flag in front (:data:`NAME_FLAGS`).
    """
    try:
        return build()
    except UnknownNameError as exc:
        flag = NAME_FLAGS.get(exc.kind)
        if flag is None:
            raise
        raise ConfigError(f"{flag}: {exc}") from None
    except ConfigError as exc:
        msg = str(exc)
        for name, flag in flags.items():
            if msg.startswith(name) and msg[len(name):][:1] in (" ", ":", "="):
                raise ConfigError(flag + msg[len(name):]) from None
        raise


def dispatch(args: argparse.Namespace) -> int:
    """Run the parsed command ``args.func(args)``: its exit status.

    Returns 0 when the command ran, 2 for bad input (one line on stderr), 1 for an
    internal error (a bug: two lines on stderr; ``HINTIK_DEBUG=1`` re-raises it
    with its traceback), 130 when interrupted.
    """
    # a command that needs no torch (``list``) sets ``torch=False``: it starts without it
    flush = _flush_subnormals(True) if getattr(args, "torch", True) else False
    try:
        return int(args.func(args))
    except HintikError as exc:
        print(f"hintik: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hintik: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("HINTIK_DEBUG"):
            raise
        print(
            f"hintik: internal error: {type(exc).__name__}: {one_line(exc, 200)}", file=sys.stderr
        )
        print("hintik: this is a bug; HINTIK_DEBUG=1 shows its traceback", file=sys.stderr)
        return 1
    finally:
        if flush:
            _flush_subnormals(False)


def _flush_subnormals(on: bool) -> bool:
    """Flush subnormal floats while a command runs (errors shrinking to 0 in the online
    training must not drop to the slow subnormal path); restored afterwards, since
    ``main`` may run inside another program (the tests)."""
    import torch

    return bool(torch.set_flush_denormal(on))
