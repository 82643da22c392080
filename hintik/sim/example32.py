"""The paper's illustrative example, section 3.2: guiding a network with a hint input.

``z = x^2 + y^2`` (eq. 9) has a circle of solutions ``(x, y)`` for each ``z``. A network
with input ``i = [z, x_h, y_h]`` (the hint ``(x_h, y_h)`` as a second input vector) and
output ``o = [x, y]``, two hidden layers of 45 tanh units, trained with resilient
back-propagation (Rprop, [19]), should answer a point of the circle near the hint. The
paper reports, for ``z = 31.25``:

- Case 1, hint ``(5, 2)``: ``o = (5.2031, 2.0727)``;
- Case 2, hint ``(-5, -2)``: ``o = (-5.1696, -2.1231)``.

The paper does not say how the training pairs and hints were made. Here the solutions
``(x, y)`` are drawn uniformly from the square ``[-extent, extent]^2``, ``z`` is eq. (9),
and the hint is the solution plus Gaussian noise of standard deviation ``hint_noise``
(``hints="noisy"``; ``hint_noise=0`` is the exact solution) or an independent uniform
draw (``hints="random"``). With noisy hints the regression target ``E[(x, y) | z, hint]``
is a point of the circle near the hint, which is the paper's behaviour; exact hints
teach the identity (the output is the hint, off the circle) and random hints teach the
hint to be ignored. See ``docs/network.md`` for the measured table and the default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor, nn

from hintik.errors import ConfigError

__all__ = ["Example32Result", "run_example32", "PAPER_CASES", "PAPER_OUTPUTS"]

#: Test inputs ``i = [z, x_h, y_h]`` of section 3.2.
PAPER_CASES: tuple[tuple[float, float, float], tuple[float, float, float]] = (
    (31.25, 5.0, 2.0),
    (31.25, -5.0, -2.0),
)
#: The paper's outputs ``o = [x, y]`` for :data:`PAPER_CASES`.
PAPER_OUTPUTS: tuple[tuple[float, float], tuple[float, float]] = (
    (5.2031, 2.0727),
    (-5.1696, -2.1231),
)


@dataclass(frozen=True)
class Example32Result:
    """Outputs of the trained network on the paper's two cases (section 3.2).

    Attributes:
        case1: ``(x, y)`` for ``i = [31.25, 5, 2]`` (paper: (5.2031, 2.0727)).
        case2: ``(x, y)`` for ``i = [31.25, -5, -2]`` (paper: (-5.1696, -2.1231)).
        case1_z: ``x^2 + y^2`` of ``case1`` (eq. 9; the input asked for 31.25).
        case2_z: ``x^2 + y^2`` of ``case2``.
        train_loss: final mean squared error on the training set, in the original
            units of ``(x, y)``.
        hints: how the training hints were made (``"noisy"`` or ``"random"``).
        hint_noise: standard deviation of the training-hint noise (0: exact hints).
        n_samples: number of training samples.
        epochs: number of full-batch Rprop epochs.
        seed: seed of the data and of the initial weights.
    """

    case1: tuple[float, float]
    case2: tuple[float, float]
    case1_z: float
    case2_z: float
    train_loss: float
    hints: str
    hint_noise: float
    n_samples: int
    epochs: int
    seed: int


def _network(hidden: tuple[int, int], generator: torch.Generator) -> nn.Sequential:
    """``3 -> hidden[0] -> hidden[1] -> 2``, tanh hidden layers, linear output; the
    weights are drawn like ``nn.Linear``'s default (``U[-1/sqrt(fan_in), 1/sqrt(fan_in)]``)
    from ``generator``, so the result does not depend on the global RNG."""
    net = nn.Sequential(
        nn.Linear(3, hidden[0]),
        nn.Tanh(),
        nn.Linear(hidden[0], hidden[1]),
        nn.Tanh(),
        nn.Linear(hidden[1], 2),
    ).to(torch.float64)
    with torch.no_grad():
        for layer in net:
            if isinstance(layer, nn.Linear):
                bound = 1.0 / math.sqrt(layer.in_features)
                nn.init.uniform_(layer.weight, -bound, bound, generator=generator)
                nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
    return net


def training_set(
    *,
    n_samples: int,
    hint_noise: float,
    hints: Literal["noisy", "random"],
    extent: float,
    generator: torch.Generator,
) -> tuple[Tensor, Tensor]:
    """Training pairs of section 3.2.

    Returns:
        ``(i, o)``: inputs (N, 3) ``[z, x_h, y_h]`` and targets (N, 2) ``[x, y]``,
        float64, with ``(x, y) ~ U[-extent, extent]^2`` and ``z = x^2 + y^2`` (eq. 9).
    """
    xy = (torch.rand(n_samples, 2, generator=generator, dtype=torch.float64) * 2 - 1) * extent
    z = (xy**2).sum(1, keepdim=True)
    if hints == "noisy":
        noise = torch.randn(n_samples, 2, generator=generator, dtype=torch.float64)
        hint = xy + hint_noise * noise
    else:
        hint = (torch.rand(n_samples, 2, generator=generator, dtype=torch.float64) * 2 - 1) * extent
    return torch.cat([z, hint], dim=1), xy


def run_example32(
    *,
    seed: int = 0,
    hints: Literal["noisy", "random"] = "noisy",
    hint_noise: float = 0.5,
    n_samples: int = 2000,
    epochs: int = 1000,
    hidden: tuple[int, int] = (45, 45),
    extent: float = 8.0,
    lr: float = 0.01,
) -> Example32Result:
    """Train the section 3.2 network with Rprop and evaluate the paper's two cases.

    Inputs and outputs are standardised with the training set's mean and standard
    deviation (as the usual toolbox preprocessing does); the reported outputs are in
    the original units. Deterministic given ``seed`` (CPU, float64).

    Args:
        seed: seed of the training data and the initial weights.
        hints: ``"noisy"``: hint = solution + N(0, hint_noise^2) per coordinate;
            ``"random"``: hint drawn uniformly, independent of the solution.
        hint_noise: noise standard deviation for ``"noisy"`` hints; 0 gives exact hints.
        n_samples: training samples (full batch).
        epochs: Rprop epochs.
        hidden: units of the two tanh hidden layers (paper: 45 and 45).
        extent: solutions are drawn from ``[-extent, extent]^2``.
        lr: Rprop's initial step size.

    Returns:
        :class:`Example32Result`.
    """
    if hints not in ("noisy", "random"):
        raise ConfigError(f"run_example32: unknown hints {hints!r}; choose one of: noisy, random")
    if not (math.isfinite(hint_noise) and hint_noise >= 0):
        raise ConfigError(f"run_example32: hint_noise must be finite and >= 0, got {hint_noise}")
    for name, v in (("n_samples", n_samples), ("epochs", epochs)):
        if not (isinstance(v, int) and v >= 1):
            raise ConfigError(f"run_example32: {name} must be an int >= 1, got {v!r}")
    if not (math.isfinite(extent) and extent > 0 and lr > 0):
        raise ConfigError("run_example32: extent and lr must be finite and > 0")

    gen = torch.Generator().manual_seed(seed)
    i, o = training_set(
        n_samples=n_samples, hint_noise=hint_noise, hints=hints, extent=extent, generator=gen
    )
    i_mean, i_std = i.mean(0), i.std(0)
    o_mean, o_std = o.mean(0), o.std(0)
    i_n = (i - i_mean) / i_std
    o_n = (o - o_mean) / o_std

    net = _network(hidden, gen)
    opt = torch.optim.Rprop(net.parameters(), lr=lr)
    for _ in range(epochs):
        opt.zero_grad()
        loss = ((net(i_n) - o_n) ** 2).mean()
        loss.backward()
        opt.step()

    with torch.no_grad():
        train_loss = float((((net(i_n) - o_n) * o_std) ** 2).mean())
        cases = torch.tensor(PAPER_CASES, dtype=torch.float64)
        out = net((cases - i_mean) / i_std) * o_std + o_mean
    (x1, y1), (x2, y2) = out.tolist()
    return Example32Result(
        case1=(x1, y1),
        case2=(x2, y2),
        case1_z=x1 * x1 + y1 * y1,
        case2_z=x2 * x2 + y2 * y2,
        train_loss=train_loss,
        hints=hints,
        hint_noise=float(hint_noise),
        n_samples=n_samples,
        epochs=epochs,
        seed=seed,
    )
