"""Rollout fingerprints: run a fixed sample of random episodes and save (or compare) every
step's joint angles, statuses, reasons and lengths.

A refactor that must leave rollouts as they are is checked with it: save at the commit
before, compare after (bit for bit: ``--tol 0``). It uses only the top-level API
(``hintik.simulate``, ``hintik.random_episode``, ``hintik.random_pipe_episode``), so the
same script runs on both sides of a change of module layout.

    python benchmarks/fingerprint.py --save /tmp/before.npz
    python benchmarks/fingerprint.py --compare /tmp/before.npz

The sample: planar3/4/5 in random tubes (``hint-nn``, ``hint-pinv``, ``distance``), spatial7
and the snake in random pipes and in the meshes made from them (``hint-nn``, ``pinv``), each
episode alone and the planar ones also in one batch.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np


def _planar(n: int, steps: int) -> dict[str, np.ndarray]:
    import hintik

    out: dict[str, np.ndarray] = {}
    for arm_name in ("planar3", "planar4", "planar5"):
        arm = hintik.Arm(arm_name)
        eps = [hintik.random_episode(arm, seed=s) for s in range(n)]
        for ctrl in ("hint-nn", "hint-pinv", "distance"):
            cfg = hintik.RunConfig(controller=ctrl, max_steps=steps)
            spaces = [e[0] for e in eps]
            th0 = np.stack([e[1] for e in eps])
            ro = hintik.simulate(arm, spaces, th0, cfg)
            _put(out, f"{arm_name}/{ctrl}/batch", ro)
            for b in range(min(n, 3)):
                ro1 = hintik.simulate(arm, spaces[b], th0[b], cfg)
                _put(out, f"{arm_name}/{ctrl}/alone{b}", ro1)
    return out


def _spatial(n: int, steps: int) -> dict[str, np.ndarray]:
    import hintik

    out: dict[str, np.ndarray] = {}
    for arm_name in ("spatial7", "snake"):
        arm = hintik.Arm(arm_name)
        for s in range(n):
            pipe, th0 = hintik.random_pipe_episode(arm, seed=s)
            for ctrl in ("hint-nn", "pinv"):
                cfg = hintik.RunConfig(controller=ctrl, hint="path3d", max_steps=steps)
                _put(out, f"{arm_name}/{ctrl}/pipe{s}", hintik.simulate(arm, pipe, th0, cfg))
            if s == 0:
                mesh = hintik.mesh_from_pipe(pipe)
                cfg = hintik.RunConfig(controller="hint-nn", hint="path3d", max_steps=steps)
                _put(out, f"{arm_name}/hint-nn/mesh{s}", hintik.simulate(arm, mesh, th0, cfg))
    return out


def _put(out: dict[str, np.ndarray], key: str, ro) -> None:
    out[key + "/theta"] = np.asarray(ro.theta)
    out[key + "/length"] = np.asarray(ro.length)
    out[key + "/status"] = np.asarray(ro.status)
    out[key + "/reason"] = np.asarray(ro.reason)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--save", metavar="NPZ")
    g.add_argument("--compare", metavar="NPZ")
    ap.add_argument("--episodes", type=int, default=6, help="planar episodes per arm")
    ap.add_argument("--pipes", type=int, default=2, help="random pipes per spatial arm")
    ap.add_argument("--steps", type=int, default=250)
    ap.add_argument("--tol", type=float, default=0.0, help="[rad] largest |difference| allowed")
    a = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    got = {**_planar(a.episodes, a.steps), **_spatial(a.pipes, a.steps)}
    print(f"{len(got) // 4} rollouts in {time.perf_counter() - t0:.0f} s on {platform.node()}")
    if a.save:
        np.savez_compressed(a.save, **got)
        print(f"saved {a.save}")
        return 0
    ref = dict(np.load(a.compare))
    bad = []
    if set(ref) != set(got):
        bad.append(f"keys differ: {sorted(set(ref) ^ set(got))[:6]}")
    for k in sorted(set(ref) & set(got)):
        r, g_ = ref[k], got[k]
        if r.dtype.kind == "f":
            if r.shape != g_.shape:
                bad.append(f"{k}: shape {r.shape} -> {g_.shape}")
            elif not np.array_equal(np.isnan(r), np.isnan(g_)) or (
                    np.nanmax(np.abs(r - g_), initial=0.0) > a.tol):
                bad.append(f"{k}: max |diff| {np.nanmax(np.abs(r - g_), initial=0.0):.3e}")
        elif not np.array_equal(r, g_):
            bad.append(f"{k}: {r.tolist()} -> {g_.tolist()}")
    for line in bad:
        print("DIFF", line)
    print(f"{len(ref) // 4} rollouts compared: {'identical' if not bad else f'{len(bad)} differ'}"
          f" (tol {a.tol:g})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
