"""Settings of the hint-input network (:class:`NetworkConfig`, section 4.2; section 5
for the paper's values) and the defaults that differ by variant."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from torch import Tensor

from hintik.errors import ConfigError
from hintik.robot.network.paper import PAPER_DEFAULTS

__all__ = ["Variant", "AngleUnit", "NetworkConfig"]

Variant = Literal["hint", "paper"]
AngleUnit = Literal["rad", "deg"]

_VARIANTS: tuple[str, ...] = ("hint", "paper")
_UNITS: tuple[str, ...] = ("rad", "deg")
# Defaults that differ by variant; a None in NetworkConfig picks these.
_DEFAULTS: dict[str, dict[str, float | int | str]] = {
    "paper": PAPER_DEFAULTS,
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
