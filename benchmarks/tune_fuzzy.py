"""Fit the fuzzy hint models' parameters by gradient (issue: fuzzy-tuned).

Situations are sampled along the suite's paths: the arm is driven by the default
controller with the geometric ``path`` hint, and at every control step the fuzzy
system's inputs (phi_i, psi_j,max, x', side, the reference direction of each link)
are recorded with the ``path`` hint's absolute link angles for the links inside.
The fuzzy models' memberships (centres, widths) and model (1)'s consequent
fractions are then fitted with Adam so that ``ref + theta_fuzzy`` matches the
``path`` hint, with smooth x' and above/under switches (the paper's hard switches
have no gradient and make the hint jump). The planar3 and planar4 tubes are the
training set; the planar5 tubes are held out.

Writes ``hintik/data/fuzzy/tuned.json`` (loaded by the ``fuzzy-tuned`` generator)
and ``tuned.meta.json`` (the fit's numbers). Run:

    python benchmarks/tune_fuzzy.py [--iters 400] [--every 4]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
import torch

from hintik.machine import cpu_name
from hintik.robot.arm import Arm
from hintik.robot.fuzzy import HintFuzzySystem, paper_defaults
from hintik.robot.hints import HintContext, PathHint, fuzzy_inputs, wrap
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.scenarios import START_POSES, suite
from hintik.sim.spaces.tube import Space

OUT = Path(__file__).resolve().parent.parent / "hintik" / "data" / "fuzzy"


class Recorder(PathHint):
    """The ``path`` hint, recording the fuzzy inputs and its own targets at every call."""

    def __init__(self, every: int) -> None:
        # the joint-space error: the trajectories tuned.json was fitted to (before the
        # link metric became the path hint's default)
        super().__init__(metric="joint")
        self.every = every
        self.calls = 0
        self.rows: list[dict[str, torch.Tensor]] = []

    def __call__(self, ctx: HintContext) -> torch.Tensor:
        self.calls += 1
        if self.calls % self.every == 0:
            inp = fuzzy_inputs(ctx)
            row = {k: v.detach().clone() for k, v in inp.items()}
            row["target"] = self.link_targets(ctx).detach().clone()
            row["inside"] = ctx.inside.clone()
            row["psi_max"] = ctx.psi_max.clone()
            self.rows.append(row)
        return super().__call__(ctx)


def collect(robots: tuple[str, ...], every: int) -> dict[str, torch.Tensor]:
    rows: list[dict[str, torch.Tensor]] = []
    for robot in robots:
        arm = Arm(robot)
        sc = suite((robot,))
        spaces = [Space.load(s.space) for s in sc]
        rec = Recorder(every)
        simulate(arm, spaces, np.radians(START_POSES[robot]), RunConfig(), batch=len(spaces),
                 hint=rec)
        for r in rec.rows:  # per robot n differs: pad links to 5 with inside = False
            n = r["target"].shape[1]
            pad = 5 - n
            out = {}
            for k, v in r.items():
                if pad:
                    fill = torch.zeros(v.shape[0], pad, dtype=v.dtype)
                    if k == "psi_max":
                        fill = fill + 1.0
                    v = torch.cat([fill, v], dim=1)  # pad at the base: the end link stays last
                out[k] = v
            rows.append(out)
    return {k: torch.cat([r[k] for r in rows]) for k in rows[0]}


def loss_fn(system: HintFuzzySystem, data: dict[str, torch.Tensor]) -> torch.Tensor:
    out = system(data["phi"], data["psi_max"], data["x"], data["side"], data["is_end"],
                 inside=data["inside"])
    err = wrap(data["ref"] + out.theta - data["target"])
    m = data["inside"].to(err.dtype)
    return (err**2 * m).sum() / m.sum().clamp_min(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iters", type=int, default=400)
    ap.add_argument("--every", type=int, default=4, help="record every k-th control step")
    ap.add_argument("--lr", type=float, default=0.02)
    a = ap.parse_args()
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    train = collect(("planar3", "planar4"), a.every)
    held = collect(("planar5",), a.every)
    t_collect = time.perf_counter() - t0
    system = HintFuzzySystem.from_dict(paper_defaults(switch_width=0.15, side_switch_width=0.05),
                                       trainable=True)
    paper = HintFuzzySystem.from_dict(paper_defaults(), trainable=False)
    with torch.no_grad():
        start = {"train": loss_fn(paper, train).item(), "held_out": loss_fn(paper, held).item()}
        smooth0 = loss_fn(system, train).item()
    opt = torch.optim.Adam(system.parameters(), lr=a.lr)
    for it in range(a.iters):
        opt.zero_grad()
        loss = loss_fn(system, train)
        loss.backward()
        opt.step()
        if it % 50 == 0 or it == a.iters - 1:
            print(f"iter {it:4d}  train rms {math.degrees(math.sqrt(loss.item())):7.3f} deg")
    with torch.no_grad():
        end = {"train": loss_fn(system, train).item(), "held_out": loss_fn(system, held).item()}
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "tuned.json").write_text(json.dumps(system.to_dict(), indent=1) + "\n")

    def rms(v: float) -> float:
        return round(math.degrees(math.sqrt(v)), 3)

    meta = {
        "what": "fuzzy models fitted to the path hint along the suite's paths "
                "(benchmarks/tune_fuzzy.py)",
        "train": "planar3 and planar4 suite tubes", "held_out": "planar5 suite tubes",
        "samples_train": int(train["inside"].any(-1).sum()),
        "samples_held_out": int(held["inside"].any(-1).sum()),
        "rms_error_deg": {"paper_train": rms(start["train"]),
                          "paper_held_out": rms(start["held_out"]),
                          "smooth_switches_before_fit_train": rms(smooth0),
                          "tuned_train": rms(end["train"]),
                          "tuned_held_out": rms(end["held_out"])},
        "iters": a.iters, "lr": a.lr, "every": a.every,
        "collect_s": round(t_collect, 1), "total_s": round(time.perf_counter() - t0, 1),
        "machine": cpu_name(), "torch": torch.__version__,
    }
    (OUT / "tuned.meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    print(json.dumps(meta["rms_error_deg"]))


if __name__ == "__main__":
    main()
