"""``hintik run``: one episode, its summary line (or JSON), optional result file and figures."""

from __future__ import annotations

import argparse
import json
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING

from hintik.cli.common import option_help, suggested_theta0, theta0, with_flags
from hintik.cli.names import CONTROLLERS, HINTS, PLANNERS
from hintik.errors import OutputError, PoseError, short_list

if TYPE_CHECKING:  # the command's modules are imported when it runs: `hintik --help` is quick
    from hintik.robot.arm import Arm
    from hintik.sim import loop
    from hintik.sim.spaces.tube import AnySpace

__all__ = ["add_parser", "add_episode_arguments", "add_method_arguments", "episode_inputs"]

#: [m] a start pose closer than this to a wall touches it
_TOUCH = 1e-9


def _start_pose(text: str, arm: Arm) -> list[float]:
    """``--theta0`` -> the start pose in the arm's units (rad; m for prismatic joints).

    Raises :class:`PoseError` for a wrong count or a value outside its joint's limits.
    """
    import numpy as np

    try:
        values = theta0(text, arm.dof)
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


def _check_start(arm: Arm, space: AnySpace, theta: list[float]) -> None:
    """Raise :class:`PoseError` if the start pose touches a wall, naming the link."""
    import torch

    from hintik.sim.world import world_of

    pts = arm.fk(torch.tensor([theta], dtype=torch.float64))[0]  # (F, 3)
    # each link on its own row of the space's world: its certified clearance
    links = torch.stack([pts[:-1], pts[1:]], dim=1)  # (F-1, 2, 3)
    seg_d = world_of([space] * len(links)).clearance(links)
    k = int(seg_d.argmin())
    if float(seg_d[k]) <= _TOUCH:
        raise PoseError(
            f"--theta0: the start pose already touches a wall of {space.name!r} "
            f"(link {arm.frame_names[k]!r})"
        )


def _theta0(text: str | None, arm: Arm, space: AnySpace, where: str) -> list[float]:
    """``--theta0``, else the space's suggested pose, checked against the limits and walls.

    A suggested pose that does not fit (its count, a limit, a wall) is the space
    file's fault: the message names it (``where``: SPACE as given) and its key, and asks
    for ``--theta0``.
    """
    if text is not None:
        th = _start_pose(text, arm)
        _check_start(arm, space, th)
        return th
    suggested = suggested_theta0(arm, space)
    try:
        th = _start_pose(suggested, arm)
        _check_start(arm, space, th)
    except PoseError as exc:
        why = str(exc).removeprefix("--theta0: ")
        why = why.replace("the start pose already", "already", 1)
        sep = " " if why.startswith("already") else ": "
        place = where if len(where) <= 60 else "..." + where[-57:]  # keep the file's name
        raise PoseError(f"{place}: start_poses[{arm.name!r}]{sep}{why}; "
                        "give --theta0") from None
    return th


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


def _seed(text: str) -> int:
    """``--seed``: an integer that fits torch's 64-bit seeds."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text[:20]!r}") from None
    if not 0 <= v < 2**63:
        raise argparse.ArgumentTypeError(f"must be in [0, 2**63), got {text[:25]}")
    return v


#: the run's settings as the flags of ``hintik run`` name them (for its error messages)
FLAGS = {"max_steps": "--max-steps", "sensor.noise_std": "--noise", "planner.depth": "--depth",
         "seed": "--seed", "sensor planes": "--scan-planes", "sensor spread": "--scan-spread",
         "sensor.elevation": "--scan-spread"}


def _config(a: argparse.Namespace) -> loop.RunConfig:
    """The run's configuration; unknown controller or hint names raise here, before any work."""
    from hintik.robot.controllers import make_controller
    from hintik.robot.hints import make_hint
    from hintik.robot.planner import PlannerConfig
    from hintik.sim import loop
    from hintik.sim.sensor import SensorConfig

    def build() -> loop.RunConfig:
        make_controller(a.controller)
        make_hint(a.hint)
        depth = a.depth if a.depth is not None else math.inf
        cfg = loop.RunConfig(
            controller=a.controller,
            hint=a.hint,
            seed=a.seed,
            max_steps=a.max_steps,
            sensor=SensorConfig(noise_std=a.noise, axis=a.sensor_axis,
                                elevation=_elevation(a.scan_planes, a.scan_spread)),
            planner=PlannerConfig(kind=a.planner, depth=depth),
        )
        return cfg.without_safety() if a.no_safety else cfg

    return with_flags(build, FLAGS)


def _elevation(planes: int | None, spread: float) -> tuple[float, ...] | None:
    """``--scan-planes`` / ``--scan-spread`` -> ``SensorConfig.elevation`` (None: chosen
    for the arm)."""
    if planes is None:
        return None
    from hintik.sim.sensor import SensorConfig

    return SensorConfig.two_axis(planes, math.radians(spread)).elevation


def _summary_line(s: dict) -> str:
    """The episode's summary on one line."""
    hint = f" ({s['hint']} hint)" if s["hint"] != "none" else ""
    return (
        f"{s['robot']} in {s['space']} with {s['controller']}{hint}: "
        f"{s['status']}{' (' + s['reason'] + ')' if s['reason'] else ''}; "
        f"depth {s['depth_m']:.3f} m, min clearance {s['min_clearance_m'] * 1e3:.1f} mm, "
        f"max tracking error {s['tracking_max_m'] * 1e3:.3f} mm, {s['steps']} steps"
    )


def episode_inputs(a: argparse.Namespace) -> tuple[Arm, AnySpace, list[float]]:
    """The arm, the space and the start pose of :func:`add_episode_arguments`' flags
    (ROBOT, SPACE, ``--theta0``, ``--end-link``), the pose checked against the joint
    limits and the walls."""
    from hintik.robot.arm import Arm
    from hintik.sim.spaces.tube import Space

    arm = Arm(a.robot, end_link=a.end_link)
    space = Space.load(a.space)
    return arm, space, _theta0(a.theta0, arm, space, a.space)


def _cmd_run(a: argparse.Namespace) -> int:
    import numpy as np

    from hintik.machine import check_device
    from hintik.plot import check_image_type, plot_episode, plot_hints
    from hintik.plot3d import html_available, plot_episode_3d, write_html
    from hintik.sim import loop

    # the cheap checks first, and every check before the run
    cfg = _config(a)
    for fig, flag in ((a.plot, "--plot"), (a.plot_hints, "--plot-hints")):
        if fig is not None:
            check_image_type(fig, flag)
    if a.html is not None:
        html_available()
    check_device(a.device)
    arm, space, th = episode_inputs(a)
    out = _writable(a.out, "--out", ".npz")
    plot = _writable(a.plot, "--plot")
    hints_plot = _writable(a.plot_hints, "--plot-hints")
    html = _writable(a.html, "--html")
    # looked up at the call, so that a test can replace hintik.sim.loop.simulate
    r = loop.simulate(arm, space, np.asarray(th), cfg, device=a.device)
    ep = r.episode(0)
    if out is not None:
        ep.to_npz(out)
    if plot is not None:  # a planar arm in a planar space: the paper's figure; else 3-D
        if space.planar and arm.is_planar:
            plot_episode(ep, space, plot)  # type: ignore[arg-type]  # planar: walls
        else:
            plot_episode_3d(ep, space, plot)
    if html is not None:
        write_html(ep, space, html)
    if hints_plot is not None:
        plot_hints(ep, hints_plot)
    s = ep.summary()
    print(json.dumps(s) if a.json else _summary_line(s))
    return 0


def add_episode_arguments(p: argparse.ArgumentParser) -> None:
    """ROBOT, SPACE, ``--theta0``, ``--end-link`` and ``--sensor-axis``: what ``hintik run``
    and ``hintik bench`` take to set an arm in a space (:func:`episode_inputs` reads them)."""
    p.add_argument("robot", help="a bundled robot's name (planar3, ...) or a URDF file")
    p.add_argument("space", help="a bundled space's name or a space JSON file")
    p.add_argument(
        "--theta0",
        default=None,
        help="start pose, one value per joint: DEG,DEG,... (metres for prismatic joints); "
        "default: the space's suggested pose for the robot (`hintik list` shows them)",
    )
    p.add_argument("--end-link", help="the end link, where the URDF has several leaves (default: "
                   "its single leaf); branches off the chain to it are ignored")
    p.add_argument("--sensor-axis", default="x", choices=("x", "y", "z", "-x", "-y", "-z"),
                   help="the end link's axis the sensor looks along (default: x, the paper's "
                   "X_e; most vendor URDFs point their tools along z)")


def add_method_arguments(p: argparse.ArgumentParser) -> None:
    """``--controller``, ``--hint`` and ``--planner`` (``run`` and ``bench``)."""
    p.add_argument("--controller", default="hint-nn",
                   help=option_help("the controller", CONTROLLERS, "hint-nn"))
    p.add_argument("--hint", default="path",
                   help=option_help("the hint generator", HINTS, "path"))
    p.add_argument("--planner", default="centered",
                   help=option_help("the path planner", PLANNERS, "centered"))


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``run`` to the ``hintik`` subcommands."""
    r = sub.add_parser("run", help="run one episode")
    add_episode_arguments(r)
    add_method_arguments(r)
    r.add_argument("--seed", type=_seed, default=0,
                   help="seed of the network's initial weights and the sensor noise (default: 0)")
    r.add_argument("--max-steps", type=int, default=2000,
                   help="control steps at most, the entrance included (default: 2000)")
    r.add_argument(
        "--depth",
        type=float,
        default=None,
        help="path length to travel [m] before 'reached' (default: as far as it can)",
    )
    r.add_argument("--noise", type=float, default=0.0, help="range noise std [m]")
    r.add_argument("--no-safety", action="store_true",
                   help="without the safety measures (RunConfig.without_safety(): no corridor "
                   "check, no scan memory, no survey, the cone from the path's start); they "
                   "are on by default (docs/safety.md)")
    r.add_argument("--scan-planes", type=int, default=None,
                   help="gamma_y planes of the two-axis scan, eq. (1) (default: 1 for a planar "
                   "arm, 25 for a spatial one)")
    r.add_argument("--scan-spread", type=float, default=120.0,
                   help="the planes' spread of gamma_y [deg] (default: 120)")
    r.add_argument("--device", default="cpu",
                   help="torch device of the rollout: cpu (default), cuda, cuda:N")
    r.add_argument("--out", help="write the result .npz here")
    r.add_argument("--plot", help="write a figure (PNG, PDF, SVG by suffix) here: the paper's "
                   "for a planar arm in a planar space, else the 3-D one")
    r.add_argument("--html", help="write a self-contained interactive 3-D page here (plotly: "
                   "the space, the arm over time with a slider, the planned path)")
    r.add_argument("--plot-hints", help="write the hint generator's profiles theta_h (PNG) here")
    r.add_argument("--json", action="store_true", help="print the metrics as one JSON line")
    r.set_defaults(func=_cmd_run)
