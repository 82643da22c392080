"""The suite: every controller x every bundled suite tube x seeds -> a table and figures.

    python benchmarks/suite.py                       # seeds 0,1,2, writes docs/suite.*
    python benchmarks/suite.py --seeds 0 --robots planar3 --out /tmp/suite

For each robot (planar3, planar4, planar5: 12 tubes each, from the robot's start
pose) and each controller, one batched ``simulate`` runs every tube and, for the
controllers whose result depends on the seed (the networks: their initial weights),
every seed at once (per-episode seeds); closed-form controllers run once. The
controllers:

* ``pinv``, ``dls``, ``nullspace``, ``hint-pinv``, ``hint-nn``: hintik's defaults;
* ``hint-nn-paper``: the paper as written (``fuzzy-paper`` hints, ``bisector`` planner,
  no guard: :func:`hintik.reproduce.as_written_config`);
* ``distance``: the map-aware reference. It sees the walls (it cheats): the upper
  bound a map-free method is compared with.

Writes ``suite.md`` (summary, then every run), ``suite.csv`` (every run) and
``suite_grid_<robot>.png`` (one row per tube, one column per controller, seed 0).
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from hintik.reproduce import as_written_config  # noqa: E402
from hintik.robot.arm import Arm  # noqa: E402
from hintik.sim.loop import RunConfig, simulate  # noqa: E402
from hintik.sim.scenarios import START_POSES, SUITE_ROBOTS, suite  # noqa: E402
from hintik.sim.spaces.tube import Space  # noqa: E402
from hintik.timing import controller_for, machine_info  # noqa: E402


@dataclass(frozen=True)
class Entry:
    """A controller of the suite: its run settings and whether the seed matters."""

    name: str
    config: RunConfig
    seeded: bool
    note: str


ENTRIES = {
    e.name: e
    for e in (
        Entry("pinv", RunConfig(controller="pinv"), False, "eq. (8), no redundancy resolution"),
        Entry("dls", RunConfig(controller="dls"), False, "damped least squares"),
        Entry("nullspace", RunConfig(controller="nullspace"), False, "eq. (7) with eq. (43)"),
        Entry("hint-pinv", RunConfig(controller="hint-pinv"), False, "eq. (7), y from the hint"),
        Entry("hint-nn", RunConfig(controller="hint-nn"), True, "the hint network (default)"),
        Entry(
            "hint-nn-paper",
            as_written_config(),
            True,
            "the paper as written: fuzzy-paper hints, bisector planner, no guard",
        ),
        Entry(
            "distance",
            RunConfig(controller="distance"),
            False,
            "map-aware reference: SEES THE WALLS (cheats)",
        ),
    )
}

COLUMNS = [
    "robot",
    "space",
    "controller",
    "hint",
    "seed",
    "status",
    "reason",
    "collided",
    "min_clearance_mm",
    "depth_m",
    "tracking_max_mm",
    "tracking_rms_mm",
    "max_joint_step_deg",
    "steps",
    "nn_iters_median",
    "batch",
    "ms_per_step",
]


def run_robot(
    robot: str, names: list[str], seeds: list[int], *, device: str, max_steps: int,
    dtype: torch.dtype = torch.float64,
) -> tuple[list[dict[str, Any]], dict[str, list[Any]], list[Space]]:
    """Every controller on every tube of ``robot``: rows, seed-0 episodes, the spaces."""
    arm = Arm(robot)
    tubes = suite((robot,))
    spaces = [Space.load(s.space) for s in tubes]
    th0 = np.radians(START_POSES[robot])
    rows: list[dict[str, Any]] = []
    first: dict[str, list[Any]] = {}
    for name in names:
        entry = ENTRIES[name]
        ss = seeds if entry.seeded else [seeds[0]]
        cfg = replace(entry.config, max_steps=max_steps, seed=ss[0])
        ctrl = controller_for(arm, cfg.controller, **cfg.controller_options)
        batch_spaces = [sp for _ in ss for sp in spaces]
        per_episode = [s for s in ss for _ in spaces]
        t0 = time.perf_counter()
        r = simulate(arm, batch_spaces, th0, cfg, controller=ctrl, seeds=per_episode,
                     device=device, dtype=dtype)
        wall = time.perf_counter() - t0
        loop_steps = max(1, r.theta.shape[1] - 1)
        ms = 1e3 * r.wall_s / loop_steps
        eps = r.episodes()
        first[name] = eps[: len(spaces)]
        for ep, seed in zip(eps, per_episode, strict=True):
            s = ep.summary()
            rows.append(
                {
                    "robot": robot,
                    "space": ep.space,
                    "controller": name,
                    "hint": s["hint"],
                    "seed": seed if entry.seeded else "-",
                    "status": s["status"],
                    "reason": s["reason"],
                    "collided": bool(s["collided"]),
                    "min_clearance_mm": 1e3 * s["min_clearance_m"],
                    "depth_m": s["depth_m"],
                    "tracking_max_mm": 1e3 * s["tracking_max_m"],
                    "tracking_rms_mm": 1e3 * s["tracking_rms_m"],
                    "max_joint_step_deg": s["max_joint_step_deg"],
                    "steps": s["steps"],
                    "nn_iters_median": s["nn_iters_median"],
                    "batch": r.batch,
                    "ms_per_step": ms,
                }
            )
        n_col = sum(1 for e in eps if e.metrics.collided)
        print(
            f"{robot:8s} {name:14s} B={r.batch:3d} {loop_steps:5d} steps {wall:7.1f} s, "
            f"{n_col} collided",
            file=sys.stderr,
            flush=True,
        )
    return rows, first, spaces


def _fmt(v: Any, key: str) -> str:
    if isinstance(v, bool):
        return "**yes**" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if key in ("depth_m",):
            return f"{v:.2f}"
        if key in ("min_clearance_mm", "max_joint_step_deg", "ms_per_step"):
            return f"{v:.1f}"
        if key in ("tracking_max_mm", "tracking_rms_mm"):
            return f"{v:.3f}"
        return f"{v:g}"
    return str(v)


def summarise(rows: list[dict[str, Any]], names: list[str], robots: list[str]) -> list[str]:
    """Markdown lines: per controller, collisions per robot and the aggregates."""
    head = (
        "| controller | "
        + " | ".join(f"collided {r}" for r in robots)
        + " | collided total | blocked | reached / max_steps | mean depth [m] "
        "| worst clearance [mm] | max tracking [mm] | median iters/step | note |"
    )
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for name in names:
        mine = [r for r in rows if r["controller"] == name]
        if not mine:
            continue
        cells = []
        for robot in robots:
            rr = [r for r in mine if r["robot"] == robot]
            cells.append(f"{sum(r['collided'] for r in rr)} / {len(rr)}")
        n_col = sum(r["collided"] for r in mine)
        blocked = sum(r["status"] == "blocked" for r in mine)
        other = sum(r["status"] in ("reached", "max_steps") for r in mine)
        depth = float(np.mean([r["depth_m"] for r in mine]))
        clr = min(r["min_clearance_mm"] for r in mine)
        trk = max(r["tracking_max_mm"] for r in mine)
        iters = float(np.median([r["nn_iters_median"] for r in mine]))
        out.append(
            f"| `{name}` | "
            + " | ".join(cells)
            + f" | **{n_col} / {len(mine)}** | {blocked} | {other} | {depth:.2f} | {clr:.1f} "
            f"| {trk:.3f} | {iters:g} | {ENTRIES[name].note} |"
        )
    return out


def _git_rev() -> str:
    root = Path(__file__).resolve().parents[1]
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return rev + (" (with uncommitted changes)" if dirty else "")


def write_markdown(
    path: Path,
    rows: list[dict[str, Any]],
    names: list[str],
    robots: list[str],
    seeds: list[int],
    argv: list[str],
    total_s: float,
    device: str,
) -> None:
    m = machine_info(device)
    lines = [
        "# The suite",
        "",
        "Written by `python benchmarks/suite.py"
        + (" " + " ".join(argv) if argv else "")
        + f"` at commit {_git_rev()}, in {total_s:.0f} s.",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, torch {m['torch']}, {m['threads']} threads, "
        f"Python {m['python']}, device `{device}`"
        + (f" ({m['gpu']})" if "gpu" in m else "")
        + (f"; load average {m['load_avg_1m']} at the end" if "load_avg_1m" in m else "")
        + ". The machine may be shared, so `ms_per_step` is indicative: the speed is in "
        "[`speed.md`](speed.md).",
        "",
        f"Every controller in every bundled suite tube ({len(robots)} robots x 12 tubes, "
        "from each robot's start pose; see docs/interpretation.md, *The suite*). "
        f"Controllers whose result depends on the seed (the networks) ran with seeds "
        f"{', '.join(map(str, seeds))}; closed-form controllers once (seed `-`). Every tube "
        "is longer than the arm can reach, so a run ends `blocked` when the arm can go no "
        "further (or `collided`): depth is how far it got, along the centerline.",
        "",
        "**`distance` cheats**: it is given the walls (closest link-wall points, a repulsive "
        "velocity for the critical point in the null space, Maciejewski-Klein style, and a "
        "velocity damper). It is the upper bound a map-free method is compared with, not a "
        "method of the paper. `hint-nn-paper` is the paper as written (fuzzy-paper hints, "
        "bisector planner, no guard). Its runs are sensitive to rounding: it trains by "
        "momentum descent for up to 2000 iterations a step on hints that jump, so changes "
        "in the last bits of its arithmetic (the order of a sum) send individual runs "
        "elsewhere (between revisions of the network's code its collision count moved "
        "between 96 and 97 of 108); the other controllers' rows stayed the same to the "
        "printed digits.",
        "",
        "## Summary",
        "",
        *summarise(rows, names, robots),
        "",
        "`collided`: runs in which a link touched a wall (certified swept clearance <= 0). "
        "`blocked`: stopped by the loop's guard or by the plan (the reason is in the full "
        "table). Worst clearance: the smallest minimum clearance over the controller's runs. "
        "`ms_per_step` below is the wall time of one batched step of the whole rollout "
        "(`batch` episodes: all tubes, all seeds), set-up included.",
        "",
        "## Every run",
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r[k], k) for k in COLUMNS) + " |")
    lines.append("")
    lines.append(
        "Figures: "
        + ", ".join(f"[`suite_grid_{r}.png`](suite_grid_{r}.png)" for r in robots)
        + " (one row per tube, one column per controller, seed 0)."
    )
    path.write_text("\n".join(lines) + "\n")


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot_robot(path: Path, robot: str, first: dict[str, list[Any]], spaces: list[Space]) -> None:
    """One row per tube, one column per controller (seed 0), the same limits along a row."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from hintik.plot import draw_episode

    names = list(first)
    rows = len(spaces)
    fig, axes = plt.subplots(
        rows, len(names), figsize=(2.0 * len(names), 1.9 * rows), squeeze=False
    )
    for k, sp in enumerate(spaces):
        pts = [np.asarray(sp.walls).reshape(-1, 3)[:, :2]]
        pts += [first[n][k].joints.reshape(-1, 3)[:, :2] for n in names]
        allp = np.concatenate(pts)
        lo, hi = allp.min(0) - 0.1, allp.max(0) + 0.1
        for i, name in enumerate(names):
            ep = first[name][k]
            ax = axes[k, i]
            why = f" ({ep.reason})" if ep.reason else ""
            draw_episode(
                ax,
                ep,
                sp,
                every=max(1, len(ep.theta) // 12),
                title=f"{ep.status}{why}\n"
                f"depth {ep.metrics.depth:.2f} m, clr {ep.metrics.min_clearance * 1e3:.0f} mm",
            )
            ax.set_xlim(lo[0], hi[0])
            ax.set_ylim(lo[1], hi[1])
            ax.set_aspect("equal", adjustable="box")
            ax.title.set_fontsize(6)
            if ep.metrics.collided:
                ax.title.set_color("tab:red")
            ax.set_xlabel("")
            ax.set_ylabel("")
            ax.tick_params(labelsize=4, length=1.5, pad=1)
            for line in ax.lines:
                line.set_linewidth(min(line.get_linewidth(), 0.7))
                line.set_markersize(min(line.get_markersize(), 1.2))
            if k == 0:
                ax.annotate(
                    name,
                    (0.5, 1.55),
                    xycoords="axes fraction",
                    ha="center",
                    fontsize=8,
                    fontweight="bold",
                )
            if i == 0:
                ax.set_ylabel(sp.name, fontsize=7, fontweight="bold")
    fig.suptitle(
        f"{robot}: every suite tube (rows), every controller (columns), seed 0 "
        "(distance sees the walls)",
        fontsize=9,
        y=0.999,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.975), pad=0.4, h_pad=0.6, w_pad=0.3)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    try:  # a palette image: a quarter of the size, for a figure committed under docs/
        from PIL import Image

        with Image.open(path) as im:
            q = im.convert("RGB").quantize(colors=128)
        q.save(path, optimize=True)
    except ImportError:
        pass


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2", help="seeds of the networks (comma-separated)")
    ap.add_argument("--robots", default=",".join(SUITE_ROBOTS))
    ap.add_argument("--controllers", default=",".join(ENTRIES))
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float64", choices=("float64", "float32"))
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs"))
    ap.add_argument("--no-plots", action="store_true")
    args = ap.parse_args(argv)
    argv_used = list(sys.argv[1:] if argv is None else argv)
    if "--out" in argv_used:  # where it was written is not part of how
        i = argv_used.index("--out")
        del argv_used[i : i + 2]
    argv_used = [a for a in argv_used if not a.startswith("--out=")]
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in names if c not in ENTRIES]
    if bad or not seeds or not robots:
        ap.error(f"unknown controllers {bad}; choose from {list(ENTRIES)}" if bad else "empty list")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for robot in robots:
        rr, first, spaces = run_robot(
            robot, names, seeds, device=args.device, max_steps=args.max_steps,
            dtype={"float64": torch.float64, "float32": torch.float32}[args.dtype],
        )
        rows.extend(rr)
        if not args.no_plots:
            plot_robot(out / f"suite_grid_{robot}.png", robot, first, spaces)
    total = time.perf_counter() - t0
    write_csv(out / "suite.csv", rows)
    write_markdown(out / "suite.md", rows, names, robots, seeds, argv_used, total, args.device)
    print("\n".join(summarise(rows, names, robots)))
    print(f"wrote {out}/suite.md, suite.csv and figures in {total:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
