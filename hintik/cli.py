"""The ``hintik`` command line: run, reproduce, bench, sweep, list.

Bad input gets one line on stderr and exit status 2; an episode that ran exits
0 whatever its outcome (its status says how it ended).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

from hintik.errors import ConfigError, HintikError, OutputError, PoseError, short_list

if TYPE_CHECKING:
    from hintik.arm import Arm
    from hintik.space import Space

__all__ = ["main"]

#: modules with an ``add_commands(subparsers)`` adding their subcommands
_COMMAND_MODULES = ("hintik.bench", "hintik.sweep_cli")

#: [m] a start pose closer than this to a wall touches it
_TOUCH = 1e-9


def _one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line, cut to ``limit`` characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors in two short lines rather than the whole usage."""

    def error(self, message: str) -> NoReturn:
        if "--theta0" in message and "expected one argument" in message:
            message += " (write --theta0=-10,20,30 when the first angle is negative)"
        self.exit(2, f"{self.prog}: error: {message}\n(`{self.prog} -h` for help)\n")


def _theta0(text: str, n: int) -> list[float]:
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


def _start_pose(text: str, arm: Arm) -> list[float]:
    """``--theta0`` -> the start pose in the arm's units (rad; m for prismatic joints).

    Raises :class:`PoseError` for a wrong count or a value outside its joint's limits.
    """
    import numpy as np

    try:
        values = _theta0(text, arm.dof)
    except PoseError as exc:
        if "expected" not in str(exc):
            raise
        got = len(re.split(r"[,\s]+", text.strip()))
        raise PoseError(
            f"--theta0: {arm.name} has {arm.dof} joints ({short_list(arm.joint_names, 4)}), "
            f"got {got} values"
        ) from None
    lo, hi = (x.numpy() for x in arm.limits())
    theta = []
    for v, name, kind, a, b in zip(values, arm.joint_names, arm.joint_types, lo, hi, strict=True):
        metres = kind == "prismatic"
        val = v if metres else math.radians(v)
        if not a <= val <= b:
            unit, (a_u, b_u) = ("m", (a, b)) if metres else ("deg", np.degrees([a, b]))
            raise PoseError(
                f"--theta0: joint {name!r} = {v:g} {unit} is outside its limits "
                f"[{a_u:g}, {b_u:g}] {unit}"
            )
        theta.append(val)
    return theta


def _check_start(arm: Arm, space: Space, theta: list[float]) -> None:
    """Raise :class:`PoseError` if the start pose touches a wall, naming the link."""
    import torch

    from hintik.geometry import segment_distance

    pts = arm.fk(torch.tensor([theta], dtype=torch.float64))[0]  # (F, 3)
    walls = space.walls_tensor()
    d = segment_distance(pts[:-1, None], pts[1:, None], walls[None, :, 0], walls[None, :, 1])
    seg_d = d.amin(-1)  # (F-1,)
    k = int(seg_d.argmin())
    if float(seg_d[k]) <= _TOUCH:
        raise PoseError(
            f"--theta0: the start pose already touches a wall of {space.name!r} "
            f"(link {arm.frame_names[k]!r})"
        )


def _writable(path: str | None, what: str, suffix: str | None = None) -> Path | None:
    """Check that ``path`` can be written, without leaving a file behind."""
    if path is None:
        return None
    p = Path(path)
    try:
        if p.is_dir():
            raise OutputError(f"{what} {p}: is a folder")
        if suffix is not None and p.suffix != suffix:
            p = p.with_name(p.name + suffix)  # what numpy writes
        if p.is_dir():
            raise OutputError(f"{what} {p}: is a folder")
        if not p.parent.is_dir():
            raise OutputError(f"{what} {p}: folder {p.parent} does not exist")
        existed = p.exists()
        with open(p, "ab"):
            pass
        if not existed:
            p.unlink()
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot write ({exc.strerror or exc})") from None
    return p


def _plot_format(path: str) -> None:
    """Raise if ``--plot`` cannot be honoured: no matplotlib, or an unknown file type."""
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise ConfigError("--plot needs matplotlib: pip install 'hintik[plot]'") from None
    kinds = FigureCanvasBase.get_supported_filetypes()
    ext = Path(path).suffix.lower().lstrip(".")
    if ext and ext not in kinds:
        raise OutputError(f"--plot {path}: unknown image type {ext!r}; use one of: png, pdf, svg")


def _device(text: str) -> str:
    """Raise :class:`ConfigError` unless ``--device`` names a device usable here."""
    import torch

    try:
        dev = torch.device(text)
    except (RuntimeError, ValueError, TypeError):
        msg = f"--device {text!r}: not a device (cpu, cuda, cuda:1, mps, ...)"
        raise ConfigError(msg) from None
    try:
        torch.zeros(1, device=dev)
    except (RuntimeError, AssertionError, ValueError, TypeError) as exc:
        raise ConfigError(f"--device {text!r}: not usable here ({_one_line(exc, 80)})") from None
    return text


def _seed(text: str) -> int:
    """``--seed``: an integer that fits torch's 64-bit seeds."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text[:20]!r}") from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(f"must be in [0, 2**63), got {text[:25]}")
    return v


def _cmd_run(a: argparse.Namespace) -> int:
    import numpy as np

    from hintik.arm import Arm
    from hintik.controllers import make_controller
    from hintik.hints import make_hint
    from hintik.loop import RunConfig, simulate
    from hintik.planner import PlannerConfig
    from hintik.sensor import SensorConfig
    from hintik.space import Space

    # the cheap checks first, and every check before the run
    make_controller(a.controller)
    make_hint(a.hint)
    cfg = RunConfig(
        controller=a.controller,
        hint=a.hint,
        seed=a.seed,
        max_steps=a.max_steps,
        sensor=SensorConfig(noise_std=a.noise),
        planner=PlannerConfig(kind=a.planner, depth=a.depth if a.depth is not None else math.inf),
    )
    for fig in (a.plot, a.plot_hints):
        if fig is not None:
            _plot_format(fig)
    device = _device(a.device)
    arm = Arm(a.robot, end_link=a.end_link)
    space = Space.load(a.space)
    th = _start_pose(a.theta0, arm)
    _check_start(arm, space, th)
    out = _writable(a.out, "--out", ".npz")
    plot = _writable(a.plot, "--plot")
    plot_hints = _writable(a.plot_hints, "--plot-hints")
    r = simulate(arm, space, np.asarray(th), cfg, device=device)
    ep = r.episode(0)
    if out is not None:
        ep.to_npz(out)
    if plot is not None:
        from hintik.plot import plot_episode

        plot_episode(ep, space, plot)
    if plot_hints is not None:
        from hintik.plot import plot_hints as draw_hints

        draw_hints(ep, plot_hints)
    s = ep.summary()
    if a.json:
        print(json.dumps(s))
    else:
        hint = f" ({s['hint']} hint)" if s["hint"] != "none" else ""
        print(
            f"{s['robot']} in {s['space']} with {s['controller']}{hint}: "
            f"{s['status']}{' (' + s['reason'] + ')' if s['reason'] else ''}; "
            f"depth {s['depth_m']:.3f} m, min clearance {s['min_clearance_m'] * 1e3:.1f} mm, "
            f"max tracking error {s['tracking_max_m'] * 1e3:.3f} mm, {s['steps']} steps"
        )
    return 0


def _cmd_list(a: argparse.Namespace) -> int:
    from hintik.arm import bundled_robots
    from hintik.controllers import CONTROLLERS
    from hintik.hints import HINTS, make_hint
    from hintik.space import bundled_spaces

    make_hint("path")  # registers the fuzzy generators
    info = {
        "robots": bundled_robots(),
        "spaces": bundled_spaces(),
        "controllers": sorted(CONTROLLERS),
        "hints": sorted(HINTS),
    }
    if a.json:
        print(json.dumps(info))
    else:
        for k, v in info.items():
            print(f"{k}: {', '.join(v)}")
    return 0


def _cmd_reproduce(a: argparse.Namespace) -> int:
    from hintik.reproduce import reproduce

    summary = reproduce(Path(a.out), quick=a.quick, progress=sys.stderr.isatty())
    print(json.dumps(summary) if a.json else f"wrote {a.out}/summary.json and figures")
    return 0


def _parser() -> argparse.ArgumentParser:
    from hintik import __version__

    p = _Parser(
        prog="hintik",
        description="Online, sensor-guided, collision-free inverse kinematics of redundant arms.",
    )
    p.add_argument("--version", action="version", version=f"hintik {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run one episode")
    r.add_argument("robot", help="a bundled robot's name (planar3, ...) or a URDF file")
    r.add_argument("space", help="a bundled space's name or a space JSON file")
    r.add_argument(
        "--theta0",
        required=True,
        help="start pose, one value per joint: DEG,DEG,... (metres for prismatic joints)",
    )
    r.add_argument("--end-link", help="the end link, where the chain branches (default: its leaf)")
    r.add_argument(
        "--controller", default="hint-nn", help="hint-nn (default); `hintik list` shows all"
    )
    r.add_argument("--hint", default="path", help="hint generator: path (default), fuzzy-tuned")
    r.add_argument("--planner", default="centered", help="centered (default) or bisector")
    r.add_argument("--seed", type=_seed, default=0, help="seed of the network's initial weights")
    r.add_argument("--max-steps", type=int, default=2000)
    r.add_argument(
        "--depth",
        type=float,
        default=None,
        help="path length to travel [m] before 'reached' (default: as far as it can)",
    )
    r.add_argument("--noise", type=float, default=0.0, help="range noise std [m]")
    r.add_argument("--device", default="cpu")
    r.add_argument("--out", help="write the result .npz here")
    r.add_argument("--plot", help="write a figure (PNG) here")
    r.add_argument("--plot-hints", help="write the hint generator's profiles theta_h (PNG) here")
    r.add_argument("--json", action="store_true", help="print the metrics as one JSON line")
    r.set_defaults(func=_cmd_run)

    q = sub.add_parser("reproduce", help="the paper's scenarios, with figures")
    q.add_argument("--out", required=True, help="output folder")
    q.add_argument("--quick", action="store_true", help="a faster, smaller example 3.2")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=_cmd_reproduce)

    import importlib
    import importlib.util

    for mod in _COMMAND_MODULES:  # subcommands that live beside the code they drive
        if importlib.util.find_spec(mod) is not None:
            importlib.import_module(mod).add_commands(sub)

    ls = sub.add_parser("list", help="bundled robots and spaces, controllers, hints")
    ls.add_argument("--json", action="store_true")
    ls.set_defaults(func=_cmd_list)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hintik`` console script.

    Returns 0 when the command ran, 2 for bad input (one line on stderr), 1 for an
    internal error (a bug: two lines on stderr; ``HINTIK_DEBUG=1`` re-raises it
    with its traceback), 130 when interrupted.
    """
    args = _parser().parse_args(argv)
    flush = _flush_subnormals(True)
    try:
        return int(args.func(args))
    except HintikError as exc:
        print(f"hintik: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hintik: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("HINTIK_DEBUG"):
            raise
        print(
            f"hintik: internal error: {type(exc).__name__}: {_one_line(exc, 200)}", file=sys.stderr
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


if __name__ == "__main__":
    sys.exit(main())
