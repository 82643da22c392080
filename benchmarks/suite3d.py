"""The 3-D suite: controllers x bundled 3-D spaces x spatial arms -> a table.

    python benchmarks/suite3d.py                       # writes docs/suite3d.md, suite3d.csv
    python benchmarks/suite3d.py --robots snake --controllers hint-nn,pinv --out /tmp/s3

For each spatial arm (``snake``, ``spatial7``) and each controller, one batched
``simulate`` runs every bundled 3-D space (the round ``pipe_*`` and the ``mesh_*``
spaces) from the start pose the space suggests for the arm. The controllers are the
suite's (``hint-nn-paper`` aside: its fuzzy hints are planar): ``pinv``, ``dls``,
``nullspace``, ``hint-pinv``, ``hint-nn`` (the default) and the map-aware ``distance``
(it sees the walls; in spaces it has no critical point for, such as meshes, "n/a").

The summary gives, per arm and controller: collisions, statuses, the median depth, the
depth against ``distance`` on the same spaces (median of the per-space ratio), the
largest tracking error and joint step, and the wall time; then every run.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from hintik.errors import HintikError  # noqa: E402
from hintik.machine import machine_info  # noqa: E402
from hintik.robot.arm import Arm  # noqa: E402
from hintik.sim.loop import RunConfig, simulate  # noqa: E402
from hintik.sim.spaces.tube import Space, bundled_spaces  # noqa: E402

CONTROLLERS = ("pinv", "dls", "nullspace", "hint-pinv", "hint-nn", "distance")
FIELDS = ("robot", "space", "controller", "status", "reason", "collided", "depth_m",
          "min_clearance_m", "tracking_max_m", "max_joint_step_deg", "steps", "wall_s")


def spaces_3d() -> list[Any]:
    """The bundled 3-D spaces (every kind but planar)."""
    out = []
    for name in bundled_spaces():
        s = Space.load(name)
        if getattr(s, "kind", "planar") != "planar":
            out.append(s)
    return out


def run(robot: str, controller: str, spaces: list[Any], max_steps: int) -> list[dict]:
    """One batched rollout per kind of space; a row per space."""
    arm = Arm(robot)
    rows = []
    kinds = sorted({s.kind for s in spaces})
    for kind in kinds:
        group = [s for s in spaces if s.kind == kind and robot in s.start_poses]
        if not group:
            continue
        th = np.radians([s.start_poses[robot] for s in group])
        t0 = time.perf_counter()
        try:
            r = simulate(arm, group, th, RunConfig(controller=controller, max_steps=max_steps))
        except HintikError as exc:  # a controller with no such spaces (distance, meshes)
            for s in group:
                rows.append({"robot": robot, "space": s.name, "controller": controller,
                             "status": "n/a", "reason": str(exc)[:60]})
            continue
        wall = time.perf_counter() - t0
        for b, s in enumerate(group):
            m = r.episode(b).summary()
            rows.append({"robot": robot, "space": s.name, "controller": controller,
                         **{k: m[k] for k in FIELDS[3:-1]}, "wall_s": wall / len(group)})
    return rows


def _f(v: Any, fmt: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        format(v, fmt)


def summary(rows: list[dict], robots: list[str], controllers: list[str]) -> list[str]:
    depth = {(r["robot"], r["space"], r["controller"]): r.get("depth_m") for r in rows}
    out = ["| robot | controller | collided | statuses | median depth [m] | depth / "
           "distance | max tracking [mm] | max joint step [deg] | s per episode |",
           "|---|---|---:|---|---:|---:|---:|---:|---:|"]
    for robot in robots:
        for c in controllers:
            rs = [r for r in rows if r["robot"] == robot and r["controller"] == c
                  and r["status"] != "n/a"]
            if not rs:
                out.append(f"| {robot} | `{c}` | n/a | | | | | | |")
                continue
            st: dict[str, int] = {}
            for r in rs:
                key = r["status"] + (f" ({r['reason']})" if r["reason"] else "")
                st[key] = st.get(key, 0) + 1
            ratios = [r["depth_m"] / d for r in rs
                      if (d := depth.get((robot, r["space"], "distance"))) and d > 0]
            out.append(
                f"| {robot} | `{c}` | **{sum(bool(r['collided']) for r in rs)} / {len(rs)}** "
                f"| {', '.join(f'{k} {v}' for k, v in sorted(st.items()))} "
                f"| {np.median([r['depth_m'] for r in rs]):.3f} "
                f"| {_f(float(np.median(ratios)) if ratios else None, '.2f')} "
                f"| {max(r['tracking_max_m'] for r in rs) * 1e3:.3f} "
                f"| {max(r['max_joint_step_deg'] for r in rs):.2f} "
                f"| {np.mean([r['wall_s'] for r in rs]):.1f} |")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", default="snake,spatial7")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--max-steps", type=int, default=2000)
    ap.add_argument("--out", default=str(ROOT / "docs"))
    a = ap.parse_args(argv)
    robots, controllers = a.robots.split(","), a.controllers.split(",")
    t_start, load0 = time.perf_counter(), os.getloadavg()[0]
    spaces = spaces_3d()
    rows: list[dict] = []
    for robot in robots:
        for c in controllers:
            got = run(robot, c, spaces, a.max_steps)
            rows += got
            bad = sum(bool(r.get("collided")) for r in got)
            print(f"{robot:9s} {c:10s} {len(got)} spaces, {bad} collided", flush=True)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "suite3d.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in FIELDS})
    m = machine_info()
    lines = [
        "# The 3-D suite: spatial arms in the bundled 3-D spaces",
        "",
        f"Written by `python benchmarks/suite3d.py` in {time.perf_counter() - t_start:.0f} s. "
        f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, torch "
        f"{m.get('torch', '?')}, {m.get('threads', '?')} threads; load average {load0:.2f} "
        f"at the start, {os.getloadavg()[0]:.2f} at the end; float64.",
        "",
        f"Spaces: {', '.join(s.name for s in spaces)}; every run from the space's suggested "
        "start pose for the arm, at most "
        f"{a.max_steps} control steps. depth / distance: the median over the spaces of the "
        "depth over the map-aware `distance` controller's on the same space.",
        "",
        *summary(rows, robots, controllers),
        "",
        "## Every run",
        "",
        "| robot | space | controller | status | collided | depth [m] | clearance [mm] "
        "| tracking [mm] | joint step [deg] | steps |",
        "|---|---|---|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        if r["status"] == "n/a":
            lines.append(f"| {r['robot']} | {r['space']} | `{r['controller']}` | n/a | | | | "
                         "| | |")
            continue
        status = r["status"] + (f" ({r['reason']})" if r["reason"] else "")
        lines.append(
            f"| {r['robot']} | {r['space']} | `{r['controller']}` | {status} "
            f"| {'yes' if r['collided'] else 'no'} | {r['depth_m']:.3f} "
            f"| {r['min_clearance_m'] * 1e3:.1f} | {r['tracking_max_m'] * 1e3:.3f} "
            f"| {r['max_joint_step_deg']:.2f} | {r['steps']} |")
    (out / "suite3d.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {out / 'suite3d.md'} and suite3d.csv")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
