"""Sugeno fuzzy models of the paper's hint generator (section 4.1).

:mod:`hintik.robot.fuzzy.layers` holds the differentiable building blocks (eqs. 10-14);
:mod:`hintik.robot.fuzzy.models` the paper's fuzzy model (1) and models (2), (3), ...
(Tables 1-3, eqs. 15-21). Interpretations are documented in ``docs/fuzzy.md``.
"""

from __future__ import annotations

from hintik.robot.fuzzy.layers import (
    FunctionSugeno,
    GaussianMF,
    ProductTNorm,
    RuleBase,
    WeightedAverage,
    ZeroOrderSugeno,
    log_weighted_average,
    normalized_firing,
    weighted_average,
)
from hintik.robot.fuzzy.models import (
    PHI_LABELS,
    PSI_LABELS,
    ConeAngleModel,
    FuzzyHint,
    HintFuzzySystem,
    LinkHintModel,
    paper_defaults,
)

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
    "PHI_LABELS",
    "PSI_LABELS",
    "ConeAngleModel",
    "LinkHintModel",
    "FuzzyHint",
    "HintFuzzySystem",
    "paper_defaults",
]
