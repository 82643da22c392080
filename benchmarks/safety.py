"""The randomized safety benchmark: random tubes nobody designed (issue 12).

    python benchmarks/safety.py --episodes 10000 --out docs        # the full run
    python benchmarks/safety.py --episodes 300 --out /tmp/safety   # a quick one
    python benchmarks/safety.py --redo sharp_turn --out docs       # rows that ended so, again
    python benchmarks/safety.py --redo reach,cone --controllers hint-nn --out docs

Episodes are split evenly over the bundled planar arms. Episode i of an arm draws its
tube and start pose with :func:`hintik.sim.spaces.random_tube.random_episode` from the seed
``(arm index, i)``, and runs its controllers with seed i. Episodes run in groups of
``--batch`` (one batched ``simulate`` per group and controller, one space per
episode). Each group's rows are appended to ``safety.csv`` as soon as the group is
done; a rerun with the same ``--out`` skips the groups (and controllers) already there,
so an interrupted run loses nothing it finished, and a controller can be added later.
``--report`` (also run at the end) writes ``safety.md`` and figures of the worst cases of
the default controller from the csv (with ``safety_note.md`` of the same folder, if there
is one, after its first lines: how the rows were run, where the csv does not say).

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
import pickle
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from hintik.plot import draw_episode  # noqa: E402
from hintik.robot.arm import Arm  # noqa: E402
from hintik.sim.loop import RunConfig, simulate  # noqa: E402
from hintik.sim.spaces.random_tube import RandomTubeConfig, random_episode  # noqa: E402
from hintik.sim.spaces.tube import Space  # noqa: E402

ARMS = ("planar3", "planar4", "planar5")
CONTROLLERS = ("hint-nn", "hint-pinv", "pinv", "distance")
COLUMNS = ["arm", "episode", "controller", "features", "start", "diameter", "status",
           "reason", "collided", "contact_independent", "min_clearance_mm", "depth_m",
           "steps", "group_s"]


def episodes(arm: Arm, k: int, ids: list[int], cfg: RandomTubeConfig
             ) -> tuple[list[Space], np.ndarray]:
    """The tubes and start poses of the episodes ``ids`` of arm ``k`` (each drawn once per
    process: a redo of several controllers runs on the same episodes; spaces are frozen)."""
    spaces, poses = [], []
    for i in ids:
        key = (arm.name, k, i, cfg)
        if key not in _DRAWN:
            _DRAWN[key] = random_episode(arm, cfg, np.random.default_rng([k, i]),
                                         name=f"{arm.name}-r{i}")
        sp, th = _DRAWN[key]
        spaces.append(sp)
        poses.append(th.copy())
    return spaces, np.stack(poses)


_DRAWN: dict[tuple[Any, ...], tuple[Space, np.ndarray]] = {}


def _load_draws(path: str | None) -> None:
    """``--draws``: the draws a previous call kept (drawing a start pose is an IK solve, a
    third of a group's time: a redo and the run after it need not draw twice)."""
    if path and Path(path).exists():
        with open(path, "rb") as fh:
            _DRAWN.update(pickle.load(fh))


def _save_draws(path: str | None) -> None:
    if path:
        tmp = Path(path).with_suffix(".tmp")
        with tmp.open("wb") as fh:
            pickle.dump(_DRAWN, fh)
        os.replace(tmp, path)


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


def run_group(arm: Arm, k: int, seeds: list[int], names: list[str], args: Any
              ) -> list[dict[str, Any]]:
    """Every controller on one group of episodes (``seeds``, also their draws): the csv
    rows."""
    spaces, th0 = episodes(arm, k, seeds, RandomTubeConfig())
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
                "arm": arm.name, "episode": seeds[b], "controller": name,
                "features": "+".join(spaces[b].extra["features"]) or "straight",
                "start": spaces[b].extra["start"], "diameter": spaces[b].diameter,
                "status": s["status"], "reason": s["reason"],
                "collided": bool(s["collided"]), "contact_independent": c_ind <= 0.0,
                "min_clearance_mm": 1e3 * c_ind, "depth_m": s["depth_m"],
                "steps": s["steps"], "group_s": wall,
            })
        n_col = sum(1 for e in r.episodes() if e.metrics.collided)
        print(f"{arm.name} {seeds[0]:5d}+{len(seeds)} {name:10s} {wall:7.1f} s, {n_col} collided",
              file=sys.stderr, flush=True)
    return rows


def done_rows(path: Path) -> set[tuple[str, int, str]]:
    """``(arm, episode, controller)`` of every row already in ``path``."""
    if not path.exists():
        return set()
    with path.open() as fh:
        return {(r["arm"], int(r["episode"]), r["controller"]) for r in csv.DictReader(fh)}


def run(args: Any) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "safety.csv"
    _cut_torn_line(path)
    done = done_rows(path)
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
                ids = list(range(first, min(first + args.batch, per_arm)))
                todo = [n for n in names if any((robot, i, n) not in done for i in ids)]
                if robot not in arms or not todo:
                    continue
                w.writerows(g for g in run_group(Arm(robot), k, ids, todo, args)
                            if (g["arm"], g["episode"], g["controller"]) not in done)
                fh.flush()
                os.fsync(fh.fileno())


def _cut_torn_line(path: Path) -> None:
    """Cut a line that a killed writer left half-written off the end of ``path`` (if any)."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        with path.open("r+b") as fh:
            fh.truncate(data.rfind(b"\n") + 1)


def redo(args: Any) -> None:
    """Rerun, at this revision, every episode (of ``--arms``) whose row in ``safety.csv``
    stopped with one of the reasons ``args.redo`` (comma-separated; per arm and
    controller, in batches of ``--batch``), and put the new rows in place of the old (the
    file is rewritten whole, then renamed over the old one).

    Each batch's new rows are appended to ``safety.redo.csv`` (the journal) as soon as the
    batch is done; a redo that was interrupted takes them up from there when it is run
    again with the same arguments, so it loses nothing it finished (delete the journal to
    start over, e.g. at another revision). The journal is removed once the rows are in.

    For a change that acts only where a run used to end with that reason (as going on
    straight where a turn is too sharp acts only where a run used to stop
    ``sharp_turn``): every other row is what this revision computes too."""
    path = Path(args.out) / "safety.csv"
    journal = path.with_suffix(".redo.csv")
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    names = args.controllers.split(",")
    todo: dict[tuple[str, str], list[int]] = {}
    for r in rows:
        if (r["reason"] in args.redo.split(",") and r["controller"] in names
                and r["arm"] in args.arms.split(",")):
            todo.setdefault((r["arm"], r["controller"]), []).append(int(r["episode"]))
    new: dict[tuple[str, int, str], dict[str, Any]] = {}
    _cut_torn_line(journal)
    if journal.exists():
        with journal.open() as fh:
            new.update({(g["arm"], int(g["episode"]), g["controller"]): g
                        for g in csv.DictReader(fh)})
        print(f"{journal}: {len(new)} rows redone before", file=sys.stderr)
    fresh = not journal.exists()
    with journal.open("a", newline="") as jf:
        jw = csv.DictWriter(jf, fieldnames=COLUMNS)
        if fresh:
            jw.writeheader()
        for (robot, name), ids in sorted(todo.items()):
            arm = Arm(robot)
            ids = [i for i in ids if (robot, i, name) not in new]
            for i in range(0, len(ids), args.batch):
                got = run_group(arm, ARMS.index(robot), ids[i:i + args.batch], [name], args)
                jw.writerows(got)
                jf.flush()
                os.fsync(jf.fileno())
                new.update({(g["arm"], int(g["episode"]), g["controller"]): g for g in got})
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(new.get((r["arm"], int(r["episode"]), r["controller"]), r) for r in rows)
    os.replace(tmp, path)
    journal.unlink()
    print(f"redid {len(new)} rows ({args.redo})", file=sys.stderr)


DIAGNOSIS = """## The collision classes and what changed

![classes](safety_classes.png): top, before (`RunConfig().without_safety()`: hintik's
defaults before issue 12); bottom, hintik's defaults now.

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
  about the path) is not followed: the segment goes on straight ahead, `standoff` short
  of what the scan hit, and the arm stops `sharp_turn` when no step of that is left. A
  straight continuation needs only the standoff, so the bundled suite is unchanged but
  for its dead ends (see below).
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
  tests only the points nearest the arm (48 then, 16 since issue 16) while it moves
  less than their margin (`hintik/robot/seen.py`), which made a group of 100 `planar3`
  episodes 2.4 times faster (43 -> 18 s) with the same steps.

**Depth.** `hint-nn` reaches 0.92 of `distance`'s median depth (0.94 from inside the
mouth, 0.94 from outside), `hint-pinv` 0.92; on the same draws the run before
(ec88e2c, under "Other revisions") gave 0.81 (0.88 and 0.75). Two mechanisms, each found
in reruns of single episodes, were fixed at 87013db; 829 `hint-nn` runs had stopped
within 5 cm of their start, 152 do now.

* *A folded start, turned the wrong way* (`cone` within a few hundred steps at the mouth,
  most of the outside starts that went nowhere: planar3 r71, from [-99.7, -174.8, -57.5]
  deg, the second link folded back onto the first). The `path` hint sets the angles of the
  links at the mouth and leaves the others at their current angles, so its theta_h moves
  with theta. The null-space projection of `theta_h - theta` lowers `|theta_h - theta|`
  only for a theta_h held fixed: from r71 the hint wanted the last link 28 deg clockwise,
  and the self-motion turned it 76 deg anticlockwise in 88 steps (joint 1 turned more than
  joint 3 came back), until link 3 lay past the located mouth beside the tube and the
  cone stopped the arm. The controller is now given `L^T L (theta_h - theta)` (L: joint
  changes to absolute link-angle changes), the descent direction of the links' angle
  errors (`PathHint(metric="link")`, the default; `hintik.robot.hints.link_metric`, tested
  against autograd): r71 goes 2.14 m in (`distance` 1.26 m), planar4 r111, r164, r105
  (stopped at 0) 1.76, 1.94 and 2.64 m. The backoff's test case (planar4 r192) now goes
  in without the backoff too. Its cost: the metric's gain depends on the pose (the
  eigenvalues of L^T L on the self-motion span 0.27-12 over planar5 poses), so the
  entrance converges more slowly where its softest direction leads (planar4 from its
  bundled start: 132 steps instead of 73).
* *The first segment into open space* (`cone` at step 0; planar5 r1). From outside, rays
  beside the tube reach the maximum range while those into it hit a cap or a bend, so the
  bisector of the maximum-range rays pointed into the open space beside the tube (planar5
  r1: 98 deg off X_e). Now the first segment follows the start's aim X_e where the chosen
  interval runs out to the sweep's edge, misses the ray along X_e, and lies on a side
  where the survey saw no wall beside the start (`PlannerConfig.aim`,
  docs/interpretation.md); from inside or at the mouth the survey sees those walls and
  the bisector stays (the first segment of each of the 63 bundled starts is the same bit
  for bit, `tests/test_seen.py`). planar5 r1 now reaches the cap at 1.01 m, as `distance`
  does. It changed the first segment of 648 of the 10,002 episodes (175 planar3, 190
  planar4, 283 planar5; 647 of them starts outside).

What is left, by how `hint-nn`'s runs ended, is in the table above. The mechanisms seen:

* *Too little redundancy to bring a link in along the path* (`cone` deeper in; planar3
  r0, a straight tube, stopped at 1.25 m where `distance` reaches 2.03 m; 0.96 m before
  the link metric). With the end-effector and joint 3 on the path, a 3-link arm has no
  freedom left: from a base 0.48 m beside the tube's axis, link 2 meets the path at 26
  deg where its cone allows 18 deg (asin(d_r / 2 a)).
* *planar4 from outside the mouth* (0.65 of `distance`'s depth, the lowest). Of the 732
  `hint-nn` runs the two fixes left more than 5 cm less deep, the largest group (206)
  are `planar4` starts outside that now stop `cone` farther in; 41 of the 732 end within
  0.3 m of their start. With 4 links the self-motion has two directions, and the metric's
  pose-dependent gain takes some runs another way. Not yet looked into episode by
  episode. Some of the largest losses are not losses: planar4 r14 went 3.89 m along the
  axis of a tube capped about 1 m in (`distance` stopped at 0.09 m), beside the tube;
  with the aim it goes in, to 0.98 m, as `distance` now does. Depth is measured along the
  tube's axis and does not ask whether the arm is in the tube; 60 of the 732 had gone
  more than 0.5 m past `distance`'s depth of the run before.
* *The scan memory's clearance* (`clearance`, 14 % from inside, tight tubes): one ray
  spacing at the maximum range (26 mm) is more than the cone leaves in the narrowest
  tubes (0.05 d_r at the cone's edge, 20 mm where d_r = 0.4 m); the hits a scan measures
  on the walls beside the links are closer together (range x 1 deg / cos(incidence):
  5 mm at 0.25 m face-on), so a clearance from each hit's own spacing would be less
  strict and as safe.

**The bundled suite** with the link metric and the aim (87013db, `--controllers
hint-nn,hint-pinv`; the aim changes no bundled start's first segment and neither change
touches a controller without hints): 0 collisions in the 144 rows of `hint-nn` and
`hint-pinv`; 58 deeper (planar3-narrow 1.10 -> 1.91 m, planar4-narrow 2.03 -> 2.38 m),
74 within 5 mm, 12 less deep by 0.5-6 cm (planar4-deadend 1.09 -> 1.04 m: the last scan
but one, from the last link's new orientation, centres that segment 4 cm higher and the
corridor then leaves no segment toward the cap's corner; planar3-bend75R 1.2 cm,
planar3-bend30L 0.6 cm); mean depth 2.05 -> 2.08 m, worst clearance 31.7 -> 36.0 mm
(docs/suite.md).

**The bundled suite** (`benchmarks/suite.py`, rerun when these measures became the
defaults, 2026-12-21, against the run before them): 0 collisions for `hint-nn` (108 runs)
and `hint-pinv` (36), as before; 376 of the 396 rows the same to 0.5 mm. The rows that
changed: the dead ends, where the corridor refuses the last segment's turn toward the
cap's corner (planar3-deadend `hint-nn` seeds 0 and 2 and `hint-pinv` 1.10 -> 1.05 m, seed
1 1.05 -> 1.10 m; planar4-deadend 1.100 -> 1.094 m, `nullspace`, `pinv`, `dls` 2-5 cm);
planar4-bend60L, where `pinv`, `dls` and `nullspace` no longer touch the wall (a
`dead_end` at 0.74 m instead); and `distance` in planar4-bend60L and -bend75L, which the
corridor stops at 0.74 and 0.66 m (before 2.66 and 2.84 m: the scans from its poses,
off the path, show the walls within the corridor of the next turn), so its mean depth
falls from 2.04 to 1.93 m. `hint-nn-paper` (as written, none of these measures) moved by
1-5 mm in 4 of 108 rows: that is this machine (an AMD EPYC; MKL's kernels round
differently from the Xeon's), its configuration being the same.
"""


def _median(xs: list[float]) -> float:
    return float(np.median(xs)) if xs else math.nan


def summary(rows: list[dict[str, str]]) -> list[str]:
    """Markdown lines: one row per controller."""
    by: dict[str, list[dict[str, str]]] = {}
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


def depth_lost(rows: list[dict[str, str]], name: str = "hint-nn", k: int = 10) -> list[str]:
    """Markdown lines: where ``name``'s depth falls short of ``distance``'s on the same
    tubes, by how its episodes ended and where they started (the ``k`` largest shares)."""
    dist = {(r["arm"], r["episode"]): float(r["depth_m"]) for r in rows
            if r["controller"] == "distance"}
    lost: dict[tuple[str, str], list[float]] = {}
    for r in rows:
        key = (r["arm"], r["episode"])
        if r["controller"] == name and key in dist:
            lost.setdefault((r["reason"] or r["status"], r["start"]), []).append(
                dist[key] - float(r["depth_m"]))
    total = sum(sum(v) for v in lost.values())
    out = [f"| `{name}` stopped | start | episodes | share of the depth missing | "
           "median shortfall [m] | within 5 cm of `distance` |",
           "|---|---|---:|---:|---:|---:|"]
    for (why, where), v in sorted(lost.items(), key=lambda kv: -sum(kv[1]))[:k]:
        share = sum(v) / total if total > 0 else math.nan
        close = sum(x <= 0.05 for x in v)
        out.append(f"| {why} | {where} | {len(v)} | {share:.0%} | {_median(v):.2f} | "
                   f"{close} |")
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
        spaces, th0 = episodes(arm, ARMS.index(r["arm"]), [i], RandomTubeConfig())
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

BEFORE = RunConfig().without_safety()  # before issue 12: no corridor check, no scan memory
SAFE = RunConfig()  # hintik's defaults: the safety measures of issue 12


def classes_figure(path: Path) -> None:
    """The collision classes: each episode before the fix (top) and after (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, len(CLASSES), figsize=(4.5 * len(CLASSES), 8), squeeze=False)
    for j, (robot, i, what) in enumerate(CLASSES):
        arm = Arm(robot)
        spaces, th0 = episodes(arm, ARMS.index(robot), [i], RandomTubeConfig())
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
    note = out / "safety_note.md"  # what the csv does not say: how its rows were run
    lines = [
        "# The randomized safety benchmark", "",
        f"Written by `python benchmarks/safety.py` ({n} random episodes, "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, this call {elapsed:.0f} s). "
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, {torch.get_num_threads()} thread(s), CPU, float64; "
        f"load average {os.getloadavg()[0]:.1f} (shared: times are indicative).", "",
        *(note.read_text().strip().splitlines() + [""] if note.exists() else []),
        "Each episode is a tube drawn by `hintik.sim.spaces.random_tube.random_episode` "
        "(`RandomTubeConfig()` defaults, in the arm's link lengths) for one of the bundled "
        "planar arms, started just inside or just outside the mouth; every controller runs "
        "the same episodes. `collided (loop)`: the loop's certified swept check; `contact "
        "(independent check)`: a brute-force distance between every link and every wall at "
        "every recorded pose and poses interpolated between them (this script, no hintik "
        "geometry). Depth: along the tube's axis from the start.", "",
        *summary(rows), "", *by_start(rows), "", *by_arm(rows), "",
        "Where `hint-nn`'s depth falls short of `distance`'s (the missing depth summed over "
        "the episodes, by how `hint-nn`'s ended):", "", *depth_lost(rows), "",
        f"![worst cases](safety_worst.png): the {len(worst)} `hint-nn` episodes of least "
        f"clearance ({', '.join(worst)}), rerun alone: walls black, arm every tenth of the "
        "run (dark to light), the plan red.", "",
        *DIAGNOSIS.splitlines(), "",
        *(["## Other revisions, same draws", ""] + _compare(compare) if compare else []),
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
    ap.add_argument("--redo", metavar="REASONS", default=None,
                    help="rerun the episodes whose rows stopped with one of REASONS "
                    "(comma-separated; each controller's own) at this revision and replace "
                    "those rows")
    ap.add_argument("--draws", metavar="FILE", default=None,
                    help="keep the episodes' draws (tubes, start poses) in this pickle and "
                    "take them from it next time (one's own file only: a pickle runs code)")
    ap.add_argument("--before", action="store_true",
                    help="run hintik as it was before issue 12 "
                    "(RunConfig().without_safety()), for comparison")
    args = ap.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    t0 = time.perf_counter()
    _load_draws(args.draws)
    if args.redo:
        redo(args)
    elif not args.report:
        run(args)
    _save_draws(args.draws)
    report(Path(args.out), time.perf_counter() - t0, args.compare)


if __name__ == "__main__":
    main()
