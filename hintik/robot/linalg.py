"""The damped pseudoinverse of a batch of Jacobians, in its two forms.

Both give ``J# = J^T (J J^T + lambda^2 I)^-1`` (eq. 7's pseudoinverse, damped near
singularities); they differ in how ``lambda`` is chosen and how ``J#`` is computed, and
each keeps its own arithmetic (results are compared bit for bit across versions):

* :func:`damped_pinv` -- a *given* damping ``lambda`` (0: the plain ``J^+``), solved
  from the normal equations ``(J J^T + lambda^2 I) X = J``; the closed-form controllers
  (``pinv``, ``dls``, ``nullspace``, ``hint-pinv``, ``distance``) and the loop's
  task-only step use it.
* :func:`damped_pinv_svd` -- a damping that turns on only near a singularity
  (``lambda^2 = lambda_max^2 (1 - (s_min/eps)^2)`` for ``s_min < eps``), computed by SVD,
  which also gives the null-space projector ``P = I - J^+ J``; the hint-input network
  (:mod:`hintik.robot.network`) and the ``hint-nn`` controller use it.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["damped_pinv", "damped_pinv_svd"]


def damped_pinv(J: Tensor, damping: float | Tensor = 0.0) -> Tensor:
    """J^T (J J^T + lambda^2 I)^-1, ``(B, m, n)`` -> ``(B, n, m)``; lambda = 0: J^+ (full rank).

    Solved from the normal equations; where ``J J^T`` is singular (a stretched arm,
    undamped) the SVD pseudoinverse of ``J J^T`` is used for that episode.
    """
    m = J.shape[-2]
    A = J @ J.transpose(-1, -2)
    lam = torch.as_tensor(damping, dtype=J.dtype, device=J.device)
    A = A + (lam**2) * torch.eye(m, dtype=J.dtype, device=J.device)
    X, info = torch.linalg.solve_ex(A, J)
    bad = info != 0
    if bool(bad.any()):  # singular J J^T (a stretched arm): the SVD pseudoinverse there
        X = torch.where(bad[:, None, None], torch.linalg.pinv(A) @ J, X)
    return X.transpose(-1, -2)


def damped_pinv_svd(J: Tensor, damping: float, singular_threshold: float) -> tuple[Tensor, Tensor]:
    """Damped pseudoinverse and null-space projector of a batch of Jacobians.

    ``J# = J^T (J J^T + lambda^2 I)^-1`` (the pseudoinverse of eq. 7, damped near
    singularities), with the per-episode
    ``lambda^2 = damping^2 (1 - (s_min / singular_threshold)^2)`` if
    ``s_min < singular_threshold``, else 0 (``s_min``: the smallest singular value of J).

    Where the damping is off (``s_min >= singular_threshold``) and ``m = 2`` (planar
    arms), ``J# = J^T (J J^T)^-1`` with the 2 x 2 inverse in closed form and
    ``P = I - J# J`` (a handful of elementwise calls instead of an SVD: 5 times cheaper
    at B = 4096, ``docs/network_pieces.md``); the rows near a singularity or conditioned
    worse than ``eps_dtype^(-1/4)``, and every row when ``m != 2``, are computed by SVD
    ``J = S_U diag(s) Vh``:
    ``J# = Vh^T diag(s / (s^2 + lambda^2)) S_U^T``, ``P = I - Vh^T Vh``. The two agree to
    rounding where both apply (tested); the closed form's ``P`` is off by
    ``O(eps (s_max / s_min)^2)``, at most ``sqrt(eps)`` by that choice.

    Args:
        J: (B, m, n) Jacobian, m <= n [m/rad].
        damping: ``lambda_max`` [m/rad].
        singular_threshold: ``eps`` [m/rad], > 0 (``inf``: constant damping).

    Returns:
        ``(J#, P)``: (B, n, m) [rad/m] and (B, n, n) ``P``, the orthogonal projector onto
        the null space of a full-row-rank ``J`` (eq. 7's ``I - J^+ J``; at a singularity
        the lost direction counts as task space). ``P J# = 0`` and ``P (I - J# J) = P``, so
        ``P dtheta* = P dtheta_h`` for every damping.
    """
    if J.shape[-2] != 2 or J.shape[0] == 0:
        return _by_svd(J, damping, singular_threshold)
    J_pinv, P, s2_min, s2_max = _regular_2(J)
    # the closed form's P is off by about eps (s_max / s_min)^2: the rows conditioned
    # worse than eps^(-1/4) take the SVD too (never at the defaults in float64: there
    # s_min >= 0.1 m/rad), and so do those where the threshold underflows (s_min = 0)
    cond = torch.finfo(J.dtype).eps ** -0.5
    regular = (s2_min >= singular_threshold**2) & (s2_min > 0) & (s2_max <= cond * s2_min)
    low = ~regular  # a NaN row too
    if bool(low.any()):
        idx = low.nonzero()[:, 0]
        Jp_low, P_low = _by_svd(J[idx], damping, singular_threshold)
        J_pinv = J_pinv.index_put((idx,), Jp_low)
        P = P.index_put((idx,), P_low)
    return J_pinv, P


def _regular_2(J: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Undamped ``J^+ = J^T (J J^T)^-1``, ``P = I - J^+ J``, ``s_min^2`` and ``s_max^2``
    of (B, 2, n).

    ``(J J^T)^-1 = (tr I - J J^T) / det`` (Cayley-Hamilton, 2 x 2). ``det`` is the sum of
    the squared 2 x 2 minors of J (Cauchy-Binet), which keeps its relative precision near
    a singularity (``a c - b^2`` would cancel); ``s_min^2 = det / lambda_max``,
    ``lambda_max = tr/2 + |(a - c)/2, b|``. Where ``det = 0`` the results are not finite;
    the caller uses them only where ``s_min`` is large.
    """
    A = torch.bmm(J, J.mT)
    o = J[:, 0, :, None] * J[:, 1, None, :]
    det = (o - o.mT).square().sum((1, 2)) * 0.5
    eye2 = torch.eye(2, dtype=J.dtype, device=J.device)
    tr = A.diagonal(dim1=1, dim2=2).sum(1)
    # (a - c)/2 and b: the off-diagonal part of A - tr/2 I has norm sqrt(2) |(a-c)/2, b|
    half = torch.linalg.matrix_norm(A - (0.5 * tr)[:, None, None] * eye2) * 0.5**0.5
    s2_max = 0.5 * tr + half
    s2_min = det / s2_max
    J_pinv = torch.bmm(J.mT, (tr[:, None, None] * eye2 - A) / det[:, None, None])
    P = torch.eye(J.shape[-1], dtype=J.dtype, device=J.device) - torch.bmm(J_pinv, J)
    return J_pinv, P, s2_min, s2_max


def _by_svd(J: Tensor, damping: float, singular_threshold: float) -> tuple[Tensor, Tensor]:
    """:func:`damped_pinv_svd` by SVD, for every row."""
    Su, s, Vh = torch.linalg.svd(J, full_matrices=False)
    s_min = s[..., -1]
    ratio = (s_min / singular_threshold).clamp(max=1.0)
    lam2 = torch.rsub(ratio.square(), 1.0) * damping**2  # (B,)
    den = s.square() + lam2[:, None]
    # den > 0 unless s = 0 undamped, where s / den is 0 / tiny = 0
    inv = s / den.clamp_min(torch.finfo(den.dtype).tiny)
    J_pinv = torch.bmm(Vh.mT, inv[:, :, None] * Su.mT)
    eye = torch.eye(J.shape[-1], dtype=J.dtype, device=J.device)
    P = eye - torch.bmm(Vh.mT, Vh)
    return J_pinv, P
