"""The hint-input network as a model: B independent networks' weights, their state, and
the forward pass (eqs. 22-29). Its online update is :mod:`hintik.robot.network.update`, its
training loop per control step :mod:`hintik.robot.network.solve`."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple, TypeVar

import torch
from torch import Tensor, nn

from hintik.errors import ConfigError
from hintik.robot.network._batched import _bvecT
from hintik.robot.network.config import _RAD_PER_DEG, NetworkConfig

__all__ = ["Layers", "NetworkModel"]

_M = TypeVar("_M", bound="NetworkModel")


class Layers(NamedTuple):
    """Outputs of the forward pass, eqs. (22)-(24), (28)-(29), in network units.

    Attributes:
        Z1: (B, 1+l1) first hidden layer with the leading 1 (eq. 28).
        Z2: (B, 1+l2) second hidden layer with the leading 1 (eq. 29).
        Z3: (B, n) linear output, the joint step [angle_unit].
    """

    Z1: Tensor
    Z2: Tensor
    Z3: Tensor


class NetworkModel(nn.Module):
    """The weights of B two-hidden-layer networks and their forward pass (section 4.2).

    The base of :class:`~hintik.robot.network.HintNetwork`, which documents the arguments. The
    weights (buffers ``U, V, W``, eqs. 25-27), the previous steps ``dU, dV, dW`` of
    eq. (33) and the per-episode ``eta, alpha`` (B,) move with ``.to()``.
    """

    U: Tensor
    V: Tensor
    W: Tensor
    dU: Tensor
    dV: Tensor
    dW: Tensor
    eta: Tensor
    alpha: Tensor

    def __init__(
        self,
        batch: int,
        m: int,
        n: int,
        config: NetworkConfig | None = None,
        *,
        seed: int | Sequence[int] = 0,
        generator: torch.Generator | None = None,
        dtype: torch.dtype = torch.float64,
        device: torch.device | str | None = None,
    ) -> None:
        super().__init__()
        config = NetworkConfig() if config is None else config
        for name, v, lo in (("batch", batch, 1), ("m", m, 1), ("n", n, 1)):
            if not isinstance(v, int) or v < lo:
                raise ConfigError(f"HintNetwork: {name} must be an int >= {lo}, got {v!r}")
        if m > n:
            raise ConfigError(f"HintNetwork: expected a redundant arm, m <= n; got m={m}, n={n}")
        self.config = config
        self.batch, self.m, self.n = batch, m, n
        l1, l2 = config.hidden
        s = config.init_scale
        shapes = ((1 + m + n, l1), (1 + l1, l2), (1 + l2, n))
        if generator is None and not isinstance(seed, int):
            seeds = [int(x) for x in seed]
            if len(seeds) != batch:
                raise ConfigError(f"HintNetwork: got {len(seeds)} seeds for a batch of {batch}")
            # one generator per episode (a loop at construction only, not in the rollout)
            per = [self._draw(torch.Generator().manual_seed(k), 1, shapes, s) for k in seeds]
            U, V, W = (torch.cat([p[i] for p in per]) for i in range(3))
        else:
            if generator is None:
                generator = torch.Generator().manual_seed(int(seed))  # type: ignore[arg-type]
            U, V, W = self._draw(generator, batch, shapes, s)
        self._set_state(*(w.to(dtype=dtype, device=device) for w in (U, V, W)))

    @staticmethod
    def _draw(
        generator: torch.Generator, batch: int, shapes: tuple[tuple[int, int], ...], s: float
    ) -> tuple[Tensor, Tensor, Tensor]:
        # Drawn on CPU in float64 so the weights do not depend on dtype or device.
        out = [
            torch.rand(batch, *sh, generator=generator, dtype=torch.float64) * (2 * s) - s
            for sh in shapes
        ]
        return out[0], out[1], out[2]

    # ------------------------------------------------------------------ state
    def _set_state(self, U: Tensor, V: Tensor, W: Tensor) -> None:
        cfg = self.config
        B = U.shape[0]
        self.register_buffer("U", U, persistent=True)
        self.register_buffer("V", V, persistent=True)
        self.register_buffer("W", W, persistent=True)
        self.register_buffer("dU", torch.zeros_like(U), persistent=True)
        self.register_buffer("dV", torch.zeros_like(V), persistent=True)
        self.register_buffer("dW", torch.zeros_like(W), persistent=True)
        for name in ("eta", "alpha"):
            value = cfg.resolved(name)
            values = (value,) * B if isinstance(value, float) else tuple(value)  # type: ignore[arg-type]
            if len(values) != B:
                raise ConfigError(
                    f"NetworkConfig.{name}: {len(values)} per-episode values for a batch of {B}"
                )
            self.register_buffer(
                name, torch.tensor(values, dtype=U.dtype, device=U.device), persistent=True
            )
        self._note_rates()
        # a loaded state dict may bring other eta, alpha
        self.register_load_state_dict_post_hook(lambda module, _keys: module._note_rates())

    def _note_rates(self) -> None:
        """Note, once, what the update needs to know of ``eta, alpha`` on the host: whether
        any episode has momentum, and whether every ``eta`` is 1 (a product ``1 * x`` is
        ``x`` exactly, so it is skipped). Read from the buffers (one sync, here only)."""
        self._momentum = bool((self.alpha != 0).any())
        self._unit_eta = bool((self.eta == 1.0).all())

    @classmethod
    def from_weights(
        cls: type[_M], U: Tensor, V: Tensor, W: Tensor, config: NetworkConfig | None = None
    ) -> _M:
        """A network with the given weights (cloned); B, m, n, hidden are read from shapes.

        Args:
            U: (B, 1+m+n, l1), V: (B, 1+l1, l2), W: (B, 1+l2, n), eqs. (25)-(27).
            config: settings; its ``hidden`` is replaced by ``(l1, l2)``.
        """
        if U.dim() != 3 or V.dim() != 3 or W.dim() != 3:
            raise ValueError("from_weights: U, V, W must be 3-D (B, rows, cols)")
        B, l1, l2, n = U.shape[0], U.shape[2], V.shape[2], W.shape[2]
        m = U.shape[1] - 1 - n
        if V.shape != (B, 1 + l1, l2) or W.shape != (B, 1 + l2, n) or m < 1:
            raise ValueError(
                f"from_weights: inconsistent shapes U {tuple(U.shape)}, "
                f"V {tuple(V.shape)}, W {tuple(W.shape)}"
            )
        config = NetworkConfig() if config is None else config
        config = dataclasses.replace(config, hidden=(l1, l2))
        net = cls.__new__(cls)
        nn.Module.__init__(net)
        net.config = config
        net.batch, net.m, net.n = B, m, n
        net._set_state(U.clone(), V.clone(), W.clone())
        return net

    def select(self: _M, index: Tensor | Sequence[int] | int) -> _M:
        """A new network holding the selected episodes (weights, momentum, eta, alpha cloned).

        Args:
            index: a (B,) bool mask, integer indices, or one int.
        """
        if isinstance(index, int):
            index = [index]
        idx = torch.as_tensor(index, device=self.U.device)
        if idx.dtype == torch.bool:
            if idx.shape != (self.batch,):
                raise ValueError(
                    f"select: a mask must have shape ({self.batch},), got {tuple(idx.shape)}"
                )
            idx = idx.nonzero().flatten()
        idx = idx.long()
        if idx.numel() == 0:
            raise ValueError("select: no episode selected")
        cfg = dataclasses.replace(
            self.config,
            eta=tuple(self.eta[idx].tolist()),
            alpha=tuple(self.alpha[idx].tolist()),
        )
        net = type(self).from_weights(self.U[idx], self.V[idx], self.W[idx], cfg)
        net.dU.copy_(self.dU[idx])
        net.dV.copy_(self.dV[idx])
        net.dW.copy_(self.dW[idx])
        return net

    def keep(self, index: Tensor) -> None:
        """Keep only the episodes ``index`` ((B',) long), in place: B becomes B'."""
        idx = index.to(self.U.device)
        for k in self._STATE:
            setattr(self, k, getattr(self, k)[idx])
        self.batch = int(idx.numel())
        self._note_rates()

    _STATE = ("U", "V", "W", "dU", "dV", "dW", "eta", "alpha")

    def _compact(self, idx: Tensor) -> tuple[Tensor, ...]:
        """Make the rows ``idx`` the whole network for a while; returns the full buffers."""
        full = tuple(getattr(self, k) for k in self._STATE)
        for k, t in zip(self._STATE, full, strict=True):
            setattr(self, k, t[idx])
        self._note_rates()
        return full

    def _expand(self, idx: Tensor, full: tuple[Tensor, ...]) -> None:
        """Write the compacted rows back into the full buffers (undoes :meth:`_compact`)."""
        for k, t in zip(self._STATE, full, strict=True):
            t[idx] = getattr(self, k)
            setattr(self, k, t)
        self._note_rates()

    @property
    def variant(self) -> str:
        """The update's variant, ``config.variant`` (``"hint"`` or ``"paper"``)."""
        return self.config.variant

    @property
    def _unit(self) -> float:
        """Radians per network angle unit."""
        return _RAD_PER_DEG if self.config.resolved("angle_unit") == "deg" else 1.0

    # ---------------------------------------------------------------- forward
    def make_input(self, dp: Tensor, dtheta_h: Tensor) -> Tensor:
        """Network input ``X = [1, dp, dtheta_h]`` of eq. (22).

        Args:
            dp: (B, m) [m] desired end-effector displacement ``p_d - p``.
            dtheta_h: (B, n) [rad] the hint error: hint minus current joints
                ``theta_h - theta``, or the hint's own (``StepInput.dtheta_h``).

        Returns:
            (B, 1+m+n), angles in the network's ``angle_unit``, network dtype and device.
        """
        dp = dp.to(dtype=self.U.dtype, device=self.U.device)
        dth = dtheta_h.to(dtype=self.U.dtype, device=self.U.device) / self._unit
        one = torch.ones_like(dp[:, :1])
        return torch.cat([one, dp, dth], dim=1)

    def layers(self, X: Tensor) -> Layers:
        """Forward pass, eqs. (22)-(24) with a linear output, (28)-(29).

        Args:
            X: (B, 1+m+n) input of eq. (22) (see :meth:`make_input`); its first column is
                the 1 of eq. (22), reused as the hidden layers' bias input.
        """
        one = X[:, :1]  # the input's leading 1
        Z1 = torch.cat([one, torch.tanh(_bvecT(X, self.U))], dim=1)  # eqs. (22), (28)
        Z2 = torch.cat([one, torch.tanh(_bvecT(Z1, self.V))], dim=1)  # eqs. (23), (29)
        Z3 = _bvecT(Z2, self.W)  # eq. (24), linear output
        return Layers(Z1, Z2, Z3)

    def forward(self, X: Tensor) -> Tensor:
        """Output ``Z3 = W^T Z2`` (eq. 24, linear): X (B, 1+m+n) -> (B, n) [angle_unit]."""
        return self.layers(X).Z3
