"""95 % confidence intervals of the sweep report: Wilson for rates, Student's t for means.

Both are written out here (no scipy): the Wilson score interval of a binomial
proportion, and ``mean +- t s / sqrt(n)`` with the t quantile from a table up to 30
degrees of freedom and the Cornish-Fisher expansion beyond (within 1e-4 there).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["Z95", "t95", "wilson", "mean_ci"]

#: the standard normal's 97.5 % quantile
Z95 = 1.959963984540054

#: Student's t 97.5 % quantiles for 1..30 degrees of freedom
_T975 = (
    12.7062, 4.3027, 3.1824, 2.7764, 2.5706, 2.4469, 2.3646, 2.3060, 2.2622, 2.2281,
    2.2010, 2.1788, 2.1604, 2.1448, 2.1314, 2.1199, 2.1098, 2.1009, 2.0930, 2.0860,
    2.0796, 2.0739, 2.0687, 2.0639, 2.0595, 2.0555, 2.0518, 2.0484, 2.0452, 2.0423,
)


def t95(df: int) -> float:
    """Student's t 97.5 % quantile for ``df >= 1`` degrees of freedom (two-sided 95 %)."""
    if df < 1:
        raise ValueError(f"t95: df must be >= 1, got {df}")
    if df <= len(_T975):
        return _T975[df - 1]
    z = Z95
    return (z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
            + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3))


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials (NaNs for ``n = 0``).

    Unlike the normal approximation it stays within [0, 1] and is not empty at
    ``k = 0`` or ``k = n``: 0 collisions in 24 episodes gives [0, 0.138].
    """
    if n <= 0:
        return math.nan, math.nan
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def mean_ci(values: Sequence[float]) -> tuple[float, float, float]:
    """(mean, low, high): the mean and its t interval; the interval is NaN below 2 values."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = math.fsum(values) / n
    if n < 2:
        return mean, math.nan, math.nan
    var = math.fsum((v - mean) ** 2 for v in values) / (n - 1)
    half = t95(n - 1) * math.sqrt(var / n)
    return mean, mean - half, mean + half
