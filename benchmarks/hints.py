"""Hint generators on the suite: the largest hint change per control step, and collisions.

For every generator (``path``, ``fuzzy-paper``, ``fuzzy-tuned``) the default
controller runs every suite tube (batched per robot). A hint that jumps is a
defect: the network follows the jump. The largest |theta_h(t) - theta_h(t-1)|
over the run (joint space, after the entrance) is reported with the run's
outcome. Writes ``docs/hints.md``. Run:

    python benchmarks/hints.py [--seeds 1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from hintik.machine import cpu_name
from hintik.robot.arm import Arm
from hintik.robot.hints import wrap
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.scenarios import START_POSES, SUITE_ROBOTS, suite
from hintik.sim.spaces.tube import Space

DOCS = Path(__file__).resolve().parent.parent / "docs"
GENERATORS = ("path", "fuzzy-paper", "fuzzy-tuned")


def hint_jump(hint: np.ndarray, theta: np.ndarray, tracking: np.ndarray) -> tuple[float, float]:
    """Largest per-step change [deg] of theta_h over consecutive tracking steps: raw, and
    beyond the arm's own motion (|d theta_h - d theta|: what the network must follow)."""
    h = torch.as_tensor(hint)
    dh = wrap(h[1:] - h[:-1])
    dt = torch.as_tensor(np.diff(theta, axis=0))
    raw = dh.abs().amax(-1).numpy()
    rel = (dh - dt).abs().amax(-1).numpy()
    ok = tracking[1:] & tracking[:-1] & np.isfinite(raw)
    if not ok.any():
        return 0.0, 0.0
    return float(np.degrees(raw[ok].max())), float(np.degrees(rel[ok].max()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controller", default="hint-nn")
    ap.add_argument("--out", default=str(DOCS / "hints.md"))
    a = ap.parse_args()
    torch.set_num_threads(1)
    rows = []
    t0 = time.perf_counter()
    for gen in GENERATORS:
        for robot in SUITE_ROBOTS:
            arm = Arm(robot)
            sc = suite((robot,))
            spaces = [Space.load(s.space) for s in sc]
            r = simulate(arm, spaces, np.radians(START_POSES[robot]),
                         RunConfig(controller=a.controller, hint=gen), batch=len(spaces))
            for b, s in enumerate(sc):
                ep = r.episode(b)
                T = int(r.length[b]) + 1
                rows.append({"hint": gen, "tube": s.name, "status": ep.status,
                             "reason": ep.reason, "collided": ep.metrics.collided,
                             "clearance_mm": ep.metrics.min_clearance * 1e3,
                             "depth_m": ep.metrics.depth,
                             "jump": hint_jump(r.hint[b, :T], r.theta[b, :T], r.tracking[b, :T])})
    lines = [f"# Hint generators on the suite ({a.controller} controller)", "",
             f"Machine: {cpu_name()}, torch {torch.__version__};"
             f" {time.perf_counter() - t0:.0f} s. Written by `benchmarks/hints.py`.", "",
             "Hint change per control step: *raw* is max |theta_h(t) - theta_h(t-1)|; "
             "*relative* subtracts the arm's own step, max |d theta_h - d theta| (links "
             "outside keep their current angle, so their hint moves with the arm). Max and "
             "median over the tubes.", "",
             "| hint | collisions | blocked | mean depth [m] | min clearance [mm] | "
             "raw jump [deg] max / median | relative jump [deg] max / median |",
             "|---|---|---|---|---|---|---|"]
    for gen in GENERATORS:
        g = [r for r in rows if r["hint"] == gen]
        raw = [r["jump"][0] for r in g]
        rel = [r["jump"][1] for r in g]
        lines.append(f"| {gen} | {sum(r['collided'] for r in g)} / {len(g)} | "
                     f"{sum(r['status'] == 'blocked' for r in g)} | "
                     f"{np.mean([r['depth_m'] for r in g]):.2f} | "
                     f"{min(r['clearance_mm'] for r in g):.0f} | "
                     f"{max(raw):.2f} / {np.median(raw):.2f} | "
                     f"{max(rel):.2f} / {np.median(rel):.2f} |")
    lines += ["", "## Every run", "", "| hint | tube | status | reason | collided | "
              "clearance [mm] | depth [m] | raw jump [deg] | relative jump [deg] |",
              "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['hint']} | {r['tube']} | {r['status']} | {r['reason']} | "
                     f"{int(r['collided'])} | {r['clearance_mm']:.0f} | {r['depth_m']:.2f} | "
                     f"{r['jump'][0]:.2f} | {r['jump'][1]:.2f} |")
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines[:14]))


if __name__ == "__main__":
    main()
