"""The sweep report's figures (matplotlib): a parameter's effect, one series per
controller with 95 % intervals, and heatmaps of a pair, one row per controller."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hintik.sweeps.report_data import NA, label, numeric_levels

__all__ = ["PANELS", "level_figure", "cell_figure", "pyplot"]

#: the panels per swept parameter: (statistic, y label, its interval)
PANELS = (
    ("collision_rate", "collision rate", "Wilson"),
    ("depth_mean_m", "mean depth [m]", "t"),
    ("nn_iters", "network iterations per step", "t"),
)
#: the two heatmaps per pair: (statistic, title, colour map)
HEATMAPS = (
    ("collision_rate", "collision rate", "Reds"),
    ("depth_mean_m", "mean depth [m]", "viridis"),
)

Series = dict[str, list[dict[str, Any] | None]]


def _name(g: str) -> str:
    return g or "episodes"


def _counts(stats: list[dict[str, Any]]) -> str:
    n = sorted({s["valid"] for s in stats})
    return f"n = {n[0]}" if len(n) == 1 else f"n = {n[0]}-{n[-1]}"


def _yerr(key: str, stats: list[dict[str, Any]]) -> np.ndarray:
    """``(2, N)`` distances from each value to its interval's ends (0 where it has none)."""
    lo = np.array([s[key] - s[f"{key}_ci"][0] for s in stats], dtype=float)
    hi = np.array([s[f"{key}_ci"][1] - s[key] for s in stats], dtype=float)
    return np.nan_to_num(np.stack([lo, hi]), nan=0.0)


def _numeric_panel(ax: Any, key: str, k: str, levels: list[Any], per_group: Series) -> None:
    """Lines over a numeric parameter; a controller it does not apply to is a dotted line."""
    xs = [float(lv) for lv in levels if lv is not NA]
    dodge = 0.012 * ((max(xs) - min(xs)) or 1.0)  # series side by side, not on top
    for i, (g, series) in enumerate(per_group.items()):
        pts = [(lv, s) for lv, s in zip(levels, series, strict=True)
               if s is not None and lv is not NA]
        colour = f"C{i}"
        if pts:
            st = [s for _, s in pts]
            x = [lv + (i - (len(per_group) - 1) / 2) * dodge for lv, _ in pts]
            ax.errorbar(x, [s[key] for s in st], yerr=_yerr(key, st),
                        fmt="o-", capsize=3, color=colour, label=f"{_name(g)} ({_counts(st)})")
        elif series[-1] is not None:  # only n/a: its overall value as a reference
            s = series[-1]
            ax.axhline(s[key], ls=":", color=colour,
                       label=f"{_name(g)}: {k} n/a ({_counts([s])})")
            lo, hi = s[f"{key}_ci"]
            if math.isfinite(lo) and math.isfinite(hi):
                ax.axhspan(lo, hi, color=colour, alpha=0.12, lw=0)


def _bar_panel(ax: Any, key: str, levels: list[Any], per_group: Series) -> None:
    """Grouped bars over a categorical parameter, one colour per controller."""
    width = 0.8 / len(per_group)
    x = np.arange(len(levels), dtype=float)
    for i, (g, series) in enumerate(per_group.items()):
        idx = [j for j, s in enumerate(series) if s is not None]
        st = [s for s in series if s is not None]
        if not st:
            continue
        ax.bar(x[idx] + (i - (len(per_group) - 1) / 2) * width, [s[key] for s in st], width,
               yerr=_yerr(key, st), capsize=3, color=f"C{i}",
               label=f"{_name(g)} ({_counts(st)})")
        for j, s in zip(idx, st, strict=True):
            if not math.isfinite(s[key]):  # e.g. no network iterations for pinv
                ax.text(x[j] + (i - (len(per_group) - 1) / 2) * width, 0.0, "n/a",
                        ha="center", va="bottom", fontsize=9, color="0.3")
    if len(per_group) == 1:  # one series: each bar's count under it
        (series,) = per_group.values()
        ticks = [f"{label(lv)}\nn = {s['valid'] if s else 0}" for lv, s in
                 zip(levels, series, strict=True)]
    else:
        ticks = [label(lv) for lv in levels]
    ax.set_xticks(x, ticks, fontsize=8)
    ax.set_xlim(-0.5, len(levels) - 0.5)


def level_figure(plt: Any, k: str, levels: list[Any], per_group: Series, rdir: Path,
                 file: str) -> Path:
    """Collision rate, mean depth (and network iterations) against ``k``: ``rdir/file``."""
    iters = any(s is not None and s["nn_iters"] > 0
                for series in per_group.values() for s in series)
    panels = [p for p in PANELS if p[0] != "nn_iters" or iters]
    fig, axes = plt.subplots(1, len(panels), figsize=(4.4 * len(panels), 4.0), squeeze=False)
    numeric = numeric_levels(levels)
    for ax, (key, ylabel, ci) in zip(axes[0], panels, strict=True):
        if numeric:
            _numeric_panel(ax, key, k, levels, per_group)
        else:
            _bar_panel(ax, key, levels, per_group)
        ax.set_title(f"{ylabel} against {k}\n(error bars: 95 % {ci} interval)", fontsize=9)
        ax.set_xlabel(k)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylim(-0.03, 1.03)
    if len(per_group) > 1 or numeric:
        axes[0][0].legend(fontsize=7, loc="best")
    total = sum(s["episodes"] for series in per_group.values() for s in series if s)
    by = ", one series per controller" if len(per_group) > 1 else ""
    fig.suptitle(f"{k}: {total} episodes{by}", fontsize=10)
    fig.tight_layout()
    f = rdir / file
    fig.savefig(f, dpi=110)
    plt.close(fig)
    return f


def cell_figure(plt: Any, a: str, b: str, levels_a: list[Any], levels_b: list[Any],
                grids: dict[str, dict[str, np.ndarray]], rdir: Path, file: str) -> Path:
    """Heatmaps of collision rate and mean depth over ``a`` x ``b``, a row per controller."""
    fig, axes = plt.subplots(len(grids), 2, figsize=(10, 4 * len(grids)), squeeze=False)
    for row, (g, grid) in zip(axes, grids.items(), strict=True):
        n = grid["episodes"][grid["episodes"] > 0]
        count = (f"n = {int(n.min())}" if n.min() == n.max() else
                 f"n = {int(n.min())}-{int(n.max())}") if n.size else "n = 0"
        for ax, (key, title, cmap) in zip(row, HEATMAPS, strict=True):
            gk = grid[key]
            kw = {"vmin": 0.0, "vmax": 1.0} if key == "collision_rate" else {}
            im = ax.imshow(gk, origin="lower", aspect="auto", cmap=cmap, **kw)
            ax.set_xticks(range(len(levels_a)), [label(v) for v in levels_a], rotation=30)
            ax.set_yticks(range(len(levels_b)), [label(v) for v in levels_b])
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(f"{g + ': ' if g else ''}{title} ({count} per cell)", fontsize=9)
            _annotate(ax, gk, im, dark_high=key == "collision_rate")
            fig.colorbar(im, ax=ax)
    total = int(sum(grid["episodes"].sum() for grid in grids.values()))
    by = ", a row per controller" if len(grids) > 1 else ""
    fig.suptitle(f"{a} x {b}: {total} episodes{by}", fontsize=10)
    fig.tight_layout()
    f = rdir / file
    fig.savefig(f, dpi=110)
    plt.close(fig)
    return f


def _annotate(ax: Any, g: np.ndarray, im: Any, *, dark_high: bool) -> None:
    """Write each finite cell's value, white on the dark end of the colour map."""
    lo, hi = im.get_clim()
    for j in range(g.shape[0]):
        for i in range(g.shape[1]):
            if math.isfinite(g[j, i]):
                dark = (g[j, i] - lo) / ((hi - lo) or 1.0)
                dark = dark > 0.6 if dark_high else dark < 0.4
                ax.text(i, j, f"{g[j, i]:.2f}", ha="center", va="center",
                        fontsize=7, color="white" if dark else "black")


def pyplot() -> Any:
    """matplotlib's pyplot (the Agg back end unless one is chosen), or None."""
    try:
        import matplotlib

        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        return None
    return plt
