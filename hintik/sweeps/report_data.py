"""What the sweep report shows, computed from the result rows: levels of a parameter,
statistics with 95 % intervals, and the split by controller.

A parameter that does not apply to an episode (``eta`` of ``pinv``) is ``None`` in
its row and the level :data:`NA` (``"n/a"``) here. Controllers are never pooled: a
sweep over several controllers is split into one series per controller.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from hintik.sweeps.intervals import mean_ci, wilson
from hintik.sweeps.params import _number
from hintik.sweeps.runner import INVALID_START

__all__ = ["NA", "label", "bins", "stats", "groups", "by_level", "numeric_levels"]

#: the level of a parameter that does not apply to an episode
NA = "n/a"


def label(v: Any) -> str:
    """A level as text: ``n/a`` for None, numbers as ``%g``."""
    if v is None:
        return NA
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(label(x) for x in v) + "]"
    return str(v)


def numeric_levels(levels: list[Any]) -> bool:
    """Whether the levels (:data:`NA` aside) are numbers, drawn on a numeric axis."""
    present = [lv for lv in levels if lv is not NA]
    return bool(present) and all(_number(lv) for lv in present)


def _present_bins(values: list[Any], max_levels: int) -> tuple[list[Any], list[Any]]:
    uniq = {json.dumps(v) for v in values}
    numeric = bool(values) and all(_number(v) for v in values)
    if numeric and len(uniq) > max_levels:
        edges = np.quantile(np.asarray(values, dtype=float), np.linspace(0, 1, 9))
        edges = np.unique(edges)
        idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
        centers = [float(0.5 * (edges[i] + edges[i + 1])) for i in range(len(edges) - 1)]
        return [centers[i] for i in idx], centers
    if numeric:
        levels = sorted({float(v) for v in values})
        return [float(v) for v in values], levels
    order: dict[str, Any] = {}
    for v in values:
        order.setdefault(label(v), v)
    return [label(v) for v in values], list(order)


def bins(values: list[Any], max_levels: int = 12) -> tuple[list[Any], list[Any]]:
    """Per-row level and the ordered levels; many distinct numbers are put in 8 bins;
    ``None`` (does not apply) is the last level, :data:`NA`."""
    present = [v for v in values if v is not None]
    level, levels = _present_bins(present, max_levels)
    it = iter(level)
    out = [NA if v is None else next(it) for v in values]
    if len(present) < len(values):
        levels = [*levels, NA]
    return out, levels


def stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Episodes, collision rate and its Wilson interval, mean depth and its t interval,
    deepest, smallest clearance, mean network iterations per step, status counts."""
    valid = [r for r in rows if r["status"] != INVALID_START]
    n = len(valid)
    coll = sum(bool(r["collided"]) for r in valid)
    depth = [r["depth_m"] for r in valid if r["depth_m"] is not None]
    clr = [r["min_clearance_m"] for r in valid if r["min_clearance_m"] is not None]
    iters = [r["nn_iters_median"] for r in valid if r.get("nn_iters_median") is not None]
    if not any(iters):  # a closed-form controller: it has no iterations (n/a, not 0)
        iters = []
    status: dict[str, int] = {}
    for r in rows:
        status[r["status"]] = status.get(r["status"], 0) + 1
    depth_mean, depth_lo, depth_hi = mean_ci(depth)
    iters_mean, iters_lo, iters_hi = mean_ci(iters)
    return {
        "episodes": len(rows),
        "valid": n,
        "collisions": coll,
        "collision_rate": coll / n if n else math.nan,
        "collision_rate_ci": wilson(coll, n),
        "depth_mean_m": depth_mean,
        "depth_mean_m_ci": (depth_lo, depth_hi),
        "depth_max_m": float(np.max(depth)) if depth else math.nan,
        "min_clearance_m": float(np.min(clr)) if clr else math.nan,
        "nn_iters": iters_mean,
        "nn_iters_ci": (iters_lo, iters_hi),
        "status": status,
    }


def groups(rows: list[dict[str, Any]], k: str) -> dict[str, list[dict[str, Any]]]:
    """The rows per controller (``{"": rows}`` for one controller or when ``k`` is it)."""
    names = list(dict.fromkeys(str(r.get("controller")) for r in rows))
    if k == "controller" or len(names) < 2:
        return {"": rows}
    return {c: [r for r in rows if str(r.get("controller")) == c] for c in names}


def by_level(
    rows: list[dict[str, Any]], k: str
) -> tuple[list[Any], dict[str, list[dict[str, Any] | None]]]:
    """The levels of ``k`` (over every row) and, per controller, each level's statistics
    (``None`` where that controller has no episode at the level)."""
    level, levels = bins([r[k] for r in rows])
    at = {id(r): lv for r, lv in zip(rows, level, strict=True)}
    out: dict[str, list[dict[str, Any] | None]] = {}
    for g, grows in groups(rows, k).items():
        by: dict[Any, list[dict[str, Any]]] = {lv: [] for lv in levels}
        for r in grows:
            by[at[id(r)]].append(r)
        out[g] = [stats(by[lv]) if by[lv] else None for lv in levels]
    return levels, out
