"""Closed-form Jacobian controllers: eq. (8), damped least squares, eq. (7)."""

from __future__ import annotations

import math

import torch

from hintik.robot.controllers.base import (
    Controller,
    StepInput,
    StepOutput,
    limit_redundancy,
    register,
)
from hintik.robot.linalg import damped_pinv

__all__ = ["Pinv", "DLS", "Nullspace", "HintPinv"]


def _nullspace_step(
    J: torch.Tensor, dp: torch.Tensor, y: torch.Tensor, damping: float, max_step: float = math.inf
) -> torch.Tensor:
    """Eq. (7): J^+ dp + (I - J^+ J) y, batched; the null-space part scaled to ``max_step``."""
    Jp = damped_pinv(J, damping)
    task = (Jp @ dp[..., None])[..., 0]
    ny = y - (Jp @ (J @ y[..., None]))[..., 0]
    return limit_redundancy(task, ny, max_step)


@register
class Pinv(Controller):
    """Eq. (8): dtheta = J^+ dp, the minimum-norm solution; no redundancy resolution."""

    name = "pinv"

    def step(self, inp: StepInput) -> StepOutput:
        return self._out((damped_pinv(inp.jacobian) @ inp.dp[..., None])[..., 0])


@register
class DLS(Controller):
    """Damped least squares: dtheta = J^T (J J^T + lambda^2 I)^-1 dp.

    Args:
        damping: lambda [m].
    """

    name = "dls"

    def __init__(self, damping: float = 0.05) -> None:
        self.damping = float(damping)

    def step(self, inp: StepInput) -> StepOutput:
        return self._out((damped_pinv(inp.jacobian, self.damping) @ inp.dp[..., None])[..., 0])


@register
class Nullspace(Controller):
    """The classical method of section 6: eq. (7) with y = -k grad g, g of eq. (43).

    g(theta) = (theta - theta_r)^T H (theta - theta_r) with a fixed posture theta_r
    (by default the start pose) and H = I.

    Args:
        gain: k, the fraction of the gradient step taken per control step.
        theta_r: ``(n,)`` [rad] the desired posture; default: the start pose.
    """

    name = "nullspace"
    per_episode = ("theta0", "theta_r")

    def __init__(self, gain: float = 0.1, theta_r: list[float] | None = None) -> None:
        self.gain = float(gain)
        self.theta_r_opt = theta_r

    def reset(self, **kw) -> None:  # type: ignore[override]
        super().reset(**kw)
        if self.theta_r_opt is not None:
            t = torch.as_tensor(
                self.theta_r_opt, dtype=self.theta0.dtype, device=self.theta0.device
            )
            self.theta_r = t.expand_as(self.theta0).clone()
        else:
            self.theta_r = self.theta0.clone()

    def step(self, inp: StepInput) -> StepOutput:
        y = -self.gain * (inp.theta - self.theta_r)  # -k/2 grad g with H = I
        return self._out(_nullspace_step(inp.jacobian, inp.dp, y, 0.0, inp.max_step))


@register
class HintPinv(Controller):
    """Eq. (7) with y from the hint: the closed-form counterpart of the hint network.

    dtheta = J^+ dp + (I - J^+ J) k y, y the hint error (theta_h - theta as the paper writes
    it; the ``path`` hint's, by default, in its links' angles: ``StepInput.dtheta_h``).

    Args:
        gain: k, the fraction of the hint error corrected per control step.
        damping: lambda of the pseudoinverse [m].
    """

    name = "hint-pinv"
    uses_hint = True
    guarded = True

    def __init__(self, gain: float = 0.2, damping: float = 0.0) -> None:
        self.gain = float(gain)
        self.damping = float(damping)

    def step(self, inp: StepInput) -> StepOutput:
        assert inp.dtheta_h is not None
        return self._out(
            _nullspace_step(
                inp.jacobian, inp.dp, self.gain * inp.dtheta_h, self.damping, inp.max_step
            )
        )
