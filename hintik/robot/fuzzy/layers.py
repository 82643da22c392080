"""Differentiable Sugeno fuzzy building blocks (paper section 4.1, eqs. 10-14).

Every block works on a leading batch dimension ``B`` (and any further feature
dimensions ``...``); no block loops over the batch in Python.

Numerics
--------
Inference runs in the *log domain*: a Gaussian membership (eq. 10/12) is held as
its logarithm ``-((q - c) / sigma)**2``, the product T-norm (eq. 13) becomes a
sum, and the weighted average (eqs. 11, 14) becomes ``softmax(log h) . z``. This
is exactly eq. (14) wherever eq. (14) is defined, and it stays finite when every
firing strength underflows to zero (an input far outside its universe): the
weights then tend to the rule with the largest log firing strength, which is the
limit of eq. (14) as the input leaves the universe. No block returns NaN for a
finite input.

dtype and device follow the input: the parameters are stored in float64 and
cast (differentiably) to the input's dtype and device in ``forward``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import cast

import torch
from torch import Tensor, nn

from hintik.errors import ConfigError

__all__ = [
    "GaussianMF",
    "ProductTNorm",
    "RuleBase",
    "WeightedAverage",
    "ZeroOrderSugeno",
    "FunctionSugeno",
    "weighted_average",
    "log_weighted_average",
    "normalized_firing",
]

Floats = Sequence[float] | Tensor


def _vector(
    values: Floats, name: str, *, positive: bool = False, length: int | None = None
) -> Tensor:
    """Validate a user-given 1-D list of numbers and return a float64 copy, shape (K,)."""
    if isinstance(values, Tensor):
        t = values.detach().to(dtype=torch.float64, device="cpu").clone()
    else:
        try:
            t = torch.tensor(list(values), dtype=torch.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{name} must be a list of numbers, got {values!r}") from exc
    if t.ndim != 1 or t.numel() == 0:
        raise ConfigError(f"{name} must be a non-empty 1-D list, got shape {tuple(t.shape)}")
    if length is not None and t.numel() != length:
        raise ConfigError(f"{name} must have {length} entries, got {t.numel()}")
    if not bool(torch.isfinite(t).all()):
        raise ConfigError(f"{name} must be finite, got {t.tolist()}")
    if positive and not bool((t > 0).all()):
        raise ConfigError(f"{name} must all be > 0, got {t.tolist()}")
    return t


def _floating(q: Tensor) -> Tensor:
    """Return ``q`` itself if floating point, else a copy in the default float dtype."""
    return q if q.is_floating_point() else q.to(torch.get_default_dtype())


class GaussianMF(nn.Module):
    """K Gaussian membership functions on one input, eq. (10) / eq. (12).

    ``mu_k(q) = exp(-((q - c_k) / sigma_k)**2)``.

    Args:
        centers: (K,) centres ``c_k``, in the unit of the input.
        sigmas: (K,) widths ``sigma_k`` > 0, in the unit of the input.
        trainable: whether the centres and widths receive gradients.

    The widths are parameterised as ``log_sigma`` so they stay positive under any
    gradient step; :attr:`centers` and :attr:`sigmas` expose the paper's values.
    Raises :class:`~hintik.errors.ConfigError` for non-finite values, widths <= 0 or
    lists of different lengths.
    """

    def __init__(self, centers: Floats, sigmas: Floats, *, trainable: bool = True) -> None:
        super().__init__()
        c = _vector(centers, "centers")
        s = _vector(sigmas, "sigmas", positive=True, length=c.numel())
        self.c = nn.Parameter(c, requires_grad=trainable)
        self.log_sigma = nn.Parameter(s.log(), requires_grad=trainable)

    @property
    def num_sets(self) -> int:
        """Number of fuzzy sets K."""
        return self.c.numel()

    @property
    def centers(self) -> Tensor:
        """(K,) centres ``c_k`` (float64, differentiable)."""
        return self.c

    @property
    def sigmas(self) -> Tensor:
        """(K,) widths ``sigma_k`` > 0 (float64, differentiable)."""
        return self.log_sigma.exp()

    def log_membership(self, q: Tensor) -> Tensor:
        """Log of eq. (10): ``q: (B, ...)`` -> ``(B, ..., K)``, ``-((q - c_k) / sigma_k)**2``."""
        q = _floating(q)
        c = self.c.to(dtype=q.dtype, device=q.device)
        s = self.sigmas.to(dtype=q.dtype, device=q.device)
        d = (q.unsqueeze(-1) - c) / s
        return -(d * d)

    def forward(self, q: Tensor) -> Tensor:
        """Eq. (10): memberships ``mu_k(q)``, ``q: (B, ...)`` -> ``(B, ..., K)`` in [0, 1]."""
        return self.log_membership(q).exp()


class ProductTNorm(nn.Module):
    """Algebraic-product T-norm over L inputs, eq. (13): ``h_k = prod_l mu_{k l}``.

    Args:
        rule_table: (K, L) non-negative ints; ``rule_table[k][l]`` is the index of
            the fuzzy set of input ``l`` in the antecedent of rule ``k``.
        set_counts: optional (L,) number of sets of each input, to validate the table.
    """

    rule_table: Tensor

    def __init__(
        self, rule_table: Sequence[Sequence[int]] | Tensor, set_counts: Sequence[int] | None = None
    ) -> None:
        super().__init__()
        try:
            table = torch.as_tensor(rule_table, dtype=torch.long)
        except (TypeError, ValueError, RuntimeError) as exc:
            raise ConfigError(f"rule_table must be a (K, L) table of ints: {exc}") from exc
        if table.ndim != 2 or table.shape[0] == 0 or table.shape[1] == 0:
            raise ConfigError(f"rule_table must have shape (K, L), got {tuple(table.shape)}")
        if bool((table < 0).any()):
            raise ConfigError("rule_table indices must be >= 0")
        if set_counts is not None:
            if len(set_counts) != table.shape[1]:
                raise ConfigError(
                    f"set_counts has {len(set_counts)} entries for {table.shape[1]} inputs"
                )
            for l, count in enumerate(set_counts):
                if int(table[:, l].max()) >= count:
                    raise ConfigError(
                        f"rule_table column {l} refers to set {int(table[:, l].max())}, "
                        f"but input {l} has only {count} sets"
                    )
        self.register_buffer("rule_table", table, persistent=False)
        self._max_index = [int(v) for v in table.max(dim=0).values]

    @property
    def num_rules(self) -> int:
        """Number of rules K."""
        return self.rule_table.shape[0]

    @property
    def num_inputs(self) -> int:
        """Number of inputs L."""
        return self.rule_table.shape[1]

    def _gather(self, values: Sequence[Tensor]) -> list[Tensor]:
        if len(values) != self.num_inputs:
            raise ValueError(f"expected {self.num_inputs} membership tensors, got {len(values)}")
        out = []
        for l, v in enumerate(values):
            if v.shape[-1] <= self._max_index[l]:
                raise ValueError(
                    f"input {l} has {v.shape[-1]} sets but the rule table uses set "
                    f"{self._max_index[l]}"
                )
            out.append(v.index_select(-1, self.rule_table[:, l].to(v.device)))
        return out

    def forward(self, *mu: Tensor) -> Tensor:
        """Eq. (13): ``mu_l: (B, ..., K_l)`` for each input -> ``h: (B, ..., K)``."""
        parts = self._gather(mu)
        h = parts[0]
        for p in parts[1:]:
            h = h * p
        return h

    def log_forward(self, *log_mu: Tensor) -> Tensor:
        """Log of eq. (13): ``log mu_l: (B, ..., K_l)`` -> ``log h: (B, ..., K)`` (a sum)."""
        parts = self._gather(log_mu)
        log_h = parts[0]
        for p in parts[1:]:
            log_h = log_h + p
        return log_h


def normalized_firing(log_h: Tensor) -> Tensor:
    """Normalised firing strengths ``h_k / sum_k h_k`` from ``log h: (B, ..., K)``.

    Computed as ``softmax(log h)``, so it is finite even when every ``h_k``
    underflows; ``-inf`` entries are clamped to the dtype's most negative finite
    value, so an all ``-inf`` row gives uniform weights instead of NaN.
    """
    log_h = log_h.clamp(min=torch.finfo(log_h.dtype).min)
    return torch.softmax(log_h, dim=-1)


def log_weighted_average(log_h: Tensor, z: Tensor) -> Tensor:
    """Weighted average of eqs. (11) and (14) from log firing strengths.

    Args:
        log_h: (B, ..., K) log firing strengths.
        z: (B, ..., K) rule outputs (or anything broadcastable to it, e.g. (K,)).

    Returns:
        (B, ...) ``sum_k h_k z_k / sum_k h_k``, never NaN for finite inputs.
    """
    return (normalized_firing(log_h) * z).sum(-1)


def weighted_average(h: Tensor, z: Tensor) -> Tensor:
    """Weighted average of eqs. (11) and (14) from plain firing strengths.

    Args:
        h: (B, ..., K) firing strengths >= 0.
        z: (B, ..., K) rule outputs (or broadcastable to it).

    Returns:
        (B, ...) ``sum_k h_k z_k / sum_k h_k``. Where every ``h_k`` of a row is 0
        (all underflowed) the plain mean of ``z`` over the K rules is returned
        instead, with finite gradients. Prefer :func:`log_weighted_average`, which
        keeps the information that plain strengths have already lost.
    """
    total = h.sum(-1, keepdim=True)
    h_eff = torch.where(total > 0, h, torch.ones_like(h))
    w = h_eff / h_eff.sum(-1, keepdim=True)
    return (w * z).sum(-1)


class WeightedAverage(nn.Module):
    """Defuzzification by weighted average, eqs. (11) and (14), in the log domain.

    ``forward(log_h: (B, ..., K), z: (B, ..., K)) -> (B, ...)``; see
    :func:`log_weighted_average`.
    """

    def forward(self, log_h: Tensor, z: Tensor) -> Tensor:
        """``log_h: (B, ..., K)``, ``z: (B, ..., K)`` -> ``(B, ...)``."""
        return log_weighted_average(log_h, z)


class RuleBase(nn.Module):
    """Antecedent part of a Sugeno model: Gaussian sets per input and the product T-norm.

    Args:
        mfs: L :class:`GaussianMF` modules, one per input (eqs. 10, 12).
        rule_table: (K, L) set index of each input in each rule (eq. 13).

    ``forward(*q)`` with L inputs ``q_l: (B, ...)`` (broadcastable) returns the
    log firing strengths ``log h: (B, ..., K)``.
    """

    def __init__(
        self, mfs: Sequence[GaussianMF], rule_table: Sequence[Sequence[int]] | Tensor
    ) -> None:
        super().__init__()
        if len(mfs) == 0:
            raise ConfigError("a rule base needs at least one input")
        self.mfs = nn.ModuleList(mfs)
        self.tnorm = ProductTNorm(rule_table, [mf.num_sets for mf in mfs])
        if self.tnorm.num_inputs != len(mfs):
            raise ConfigError(
                f"rule_table has {self.tnorm.num_inputs} columns for {len(mfs)} inputs"
            )

    @property
    def num_rules(self) -> int:
        """Number of rules K."""
        return self.tnorm.num_rules

    def forward(self, *q: Tensor) -> Tensor:
        """Eqs. (12)-(13) in the log domain: ``q_l: (B, ...)`` -> ``log h: (B, ..., K)``."""
        if len(q) != len(self.mfs):
            raise ValueError(f"expected {len(self.mfs)} inputs, got {len(q)}")
        mfs = cast("list[GaussianMF]", list(self.mfs))
        return self.tnorm.log_forward(
            *(mf.log_membership(x) for mf, x in zip(mfs, q, strict=True))
        )


class ZeroOrderSugeno(nn.Module):
    """Zero-order Sugeno model: constant consequents, eqs. (10)-(11) / (12)-(13).

    Args:
        mfs: one :class:`GaussianMF` per input.
        rule_table: (K, L) set index of each input in each rule.
        consequents: (K,) or (K, M) constants ``C_{jk}``; M outputs per rule.
        trainable: whether the consequents receive gradients (the sets follow
            their own ``trainable`` flag).

    ``forward(*q)`` with ``q_l: (B, ...)`` returns ``(B, ..., M)``, or ``(B, ...)``
    for 1-D consequents: ``z_j = sum_k h_k C_{jk} / sum_k h_k`` (eq. 11).
    """

    def __init__(
        self,
        mfs: Sequence[GaussianMF],
        rule_table: Sequence[Sequence[int]] | Tensor,
        consequents: Sequence[float] | Sequence[Sequence[float]] | Tensor,
        *,
        trainable: bool = True,
    ) -> None:
        super().__init__()
        self.rules = RuleBase(mfs, rule_table)
        if isinstance(consequents, Tensor):
            cons = consequents.detach().to(dtype=torch.float64, device="cpu").clone()
        else:
            try:
                cons = torch.tensor(consequents, dtype=torch.float64)
            except (TypeError, ValueError) as exc:
                raise ConfigError(f"consequents must be numbers: {exc}") from exc
        if cons.ndim not in (1, 2) or cons.shape[0] != self.rules.num_rules:
            raise ConfigError(
                f"consequents must have shape ({self.rules.num_rules},) or "
                f"({self.rules.num_rules}, M), got {tuple(cons.shape)}"
            )
        if not bool(torch.isfinite(cons).all()):
            raise ConfigError("consequents must be finite")
        self.consequents = nn.Parameter(cons, requires_grad=trainable)

    def forward(self, *q: Tensor) -> Tensor:
        """Eq. (11): ``q_l: (B, ...)`` -> ``(B, ..., M)`` (or ``(B, ...)`` for 1-D consequents)."""
        w = normalized_firing(self.rules(*q))
        c = self.consequents.to(dtype=w.dtype, device=w.device)
        if c.ndim == 1:
            return (w * c).sum(-1)
        return w @ c


class FunctionSugeno(nn.Module):
    """Sugeno model whose rule consequents are functions computed by the caller, eq. (14).

    Args:
        mfs: one :class:`GaussianMF` per input.
        rule_table: (K, L) set index of each input in each rule.

    ``forward(*q, z)`` with ``q_l: (B, ...)`` and the rule outputs
    ``z: (B, ..., K)`` (or broadcastable, e.g. (K,)) returns
    ``sum_k h_k z_k / sum_k h_k: (B, ...)`` with ``h_k`` from eq. (13).
    """

    def __init__(
        self, mfs: Sequence[GaussianMF], rule_table: Sequence[Sequence[int]] | Tensor
    ) -> None:
        super().__init__()
        self.rules = RuleBase(mfs, rule_table)

    def forward(self, *q: Tensor, z: Tensor) -> Tensor:
        """Eq. (14): ``q_l: (B, ...)``, ``z: (B, ..., K)`` -> ``(B, ...)``."""
        log_h = self.rules(*q)
        if z.shape[-1] != log_h.shape[-1]:
            raise ValueError(f"z has {z.shape[-1]} rule outputs, the model has {log_h.shape[-1]}")
        return log_weighted_average(log_h, z.to(dtype=log_h.dtype))
