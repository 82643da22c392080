"""The hint-input back-propagation network of section 4.2, batched per episode.

One :class:`HintNetwork` holds B independent networks, one per episode, as batched
weight tensors (eqs. 25-29, biases in the first row)::

    U: (B, 1+m+n, l1)    V: (B, 1+l1, l2)    W: (B, 1+l2, n)

The input is ``X = [1, dp, dtheta_h]`` (eq. 22), the hidden layers are tanh
(eqs. 22-23) and the output ``Z3 = W^T Z2`` is **linear**: eq. (24) prints sigma on
the output, but eq. (32) (the cost the update is derived from) assumes a linear
output, and a joint step is unbounded, so the output is linear here.

At every control step :meth:`HintNetwork.solve` trains the networks online,
warm-started from the weights left by the previous control step (the weights are
the controller's state), until each episode's stopping test holds or
``max_iters`` is reached. Episodes that have stopped are masked: they stay in the
batch and stop changing. Two variants (see ``docs/network.md``):

``"paper"``
    The paper as written: ``e = dp - J Z3`` (eq. 30), ``delta_3 = J^T e`` (eq. 35),
    eqs. (36)-(40) with momentum (eq. 33). Angles inside the network are in degrees
    by default (input ``dtheta_h``, output ``Z3``, ``J`` in m/deg), the only units in
    which ``eta = 0.1, alpha = 0.9`` converge. Its null-space motion is never trained.

``"hint"`` (default)
    Trains ``Z3`` toward ``dtheta* = J# dp + (I - J# J) dtheta_h`` (eq. 7 with
    ``y = dtheta_h``, ``J#`` a damped pseudoinverse) with a normalised
    (affine-projection, Gauss-Newton in output space) step: ``delta_3 = (K + mu I)^-1 r``,
    ``r = dtheta* - Z3``, ``K`` the network's tangent kernel, then ordinary
    back-propagation, eqs. (36)-(40). Converges in a few iterations per control step.

All user-facing angles are radians; Jacobians are m/rad; lengths are metres.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, NamedTuple

import torch
from torch import Tensor, nn

from hintik.errors import ConfigError
from hintik.robot.linalg import damped_pinv_svd

__all__ = [
    "Variant",
    "AngleUnit",
    "NetworkConfig",
    "NetworkStep",
    "Layers",
    "WeightStep",
    "HintNetwork",
]

Variant = Literal["hint", "paper"]
AngleUnit = Literal["rad", "deg"]

_VARIANTS: tuple[str, ...] = ("hint", "paper")
_UNITS: tuple[str, ...] = ("rad", "deg")
# Defaults that differ by variant; a None in NetworkConfig picks these.
_DEFAULTS: dict[str, dict[str, float | int | str]] = {
    "paper": {"eta": 0.1, "alpha": 0.9, "max_iters": 2000, "angle_unit": "deg"},
    "hint": {"eta": 1.0, "alpha": 0.0, "max_iters": 100, "angle_unit": "rad"},
}
_RAD_PER_DEG = math.pi / 180.0


def _per_episode(name: str, value: float | Sequence[float] | Tensor | None) -> object:
    """Validate eta/alpha: None, a finite float, or a sequence/(B,) tensor of finite floats."""
    if value is None:
        return None
    if isinstance(value, Tensor):
        if value.dim() != 1:
            raise ConfigError(
                f"NetworkConfig.{name}: a tensor must have shape (B,), got {tuple(value.shape)}"
            )
        value = tuple(float(v) for v in value.detach().cpu().tolist())
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        values: tuple[float, ...] = (float(value),)
        out: object = float(value)
    elif isinstance(value, Sequence) and not isinstance(value, str):
        values = tuple(float(v) for v in value)
        if not values:
            raise ConfigError(f"NetworkConfig.{name}: an empty sequence")
        out = values
    else:
        raise ConfigError(
            f"NetworkConfig.{name}: expected a float, a sequence of floats or a "
            f"(B,) tensor, got {type(value).__name__}"
        )
    if not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ConfigError(f"NetworkConfig.{name}: values must be finite and >= 0, got {value}")
    return out


@dataclass(frozen=True)
class NetworkConfig:
    """Settings of :class:`HintNetwork` (section 4.2; section 5 for the paper's values).

    Fields left ``None`` take the variant's default (listed per field).

    Attributes:
        hidden: ``(l1, l2)`` tanh units of the two hidden layers (section 5: 30 and 30).
        variant: ``"hint"`` (default, trains the null-space motion toward the hint) or
            ``"paper"`` (eqs. 30-40 as written, trains on the Cartesian error only).
        eta: learning rate of eq. (33); a float, or one value per episode (a length-B
            sequence or a (B,) tensor, stored as a tuple). Default 1.0 (hint: a full
            normalised step), 0.1 (paper, section 5).
        alpha: momentum factor of eq. (33); float or per episode like ``eta``.
            Default 0.0 (hint), 0.9 (paper, section 5).
        tol: Cartesian stopping tolerance on ``|dp - J dtheta|`` [m].
        null_tol: hint variant's stopping tolerance on the null-space hint error
            ``|P (dtheta_h - dtheta)|``, ``P = I - J^+ J`` [rad]. Unused by ``"paper"``.
        max_iters: cap on online iterations per control step. Default 100 (hint),
            2000 (paper).
        damping: largest damping ``lambda_max`` of the damped pseudoinverse [m/rad].
        singular_threshold: smallest singular value ``s_min`` of ``J`` below which the
            damping turns on: ``lambda^2 = lambda_max^2 (1 - (s_min/eps)^2)`` for
            ``s_min < eps``, else 0 (exact pseudoinverse) [m/rad]. ``inf`` gives a constant
            damping ``lambda_max``.
        mu: regulariser of the hint variant's normalised step ``(K + mu I)^-1`` [-].
        angle_unit: unit of the angles inside the network (input ``dtheta_h``, output
            ``Z3``; ``J`` is then m/unit). Default ``"rad"`` (hint), ``"deg"`` (paper: the
            only unit in which its ``eta, alpha`` converge). User-facing angles are always
            radians.
        init_scale: initial weights are drawn from ``U[-init_scale, init_scale]``
            (section 5: 1).
        max_step: an episode whose output ``|dtheta|`` exceeds this [rad], or is not
            finite, is flagged as diverged.
        restore_diverged: give a diverged episode back the weights it had at the start of
            the call (costs a copy of every weight per call; a closed loop that ends a
            diverged episode can turn it off).
    """

    hidden: tuple[int, int] = (30, 30)
    variant: Variant = "hint"
    # A sequence or (B,) tensor is stored as a tuple of floats (hashable, comparable).
    eta: float | Sequence[float] | Tensor | None = None
    alpha: float | Sequence[float] | Tensor | None = None
    tol: float = 1e-4
    null_tol: float = 1e-4
    max_iters: int | None = None
    damping: float = 0.05
    singular_threshold: float = 0.1
    mu: float = 1.0
    angle_unit: AngleUnit | None = None
    init_scale: float = 1.0
    max_step: float = 100.0
    restore_diverged: bool = True

    def __post_init__(self) -> None:
        if self.variant not in _VARIANTS:
            raise ConfigError(
                f"NetworkConfig.variant: unknown {self.variant!r}; choose one of: "
                f"{', '.join(_VARIANTS)}"
            )
        if self.angle_unit is not None and self.angle_unit not in _UNITS:
            raise ConfigError(
                f"NetworkConfig.angle_unit: unknown {self.angle_unit!r}; choose "
                f"one of: {', '.join(_UNITS)}"
            )
        hidden = tuple(self.hidden)
        if len(hidden) != 2 or not all(isinstance(h, int) and h >= 1 for h in hidden):
            raise ConfigError(
                f"NetworkConfig.hidden: expected two positive ints, got {self.hidden!r}"
            )
        object.__setattr__(self, "hidden", hidden)
        object.__setattr__(self, "eta", _per_episode("eta", self.eta))
        object.__setattr__(self, "alpha", _per_episode("alpha", self.alpha))
        for name in ("tol", "null_tol", "init_scale", "max_step", "mu"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"NetworkConfig.{name}: expected a finite float > 0, got {v!r}")
        if not (math.isfinite(self.damping) and self.damping >= 0):
            raise ConfigError(
                f"NetworkConfig.damping: expected a finite float >= 0, got {self.damping!r}"
            )
        if not self.singular_threshold > 0:
            raise ConfigError(
                f"NetworkConfig.singular_threshold: expected > 0 (inf allowed), "
                f"got {self.singular_threshold!r}"
            )
        if self.max_iters is not None and not (
            isinstance(self.max_iters, int) and self.max_iters >= 0
        ):
            raise ConfigError(
                f"NetworkConfig.max_iters: expected an int >= 0, got {self.max_iters!r}"
            )

    def resolved(self, name: str) -> object:
        """The value of field ``name`` with ``None`` replaced by the variant's default."""
        value = getattr(self, name)
        if value is None:
            return _DEFAULTS[self.variant][name]
        return value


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


# Batched products use torch.bmm: with one intra-op thread per process (what the loop and
# the benchmarks use) it is as fast as a broadcast multiply-and-sum at B = 1 and 3-4x faster
# at B >= 1024. (With several threads on a busy 2-core machine, bmm of these tiny matrices
# can stall on thread start-up; the loop and the benchmarks run single-threaded.)
def _norm(x: Tensor) -> Tensor:
    """Row norms of (B, k) (``Tensor.norm`` goes through a slower Python wrapper)."""
    return torch.linalg.vector_norm(x, dim=1)


def _bvec(A: Tensor, x: Tensor) -> Tensor:
    """Batched matrix-vector product ``A x``: A (B, p, q), x (B, q) -> (B, p)."""
    return torch.bmm(A, x[:, :, None])[:, :, 0]


def _bvecT(x: Tensor, A: Tensor) -> Tensor:
    """Batched row-vector-matrix product ``x^T A``: x (B, p), A (B, p, q) -> (B, q)."""
    return torch.bmm(x[:, None, :], A)[:, 0, :]


class HintNetwork(nn.Module):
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
        cls, U: Tensor, V: Tensor, W: Tensor, config: NetworkConfig | None = None
    ) -> HintNetwork:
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

    def select(self, index: Tensor | Sequence[int] | int) -> HintNetwork:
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
        net = HintNetwork.from_weights(self.U[idx], self.V[idx], self.W[idx], cfg)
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

    def reset_momentum(self, mask: Tensor | None = None) -> None:
        """Zero the previous steps ``dU, dV, dW`` of eq. (33) (all episodes, or a (B,) mask)."""
        for buf in (self.dU, self.dV, self.dW):
            if mask is None:
                buf.zero_()
            else:
                buf[mask.to(buf.device)] = 0.0

    @property
    def variant(self) -> str:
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
            d3 = _bvec(prob.J.mT, prob.dp - _bvec(prob.J, L.Z3))  # eqs. (30), (35)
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

    def grads_autograd(self, dp: Tensor, dtheta_h: Tensor, J: Tensor) -> WeightStep:
        """The same directions as :meth:`directions`, computed by ``torch.autograd``.

        An independent path for tests: the forward pass is written again with
        ``torch.matmul``; the paper loss is ``1/2 Tr(e e^T)`` (eq. 31); the hint loss is
        built from ``r = J# e + (I - J# J)(dtheta_h - Z3)`` with
        ``J# = J^T (J J^T + lambda^2 I)^-1`` (no SVD), and its kernel ``K`` from
        autograd Jacobians of ``Z3``.
        """
        c = self._unit
        dt, dev = self.U.dtype, self.U.device
        dp = dp.to(dtype=dt, device=dev)
        dth = dtheta_h.to(dtype=dt, device=dev) / c
        Jn = J.to(dtype=dt, device=dev) * c
        U, V, W = (w.detach().clone().requires_grad_(True) for w in (self.U, self.V, self.W))
        X = torch.cat([torch.ones_like(dp[:, :1]), dp, dth], dim=1)[:, None, :]
        ones = torch.ones_like(X[:, :, :1])
        Z1 = torch.cat([ones, torch.tanh(X @ U)], dim=2)
        Z2 = torch.cat([ones, torch.tanh(Z1 @ V)], dim=2)
        Z3 = (Z2 @ W)[:, 0, :]  # (B, n)
        e = dp - (Jn @ Z3[:, :, None])[:, :, 0]
        if self.variant == "paper":
            E = 0.5 * torch.einsum("bi,bi->", e, e)
        else:
            s_min = torch.linalg.svdvals(J.to(dtype=dt, device=dev))[:, -1]
            ratio = (s_min / self.config.singular_threshold).clamp(max=1.0)
            lam2 = (self.config.damping**2) * (1.0 - ratio**2) * c * c
            eye_m = torch.eye(self.m, dtype=dt, device=dev)
            eye_n = torch.eye(self.n, dtype=dt, device=dev)
            Jp = Jn.mT @ torch.linalg.inv(Jn @ Jn.mT + lam2[:, None, None] * eye_m)
            r = (Jp @ e[:, :, None])[:, :, 0] + ((eye_n - Jp @ Jn) @ (dth - Z3)[:, :, None])[
                :, :, 0
            ]
            rows = []
            for a in range(self.n):  # per-episode Jacobian rows (episodes are independent)
                g = torch.autograd.grad(Z3[:, a].sum(), (U, V, W), retain_graph=True)
                rows.append(torch.cat([t.flatten(1) for t in g], dim=1))
            G = torch.stack(rows, dim=1)  # (B, n, P)
            A = torch.linalg.inv(G @ G.mT + self.config.mu * eye_n).detach()
            E = 0.5 * torch.einsum("ba,bac,bc->", r, A, r)
        gU, gV, gW = torch.autograd.grad(E, (U, V, W))
        return WeightStep(-gU, -gV, -gW)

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
                ok = e <= cfg.tol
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

    def _active(self, active: Tensor | None) -> Tensor:
        if active is None:
            return torch.ones(self.batch, dtype=torch.bool, device=self.U.device)
        if active.shape != (self.batch,) or active.dtype != torch.bool:
            raise ValueError(
                f"active: expected a ({self.batch},) bool tensor, got "
                f"{tuple(active.shape)} {active.dtype}"
            )
        return active if active.device == self.U.device else active.to(self.U.device)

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
