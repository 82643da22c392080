"""What each piece of one online iteration of the network costs (issue 16), at B = 1 and
a large B, against eq. (7)'s closed form and against other ways of computing the same.

    OMP_NUM_THREADS=1 python benchmarks/network_pieces.py [--out docs/network_pieces.md]

planar3's sizes (m = 2, n = 3, 30-30 hidden), float64, one thread, each piece timed on
its own (the best of 3 repetitions of many calls). The alternatives are checked against
what hintik computes (the largest difference is printed beside them): the damped
pseudoinverse and null-space projector of ``damped_pinv_svd`` (what the network uses:
for m = 2 away from singularities the 2 x 2 inverse of ``J J^T`` in closed form, by SVD
elsewhere) against the SVD for every row (what it was before), a Cholesky solve of
``J J^T`` (``lambda = 0``: ``J# = J^T (J J^T)^-1``, ``P = I - J# J``) and ``damped_pinv``
(``solve_ex``, the closed-form controllers'); the kernel's solve
by ``solve_ex`` (LU) against a Cholesky factorisation of the symmetric positive definite
``K + mu I``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout

from hintik.machine import cpu_name  # noqa: E402
from hintik.robot.linalg import _by_svd, damped_pinv, damped_pinv_svd  # noqa: E402
from hintik.robot.network import HintNetwork, NetworkConfig  # noqa: E402


def best_us(f, n: int) -> float:
    for _ in range(max(3, n // 20)):
        f()
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(n):
            f()
        best = min(best, (time.perf_counter() - t) / n)
    return best * 1e6


def pinv_cholesky(J: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``J# = J^T (J J^T)^-1`` and ``P = I - J# J`` by Cholesky (lambda = 0)."""
    L, _ = torch.linalg.cholesky_ex(torch.bmm(J, J.mT))
    Jp = torch.cholesky_solve(J, L).mT
    return Jp, torch.eye(J.shape[-1], dtype=J.dtype) - torch.bmm(Jp, J)


def rows_for(B: int, reps: int) -> list[tuple[str, float, str]]:
    g = torch.Generator().manual_seed(0)
    m, n = 2, 3
    base = torch.tensor([[0.6, 0.3, 0.1], [-0.2, 0.4, 0.2]], dtype=torch.float64)
    # full rank, away from singularities (s_min > eps)
    J = base + 0.05 * torch.randn(B, m, n, generator=g, dtype=torch.float64)
    dp = 1e-3 * torch.randn(B, m, generator=g, dtype=torch.float64)
    dth = 1e-2 * torch.randn(B, n, generator=g, dtype=torch.float64)
    cfg = NetworkConfig()
    net = HintNetwork(B, m, n, cfg, seed=0)
    s_min = torch.linalg.svdvals(J)[:, -1]
    assert bool((s_min > cfg.singular_threshold).all())
    Jp, P = damped_pinv_svd(J, cfg.damping, cfg.singular_threshold)

    def diff(other: tuple[torch.Tensor, torch.Tensor]) -> str:
        return f"{max(float((other[0] - Jp).abs().max()), float((other[1] - P).abs().max())):.0e}"

    prob = net._problem(dp, dth, J)
    L = net.layers(prob.X)
    D1 = torch.rsub(L.Z1[:, 1:].square(), 1.0)
    D2 = torch.rsub(L.Z2[:, 1:].square(), 1.0)
    Mx = torch.bmm(net.V[:, 1:], D2[:, :, None] * net.W[:, 1:])
    K = net._kernel(prob.X, L, D1, D2, Mx)
    rhs = (prob.target - L.Z3)[:, :, None]
    d_lu = torch.linalg.solve_ex(K, rhs)[0]
    d_ch = torch.cholesky_solve(rhs, torch.linalg.cholesky_ex(K)[0])
    running = torch.ones(B, dtype=torch.bool)
    step = net._directions(prob, L)

    def test() -> None:
        res = prob.b - torch.bmm(prob.A, L.Z3[:, :, None])[:, :, 0]
        e = torch.linalg.vector_norm(res[:, :m], dim=1)
        ok = (e <= prob.e_lim) & (torch.linalg.vector_norm(res[:, m:], dim=1) <= cfg.null_tol)
        good = torch.linalg.vector_norm(L.Z3, dim=1) <= cfg.max_step
        bool((running & good & ~ok).any())

    def take() -> None:
        net._take_step(step, running, True)

    cfg1 = NetworkConfig(max_iters=1)
    net1 = HintNetwork(B, m, n, cfg1, seed=0)
    eq7 = damped_pinv(J)
    out = [
        ("eq. (7)'s step: damped_pinv (solve_ex) + products (hint-pinv's arithmetic)",
         best_us(lambda: torch.bmm(damped_pinv(J), (dp - torch.bmm(J, dth[:, :, None])[:, :, 0]
                                                    )[:, :, None]), reps), ""),
        ("damped pinv + projector (damped_pinv_svd, the network's: 2 x 2 closed form here)",
         best_us(lambda: damped_pinv_svd(J, cfg.damping, cfg.singular_threshold), reps), "-"),
        ("  the same by SVD for every row (before)",
         best_us(lambda: _by_svd(J, cfg.damping, cfg.singular_threshold), reps),
         diff(_by_svd(J, cfg.damping, cfg.singular_threshold))),
        ("  the same by Cholesky of J J^T (lambda = 0)", best_us(lambda: pinv_cholesky(J), reps),
         diff(pinv_cholesky(J))),
        ("  damped_pinv (solve_ex), no projector", best_us(lambda: damped_pinv(J), reps),
         f"{float((eq7 - Jp).abs().max()):.0e}"),
        ("the problem (_problem: pinv, P, eq. 7's target, the stacked A, b)",
         best_us(lambda: net._problem(dp, dth, J), reps), ""),
        ("forward pass (layers, eqs. 22-24)", best_us(lambda: net.layers(prob.X), reps), ""),
        ("stopping test (residuals, norms, comparisons, one sync)", best_us(test, reps), ""),
        ("kernel K + mu I (_kernel)", best_us(lambda: net._kernel(prob.X, L, D1, D2, Mx), reps),
         ""),
        ("solve (K + mu I) d = r by solve_ex (LU: the network's)",
         best_us(lambda: torch.linalg.solve_ex(K, rhs), reps), "-"),
        ("  the same by cholesky_ex + cholesky_solve",
         best_us(lambda: torch.cholesky_solve(rhs, torch.linalg.cholesky_ex(K)[0]), reps),
         f"{float((d_ch - d_lu).abs().max()):.0e}"),
        ("directions (_directions: D1, D2, M, K, the solve, delta_2, delta_1)",
         best_us(lambda: net._directions(prob, L), reps), ""),
        ("weight update (_take_step, three rank-one addcmul_)", best_us(take, reps), ""),
        ("one solve, one iteration (max_iters = 1: problem, 2 forward, test, update)",
         best_us(lambda: net1.solve(dp, dth, J), reps), ""),
    ]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=4096, help="the large B")
    ap.add_argument("--out", default=None, help="also write the table to this Markdown file")
    a = ap.parse_args()
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    with torch.inference_mode():
        small = rows_for(1, 2000)
        large = rows_for(a.batch, 20)
    head = (f"machine: {cpu_name()}, {os.cpu_count()} cores, torch {torch.__version__}, "
            f"{torch.get_num_threads()} thread(s), float64; load average "
            f"{os.getloadavg()[0]:.1f}")
    lines = [head, "", f"| piece | B = 1 [us] | B = {a.batch} [us] | max diff |",
             "|---|---:|---:|---|"]
    for (name, t1, d), (_, tb, _) in zip(small, large, strict=True):
        lines.append(f"| {name} | {t1:.1f} | {tb:.0f} | {d} |")
    print("\n".join(lines))
    if a.out:
        Path(a.out).write_text(
            "# The pieces of one network iteration\n\nWritten by `python "
            "benchmarks/network_pieces.py`: " + __doc__.split("\n\n", 2)[2].strip()
            + "\n\n" + "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
