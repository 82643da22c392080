"""The ``hintik`` command line: run, reproduce, bench, sweep, list.

Bad input gets one line on stderr and exit status 2; an episode that ran exits
0 whatever its outcome (its status says how it ended).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from hintik.errors import HintikError, OutputError, PoseError

__all__ = ["main"]

#: modules with an ``add_commands(subparsers)`` adding their subcommands
_COMMAND_MODULES = ("hintik.bench", "hintik.sweep_cli")


def _theta0(text: str, n: int) -> list[float]:
    parts = [p.strip() for p in text.split(",")]
    out = []
    for i, p in enumerate(parts):
        try:
            v = float(p)
        except ValueError:
            raise PoseError(f"--theta0: value {i + 1} ({p!r}) is not a number") from None
        if not math.isfinite(v):
            raise PoseError(f"--theta0: value {i + 1} ({p!r}) is not finite")
        out.append(v)
    if len(out) != n:
        raise PoseError(f"--theta0: expected {n} angles [deg], one per joint, got {len(out)}")
    return out


def _writable(path: str | None, what: str) -> Path | None:
    if path is None:
        return None
    p = Path(path)
    if p.exists() and p.is_dir():
        raise OutputError(f"{what} {p}: is a directory")
    if not p.parent.exists():
        raise OutputError(f"{what} {p}: folder {p.parent} does not exist")
    try:
        with open(p, "ab"):
            pass
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot write ({exc.strerror})") from None
    return p


def _cmd_run(a: argparse.Namespace) -> int:
    import numpy as np

    from hintik.arm import Arm
    from hintik.controllers import make_controller
    from hintik.hints import make_hint
    from hintik.planner import PlannerConfig
    from hintik.sensor import SensorConfig
    from hintik.simulate import RunConfig, simulate
    from hintik.space import Space

    arm = Arm(a.robot)
    space = Space.load(a.space)
    th = _theta0(a.theta0, arm.dof)
    out = _writable(a.out, "--out")
    plot = _writable(a.plot, "--plot")
    make_controller(a.controller)  # validates the name before the run
    make_hint(a.hint)
    cfg = RunConfig(
        controller=a.controller,
        hint=a.hint,
        seed=a.seed,
        max_steps=a.max_steps,
        sensor=SensorConfig(noise_std=a.noise),
        planner=PlannerConfig(kind=a.planner, depth=a.depth if a.depth is not None else math.inf),
    )
    r = simulate(arm, space, np.radians(th), cfg, device=a.device)
    ep = r.episode(0)
    if out is not None:
        ep.to_npz(out)
    if plot is not None:
        from hintik.plot import plot_episode

        plot_episode(ep, space, plot)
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

    p = argparse.ArgumentParser(
        prog="hintik",
        description="Online, sensor-guided, collision-free inverse kinematics of redundant arms.",
    )
    p.add_argument("--version", action="version", version=f"hintik {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run one episode")
    r.add_argument("robot", help="a bundled robot's name (planar3, ...) or a URDF file")
    r.add_argument("space", help="a bundled space's name or a space JSON file")
    r.add_argument("--theta0", required=True, help="start pose, degrees: DEG,DEG,...")
    r.add_argument("--controller", default="hint-nn")
    r.add_argument("--hint", default="path", help="hint generator")
    r.add_argument("--planner", default="centered", help="centered (default) or bisector")
    r.add_argument("--seed", type=int, default=0)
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
    """Entry point of the ``hintik`` console script."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except HintikError as exc:
        print(f"hintik: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hintik: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
