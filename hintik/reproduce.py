"""``hintik reproduce``: the paper's scenarios (Figs. 8-10) and example 3.2, with figures.

Each scenario runs with the default controller and, beside it, the paper's
network and fuzzy hints as written (``hint-nn-paper`` with ``fuzzy-paper``) for
comparison. ``summary.json`` holds, for ``fig8``, ``fig9``, ``fig10``, the
default run's status, collided, minimum clearance, tracking error, depth and
steps, and the as-written run's under ``as_written``; for ``example32`` the
outputs of ``case1`` and ``case2``.

While it runs, a line per scenario as it starts and as it ends goes to stderr (a
tqdm bar too with ``progress=True``); at the end :func:`format_table` prints one
line per run to stdout: status, depth, clearance and the paper's result beside
hintik's.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hintik.errors import OutputError, SpaceError
from hintik.plot import episode_title, plot_episode, plot_example32
from hintik.plot3d import plot_episode_3d
from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig, Safety
from hintik.robot.planner import PlannerConfig
from hintik.sim.example32 import PAPER_CASES, PAPER_OUTPUTS, run_example32
from hintik.sim.loop import simulate
from hintik.sim.scenarios import PAPER_SCENARIOS, SPATIAL_SCENARIOS, Scenario
from hintik.sim.spaces.tube import Space

__all__ = ["reproduce", "as_written_config", "format_table", "PAPER_RESULTS", "AS_WRITTEN"]

#: What the paper reports for each scenario. Figs. 8-10 are figures only (missing
#: from the text): the runs are said to avoid collisions; no depth or clearance.
PAPER_RESULTS: dict[str, str] = {
    "fig8": "collision-free (depth, clearance n/a)",
    "fig9": "collision-free (depth, clearance n/a)",
    "fig10": "collision-free (depth, clearance n/a)",
}
#: The as-written variant, as the figures and the table name it.
AS_WRITTEN = "hint-nn-paper, fuzzy-paper hints, bisector planner, no guard"


def as_written_config() -> RunConfig:
    """The paper as written: its network, its fuzzy hints, the bisector planner, no guard
    (and none of the safety measures: :meth:`RunConfig.without_safety`)."""
    return RunConfig(
        controller="hint-nn-paper",
        hint="fuzzy-paper",
        planner=PlannerConfig(kind="bisector"),
        safety=Safety(guard=False),
    ).without_safety()


def _default_name(cfg: RunConfig) -> str:
    return (
        f"{cfg.controller}, {cfg.hint} hints, {cfg.planner.kind} planner, "
        f"{'guard on' if cfg.guard else 'no guard'}"
    )


def _scenario_metrics(ep: Any) -> dict[str, Any]:
    s = ep.summary()
    return {
        k: s[k]
        for k in (
            "status",
            "reason",
            "collided",
            "min_clearance_m",
            "tracking_max_m",
            "tracking_rms_m",
            "depth_m",
            "steps",
            "max_joint_step_deg",
            "nn_iters_median",
            "controller",
            "hint",
        )
    }


def _run_scenario(key: str, sc: Scenario, out: Path, max_steps: int | None) -> dict[str, Any]:
    """The default and the as-written run of one scenario, their figures, their metrics."""
    arm = Arm(sc.robot)
    space = Space.load(sc.space)
    if not space.planar:  # a round pipe or a mesh
        raise SpaceError(f"{sc.space}: {space.label}; the paper's scenarios are planar")
    th0 = np.radians(sc.theta0_deg)
    entry: dict[str, Any] = {}
    for variant, cfg in (("default", RunConfig()), ("as_written", as_written_config())):
        if max_steps is not None:
            cfg = replace(cfg, max_steps=max_steps)
        ep = simulate(arm, space, th0, cfg).episode(0)
        name = f"as written ({AS_WRITTEN})" if variant == "as_written" else (
            f"hintik default ({_default_name(cfg)})"
        )
        head = f"{key}: {sc.robot} in enclosed space {sc.space}, {name}"
        png = out / (f"{key}_as_written.png" if variant == "as_written" else f"{key}.png")
        plot_episode(ep, space, png, title=episode_title(ep, space, head))
        if variant == "default":
            entry.update(_scenario_metrics(ep))
        else:
            entry["as_written"] = _scenario_metrics(ep)
    return entry


def _run_spatial(key: str, sc: Scenario, out: Path, max_steps: int | None) -> dict[str, Any]:
    """A 3-D scenario: the default controller and, beside it, ``pinv`` (no hint, no
    redundancy resolution), their 3-D figures, their metrics."""
    arm = Arm(sc.robot)
    space = Space.load(sc.space)
    th0 = np.radians(sc.theta0_deg or space.start_poses[sc.robot])
    entry: dict[str, Any] = {}
    for variant, cfg in (("default", RunConfig()), ("pinv", RunConfig(controller="pinv"))):
        if max_steps is not None:
            cfg = replace(cfg, max_steps=max_steps)
        ep = simulate(arm, space, th0, cfg).episode(0)
        png = out / (f"{key}.png" if variant == "default" else f"{key}_{variant}.png")
        plot_episode_3d(ep, space, png, title=episode_title(
            ep, space, f"{key}: {sc.robot} in the round pipe {sc.space}, {cfg.controller}"))
        if variant == "default":
            entry.update(_scenario_metrics(ep))
        else:
            entry[variant] = _scenario_metrics(ep)
    return entry


def _example32_summary(quick: bool, out: Path) -> dict[str, Any]:
    ex = run_example32(epochs=150, n_samples=1000) if quick else run_example32()
    plot_example32(ex, out / "example32.png")
    return {
        "case1": {
            "input": list(PAPER_CASES[0]),
            "output": list(ex.case1),
            "x2_plus_y2": ex.case1_z,
            "paper_output": list(PAPER_OUTPUTS[0]),
        },
        "case2": {
            "input": list(PAPER_CASES[1]),
            "output": list(ex.case2),
            "x2_plus_y2": ex.case2_z,
            "paper_output": list(PAPER_OUTPUTS[1]),
        },
        "hints": ex.hints,
        "hint_noise": ex.hint_noise,
        "epochs": ex.epochs,
        "n_samples": ex.n_samples,
        "seed": ex.seed,
    }


def reproduce(
    out: Path,
    *,
    quick: bool = False,
    progress: bool = False,
    stream: TextIO | None = None,
    table: bool = True,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """Run the paper's scenarios and example 3.2; write figures and ``summary.json`` to ``out``.

    Args:
        out: output folder (made if missing).
        quick: a smaller, faster example 3.2 (150 epochs, 1000 samples).
        progress: also show a tqdm bar on ``stream`` (where tqdm is installed).
        stream: where the progress lines go (default: ``sys.stderr`` at call time).
        table: print :func:`format_table` of the results to ``sys.stdout`` at the end.
        max_steps: cap every run's control steps (default: RunConfig's).

    Returns:
        The contents of ``summary.json``.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create folder ({exc.strerror})") from None
    err = sys.stderr if stream is None else stream
    items: list[tuple[str, Scenario | None]] = [*PAPER_SCENARIOS.items(), ("example32", None),
                                                *SPATIAL_SCENARIOS.items()]
    say = _progress(len(items), progress, err)
    summary: dict[str, Any] = {}
    for n, (key, sc) in enumerate(items, 1):
        beside = "pinv" if key in SPATIAL_SCENARIOS else "as written"
        what = "example 3.2, training the network" if sc is None else (
            f"{sc.robot} in {sc.space}, default and {beside}"
        )
        say(f"[{n}/{len(items)}] {key}: {what} ...", False)
        t0 = time.perf_counter()
        if sc is None:
            summary[key] = _example32_summary(quick, out)
        elif key in SPATIAL_SCENARIOS:
            summary[key] = _run_spatial(key, sc, out, max_steps)
        else:
            summary[key] = _run_scenario(key, sc, out, max_steps)
        done = _outcome(key, summary[key])
        say(f"[{n}/{len(items)}] {key}: done in {time.perf_counter() - t0:.0f} s: {done}", True)
    clean = json.loads(json.dumps(summary, default=float), parse_constant=lambda c: None)
    (out / "summary.json").write_text(json.dumps(clean, indent=1, allow_nan=False) + "\n")
    if table:
        print(format_table(clean), file=sys.stdout, flush=True)
    return clean


def _outcome(key: str, entry: dict[str, Any]) -> str:
    """One phrase for a finished scenario's progress line."""
    if key == "example32":
        (x1, y1), (x2, y2) = entry["case1"]["output"], entry["case2"]["output"]
        return f"case 1 ({x1:.3f}, {y1:.3f}), case 2 ({x2:.3f}, {y2:.3f})"
    if "pinv" in entry:
        return f"default {_status(entry)}, pinv {_status(entry['pinv'])}"
    aw = entry["as_written"]
    return f"default {_status(entry)}, as written {_status(aw)}"


def _status(e: dict[str, Any]) -> str:
    return f"{e['status']}{' (' + e['reason'] + ')' if e.get('reason') else ''}"


def _num(v: Any, fmt: str, scale: float = 1.0) -> str:
    return "n/a" if v is None else format(v * scale, fmt)


def _table_rows(summary: dict[str, Any]) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = []
    for key in PAPER_RESULTS:
        if key not in summary:
            continue
        for run, e in (("default", summary[key]), ("as written", summary[key].get("as_written"))):
            if e is None:
                continue
            rows.append((
                key,
                run,
                _status(e),
                _num(e.get("depth_m"), ".2f"),
                _num(e.get("min_clearance_m"), ".0f", 1e3),
                "collided" if e.get("collided") else "collision-free",
                PAPER_RESULTS[key],
            ))
    for key in SPATIAL_SCENARIOS:
        if key not in summary:
            continue
        for run, e in (("default", summary[key]), ("pinv", summary[key].get("pinv"))):
            rows.append((key, run, _status(e), _num(e.get("depth_m"), ".2f"),
                         _num(e.get("min_clearance_m"), ".0f", 1e3),
                         "collided" if e.get("collided") else "collision-free",
                         "not in the paper (3-D)"))
    ex: dict[str, Any] = summary.get("example32") or {}
    for c in (1, 2) if ex else ():
        case = ex[f"case{c}"]
        x, y = case["output"]
        px, py = case["paper_output"]
        rows.append((
            f"example32 case {c}",
            f"{ex.get('hints', '')} hints",
            f"trained, x^2+y^2 = {_num(case.get('x2_plus_y2'), '.2f')}",
            "n/a",
            "n/a",
            f"({x:.3f}, {y:.3f})",
            f"({px}, {py})",
        ))
    return rows


def format_table(summary: dict[str, Any]) -> str:
    """The closing console table of :func:`reproduce`: one line per run of each
    scenario (fig8, fig9, fig10 default and as written; example 3.2's two cases),
    with status, depth, clearance, hintik's result and the paper's beside it."""
    head = ("scenario", "run", "status", "depth [m]", "clearance [mm]", "hintik", "paper")
    rows = [head, *_table_rows(summary)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    lines += [
        f"default = {_default_name(RunConfig())}; as written = {AS_WRITTEN}.",
        "paper: Figs. 8-10 show collision-free runs and give no depth or clearance (n/a);",
        "example 3.2's outputs are those of section 3.2 for z = 31.25;",
        "snake_*: the 32-joint snake in out-of-plane bends of round pipes (3-D, not in the "
        "paper), beside pinv.",
    ]
    return "\n".join(lines)


def _progress(total: int, bar: bool, stream: TextIO) -> Callable[[str, bool], None]:
    """``say(line, finished)``: write ``line`` to ``stream`` (through tqdm's ``write``
    beside a bar when ``bar`` and tqdm is installed); ``finished`` advances the bar."""
    t: Any = None
    if bar:
        try:
            from tqdm import tqdm

            t = tqdm(total=total, desc="reproduce", unit="scenario", file=stream)
        except ImportError:
            t = None

    def say(line: str, finished: bool) -> None:
        if t is None:
            print(line, file=stream, flush=True)
            return
        t.write(line, file=stream)
        if finished:
            t.update(1)
            if t.n >= total:
                t.close()

    return say
