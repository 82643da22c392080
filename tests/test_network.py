"""Tests of hintik.robot.network against independent references (autograd, torch.linalg.pinv,
closed-form planar kinematics) and of its batching, masking and failure handling."""

from __future__ import annotations

import math
import statistics

import pytest
import torch

from hintik.errors import ConfigError
from hintik.robot.linalg import damped_pinv_svd
from hintik.robot.network import HintNetwork, NetworkConfig

DT = torch.float64
TH0 = torch.tensor([165.0, -153.0, -11.0], dtype=DT) * math.pi / 180  # section 5, 3-link


# ---------------------------------------------------------------- references
def planar_fk(theta: torch.Tensor, lengths: float = 1.0) -> torch.Tensor:
    """End-effector (B, 2) [m] of a planar arm with equal links: theta (B, n) [rad]."""
    phi = torch.cumsum(theta, dim=-1)
    return lengths * torch.stack([torch.cos(phi).sum(-1), torch.sin(phi).sum(-1)], dim=-1)


def planar_jacobian(theta: torch.Tensor, lengths: float = 1.0) -> torch.Tensor:
    """Closed-form positional Jacobian (B, 2, n) [m/rad]:
    J[0, i] = -sum_{k>=i} L sin(phi_k), J[1, i] = sum_{k>=i} L cos(phi_k)."""
    phi = torch.cumsum(theta, dim=-1)

    def tail(x: torch.Tensor) -> torch.Tensor:
        return torch.flip(torch.cumsum(torch.flip(x, [-1]), -1), [-1])

    return lengths * torch.stack([-tail(torch.sin(phi)), tail(torch.cos(phi))], dim=-2)


def random_problem(B: int, n: int = 3, seed: int = 0, scale: float = 0.05):
    g = torch.Generator().manual_seed(seed)
    theta = (torch.rand(B, n, generator=g, dtype=DT) * 2 - 1) * 2.5
    dp = (torch.rand(B, 2, generator=g, dtype=DT) * 2 - 1) * scale
    dth = (torch.rand(B, n, generator=g, dtype=DT) * 2 - 1) * 0.3
    return dp, dth, planar_jacobian(theta)


def regular_problem(B: int, n: int = 3, seed: int = 0):
    """Problems whose Jacobian is far from singular (s_min > 0.3 m/rad: no damping)."""
    dp, dth, J = random_problem(4 * B, n, seed)
    keep = torch.linalg.svdvals(J)[:, -1] > 0.3
    assert int(keep.sum()) >= B
    return dp[keep][:B], dth[keep][:B], J[keep][:B]


def eq7_target(dp: torch.Tensor, dth: torch.Tensor, J: torch.Tensor) -> torch.Tensor:
    """Eq. (7) with y = dtheta_h, pseudoinverse from torch.linalg.pinv."""
    Jp = torch.linalg.pinv(J)
    eye = torch.eye(J.shape[-1], dtype=J.dtype)
    return (Jp @ dp[..., None] + (eye - Jp @ J) @ dth[..., None])[..., 0]


def smooth_run(config: NetworkConfig, steps: int, B: int = 1, seed: int = 0):
    """Closed-loop tracking of a smooth path by a 3-link planar arm (1 m links)."""
    net = HintNetwork(B, 2, 3, config, seed=seed)
    amp = torch.tensor([0.4, 0.6, -0.5], dtype=DT)
    drift = torch.tensor([0.2, -0.1, 0.3], dtype=DT)

    def desired(t: float) -> torch.Tensor:
        return (TH0 + amp * math.sin(math.pi * t) + drift * t).expand(B, 3)

    theta = TH0.expand(B, 3).clone()
    iters, results = [], []
    for s in range(steps):
        t = (s + 1) / 100
        dp = planar_fk(desired(t)) - planar_fk(theta)
        hint = desired(t) + torch.tensor([0.1, -0.2, 0.1], dtype=DT) * math.cos(3 * t)
        res = net.solve(dp, hint - theta, planar_jacobian(theta))
        iters.append(int(res.iters[0]))
        results.append(res)
        theta = theta + res.dtheta
    return iters, results, theta


def autograd_directions(net: HintNetwork, dp: torch.Tensor, dth: torch.Tensor,
                        J: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The descent directions ``-dE/d(U, V, W)`` of ``net.directions``, by ``torch.autograd``.

    Written apart from hintik: the forward pass with ``torch.matmul``; the paper loss is
    ``1/2 Tr(e e^T)`` (eq. 31); the hint loss ``1/2 r^T (K + mu I)^-1 r`` is built from
    ``r = J# e + (I - J# J)(dtheta_h - Z3)`` with ``J# = J^T (J J^T + lambda^2 I)^-1`` (no
    SVD), and its kernel ``K`` from autograd Jacobians of ``Z3``.
    """
    cfg = net.config
    c = math.pi / 180 if cfg.resolved("angle_unit") == "deg" else 1.0  # rad per unit
    m, n = J.shape[-2], J.shape[-1]
    dth = dth / c
    Jn = J * c
    U, V, W = (w.detach().clone().requires_grad_(True) for w in (net.U, net.V, net.W))
    X = torch.cat([torch.ones_like(dp[:, :1]), dp, dth], dim=1)[:, None, :]
    ones = torch.ones_like(X[:, :, :1])
    Z1 = torch.cat([ones, torch.tanh(X @ U)], dim=2)
    Z2 = torch.cat([ones, torch.tanh(Z1 @ V)], dim=2)
    Z3 = (Z2 @ W)[:, 0, :]  # (B, n)
    e = dp - (Jn @ Z3[:, :, None])[:, :, 0]
    if cfg.variant == "paper":
        E = 0.5 * torch.einsum("bi,bi->", e, e)
    else:
        s_min = torch.linalg.svdvals(J)[:, -1]
        ratio = (s_min / cfg.singular_threshold).clamp(max=1.0)
        lam2 = (cfg.damping**2) * (1.0 - ratio**2) * c * c
        eye_m, eye_n = torch.eye(m, dtype=DT), torch.eye(n, dtype=DT)
        Jp = Jn.mT @ torch.linalg.inv(Jn @ Jn.mT + lam2[:, None, None] * eye_m)
        r = (Jp @ e[:, :, None])[:, :, 0] + ((eye_n - Jp @ Jn) @ (dth - Z3)[:, :, None])[:, :, 0]
        rows = []
        for a in range(n):  # per-episode Jacobian rows (episodes are independent)
            g = torch.autograd.grad(Z3[:, a].sum(), (U, V, W), retain_graph=True)
            rows.append(torch.cat([t.flatten(1) for t in g], dim=1))
        G = torch.stack(rows, dim=1)  # (B, n, P)
        A = torch.linalg.inv(G @ G.mT + cfg.mu * eye_n).detach()
        E = 0.5 * torch.einsum("ba,bac,bc->", r, A, r)
    gU, gV, gW = torch.autograd.grad(E, (U, V, W))
    return -gU, -gV, -gW


# ------------------------------------------------------------- the reference
def test_planar_jacobian_matches_finite_differences():
    g = torch.Generator().manual_seed(1)
    theta = torch.rand(5, 4, generator=g, dtype=DT) * 6 - 3
    J = planar_jacobian(theta)
    h = 1e-6
    for i in range(4):
        e = torch.zeros(4, dtype=DT)
        e[i] = h
        fd = (planar_fk(theta + e) - planar_fk(theta - e)) / (2 * h)
        torch.testing.assert_close(J[:, :, i], fd, atol=1e-8, rtol=0)


# ------------------------------------------------- hand update == autograd
@pytest.mark.parametrize("unit", ["deg", "rad"])
def test_paper_update_equals_autograd(unit):
    dp, dth, J = random_problem(3, seed=1)
    net = HintNetwork(3, 2, 3, NetworkConfig(variant="paper", angle_unit=unit), seed=2)
    hand = net.directions(dp, dth, J)
    auto = autograd_directions(net, dp, dth, J)
    for h, a in zip(hand, auto, strict=True):
        torch.testing.assert_close(h, a, atol=1e-10, rtol=0)
        assert h.abs().max() > 1e-8  # not trivially zero


@pytest.mark.parametrize("near_singular", [False, True])
def test_hint_update_equals_autograd(near_singular):
    dp, dth, J = random_problem(6, seed=4)
    if near_singular:  # almost stretched arm: s_min < singular_threshold, damping active
        J = planar_jacobian(torch.tensor([[0.3, 0.01, -0.02]] * 6, dtype=DT))
        assert torch.linalg.svdvals(J)[:, -1].max() < 0.1
    net = HintNetwork(6, 2, 3, NetworkConfig(), seed=5)
    hand = net.directions(dp, dth, J)
    auto = autograd_directions(net, dp, dth, J)
    for h, a in zip(hand, auto, strict=True):
        torch.testing.assert_close(h, a, atol=1e-10, rtol=1e-10)


def test_update_applies_momentum_eq33():
    dp, dth, J = random_problem(3, seed=6)
    eta = torch.tensor([0.1, 0.05, 0.2], dtype=DT)
    cfg = NetworkConfig(variant="paper", eta=eta, alpha=0.9)
    net = HintNetwork(3, 2, 3, cfg, seed=7)
    W0 = net.W.clone()
    g1 = autograd_directions(net, dp, dth, J)[2]
    net.update(dp, dth, J)
    g2 = autograd_directions(net, dp, dth, J)[2]
    net.update(dp, dth, J)
    d1 = eta[:, None, None] * g1
    d2 = 0.9 * d1 + eta[:, None, None] * g2
    torch.testing.assert_close(net.W, W0 + d1 + d2, atol=1e-12, rtol=0)


@pytest.mark.parametrize("B", [1, 4])
def test_hint_default_update_equals_autograd_step(B):
    # eta = 1, alpha = 0 (the hint default): one update is W + G with G from autograd, on
    # the active rows only (B = 1: the one-row path without the all-active test)
    dp, dth, J = random_problem(B, seed=30)
    net = HintNetwork(B, 2, 3, NetworkConfig(), seed=31)
    w0 = (net.U.clone(), net.V.clone(), net.W.clone())
    auto = autograd_directions(net, dp, dth, J)
    active = torch.ones(B, dtype=torch.bool)
    active[1:2] = False  # B = 4: row 1 frozen
    net.update(dp, dth, J, active=active)
    for w, w_0, g in zip((net.U, net.V, net.W), w0, auto, strict=True):
        expect = torch.where(active[:, None, None], w_0 + g, w_0)
        torch.testing.assert_close(w, expect, atol=1e-10, rtol=0)
        assert g.abs().max() > 1e-6


def test_loaded_state_brings_its_momentum_eq33():
    # a network built without momentum, given another's state (alpha = 0.5, eta = 0.3),
    # updates with eq. (33)'s momentum, as the autograd reference says
    dp, dth, J = random_problem(2, seed=32)
    src = HintNetwork(2, 2, 3, NetworkConfig(variant="paper", eta=0.3, alpha=0.5), seed=33)
    net = HintNetwork(2, 2, 3, NetworkConfig(variant="paper", eta=1.0, alpha=0.0), seed=0)
    net.load_state_dict(src.state_dict())
    W0 = net.W.clone()
    g1 = autograd_directions(net, dp, dth, J)[2]
    net.update(dp, dth, J)
    g2 = autograd_directions(net, dp, dth, J)[2]
    net.update(dp, dth, J)
    d1 = 0.3 * g1
    torch.testing.assert_close(net.W, W0 + d1 + (0.5 * d1 + 0.3 * g2), atol=1e-12, rtol=0)


# ----------------------------------------------------- batch == per episode
@pytest.mark.parametrize("B", [1, 3, 6, 7])
@pytest.mark.parametrize("variant", ["hint", "paper"])
def test_batch_equals_separate_networks(B, variant):
    eta = torch.linspace(0.5, 1.0, B, dtype=DT) if variant == "hint" else 0.1
    cfg = NetworkConfig(variant=variant, eta=eta, max_iters=40)
    net = HintNetwork(B, 2, 3, cfg, seed=B)
    singles = [
        HintNetwork.from_weights(
            net.U[i : i + 1],
            net.V[i : i + 1],
            net.W[i : i + 1],
            NetworkConfig(variant=variant, eta=float(net.eta[i]), max_iters=40),
        )
        for i in range(B)
    ]
    for step in range(3):
        dp, dth, J = random_problem(B, seed=10 + step)
        res = net.solve(dp, dth, J)
        for i, single in enumerate(singles):
            r1 = single.solve(dp[i : i + 1], dth[i : i + 1], J[i : i + 1])
            torch.testing.assert_close(res.dtheta[i : i + 1], r1.dtheta, atol=1e-12, rtol=0)
            assert int(res.iters[i]) == int(r1.iters[0])
            torch.testing.assert_close(net.W[i : i + 1], single.W, atol=1e-12, rtol=0)
            torch.testing.assert_close(net.U[i : i + 1], single.U, atol=1e-12, rtol=0)


@pytest.mark.parametrize("variant", ["hint", "paper"])
def test_batch_with_few_rows_still_learning_equals_separate_networks(variant):
    """When most episodes stop at the first test, the rest iterate on their own rows
    (compacted); the result must not change: same steps, iterations and weights."""
    B = 40
    cfg = NetworkConfig(variant=variant, max_iters=60)
    net = HintNetwork(B, 2, 3, cfg, seed=5)
    singles = [HintNetwork.from_weights(net.U[i : i + 1], net.V[i : i + 1], net.W[i : i + 1],
                                        cfg) for i in range(B)]
    dp1, dth1, J1 = random_problem(B, seed=20)
    dp2, dth2, J2 = random_problem(B, seed=21)
    keep = torch.arange(B) < 3 * B // 4  # these see the same problem again: done at once
    steps = [(dp1, dth1, J1),
             (torch.where(keep[:, None], dp1, dp2), torch.where(keep[:, None], dth1, dth2),
              torch.where(keep[:, None, None], J1, J2))]
    for dp, dth, J in steps:
        res = net.solve(dp, dth, J)
        for i, single in enumerate(singles):
            r1 = single.solve(dp[i : i + 1], dth[i : i + 1], J[i : i + 1])
            torch.testing.assert_close(res.dtheta[i : i + 1], r1.dtheta, atol=1e-12, rtol=0)
            assert int(res.iters[i]) == int(r1.iters[0])
            torch.testing.assert_close(net.U[i : i + 1], single.U, atol=1e-12, rtol=0)
            torch.testing.assert_close(net.dW[i : i + 1], single.dW, atol=1e-12, rtol=0)
    if variant == "hint":  # (the paper's network rarely converges in 60 iterations)
        assert int((res.iters[keep] == 0).sum()) >= B // 2  # the compacted path really ran


def test_select_keeps_state():
    net = HintNetwork(4, 2, 3, NetworkConfig(eta=(1.0, 0.9, 0.8, 0.7)), seed=1)
    dp, dth, J = random_problem(4, seed=2)
    net.solve(dp, dth, J)
    sub = net.select(torch.tensor([False, True, False, True]))
    assert sub.batch == 2
    torch.testing.assert_close(sub.eta, torch.tensor([0.9, 0.7], dtype=DT))
    torch.testing.assert_close(sub.V, net.V[[1, 3]], atol=0, rtol=0)
    dp2, dth2, J2 = random_problem(4, seed=3)
    full = net.solve(dp2, dth2, J2)
    part = sub.solve(dp2[[1, 3]], dth2[[1, 3]], J2[[1, 3]])
    torch.testing.assert_close(part.dtheta, full.dtheta[[1, 3]], atol=1e-12, rtol=0)


# ------------------------------------------------------ default variant
def test_hint_solve_reaches_tol_and_eq7_target():
    dp, dth, J = regular_problem(5, seed=8)
    cfg = NetworkConfig()
    res = HintNetwork(5, 2, 3, cfg, seed=9).solve(dp, dth, J)
    assert res.converged.all() and not res.diverged.any()
    assert (res.error <= cfg.tol).all()
    assert (res.null_error <= cfg.null_tol).all()
    # Independent check of the reported error.
    torch.testing.assert_close(res.error, (dp - (J @ res.dtheta[..., None])[..., 0]).norm(dim=1))
    # |dtheta - dtheta*| <= |J^+| tol + null_tol  (row-space and null-space parts).
    s_min = torch.linalg.svdvals(J)[:, -1]
    dist = (res.dtheta - eq7_target(dp, dth, J)).norm(dim=1)
    assert (dist <= cfg.tol / s_min + cfg.null_tol).all()
    # With tight tolerances it converges to eq. (7) itself.
    tight = NetworkConfig(tol=1e-11, null_tol=1e-11)
    res = HintNetwork(5, 2, 3, tight, seed=9).solve(dp, dth, J)
    assert res.converged.all()
    torch.testing.assert_close(res.dtheta, eq7_target(dp, dth, J), atol=1e-9, rtol=0)


def test_zero_inputs_give_zero_step():
    B = 3
    theta = torch.tensor([[0.3, 0.8, -0.6], [1.0, -1.2, 0.5], [2.0, 0.7, 0.9]], dtype=DT)
    J = planar_jacobian(theta)
    cfg = NetworkConfig()
    res = HintNetwork(B, 2, 3, cfg, seed=0).solve(
        torch.zeros(B, 2, dtype=DT), torch.zeros(B, 3, dtype=DT), J
    )
    assert res.converged.all()
    s_min = torch.linalg.svdvals(J)[:, -1]
    assert (res.dtheta.norm(dim=1) <= cfg.tol / s_min + cfg.null_tol).all()


def test_few_iterations_after_warm_start_and_tracking():
    iters, results, theta = smooth_run(NetworkConfig(), steps=60)
    assert all(bool(r.converged.all()) for r in results)
    assert statistics.median(iters[1:]) <= 5
    assert max(iters[1:]) <= 10
    assert all(float(r.error.max()) <= 1e-4 for r in results)


def test_damped_pinv_svd_matches_pinv_when_regular_and_projects():
    dp, dth, J = regular_problem(6, seed=11)
    Jp, P = damped_pinv_svd(J, 0.05, 0.1)
    torch.testing.assert_close(Jp, torch.linalg.pinv(J), atol=1e-12, rtol=0)
    torch.testing.assert_close(P @ P, P, atol=1e-12, rtol=0)
    torch.testing.assert_close(J @ P, torch.zeros_like(J), atol=1e-12, rtol=0)
    # At a singular configuration the damped inverse stays bounded: |J#| <= 1/(2 lambda).
    Js = planar_jacobian(torch.tensor([[0.4, 0.0, 0.0]], dtype=DT))
    Jps, Ps = damped_pinv_svd(Js, 0.05, 0.1)
    assert torch.isfinite(Jps).all()
    assert torch.linalg.matrix_norm(Jps, ord=2).max() <= 1 / (2 * 0.05) + 1e-9
    torch.testing.assert_close(Ps @ Jps, torch.zeros_like(Jps), atol=1e-12, rtol=0)


@pytest.mark.parametrize(("m", "n"), [(2, 3), (2, 5), (3, 7)])
def test_damped_pinv_svd_against_numpy_on_either_side_of_the_threshold(m, n):
    """Random Jacobians whose smallest singular value lies on either side of the
    threshold (and at 0): the closed form (m = 2, s_min >= eps) and the SVD (the other
    rows) in one batch, against numpy's SVD of the same formula, row by row:
    ``J# = J^T (J J^T + lambda^2 I)^-1``, ``P = I - V V^T``."""
    import numpy as np
    eps, lam = 0.1, 0.05
    rng = np.random.default_rng(m * 10 + n)
    B = 400
    U = np.linalg.qr(rng.normal(size=(B, m, m)))[0]
    V = np.linalg.qr(rng.normal(size=(B, n, n)))[0][:, :, :m]
    s = np.sort(rng.uniform(0.3, 2.0, (B, m)), 1)[:, ::-1].copy()
    s[:, -1] = rng.choice([0.0, 0.02, 0.0999, 0.1001, 0.15, 1.0], B) * rng.uniform(0.9, 1.1, B)
    J = U @ (s[:, :, None] * V.transpose(0, 2, 1))
    Jp, P = damped_pinv_svd(torch.as_tensor(J), lam, eps)
    ratio = np.minimum(s[:, -1] / eps, 1.0)
    lam2 = lam**2 * (1 - ratio**2)
    want = J.transpose(0, 2, 1) @ np.linalg.inv(J @ J.transpose(0, 2, 1)
                                                + lam2[:, None, None] * np.eye(m))
    assert np.allclose(Jp.numpy(), want, rtol=0, atol=1e-12)
    full = s[:, -1] > 1e-9  # where the null space is defined
    Pn = np.eye(n) - V @ V.transpose(0, 2, 1)
    assert np.allclose(P.numpy()[full], Pn[full], rtol=0, atol=1e-12)
    assert (s[:, -1] >= eps).any() and (s[:, -1] < eps).any()


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_damped_pinv_svd_closed_form_only_where_it_is_precise(dtype):
    """The closed form's P is off by about eps (s_max/s_min)^2, so rows conditioned worse
    than eps^(-1/4) take the SVD: over s_max/s_min up to 1e5 (above a tiny threshold),
    no row's P is farther from numpy's float64 projector than the SVD's own (all rows by
    SVD) or 10 sqrt(eps); and a threshold whose square underflows does not send a rank-1
    row to the closed form (a division by det = 0)."""
    import numpy as np

    from hintik.robot.linalg import _by_svd
    rng = np.random.default_rng(4)
    B, n = 300, 3
    U = np.linalg.qr(rng.normal(size=(B, 2, 2)))[0]
    V = np.linalg.qr(rng.normal(size=(B, n, n)))[0][:, :, :2]
    s = np.stack([np.ones(B), 10.0 ** -rng.uniform(0, 5, B)], 1)
    J = U @ (s[:, :, None] * V.transpose(0, 2, 1))
    Jt = torch.as_tensor(J, dtype=dtype)
    Pn = np.eye(n) - V @ V.transpose(0, 2, 1)
    err = np.abs(damped_pinv_svd(Jt, 0.05, 1e-12)[1].double().numpy() - Pn).max((1, 2))
    err_svd = np.abs(_by_svd(Jt, 0.05, 1e-12)[1].double().numpy() - Pn).max((1, 2))
    assert (err <= np.maximum(err_svd, 10 * torch.finfo(dtype).eps ** 0.5)).all()
    Js = torch.tensor([[[1.0, 2.0, 1.0], [2.0, 4.0, 2.0]]], dtype=torch.float64)  # rank 1
    Jp, P1 = damped_pinv_svd(Js, 0.05, 1e-200)
    assert torch.isfinite(Jp).all() and torch.isfinite(P1).all()


def test_hint_near_singularity_finite_and_damped():
    theta = torch.tensor([[0.4, 1e-3, -1e-3]], dtype=DT)  # nearly stretched arm
    dp = torch.tensor([[0.05, 0.0]], dtype=DT)  # partly along the lost direction
    res = HintNetwork(1, 2, 3, NetworkConfig(), seed=0).solve(
        dp, torch.zeros(1, 3, dtype=DT), planar_jacobian(theta)
    )
    assert res.converged.all() and torch.isfinite(res.dtheta).all()
    assert res.dtheta.norm() < 10.0


# ------------------------------------------------------ paper as written
def test_paper_variant_does_not_learn_null_space_finding_a():
    B = 8
    dp, dth, J = regular_problem(B, seed=12)
    cfg = NetworkConfig(variant="paper", max_iters=3000)
    net = HintNetwork(B, 2, 3, cfg, seed=13)
    P = torch.eye(3, dtype=DT) - torch.linalg.pinv(J) @ J
    z0 = net(net.make_input(dp, dth)) * math.pi / 180  # untrained output [rad]
    before = (P @ (dth - z0)[..., None])[..., 0].norm(dim=1)
    res = net.solve(dp, dth, J)
    ok = res.converged
    assert ok.float().mean() >= 0.75
    assert (res.error[ok] <= cfg.tol).all()
    # The end-effector is on target, but training left the null-space error to the hint
    # where the random initial weights put it (finding (a)).
    ratio = res.null_error[ok] / before[ok]
    assert float(ratio.median()) > 0.7
    hint = HintNetwork(B, 2, 3, NetworkConfig(), seed=13).solve(dp, dth, J)
    assert (hint.null_error <= 1e-4).all()


def test_paper_variant_in_radians_diverges_finding_b():
    dp, dth, J = random_problem(2, seed=14)
    net = HintNetwork(2, 2, 3, NetworkConfig(variant="paper", angle_unit="rad"), seed=15)
    U0 = net.U.clone()
    res = net.solve(dp, dth, J)
    assert res.diverged.all() and not res.converged.any()
    assert torch.equal(res.dtheta, torch.zeros_like(res.dtheta))
    torch.testing.assert_close(net.U, U0, atol=0, rtol=0)  # weights restored
    assert torch.isfinite(net.W).all()


# ------------------------------------------------- failures, masks, dtypes
def test_nan_inputs_flag_diverged_and_do_not_leak():
    dp, dth, J = random_problem(3, seed=16)
    net = HintNetwork(3, 2, 3, NetworkConfig(), seed=17)
    ref = net.select([0, 2])
    J = J.clone()
    J[1, 0, 1] = float("nan")
    dp_in, J_in = dp.clone(), J.clone()
    res = net.solve(dp, dth, J)
    assert res.diverged.tolist() == [False, True, False]
    assert torch.isfinite(res.dtheta).all()
    assert torch.equal(res.dtheta[1], torch.zeros(3, dtype=DT))
    assert math.isinf(float(res.error[1]))
    assert torch.isfinite(net.U).all() and torch.isfinite(net.W).all()
    good = ref.solve(dp[[0, 2]], dth[[0, 2]], J[[0, 2]])
    torch.testing.assert_close(res.dtheta[[0, 2]], good.dtheta, atol=1e-12, rtol=0)
    assert torch.equal(dp, dp_in) and torch.equal(J.isnan(), J_in.isnan())  # inputs untouched


def test_active_mask_freezes_episodes():
    dp, dth, J = random_problem(3, seed=18)
    net = HintNetwork(3, 2, 3, NetworkConfig(), seed=19)
    W0 = net.W.clone()
    res = net.solve(dp, dth, J, active=torch.tensor([True, False, True]))
    assert torch.equal(net.W[1], W0[1])
    assert not torch.equal(net.W[0], W0[0])
    assert int(res.iters[1]) == 0 and torch.equal(res.dtheta[1], torch.zeros(3, dtype=DT))
    assert res.converged[[0, 2]].all()


@pytest.mark.parametrize("net_dtype", [torch.float32, torch.float64])
def test_float32_in_float32_out(net_dtype):
    dp, dth, J = regular_problem(3, seed=20)
    net = HintNetwork(3, 2, 3, NetworkConfig(), seed=21, dtype=net_dtype)
    res = net.solve(dp.float(), dth.float(), J.float())
    assert res.dtheta.dtype == torch.float32 and res.error.dtype == torch.float32
    assert res.converged.all()
    assert (res.error <= 1e-4).all()


def test_weights_uniform_and_seeded():
    a = HintNetwork(2, 2, 3, NetworkConfig(), seed=3)
    b = HintNetwork(2, 2, 3, NetworkConfig(), seed=3, dtype=torch.float32)
    assert a.U.shape == (2, 6, 30) and a.V.shape == (2, 31, 30) and a.W.shape == (2, 31, 3)
    assert a.U.abs().max() <= 1.0 and a.U.min() < -0.9 and a.U.max() > 0.9
    torch.testing.assert_close(a.W.float(), b.W)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"variant": "fuzzy"},
        {"eta": -0.1},
        {"alpha": float("nan")},
        {"hidden": (30,)},
        {"tol": 0.0},
        {"angle_unit": "grad"},
        {"max_iters": -1},
        {"damping": -1.0},
    ],
)
def test_bad_config_raises(kwargs):
    with pytest.raises(ConfigError):
        NetworkConfig(**kwargs)


def test_bad_shapes_and_per_episode_length():
    with pytest.raises(ConfigError):
        HintNetwork(3, 2, 3, NetworkConfig(eta=(0.1, 0.2)))
    net = HintNetwork(2, 2, 3)
    dp, dth, J = random_problem(3)
    with pytest.raises(ValueError):
        net.solve(dp, dth, J)


def test_to_moves_state():
    net = HintNetwork(2, 2, 3, NetworkConfig(eta=(0.5, 1.0)), seed=0).to(torch.float32)
    assert net.U.dtype == net.dW.dtype == net.eta.dtype == torch.float32
    dp, dth, J = regular_problem(2, seed=1)
    assert net.solve(dp, dth, J).converged.all()
