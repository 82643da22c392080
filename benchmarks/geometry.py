"""What the simulator's geometry costs: one scan's ray casting and one clearance, by kind.

    python benchmarks/geometry.py                    # writes docs/geometry.md
    python benchmarks/geometry.py --batches 1,64 --out /tmp/geometry.md

For each kind of space (planar walls, a round pipe, a triangle mesh where one is
bundled) and each batch size B it times, in one process:

* ``scan``: one exploring-sensor scan (every ray of ``SensorConfig``: one plane of 121
  rays for a planar arm, the 25 x 121 two-axis scan of a spatial arm), what the
  simulator runs at each replan;
* ``clearance``: one certified clearance of the arm's links (what the evaluation runs
  every control step, before any bisection between steps);

the median of ``--repeat`` calls (after a warm-up), with the ratio to the planar walls'
time at the same B measured in the same run. Planar walls are scanned by planar3 in
``planar3-bend45L``; pipes and meshes by spatial7 from the mouth of the bundled pipe.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from hintik.robot.arm import Arm  # noqa: E402
from hintik.sim.sensor import ExploringSensor, SensorConfig  # noqa: E402
from hintik.sim.spaces.tube import Space, bundled_spaces  # noqa: E402
from hintik.sim.world import world_of  # noqa: E402
from hintik.timing import machine_info  # noqa: E402


def _time(fn, repeat: int) -> float:
    fn()  # warm-up
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out) * 1e3


def _pose(arm: Arm, B: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Origins, sensor frames and link points of B copies of a pose inside the space."""
    th = torch.zeros(B, arm.dof, dtype=torch.float64)
    if arm.is_planar:
        th[:] = torch.deg2rad(torch.tensor([165.0, -153.0, -11.0]))
    kin = arm.kinematics(th)
    return kin.ee, kin.rotation, kin.points


def _cases() -> list[tuple[str, str, str, SensorConfig]]:
    spatial = SensorConfig().for_arm(False)
    out = [("planar walls", "planar3", "planar3-bend45L", SensorConfig().for_arm(True)),
           ("pipe", "spatial7", "pipe_bend60", spatial)]
    if "mesh_duct" in bundled_spaces():
        out.append(("mesh", "spatial7", "mesh_duct", spatial))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", default="1,64,1024,4096")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--out", default=str(ROOT / "docs" / "geometry.md"))
    a = ap.parse_args(argv)
    t_start = time.perf_counter()
    m, load0 = machine_info(), os.getloadavg()[0]
    rows = []
    base: dict[tuple[str, int], float] = {}
    for kind, robot, space_name, cfg in _cases():
        arm, space = Arm(robot), Space.load(space_name)
        sensor = ExploringSensor(cfg)
        for B in (int(b) for b in a.batches.split(",")):
            world = world_of([space] * B, planar_arm=arm.is_planar)
            o, R, pts = _pose(arm, B)
            if not arm.is_planar:  # the sensor at the mouth, looking in
                o = torch.as_tensor(space.centerline[0], dtype=torch.float64).expand(B, 3)
                R = torch.eye(3, dtype=torch.float64).expand(B, 3, 3)
                pts = pts + (o - pts[:, -1])[:, None, :] * 0.999
            rays = cfg.gamma_y.numel() * cfg.gamma_z.numel()
            with torch.inference_mode():
                t_scan = _time(lambda: sensor.scan(o, R, world), a.repeat)  # noqa: B023
                t_clr = _time(lambda: world.clearance(pts), a.repeat)  # noqa: B023
            if kind == "planar walls":
                base[("scan", B)], base[("clearance", B)] = t_scan, t_clr
            rows.append((kind, space_name, B, rays, t_scan, t_clr,
                         t_scan / base[("scan", B)], t_clr / base[("clearance", B)]))
            print(f"{kind:13s} B={B:5d} rays={rays:5d} scan {t_scan:9.3f} ms  "
                  f"clearance {t_clr:9.3f} ms", flush=True)
    lines = [
        "# Geometry: ray casting and clearance by kind of space",
        "",
        f"Written by `python benchmarks/geometry.py` in {time.perf_counter() - t_start:.0f} s.",
        "",
        f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, torch "
        f"{m.get('torch', '?')}, {m.get('threads', '?')} threads, Python "
        f"{m.get('python', '?')}; load average {load0:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end; float64.",
        "",
        "scan: one exploring-sensor scan of B sensors (every ray; the simulator scans at "
        "each replan, every segment_length / step_length = 50 control steps); clearance: "
        "one certified clearance of B arms' links (every control step). Median of "
        f"{a.repeat} calls after a warm-up; x walls: over the planar walls' time at the "
        "same B, this run.",
        "",
        "| kind | space | B | rays | scan [ms] | clearance [ms] | scan x walls "
        "| clearance x walls |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for kind, sp, B, rays, ts, tc, rs, rc in rows:
        lines.append(f"| {kind} | `{sp}` | {B} | {rays} | {ts:.3f} | {tc:.3f} | {rs:.1f} "
                     f"| {rc:.1f} |")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
