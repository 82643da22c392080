"""The randomized safety benchmark: random tubes nobody designed (issue 12).

    python benchmarks/safety.py --episodes 10000 --out docs        # the full run
    python benchmarks/safety.py --episodes 300 --out /tmp/safety   # a quick one

Episodes are split evenly over the bundled planar arms. Episode i of an arm draws its
tube and start pose with :func:`hintik.random_tubes.random_episode` from the seed
``(arm index, i)``, and runs its controllers with seed i. Episodes run in groups of
``--batch`` (one batched ``simulate`` per group and controller, one space per
episode). Each group's rows are appended to ``safety.csv`` as soon as the group is
done; a rerun with the same ``--out`` skips the groups already there, so an interrupted
run loses nothing it finished. ``--report`` (also run at the end) writes
``safety.md`` and figures of the worst cases of the default controller from the csv.

Every episode's contact is checked twice: by the loop (``collided``, certified swept
clearance) and here, independently, by a brute-force distance between every link
segment and every wall segment at every recorded pose and at poses interpolated
between them in joint space (``--substeps``).
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from hintik.arm import Arm  # noqa: E402
from hintik.loop import RunConfig, simulate  # noqa: E402
from hintik.plot import draw_episode  # noqa: E402
from hintik.random_tubes import RandomTubeConfig, random_episode  # noqa: E402
from hintik.space import Space  # noqa: E402

ARMS = ("planar3", "planar4", "planar5")
CONTROLLERS = ("hint-nn", "hint-pinv", "pinv", "distance")
COLUMNS = ["arm", "episode", "controller", "features", "start", "diameter", "status",
           "reason", "collided", "contact_independent", "min_clearance_mm", "depth_m",
           "steps", "group_s"]


def episodes(arm: Arm, k: int, first: int, count: int, cfg: RandomTubeConfig
             ) -> tuple[list[Space], np.ndarray]:
    """The tubes and start poses of episodes ``first .. first + count - 1`` of arm ``k``."""
    spaces, poses = [], []
    for i in range(first, first + count):
        sp, th = random_episode(arm, cfg, np.random.default_rng([k, i]),
                                name=f"{arm.name}-r{i}")
        spaces.append(sp)
        poses.append(th)
    return spaces, np.stack(poses)


def _seg_dist2(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Squared 2-D distances between segments p (..., 2) and q (..., 2), broadcast."""
    def pt(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = b - a
        t = np.clip(((x - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
        e = x - (a + t[..., None] * d)
        return (e * e).sum(-1)

    u, v = p1 - p0, q1 - q0
    w = q0 - p0
    den = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    safe = np.where(np.abs(den) > 1e-300, den, 1.0)
    t = (w[..., 0] * v[..., 1] - w[..., 1] * v[..., 0]) / safe
    s = (w[..., 0] * u[..., 1] - w[..., 1] * u[..., 0]) / safe
    cross = (np.abs(den) > 1e-300) & (t >= 0) & (t <= 1) & (s >= 0) & (s <= 1)
    d2 = np.minimum(np.minimum(pt(p0, q0, q1), pt(p1, q0, q1)),
                    np.minimum(pt(q0, p0, p1), pt(q1, p0, p1)))
    return np.where(cross, 0.0, d2)


def independent_clearance(points: np.ndarray, walls: np.ndarray) -> float:
    """[m] the smallest distance between the links (``(T, F, 3)`` frame origins, consecutive
    points are link segments) and the walls ``(W, 2, 3)``: brute force, no hintik code."""
    p0, p1 = points[:, :-1, None, :2], points[:, 1:, None, :2]
    q0, q1 = walls[None, None, :, 0, :2], walls[None, None, :, 1, :2]
    return float(np.sqrt(_seg_dist2(p0, p1, q0, q1).min()))


def check_episode(arm: Arm, theta: np.ndarray, walls: np.ndarray, substeps: int) -> float:
    """Independent clearance of a recorded joint trajectory ``(T, n)``, with ``substeps``
    poses interpolated between consecutive ones (the arm's forward kinematics only)."""
    f = np.linspace(0, 1, substeps + 1)[:-1]
    th = theta[:-1, None] + f[None, :, None] * np.diff(theta, axis=0)[:, None]
    th = np.concatenate([th.reshape(-1, theta.shape[1]), theta[-1:]])
    pts = arm.fk(torch.as_tensor(th)).numpy()
    return min(independent_clearance(pts[i:i + 2000], walls) for i in range(0, len(pts), 2000))


def run_group(arm: Arm, k: int, first: int, count: int, names: list[str], args: Any
              ) -> list[dict[str, Any]]:
    """Every controller on one group of episodes: the csv rows."""
    spaces, th0 = episodes(arm, k, first, count, RandomTubeConfig())
    seeds = list(range(first, first + count))
    rows = []
    for name in names:
        base = BEFORE if getattr(args, "before", False) else SAFE
        cfg = replace(base, controller=name, max_steps=args.max_steps)
        t0 = time.perf_counter()
        r = simulate(arm, spaces, th0, cfg, seeds=seeds)
        wall = time.perf_counter() - t0
        for b, ep in enumerate(r.episodes()):
            T = int(r.length[b])
            c_ind = check_episode(arm, r.theta[b, : T + 1], spaces[b].walls, args.substeps)
            s = ep.summary()
            rows.append({
                "arm": arm.name, "episode": first + b, "controller": name,
                "features": "+".join(spaces[b].extra["features"]) or "straight",
                "start": spaces[b].extra["start"], "diameter": spaces[b].diameter,
                "status": s["status"], "reason": s["reason"],
                "collided": bool(s["collided"]), "contact_independent": c_ind <= 0.0,
                "min_clearance_mm": 1e3 * c_ind, "depth_m": s["depth_m"],
                "steps": s["steps"], "group_s": wall,
            })
        n_col = sum(1 for e in r.episodes() if e.metrics.collided)
        print(f"{arm.name} {first:5d}+{count} {name:10s} {wall:7.1f} s, {n_col} collided",
              file=sys.stderr, flush=True)
    return rows


def done_groups(path: Path) -> set[tuple[str, int]]:
    if not path.exists():
        return set()
    with path.open() as fh:
        return {(r["arm"], int(r["episode"])) for r in csv.DictReader(fh)}


def run(args: Any) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "safety.csv"
    done = done_groups(path)
    names = args.controllers.split(",")
    per_arm = math.ceil(args.episodes / len(ARMS))
    new = not path.exists()
    with path.open("a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        if new:
            w.writeheader()
        arms = args.arms.split(",")
        for first in range(0, per_arm, args.batch):
            for k, robot in enumerate(ARMS):
                if robot not in arms or (robot, first) in done:
                    continue
                count = min(args.batch, per_arm - first)
                w.writerows(run_group(Arm(robot), k, first, count, names, args))
                fh.flush()
                os.fsync(fh.fileno())


DIAGNOSIS = """## The collision classes and what changed

![classes](safety_classes.png): top, before (`planner.corridor=None`, `scan_memory=False`:
hintik's defaults); bottom, `RunConfig().with_safety()`.

* **Dead ends** (the issue's five of six). When the scan shows the cap closer than the
  maximum range, the sensor's heading falls back to the rays long enough to hold a
  segment (`sensor.py`): near a cap those point sideways, often back toward the mouth.
  The planner (`planner.py`) only kept the segment's end `standoff` short of the hits
  *along* it, so it planned a segment that turned 100-130 deg along the cap or into a
  side wall; the guard checks the links against the *plan*, which itself ran into the
  wall, so the end-effector and the last link followed it. Fix (planner): a new segment
  that turns by phi needs `w = min(0.9 d_r/2, (a_max/2) tan(phi/2))` free beside it, the
  distance the longest link bows following that turn; a scan hit within `w` beside it
  shortens it, and with less than one step left the arm stops `dead_end`. A turn sharper
  than `2 asin(0.9 d_r / a_max)` (the longest link reaches the inner corner of the tube
  about the path) stops `sharp_turn`. A straight continuation needs only the standoff, so
  the bundled suite is unchanged but for its dead ends (see the report).
* **Links bowing across corners and into walls the plan passes close to** (several bends,
  tight tubes). The cone keeps links within 0.9 d_r/2 of the plan, but the plan is only as
  central as the scan allowed, so a link within its cone can still touch. Fix (guard,
  `Seen`, reason `clearance`): the robot keeps the hit points of its last scans (one per
  segment, as many as its links can still be beside) and refuses a step that brings a
  link within one ray spacing (`max_range * step`, 26 mm) of one of them.
* **Starts inside the mouth** (right): the path starts at the end-effector, inside, so
  the part of the arm between the real mouth and the path's start is watched by neither
  the cone (arc > 0) nor the opening (arc = 0), and the walls behind the end-effector
  are outside every scan (+-60 deg ahead). A link crossing the mouth beside it, or
  swinging through it during the entrance, touched a wall's end (65 of the 2,800 episodes
  of the run of 2026-12-15, all inside starts). Two attempts at it through the cone (the
  cone extended behind the start; links crossing the start within their cone angle)
  stopped half of the bundled suite at its mouth. Fix (sensor and scan memory): one
  survey all round at the start (`sensor.survey = 2 pi`, 360 rays), whose hits the scan
  memory keeps all episode long. From inside, its rays hit the inner faces of the walls
  up to a few millimetres from their ends (1 deg apart at 0.3-0.5 m), so the clearance
  of one ray spacing (26 mm) keeps the links off the ends; the 65 episodes rerun stop
  `clearance` (64) or `cone` (1) with no contact. The memory's test stays exact but
  tests only the 48 points nearest the arm while it moves less than their margin
  (`hintik/seen.py`), which made a group of 100 `planar3` episodes 2.4 times faster
  (43 -> 18 s) with the same steps.

**Depth.** On the first 300 draws (100 per arm) the default's median depth went from
1.38 m before to 1.29 m (`distance`: 1.66 m; 0.83 -> 0.78 of it): the corridor stops
some runs `dead_end` in bends where a turned segment has the inner *and* the outer wall
within `w`. Counting only the hits on the turn's inner side (where the link bows) gave
1.34 m but let four dead-end contacts back in (10 of 300), so the stricter rule stays.
The issue's 90 % target is not met on these tubes, nor was it before (83 %).

**Where the depth is lost** (the 2,800-episode run of 2026-12-15, `hint-nn` against
`distance` on the same tubes): 62 % of the depth missing in all (574 of 926 m) is in
episodes stopped `cone`, and 316 m of that in 235 episodes stopped at the mouth (depth
< 5 cm), 218 of them started outside it. There the path starts at the end-effector,
outside, and the cone counts every link point past that start (arc > 0) as inside the
tube: during the entrance a middle joint swings up to the plane of the path's start
beside the tube (planar4 r23: 1.19 m to the side of the path, the cone allows 0.35 m)
and the guard stops it. Those points are in free space the survey has seen, not in the
tube; a cone that applies only to points past the real mouth (from the survey's wall
ends) would recover them (0.78 -> at most 0.84 of `distance` if they went as deep as
it). Not done yet.

**The bundled suite** (`benchmarks/suite.py --controllers hint-nn,hint-pinv --seeds 0`):
0 collisions; 68 of its 72 rows are unchanged to the printed digits, the four dead-end
rows changed: planar3-deadend stops at 1.05 m instead of 1.10 m (both controllers;
clearance 100 -> 153 mm), planar4-deadend `hint-pinv` at 1.09 m (clearance 100 -> 106 mm),
planar4-deadend `hint-nn` the same depth (clearance +0.005 mm): their last segment
turned toward the cap's corner, which the corridor now refuses.
"""


def _median(xs: list[float]) -> float:
    return float(np.median(xs)) if xs else math.nan


def summary(rows: list[dict[str, str]]) -> list[str]:
    """Markdown lines: one row per controller."""
    by = {}
    for r in rows:
        by.setdefault(r["controller"], []).append(r)
    dist = {(r["arm"], r["episode"]): float(r["depth_m"]) for r in by.get("distance", [])}
    out = ["| controller | episodes | collided (loop) | contact (independent check) | "
           "contacts not reported | median depth [m] | median depth of `distance` on the "
           "same tubes [m] | ratio | time [s] | statuses by reason |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for name, rr in by.items():
        col = sum(r["collided"] == "True" for r in rr)
        ind = sum(r["contact_independent"] == "True" for r in rr)
        unrep = sum(r["contact_independent"] == "True" and r["collided"] != "True" for r in rr)
        depth = _median([float(r["depth_m"]) for r in rr])
        ref = _median([dist[(r["arm"], r["episode"])] for r in rr
                       if (r["arm"], r["episode"]) in dist])
        groups = {(r["arm"], int(r["episode"]) // 100): float(r["group_s"]) for r in rr}
        reasons: dict[str, int] = {}
        for r in rr:
            key = r["reason"] or r["status"]
            reasons[key] = reasons.get(key, 0) + 1
        why = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]))
        out.append(f"| `{name}` | {len(rr)} | **{col}** | {ind} | {unrep} | {depth:.2f} | "
                   f"{ref:.2f} | {depth / ref:.2f} | {sum(groups.values()):.0f} | {why} |")
    return out


def by_start(rows: list[dict[str, str]]) -> list[str]:
    """Markdown lines: collisions per controller for starts inside and outside the mouth."""
    out = ["| controller | collided, start inside | collided, start outside |", "|---|---|---|"]
    for name in dict.fromkeys(r["controller"] for r in rows):
        cells = []
        for where in ("inside", "outside"):
            rr = [r for r in rows if r["controller"] == name and r["start"] == where]
            cells.append(f"{sum(r['collided'] == 'True' for r in rr)} / {len(rr)}")
        out.append(f"| `{name}` | " + " | ".join(cells) + " |")
    return out


def by_arm(rows: list[dict[str, str]]) -> list[str]:
    """Markdown lines: per arm and start, the median depth of each controller over
    ``distance``'s on the same tubes."""
    dist = {(r["arm"], r["episode"]): float(r["depth_m"]) for r in rows
            if r["controller"] == "distance"}
    names = [n for n in dict.fromkeys(r["controller"] for r in rows) if n != "distance"]
    out = ["| arm | start | episodes | median depth of `distance` [m] | "
           + " | ".join(f"`{n}` [m] (ratio)" for n in names) + " |",
           "|---|---|---|---|" + "---|" * len(names)]
    for arm in dict.fromkeys(r["arm"] for r in rows):
        for where in ("inside", "outside"):
            rr = [r for r in rows if r["arm"] == arm and r["start"] == where]
            ref = _median([dist[(r["arm"], r["episode"])] for r in rr
                           if r["controller"] == "distance"])
            cells = []
            for n in names:
                d = _median([float(r["depth_m"]) for r in rr if r["controller"] == n])
                cells.append(f"{d:.2f} ({d / ref:.2f})")
            n_ep = sum(r["controller"] == "distance" for r in rr)
            out.append(f"| {arm} | {where} | {n_ep} | {ref:.2f} | " + " | ".join(cells) + " |")
    return out


def _draw(ax: Any, ro: Any, space: Space, title: str) -> None:
    """One episode of a figure: walls, the arm every tenth of the run, the plan, the
    contact (:func:`hintik.plot.draw_episode`)."""
    ep = ro.episode(0)
    draw_episode(ax, ep, space, every=max(1, len(ep.theta) // 10), title=title)


def worst_figure(rows: list[dict[str, str]], path: Path, k: int = 4) -> list[str]:
    """Rerun the ``k`` hint-nn episodes of least clearance alone and draw them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mine = sorted((r for r in rows if r["controller"] == "hint-nn"),
                  key=lambda r: float(r["min_clearance_mm"]))[:k]
    if not mine:
        return []
    fig, axs = plt.subplots(1, len(mine), figsize=(4.5 * len(mine), 4.5), squeeze=False)
    names = []
    for ax, r in zip(axs[0], mine, strict=False):
        arm, i = Arm(r["arm"]), int(r["episode"])
        spaces, th0 = episodes(arm, ARMS.index(r["arm"]), i, 1, RandomTubeConfig())
        ro = simulate(arm, spaces, th0, SAFE, seeds=[i])
        _draw(ax, ro, spaces[0],
              f"{r['arm']} r{i}: {ro.status[0]} {ro.reason[0]}\n{r['features']}, "
              f"start {r['start']}, clearance {float(r['min_clearance_mm']):.0f} mm")
        names.append(f"{r['arm']} r{i}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return names


#: the collision classes of issue 12 (arm, episode of the default draw), before and after
CLASSES = (("planar4", 2, "dead end, straight: the last segment turns back into a side wall"),
           ("planar5", 0, "dead end: a sharp turn along the cap"),
           ("planar5", 23, "start inside: a link crosses the mouth beside it"))

BEFORE = RunConfig()  # hintik's defaults: no corridor check, no scan memory
SAFE = RunConfig().with_safety()  # the safety measures of issue 12 (opt-in for now)


def classes_figure(path: Path) -> None:
    """The collision classes: each episode before the fix (top) and after (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, len(CLASSES), figsize=(4.5 * len(CLASSES), 8), squeeze=False)
    for j, (robot, i, what) in enumerate(CLASSES):
        arm = Arm(robot)
        spaces, th0 = episodes(arm, ARMS.index(robot), i, 1, RandomTubeConfig())
        for row, cfg in enumerate((BEFORE, SAFE)):
            ro = simulate(arm, spaces, th0, cfg, seeds=[i])
            when = "before" if row == 0 else "after"
            _draw(axs[row, j], ro, spaces[0],
                  f"{robot} r{i} {when}: {ro.status[0]} {ro.reason[0]}\n{what}")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _compare(compare: list[str]) -> list[str]:
    """Tables of other runs' csv files, ``label=path`` each (earlier revisions)."""
    lines: list[str] = []
    for item in compare:
        label, _, path = item.partition("=")
        with open(path) as fh:
            other = list(csv.DictReader(fh))
        n = len({(r["arm"], r["episode"]) for r in other})
        lines += [f"### {label} ({n} episodes, the first of each arm's draw)", "",
                  *summary(other), ""]
    return lines


def report(out: Path, elapsed: float, compare: list[str] | None = None) -> None:
    """``safety.md`` and ``safety_worst.png`` from ``safety.csv``."""
    with (out / "safety.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    worst = worst_figure(rows, out / "safety_worst.png")
    classes_figure(out / "safety_classes.png")
    n = len({(r["arm"], r["episode"]) for r in rows})
    lines = [
        "# The randomized safety benchmark", "",
        f"Written by `python benchmarks/safety.py` ({n} random episodes, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, this call {elapsed:.0f} s). "
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), CPU, float64; "
        f"load average {os.getloadavg()[0]:.1f} (shared: times are indicative).", "",
        "Each episode is a tube drawn by `hintik.random_tubes.random_episode` "
        "(`RandomTubeConfig()` defaults, in the arm's link lengths) for one of the bundled "
        "planar arms, started just inside or just outside the mouth; every controller runs "
        "the same episodes. `collided (loop)`: the loop's certified swept check; `contact "
        "(independent check)`: a brute-force distance between every link and every wall at "
        "every recorded pose and poses interpolated between them (this script, no hintik "
        "geometry). Depth: along the tube's axis from the start.", "",
        *summary(rows), "", *by_start(rows), "", *by_arm(rows), "",
        f"![worst cases](safety_worst.png): the {len(worst)} `hint-nn` episodes of least "
        f"clearance ({', '.join(worst)}), rerun alone: walls black, arm every tenth of the "
        "run (dark to light), the plan red.", "",
        *DIAGNOSIS.splitlines(), "",
        *(["## Earlier revisions, same draws", ""] + _compare(compare) if compare else []),
    ]
    (out / "safety.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'safety.md'}", file=sys.stderr)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=10_000, help="episodes (all arms)")
    ap.add_argument("--out", default="docs", help="folder of safety.csv / safety.md")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--batch", type=int, default=100, help="episodes per simulate call")
    ap.add_argument("--arms", default=",".join(ARMS),
                    help="run only these arms' episodes (the draws stay those of the full "
                    "run: several processes can share the work, each with its own --out, "
                    "and their csv files be joined)")
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--substeps", type=int, default=4)
    ap.add_argument("--report", action="store_true", help="only write safety.md from the csv")
    ap.add_argument("--compare", action="append", default=[], metavar="LABEL=CSV",
                    help="also tabulate another run's safety.csv (repeatable)")
    ap.add_argument("--before", action="store_true",
                    help="run hintik as it was before issue 12 (planner.corridor=None, "
                    "scan_memory=False), for comparison")
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    t0 = time.perf_counter()
    if not args.report:
        run(args)
    report(Path(args.out), time.perf_counter() - t0, args.compare)


if __name__ == "__main__":
    main()
