"""One online iteration of the hint-input network (section 4.2; ``docs/network.md``).

Per control step, :meth:`OnlineNetwork._problem` prepares the step's data once (eq. 7's
damped target, the null-space projector, the stopping test's residuals); each iteration
then takes the output delta ``delta_3`` of the variant, back-propagates it (eqs. 35-37) and
moves the weights along the rank-one gradients of eqs. (38)-(40) with the momentum of
eq. (33). The hint variant's ``delta_3 = (K + mu I)^-1 (dtheta* - Z3)`` is here (the
tangent kernel ``K``), the paper's ``delta_3 = J^T e`` in :mod:`hintik.robot.network.paper`.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from hintik.robot.linalg import damped_pinv_svd
from hintik.robot.network._batched import _bvec, _norm
from hintik.robot.network.model import Layers, NetworkModel
from hintik.robot.network.paper import paper_delta_3

__all__ = ["WeightStep", "OnlineNetwork"]


class WeightStep(NamedTuple):
    """Descent directions ``-dE/dU, -dE/dV, -dE/dW`` of one variant's loss (eqs. 35-40).

    Shapes as the weights: U (B, 1+m+n, l1), V (B, 1+l1, l2), W (B, 1+l2, n).
    """

    U: Tensor
    V: Tensor
    W: Tensor


class _Factors(NamedTuple):
    """Rank-one factors ``(z, delta)`` of the gradients of U, V, W: ``G = z delta^T``."""

    U: tuple[Tensor, Tensor]
    V: tuple[Tensor, Tensor]
    W: tuple[Tensor, Tensor]


class _Problem(NamedTuple):
    """One control step's data, prepared once per call, in network units."""

    X: Tensor  # (B, 1+m+n) input, eq. (22)
    dp: Tensor  # (B, m) [m]
    J: Tensor  # (B, m, n) [m/unit]
    target: Tensor  # (B, n) [unit] dtheta* of eq. (7), damped
    P: Tensor  # (B, n, n) null-space projector I - J^+ J
    dtheta_h: Tensor  # (B, n) [unit]
    target_error: Tensor  # (B,) [m] |dp - J dtheta*|, zero unless damped
    bad: Tensor  # (B,) bool, non-finite inputs (replaced by zeros above)
    A: Tensor  # (B, m+n, n) [J; P]: the stopping test's residuals are b - A Z3
    b: Tensor  # (B, m+n) [dp; P dtheta_h]
    e_lim: Tensor  # (B,) [m] the Cartesian stopping limit, tol + target_error


class OnlineNetwork(NetworkModel):
    """:class:`~hintik.robot.network.model.NetworkModel` with its online update (eqs. 33-40):
    one iteration (:meth:`update`) and its descent directions (:meth:`directions`).
    The base of :class:`~hintik.robot.network.HintNetwork`."""

    def _active(self, active: Tensor | None) -> Tensor:
        if active is None:
            return torch.ones(self.batch, dtype=torch.bool, device=self.U.device)
        if active.shape != (self.batch,) or active.dtype != torch.bool:
            raise ValueError(
                f"active: expected a ({self.batch},) bool tensor, got "
                f"{tuple(active.shape)} {active.dtype}"
            )
        return active if active.device == self.U.device else active.to(self.U.device)

    # ----------------------------------------------------------- the problem
    def _problem(self, dp: Tensor, dtheta_h: Tensor, J: Tensor) -> _Problem:
        B, m, n = self.batch, self.m, self.n
        if dp.shape != (B, m) or dtheta_h.shape != (B, n) or J.shape != (B, m, n):
            raise ValueError(
                f"expected dp ({B}, {m}), dtheta_h ({B}, {n}), J ({B}, {m}, {n}); got "
                f"{tuple(dp.shape)}, {tuple(dtheta_h.shape)}, {tuple(J.shape)}"
            )
        dt, dev = self.U.dtype, self.U.device
        if any(t.dtype != dt or t.device != dev for t in (dp, dtheta_h, J)):
            dp, dtheta_h, J = (t.to(dtype=dt, device=dev) for t in (dp, dtheta_h, J))
        bad = ~torch.cat([dp, dtheta_h, J.flatten(1)], dim=1).isfinite().all(1)
        if bool(bad.any()):
            # Non-finite rows are computed on zeros (flagged, never trained): no NaN leaks
            # into the SVD or into the weights.
            dp = torch.where(bad[:, None], 0.0, dp)
            dtheta_h = torch.where(bad[:, None], 0.0, dtheta_h)
            J = torch.where(bad[:, None, None], 0.0, J)
        cfg = self.config
        J_pinv, P = damped_pinv_svd(J, cfg.damping, cfg.singular_threshold)
        target = _bvec(J_pinv, dp - _bvec(J, dtheta_h)) + dtheta_h  # eq. (7)
        target_error = _norm(dp - _bvec(J, target))
        c = self._unit
        one = torch.ones_like(dp[:, :1])
        if c != 1.0:
            dtheta_h, target, J = dtheta_h / c, target / c, J * c
        X = torch.cat([one, dp, dtheta_h], dim=1)
        A = torch.cat([J, P], dim=1)
        b = torch.cat([dp, _bvec(P, dtheta_h)], dim=1)
        return _Problem(X, dp, J, target, P, dtheta_h, target_error, bad, A, b,
                        target_error + cfg.tol)

    # ------------------------------------------------------------- updates
    def _kernel(self, X: Tensor, L: Layers, D1: Tensor, D2: Tensor, M: Tensor) -> Tensor:
        """Tangent kernel plus the regulariser, ``K + mu I``, ``K = G G^T``,
        ``G = dZ3/d(U, V, W)``: (B, n, n).

        ``K = |Z2|^2 I + |Z1|^2 W~^T D2^2 W~ + |X|^2 M^T D1^2 M`` with
        ``D_i = diag(1 - Z~_i^2)`` (eqs. 36-37) and ``M = V~ D2 W~`` (l1, n).
        """
        Wt = self.W[:, 1:]
        a = (L.Z1 * L.Z1).sum(1, keepdim=True) * (D2 * D2)  # |Z1|^2 D2^2: (B, l2)
        c = (X * X).sum(1, keepdim=True) * (D1 * D1)  # |X|^2 D1^2: (B, l1)
        K = torch.baddbmm(torch.bmm((Wt * a[:, :, None]).mT, Wt), (M * c[:, :, None]).mT, M)
        K.diagonal(dim1=1, dim2=2).add_(((L.Z2 * L.Z2).sum(1) + self.config.mu)[:, None])
        return K

    def _directions(self, prob: _Problem, L: Layers) -> _Factors:
        """Back-propagation of delta_3, eqs. (35)-(37): the gradients of eqs. (38)-(40)
        as the rank-one factors ``(input, delta)`` of each layer, never as matrices.

        ``"paper"``: ``delta_3 = J^T e`` (eqs. 30, 35). ``"hint"``:
        ``delta_3 = (K + mu I)^-1 r``, ``r = dtheta* - Z3 = J# e + (I - J# J)(dtheta_h - Z3)``.
        With ``M = V~ D2 W~``, eq. (37)'s ``delta_1 = D1 V~ D2 W~ delta_3 = D1 M delta_3``.
        """
        D1 = torch.rsub(L.Z1[:, 1:].square(), 1.0)
        D2 = torch.rsub(L.Z2[:, 1:].square(), 1.0)
        Wt = self.W[:, 1:]
        M = torch.bmm(self.V[:, 1:], D2[:, :, None] * Wt)  # V~ D2 W~: (B, l1, n)
        if self.variant == "paper":
            d3 = paper_delta_3(prob.J, prob.dp, L.Z3)  # eqs. (30), (35)
        else:
            # K + mu I is symmetric positive definite (K >= |Z2|^2 I >= I); solve_ex does
            # not raise, a failed row gives non-finite weights and is flagged as diverged.
            K = self._kernel(prob.X, L, D1, D2, M)
            d3 = torch.linalg.solve_ex(K, (prob.target - L.Z3)[:, :, None])[0][:, :, 0]
        d2 = D2 * _bvec(Wt, d3)  # eq. (36)
        d1 = D1 * _bvec(M, d3)  # eq. (37)
        # eq. (40): X delta_1^T; eq. (39): Z1 delta_2^T; eq. (38): Z2 delta_3^T
        return _Factors((prob.X, d1), (L.Z1, d2), (L.Z2, d3))

    def _take_step(self, step: _Factors, active: Tensor, every: bool | None = None) -> None:
        """Eq. (33): ``D(k) = alpha D(k-1) + eta G``, ``weight += D(k)``, on active rows.

        ``G = z delta^T`` is applied as a rank-one ``addcmul`` (one pass over each weight
        tensor, no gradient matrix is made). Without momentum (``alpha = 0`` in every
        episode, the ``hint`` default) ``D`` plays no part in the update and is not kept:
        ``dU, dV, dW`` then stay zero.

        ``every``: the caller knows that every row is active (None: test ``active``).
        """
        # an inactive row gets no change (its factors may even be non-finite: where on the
        # small factors, never a multiplication by 0)
        if every is None:
            every = bool(active.all())
        a = active[:, None]
        coef = self.eta[:, None] if every else torch.where(a, self.eta[:, None], 0.0)
        momentum = self._momentum  # noted with the buffers: no sync per iteration
        keep = torch.where(active, self.alpha, 1.0)[:, None, None] if momentum else None
        for w, d, (z, delta) in zip((self.U, self.V, self.W), (self.dU, self.dV, self.dW),
                                    step, strict=True):
            if every:
                # eta = 1 everywhere (the hint default): eta * delta is delta, bit for bit
                g = delta if self._unit_eta else coef * delta
                z, g = z[:, :, None], g[:, None, :]
            else:  # eta delta^T, 0 where inactive
                z = torch.where(a, z, 0.0)[:, :, None]
                g = torch.where(a, coef * delta, 0.0)[:, None, :]
            if keep is None:
                w.addcmul_(z, g)
            else:
                d.mul_(keep).addcmul_(z, g)  # D(k) = alpha D(k-1) + eta G on active rows
                w.add_(d if every else torch.where(a[:, :, None], d, 0.0))

    def directions(self, dp: Tensor, dtheta_h: Tensor, J: Tensor) -> WeightStep:
        """Hand-derived descent directions ``-dE/d(U, V, W)`` at the current weights.

        ``"paper"``: ``E = 1/2 |dp - J Z3|^2`` (eqs. 31-32), directions of eqs. (38)-(40).
        ``"hint"``: ``E = 1/2 r^T (K + mu I)^-1 r``, ``r = dtheta* - Z3``, with the matrix
        ``(K + mu I)^-1`` held constant. Angles in ``angle_unit`` (``J`` in m/unit).

        Args:
            dp: (B, m) [m]; dtheta_h: (B, n) [rad]; J: (B, m, n) [m/rad].
        """
        prob = self._problem(dp, dtheta_h, J)
        f = self._directions(prob, self.layers(prob.X))
        return WeightStep(*(z[:, :, None] * d[:, None, :] for z, d in f))

    def update(
        self, dp: Tensor, dtheta_h: Tensor, J: Tensor, *, active: Tensor | None = None
    ) -> None:
        """One online iteration, eqs. (33), (38)-(40), on the active episodes.

        Args:
            dp: (B, m) [m]; dtheta_h: (B, n) [rad]; J: (B, m, n) [m/rad].
            active: (B,) bool, episodes to update (default all). Rows with non-finite
                inputs are never updated.
        """
        prob = self._problem(dp, dtheta_h, J)
        act = self._active(active) & ~prob.bad
        self._take_step(self._directions(prob, self.layers(prob.X)), act)
