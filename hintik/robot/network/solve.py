"""A control step of the hint-input network: :meth:`HintNetwork.solve` trains online until
each episode's stopping test holds (section 4.2) and returns the joint step."""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import Tensor

from hintik.robot.network._batched import _bvec, _norm
from hintik.robot.network.paper import paper_stopped
from hintik.robot.network.update import OnlineNetwork, _Problem

__all__ = ["NetworkStep", "HintNetwork"]


class NetworkStep(NamedTuple):
    """Result of :meth:`HintNetwork.solve` for one control step.

    Attributes:
        dtheta: (B, n) [rad] joint step; zero where ``diverged`` or not active.
        iters: (B,) int64 online weight updates made in this call.
        error: (B,) [m] Cartesian error ``|dp - J dtheta|``; ``inf`` where the inputs
            were not finite.
        null_error: (B,) [rad] null-space hint error ``|P (dtheta_h - dtheta)|``,
            ``P = I - J^+ J``; ``inf`` where the inputs were not finite.
        converged: (B,) bool, the stopping test held (see :class:`NetworkConfig`).
        diverged: (B,) bool, non-finite inputs, or the output became non-finite or larger
            than ``max_step``; the episode's weights are restored to their values at the
            start of the call.
        null_projector: (B, n, n) ``P = I - J^+ J`` of this step (see
            :func:`~hintik.robot.linalg.damped_pinv_svd`), for callers that split ``dtheta``
            into task and null-space parts.
    """

    dtheta: Tensor
    iters: Tensor
    error: Tensor
    null_error: Tensor
    converged: Tensor
    diverged: Tensor
    null_projector: Tensor | None = None


class HintNetwork(OnlineNetwork):
    """B independent two-hidden-layer networks trained online (section 4.2).

    Args:
        batch: B, number of episodes.
        m: task dimension (2 planar, 3 spatial).
        n: number of joints.
        config: settings; ``None`` gives ``NetworkConfig()`` (hint variant).
        seed: seed of the generator that draws the initial weights ``U[-s, s]``
            (section 5), used when ``generator`` is None. A sequence of B seeds gives
            every episode its own generator, so episode b's weights equal those of a
            B = 1 network with ``seed=seeds[b]`` (a sweep batch equals its episodes run
            one by one).
        generator: a CPU ``torch.Generator`` to draw the weights from instead.
        dtype: dtype of weights and computations (default float64).
        device: device of the weights (default CPU).

    The weights (buffers ``U, V, W``, eqs. 25-27), the previous steps ``dU, dV, dW`` of
    eq. (33) and the per-episode ``eta, alpha`` (B,) move with ``.to()``.

    Built in layers: :class:`~hintik.robot.network.model.NetworkModel` (weights, forward pass),
    :class:`~hintik.robot.network.update.OnlineNetwork` (one online iteration) and this class
    (the training loop of a control step, :meth:`solve`).
    """

    # ------------------------------------------------------------------ solve
    @torch.no_grad()
    def solve(
        self, dp: Tensor, dtheta_h: Tensor, J: Tensor, *, active: Tensor | None = None
    ) -> NetworkStep:
        """Train online until each episode stops, and return the joint step (section 4.2).

        Each iteration evaluates the network (eqs. 22-24), tests each episode, and
        updates those still running (eq. 33 with eqs. 38-40). An episode stops when

        - ``"paper"``: ``|dp - J Z3| <= tol``;
        - ``"hint"``: ``|dp - J Z3| <= tol + |dp - J dtheta*|`` (the second term is the
          damped target's own residual, 0 away from singularities) and
          ``|P (dtheta_h - Z3)| <= null_tol`` (null-space hint error, ``P = I - J^+ J``);

        or diverges, or after ``max_iters`` updates. Weights persist to the next call.

        Args:
            dp: (B, m) [m] ``p_d - p``.
            dtheta_h: (B, n) [rad] ``theta_h - theta``.
            J: (B, m, n) [m/rad] positional Jacobian at ``theta``.
            active: (B,) bool; inactive episodes are not trained and get ``dtheta = 0``.

        Returns:
            :class:`NetworkStep`; ``dtheta`` has the dtype and device of ``dp``.
        """
        prob = self._problem(dp, dtheta_h, J)
        running = self._active(active) & ~prob.bad
        started = running.clone()
        saved = (
            tuple(t.clone() for t in (self.U, self.V, self.W, self.dU, self.dV, self.dW))
            if self.config.restore_diverged
            else None
        )
        iters = torch.zeros(self.batch, dtype=torch.int64, device=self.U.device)
        converged = torch.zeros_like(running)
        diverged = prob.bad.clone()
        Z3 = torch.zeros(self.batch, self.n, dtype=self.U.dtype, device=self.U.device)
        state = [Z3, iters, converged, diverged, running]
        self._train(prob, state)
        # Diverged episodes get their weights back; their step is zero.
        self._restore(saved, state[3] & started)
        return self._result(prob, state, started, dp)

    def _train(self, prob: _Problem, state: list[Tensor]) -> None:
        """Every online iteration of one call (:meth:`_iterate`), ``state`` updated in place.

        After the first test (where most episodes stop), when few episodes are left
        running in a large batch, the iterations run on those rows only.
        """
        max_iters = int(self.config.resolved("max_iters"))  # type: ignore[call-overload]
        if self._iterate(prob, state, 0, 1):  # the first test: most episodes stop here
            return
        running = state[4]
        if self.batch >= 32 and 2 * int(running.sum()) <= self.batch:
            # few episodes still learn: iterate on those rows only, then put them back
            idx = torch.nonzero(running).squeeze(1)
            full = self._compact(idx)
            sub = [t[idx] for t in state]
            try:
                self._iterate(_Problem(*(f[idx] for f in prob)), sub, 1, max_iters + 1)
            finally:
                self._expand(idx, full)
            for t, u in zip(state, sub, strict=True):
                t[idx] = u
        else:
            self._iterate(prob, state, 1, max_iters + 1)

    def _iterate(self, prob: _Problem, state: list[Tensor], k0: int, k1: int) -> bool:
        """Online iterations ``k0 <= k < k1`` (each: test, then update the running rows).

        ``state`` is ``[Z3, iters, converged, diverged, running]``, updated in place
        (``Z3`` by replacement). Returns True when no episode is left running (or the cap
        ``max_iters`` is hit).
        """
        cfg = self.config
        c = self._unit
        max_iters = int(cfg.resolved("max_iters"))  # type: ignore[call-overload]
        _, iters, converged, diverged, running = state
        m = self.m
        # one row: once it is found running, every row is (no second test in _take_step)
        every = True if running.shape[0] == 1 else None
        for k in range(k0, k1):
            L = self.layers(prob.X)
            state[0] = torch.where(running[:, None], L.Z3, state[0])
            res = prob.b - _bvec(prob.A, L.Z3)  # [dp - J Z3; P (dtheta_h - Z3)]
            e = _norm(res[:, :m])
            if self.variant == "paper":
                ok = paper_stopped(e, cfg.tol)
            else:
                ok = (e <= prob.e_lim) & (_norm(res[:, m:]) <= cfg.null_tol / c)
            # finite and not too large (a NaN fails every comparison)
            good = _norm(L.Z3) <= cfg.max_step / c
            diverged |= running & ~good
            converged |= running & ok & good
            running &= good & ~ok
            if k == max_iters or not bool(running.any()):
                return True
            self._take_step(self._directions(prob, L), running, every)
            iters += running
        return False

    def _restore(self, saved: tuple[Tensor, ...] | None, restore: Tensor) -> None:
        """Give the episodes ``restore`` ``(B,)`` back the weights ``saved`` (if kept)."""
        if saved is not None and bool(restore.any()):
            for t, s in zip(
                (self.U, self.V, self.W, self.dU, self.dV, self.dW), saved, strict=True
            ):
                t.copy_(torch.where(restore.view(-1, 1, 1), s, t))

    def _result(self, prob: _Problem, state: list[Tensor], started: Tensor, like: Tensor
                ) -> NetworkStep:
        """The :class:`NetworkStep` of one call (``state`` as :meth:`_iterate` left it), in
        SI units, with the dtype and device of ``like``."""
        Z3, iters, converged, diverged, _ = state
        out_dtype, out_device = like.dtype, like.device
        c = self._unit
        step = torch.where((started & ~diverged)[:, None], Z3, 0.0)  # [unit]
        dtheta = step * c if c != 1.0 else step
        # Reported metrics in SI units.
        res = prob.b - _bvec(prob.A, step)
        error = torch.where(prob.bad, math.inf, _norm(res[:, : self.m]))
        null_error = torch.where(prob.bad, math.inf, _norm(res[:, self.m :]) * c)
        if out_dtype == Z3.dtype and out_device == Z3.device:  # the usual case: no copies
            return NetworkStep(dtheta, iters, error, null_error, converged, diverged, prob.P)
        return NetworkStep(
            dtheta=dtheta.to(dtype=out_dtype, device=out_device),
            iters=iters.to(out_device),
            error=error.to(dtype=out_dtype, device=out_device),
            null_error=null_error.to(dtype=out_dtype, device=out_device),
            converged=converged.to(out_device),
            diverged=diverged.to(out_device),
            null_projector=prob.P.to(dtype=out_dtype, device=out_device),
        )
