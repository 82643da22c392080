"""The hint-input network as a controller (section 4.2, eqs. 22-40).

``hint-nn`` (the default) trains the network online to follow eq. (7) with
y = k (theta_h - theta) (or the hint's own error, ``StepInput.dtheta_h``): the Cartesian
error through the pseudoinverse plus the null-space hint error (``docs/network.md``);
its null-space motion is then scaled
to the loop's joint-step limit. ``hint-nn-paper`` is the network exactly as
written: delta_3 = J^T e, eta = 0.1, alpha = 0.9, the full hint error as input,
degrees inside.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch

from hintik.errors import ConfigError
from hintik.robot.controllers.base import (
    Controller,
    StepInput,
    StepOutput,
    limit_redundancy,
    register,
)
from hintik.robot.linalg import damped_pinv_svd
from hintik.robot.network import HintNetwork, NetworkConfig, Variant

__all__ = ["HintNN", "HintNNPaper"]


@register
class HintNN(Controller):
    """The hint-input network trained online to follow the hint in the null space.

    Args:
        gain: k, the fraction of the hint error the network is asked to remove per
            control step (the hint moves with the path; k < 1 filters it).
        **network: fields of :class:`hintik.robot.network.NetworkConfig` (hidden, eta, alpha,
            tol, null_tol, max_iters, ...).
    """

    name = "hint-nn"
    uses_hint = True
    guarded = True
    variant: ClassVar[Variant] = "hint"

    def __init__(self, gain: float = 0.2, **network: Any) -> None:
        self.gain = float(gain)
        if not 0 < self.gain <= 1:
            raise ConfigError(f"controller {self.name!r}: gain must be in (0, 1], got {gain}")
        self.network_options = network
        # the loop ends a diverged episode: no need to copy every weight each step to
        # give it back its old weights
        network.setdefault("restore_diverged", False)
        self.config = NetworkConfig(variant=self.variant, **network)

    def reset(
        self, *, batch: int, n: int, m: int, theta0: torch.Tensor, seed: int, walls: Any = None
    ) -> None:
        super().reset(batch=batch, n=n, m=m, theta0=theta0, seed=seed, walls=walls)
        self.net = HintNetwork(
            batch, m, n, self.config, seed=seed, dtype=theta0.dtype, device=theta0.device
        )

    def keep(self, index: torch.Tensor) -> None:
        super().keep(index)
        self.net.keep(index)

    def _hint_input(self, dtheta_h: torch.Tensor) -> torch.Tensor:
        return self.gain * dtheta_h

    def step(self, inp: StepInput) -> StepOutput:
        assert inp.dtheta_h is not None
        out = self.net.solve(
            inp.dp, self._hint_input(inp.dtheta_h), inp.jacobian, active=inp.active
        )
        dth = out.dtheta
        # split into the task part and the null-space part; scale the latter to the limit
        P = out.null_projector
        if P is None:
            cfg = self.config
            _, P = damped_pinv_svd(inp.jacobian, cfg.damping, cfg.singular_threshold)
        null = (P @ dth[..., None])[..., 0]
        dth = limit_redundancy(dth - null, null, inp.max_step)
        return self._out(dth, out.iters, out.diverged)


@register
class HintNNPaper(HintNN):
    """The network as written in the paper (eqs. 30-40, section 5's eta and alpha).

    Planar arms only, as in the paper: a spatial arm is refused (use ``hint-nn``)."""

    name = "hint-nn-paper"
    variant: ClassVar[Variant] = "paper"
    arms = "planar"
    arms_note = ("the paper's method as written: its hints are the fuzzy Tables 1-3, "
                 "angles in the plane")
    instead = "hint-nn"

    def __init__(self, **network: Any) -> None:
        super().__init__(gain=1.0, **network)

    def step(self, inp: StepInput) -> StepOutput:
        assert inp.dtheta_h is not None
        out = self.net.solve(inp.dp, inp.dtheta_h, inp.jacobian, active=inp.active)
        return self._out(out.dtheta, out.iters, out.diverged)
