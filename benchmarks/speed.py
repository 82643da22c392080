"""Speed of the batched control loop: every controller at B = 1, 64, 1024, 4096.

    python benchmarks/speed.py                       # writes docs/speed.md
    python benchmarks/speed.py --device cuda --out /tmp/speed_gpu.md

Each (controller, B) runs in its own process (``hintik bench ... --json``), so that
its peak memory is its own and one run's caches do not help the next. For each it
reports the median wall time of one batched control step (the set-up and the first
step excluded), episode-steps per second (B x timed steps / their time), the median
online iterations per step, the process's peak memory (resident set on CPU,
allocated device memory on CUDA) and its growth during the run, and the step's cost
relative to one pytorch-kinematics Jacobian call (``Arm.jacobian``: FK and
``jacobian_tensor``) at the same B, timed in the same process, and to the ``pinv``
controller's step at the same B, timed in the same run of this script.

Short configurations run ``--repeat`` times and the fastest run is kept: the
machine may be shared, and the least disturbed run is the closest to its cost. A
run whose reference Jacobian call was over 3x slower than in an earlier run at the
same B was disturbed, and is repeated too.
A configuration whose estimated time exceeds ``--budget-s`` runs fewer steps (at
least 3), and one estimated above ``--skip-s`` is skipped; the table says so. The
estimate scales the previous batch size's step time linearly in B.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout

from hintik.robot.arm import resolve_robot  # noqa: E402
from hintik.sim.scenarios import START_POSES  # noqa: E402

CONTROLLERS = ("pinv", "dls", "nullspace", "hint-pinv", "hint-nn", "hint-nn-paper", "distance")
#: extra ``hintik bench`` options: the paper's network runs as written (as in the suite)
EXTRA = {"hint-nn-paper": ["--hint", "fuzzy-paper", "--planner", "bisector", "--no-guard"]}


def run_one(
    args: argparse.Namespace, controller: str, batch: int, steps: int
) -> dict[str, Any] | str:
    """One ``hintik bench`` in a child process: its JSON result, or why there is none."""
    cmd = [
        sys.executable,
        "-m",
        "hintik.cli",
        "bench",
        args.robot,
        args.space,
        f"--theta0={args.theta0}",
        "--controller",
        controller,
        "--batch",
        str(batch),
        "--steps",
        str(steps),
        "--device",
        args.device,
        "--dtype",
        args.dtype,
        "--json",
        *EXTRA.get(controller, []),
    ]
    if args.threads is not None:
        cmd += ["--threads", str(args.threads)]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=args.skip_s + 120)
    except subprocess.TimeoutExpired:
        return "timed out"
    if p.returncode != 0:
        tail = (p.stderr.strip().splitlines() or ["?"])[-1]
        return f"failed (exit {p.returncode}: {tail})"
    return json.loads(p.stdout.strip().splitlines()[-1])


def pinocchio_ms(robot: str) -> float:
    """[ms] one pinocchio FK + Jacobian call (``computeJointJacobians``, which runs the
    forward kinematics) for one configuration, median of 2000, in this process; NaN
    without pinocchio."""
    try:
        import pinocchio as pin
    except ImportError:
        return math.nan
    model = pin.buildModelFromUrdf(str(resolve_robot(robot)))
    data = model.createData()
    q = pin.neutral(model)
    times = []
    for _ in range(2000):
        t0 = time.perf_counter()
        pin.computeJointJacobians(model, data, q)
        times.append(time.perf_counter() - t0)
    return 1e3 * sorted(times)[len(times) // 2]


def _f(v: float, digits: int = 2) -> str:
    if not math.isfinite(v):
        return "-"
    if abs(v) >= 1000:
        return f"{v:,.0f}"
    return f"{v:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="planar3")
    ap.add_argument("--space", default="planar3-bend45L")
    ap.add_argument("--theta0", default=None, help="degrees; default: the robot's start pose")
    ap.add_argument("--batches", default="1,64,1024,4096")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--steps", type=int, default=300, help="control steps per run at most")
    ap.add_argument("--budget-s", type=float, default=45.0, help="target seconds per run")
    ap.add_argument("--skip-s", type=float, default=240.0, help="skip a run estimated above")
    ap.add_argument("--repeat", type=int, default=3, help="runs of a short configuration")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "speed.md"))
    ap.add_argument("--no-floor", action="store_true",
                    help="leave out the stage tables (benchmarks/robot_ops.py at B = 1 and "
                    "at the largest B)")
    args = ap.parse_args(argv)
    if args.theta0 is None:
        if args.robot not in START_POSES:
            ap.error(f"--theta0 is needed for {args.robot}")
        args.theta0 = ",".join(f"{v:g}" for v in START_POSES[args.robot])
    batches = [int(b) for b in args.batches.split(",")]
    names = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if "pinv" in names:  # the reference of the last column runs first at every B
        names = ["pinv"] + [c for c in names if c != "pinv"]

    t_all = time.perf_counter()
    load0 = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
    results: dict[tuple[str, int], dict[str, Any] | str] = {}
    notes: list[str] = []
    machine: dict[str, Any] | None = None
    for B in batches:
        for c in names:
            steps = args.steps
            prev = [
                (b, results[(c, b)])
                for b in batches
                if b < B and isinstance(results.get((c, b)), dict)
            ]
            if prev:
                b0, r0 = prev[-1]
                assert isinstance(r0, dict)
                est = r0["step_ms_median"] / 1e3 * B / b0  # [s] per step, linear in B
                if 3 * est > args.skip_s:
                    results[(c, B)] = f"skipped (estimated {est:.0f} s per step)"
                    notes.append(f"`{c}` at B = {B}: skipped, estimated {est:.0f} s per step.")
                    print(f"B={B:5d} {c:14s} skipped", file=sys.stderr, flush=True)
                    continue
                if est * steps > args.budget_s:
                    steps = max(3, int(args.budget_s / est))
                    notes.append(
                        f"`{c}` at B = {B}: {steps} steps instead of {args.steps} (time budget)."
                    )
            t0 = time.perf_counter()
            res = run_one(args, c, B, steps)
            # the machine may be shared: repeat short runs, and any run whose reference
            # Jacobian call was much slower than at the same B before (disturbed); keep the
            # fastest
            jac = [
                r["jacobian_ms_median"]
                for (_, b), r in results.items()
                if b == B and isinstance(r, dict)
            ]
            for _ in range(args.repeat - 1):
                if not isinstance(res, dict):
                    break
                disturbed = bool(jac) and res["jacobian_ms_median"] > 3 * min(jac)
                if res["total_s"] > args.budget_s and not disturbed:
                    break
                again = run_one(args, c, B, steps)
                if isinstance(again, dict) and again["step_ms_median"] < res["step_ms_median"]:
                    res = again
            results[(c, B)] = res
            if isinstance(res, dict):
                machine = machine or res["machine"]
                msg = f"{res['step_ms_median']:.2f} ms/step"
            else:
                msg = res
            print(
                f"B={B:5d} {c:14s} {msg} ({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    pin_ms = pinocchio_ms(args.robot)
    floors = [] if args.no_floor or args.device != "cpu" else [
        (b, stage_table(args, b)) for b in sorted({batches[0], batches[-1]})]
    total = time.perf_counter() - t_all
    load1 = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan

    shown = list(sys.argv[1:] if argv is None else argv)
    if "--out" in shown:  # where it was written is not part of how
        i = shown.index("--out")
        del shown[i : i + 2]
    shown = [a for a in shown if not a.startswith("--out=")]
    m = machine or {}
    lines = [
        "# Speed",
        "",
        "Written by `python benchmarks/speed.py"
        + (" " + " ".join(shown) if shown else "")
        + f"` in {total:.0f} s.",
        "",
        f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores, torch "
        f"{m.get('torch', '?')}, {m.get('threads', '?')} threads, Python "
        f"{m.get('python', '?')}; load average {load0:.2f} at the start, {load1:.2f} at the "
        f"end; device `{args.device}`"
        + (f" ({m['gpu']})" if "gpu" in m else "")
        + f", {args.dtype}.",
        "",
        f"Scenario: {args.robot} in {args.space} from [{args.theta0}] deg, one space shared by "
        f"the batch; at most {args.steps} control steps from the start (the hint controllers "
        "spend the first of them in the entrance reconfiguration, then track, scanning and "
        "planning a segment as they go; the others track from the start). `hint-nn-paper` "
        "runs as written (fuzzy-paper hints, bisector planner, no guard), as in the suite. "
        "Every (controller, B) ran in its own process; short ones "
        f"{args.repeat} times, the fastest kept.",
        "",
        "ms/step: median wall time of one batched control step (p90 beside it); "
        "episode-steps/s: running episodes' steps in the timed steps / their wall time (the "
        "B episodes share tube and start; the networks' initial weights differ from episode to "
        "episode, so they reach their segments' ends at different steps); "
        "iters/step: median online iterations per step; memory: "
        "peak resident set of the process (CPU) or peak allocated device memory (CUDA) "
        "[MiB], and its growth during the run; x Jacobian: the step's time over one "
        "pytorch-kinematics Jacobian call (`Arm.jacobian`, FK + `jacobian_tensor`) at the same "
        "B in the same process; x pinv, x hint-pinv: over those controllers' steps at the "
        "same B; robot ms: the robot side's step alone (`OnlineIK.step`, median); x pinocchio: "
        "over B pinocchio FK + Jacobian calls (`computeJointJacobians`, one configuration "
        f"each: {_f(pin_ms, 4)} ms per call, measured in this run; pinocchio has no batch).",
        "",
        "| B | controller | steps | ms/step | p90 | robot ms | episode-steps/s | iters/step "
        "| memory [MiB] | growth [MiB] | Jacobian [ms] | x Jacobian | x pinv | x hint-pinv "
        "| x pinocchio |",
        "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for B in batches:
        ref = results.get(("pinv", B))
        ref_h = results.get(("hint-pinv", B))
        for c in names:
            r = results[(c, B)]
            if not isinstance(r, dict):
                lines.append(f"| {B} | `{c}` | {r} |" + "  |" * 12)
                continue
            step = r["step_ms_median"]
            x_pinv = step / ref["step_ms_median"] if isinstance(ref, dict) else math.nan
            x_h = step / ref_h["step_ms_median"] if isinstance(ref_h, dict) else math.nan
            lines.append(
                f"| {B} | `{c}` | {r['steps']} | {_f(step)} "
                f"| {_f(r['step_ms_p90'])} | {_f(r.get('robot_step_ms_median', math.nan))} "
                f"| {_f(r['episode_steps_per_s'], 0)} "
                f"| {r['nn_iters_median']:g} | {_f(r['peak_mem_mb'], 0)} "
                f"| {_f(r['peak_mem_delta_mb'], 0)} | {_f(r['jacobian_ms_median'], 3)} "
                f"| {_f(step / r['jacobian_ms_median'], 0)} | {_f(x_pinv, 1)} | {_f(x_h, 1)} "
                f"| {_f(step / (B * pin_ms), 0)} |"
            )
    if notes:
        lines += ["", "Capped or skipped:", ""] + [f"* {n}" for n in notes]
    lines += targets(results, batches)
    for b, table in floors:
        lines += ["", f"### Where the step goes, B = {b} (`benchmarks/robot_ops.py --batch {b}"
                  f" --steps {args.steps}`, `hint-nn`)", "", "```", table.strip(), "```"]
    text = "\n".join(lines) + "\n"
    Path(args.out).write_text(text)
    print(text)
    return 0


def stage_table(args: argparse.Namespace, batch: int) -> str:
    """``benchmarks/robot_ops.py``'s table for the default controller at ``batch``."""
    threads = args.threads if args.threads is not None else (1 if batch == 1 else 2)
    cmd = [sys.executable, str(ROOT / "benchmarks" / "robot_ops.py"), "--robot", args.robot,
           "--space", args.space, "--steps", str(args.steps), "--batch", str(batch),
           "--threads", str(threads)]
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    return p.stdout if p.returncode == 0 else f"failed: {p.stderr.strip().splitlines()[-1:]}"


#: issue 16's targets for the default controller (planar3, this 2-core CPU machine)
TARGETS = (("robot side, B = 1: median ms per step", 1, "robot_step_ms_median", 0.5, "<="),
           ("simulated step, B = 1: median ms per step", 1, "step_ms_median", 1.0, "<="),
           ("B = 4096: episode-steps/s", 4096, "episode_steps_per_s", 100_000, ">="))


def targets(results: dict[tuple[str, int], Any], batches: list[int]) -> list[str]:
    """The targets of the default controller, measured beside them (rows not run: left out)."""
    out = ["", "### The targets (`hint-nn`)", "", "| target | wanted | measured | met |",
           "|---|---:|---:|---|"]
    for name, B, key, want, how in TARGETS:
        r = results.get(("hint-nn", B))
        if B not in batches or not isinstance(r, dict):
            continue
        got = float(r[key])
        ok = got <= want if how == "<=" else got >= want
        out.append(f"| {name} | {how} {want:,g} | {_f(got, 2 if want < 10 else 0)} "
                   f"| {'yes' if ok else 'no'} |")
    return out if len(out) > 5 else []


if __name__ == "__main__":
    sys.exit(main())
