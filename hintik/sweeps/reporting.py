"""The report of a sweep folder (:func:`report`): a Markdown table per swept parameter
and per heatmap pair, and their figures (matplotlib, when installed)."""

from __future__ import annotations

import contextlib
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hintik.errors import ConfigError, OutputError
from hintik.sweeps.params import PARAMS, _number
from hintik.sweeps.runner import INVALID_START
from hintik.sweeps.store import MANIFEST, RESULTS, read_results

__all__ = ["ReportResult", "report", "REPORT_DIR"]

REPORT_DIR = "report"

#: the two figures' panels per swept parameter: (statistic, y label)
_PANELS = (("collision_rate", "collision rate"), ("depth_mean_m", "mean depth [m]"))
#: the two heatmaps per pair: (statistic, title, colour map)
_HEATMAPS = (
    ("collision_rate", "collision rate", "Reds"),
    ("depth_mean_m", "mean depth [m]", "viridis"),
)


@dataclass(frozen=True)
class ReportResult:
    """Files written by :func:`report`: the Markdown table and the figures."""

    markdown: Path
    figures: tuple[Path, ...]


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_label(x) for x in v) + "]"
    return str(v)


def _bins(values: list[Any], max_levels: int = 12) -> tuple[list[Any], list[Any]]:
    """Per-row level and the ordered levels; many distinct numbers are put in 8 bins."""
    uniq = {json.dumps(v) for v in values}
    numeric = all(_number(v) for v in values)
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
        order.setdefault(_label(v), v)
    return [_label(v) for v in values], list(order)


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    valid = [r for r in rows if r["status"] != INVALID_START]
    n = len(valid)
    coll = sum(bool(r["collided"]) for r in valid)
    depth = [r["depth_m"] for r in valid if r["depth_m"] is not None]
    clr = [r["min_clearance_m"] for r in valid if r["min_clearance_m"] is not None]
    status: dict[str, int] = {}
    for r in rows:
        status[r["status"]] = status.get(r["status"], 0) + 1
    return {
        "episodes": len(rows),
        "collision_rate": coll / n if n else math.nan,
        "depth_mean_m": float(np.mean(depth)) if depth else math.nan,
        "depth_max_m": float(np.max(depth)) if depth else math.nan,
        "min_clearance_m": float(np.min(clr)) if clr else math.nan,
        "status": status,
    }


def report(
    out: str | Path,
    *,
    params: Sequence[str] | None = None,
    heatmaps: Sequence[tuple[str, str]] | None = None,
    dest: str | Path | None = None,
) -> ReportResult:
    """Plots and a Markdown table of a sweep folder's results.

    For every swept parameter (the manifest's, seed excluded; or ``params``): collision
    rate and mean depth against it; a heatmap of both for each pair in ``heatmaps``
    (default: the first two swept parameters). Writes ``DIR/report/report.md`` and
    ``DIR/report/*.png``.
    """
    d = Path(out)
    table = read_results(d)
    rows = table.to_pylist()
    if not rows:
        raise OutputError(f"{d}: the sweep has no results yet")
    man = _manifest(d)
    columns = set(table.column_names)
    swept = _swept(d, params, man, columns, rows)
    if heatmaps is None:
        heatmaps = [(swept[0], swept[1])] if len(swept) >= 2 else []
    for a, b in heatmaps:
        for k in (a, b):
            if k not in columns:
                raise ConfigError(f"report: no parameter {k!r} in {d}")
    rdir = Path(dest) if dest is not None else d / REPORT_DIR
    try:
        rdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{rdir}: cannot create ({exc.strerror})") from None

    md = _summary(d, man, rows)
    figures: list[Path] = []
    plt = _pyplot()
    for k in swept:
        levels, st = _by_level(rows, k)
        md += _level_table(k, levels, st)
        if plt is not None:
            figures.append(_level_figure(plt, k, levels, st, rdir))
    for a, b in heatmaps:
        levels_a, levels_b, grids = _cells(rows, a, b)
        md += _cell_table(a, b, levels_a, levels_b, grids)
        if plt is not None:
            figures.append(_cell_figure(plt, a, b, levels_a, levels_b, grids, rdir))
    if plt is None:
        md += ["*No figures: matplotlib is not installed (pip install 'hintik[plot]').*", ""]
    mdp = rdir / "report.md"
    try:
        mdp.write_text("\n".join(md))
    except OSError as exc:
        raise OutputError(f"{mdp}: cannot write ({exc.strerror})") from None
    return ReportResult(mdp, tuple(figures))


def _manifest(d: Path) -> dict[str, Any]:
    """The folder's ``sweep.json`` ({} where it is missing or unreadable)."""
    man: dict[str, Any] = {}
    if (d / MANIFEST).is_file():
        with contextlib.suppress(OSError, ValueError):
            man = json.loads((d / MANIFEST).read_text())
    return man


def _swept(
    d: Path,
    params: Sequence[str] | None,
    man: dict[str, Any],
    columns: set[str],
    rows: list[dict[str, Any]],
) -> list[str]:
    """The parameters to report: ``params``, else the manifest's, else those that vary."""
    if params is None:
        swept = [k for k in man.get("swept", []) if k != "seed" and k in columns]
        if not swept:  # no manifest: every parameter with more than one value
            swept = [
                k for k in PARAMS
                if k != "seed" and k in columns
                and len({json.dumps(r[k]) for r in rows}) > 1
            ]
        return swept
    swept = list(params)
    for k in swept:
        if k not in columns:
            raise ConfigError(
                f"report: no parameter {k!r} in {d}; parameters: {', '.join(PARAMS)}"
            )
    return swept


def _summary(d: Path, man: dict[str, Any], rows: list[dict[str, Any]]) -> list[str]:
    """The report's title and its lines over every episode."""
    partial = not (d / RESULTS).is_file()
    total = _stats(rows)
    md = [f"# Sweep {man.get('name', d.name)}", ""]
    if partial:
        md += ["*Partial: the sweep has not finished (read from its chunks).*", ""]
    md += [
        f"{total['episodes']} episodes"
        + (f" of {man['episodes']}" if "episodes" in man else "")
        + f"; collision rate {total['collision_rate']:.3f}, mean depth "
        f"{total['depth_mean_m']:.3f} m, deepest {total['depth_max_m']:.3f} m, smallest "
        f"clearance {total['min_clearance_m'] * 1e3:.1f} mm.",
        "",
        "Status: " + ", ".join(f"{k} {v}" for k, v in sorted(total["status"].items())) + ".",
        "",
    ]
    return md


def _by_level(rows: list[dict[str, Any]], k: str) -> tuple[list[Any], list[dict[str, Any]]]:
    """The levels of parameter ``k`` and the statistics of the rows at each."""
    level, levels = _bins([r[k] for r in rows])
    by: dict[Any, list[dict[str, Any]]] = {lv: [] for lv in levels}
    for r, lv in zip(rows, level, strict=True):
        by[lv].append(r)
    return levels, [_stats(by[lv]) for lv in levels]


def _level_table(k: str, levels: list[Any], st: list[dict[str, Any]]) -> list[str]:
    md = [
        f"## {k}",
        "",
        f"| {k} | episodes | collision rate | mean depth [m] | max depth [m] "
        "| min clearance [mm] | status |",
        "|---|---|---|---|---|---|---|",
    ]
    for lv, s in zip(levels, st, strict=True):
        md.append(
            f"| {_label(lv)} | {s['episodes']} | {s['collision_rate']:.3f} | "
            f"{s['depth_mean_m']:.3f} | {s['depth_max_m']:.3f} | "
            f"{s['min_clearance_m'] * 1e3:.1f} | "
            + ", ".join(f"{a} {b}" for a, b in sorted(s["status"].items()))
            + " |"
        )
    md.append("")
    return md


def _level_figure(
    plt: Any, k: str, levels: list[Any], st: list[dict[str, Any]], rdir: Path
) -> Path:
    """Collision rate and mean depth against parameter ``k``: ``rdir/<k>.png``."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    numeric = all(_number(lv) for lv in levels)
    x = levels if numeric else list(range(len(levels)))
    for ax, (key, ylabel) in zip(axes, _PANELS, strict=True):
        y = [s[key] for s in st]
        if numeric:
            ax.plot(x, y, "o-")
        else:
            ax.bar(x, y)
            ax.set_xticks(x, [str(lv) for lv in levels], rotation=20)
        ax.set_xlabel(k)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.03, 1.03)
    fig.tight_layout()
    f = rdir / f"{_safe(k)}.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    return f


def _cells(
    rows: list[dict[str, Any]], a: str, b: str
) -> tuple[list[Any], list[Any], dict[str, np.ndarray]]:
    """The levels of ``a`` and ``b`` and the statistics' grids (rows: b, columns: a)."""
    la, levels_a = _bins([r[a] for r in rows])
    lb, levels_b = _bins([r[b] for r in rows])
    cells: dict[tuple[Any, Any], list[dict[str, Any]]] = {}
    for r, va, vb in zip(rows, la, lb, strict=True):
        cells.setdefault((va, vb), []).append(r)
    grids = {
        key: np.array(
            [[_stats(cells.get((va, vb), []))[key] if (va, vb) in cells else math.nan
              for va in levels_a] for vb in levels_b]
        )
        for key in ("collision_rate", "depth_mean_m")
    }
    return levels_a, levels_b, grids


def _cell_table(
    a: str, b: str, levels_a: list[Any], levels_b: list[Any], grids: dict[str, np.ndarray]
) -> list[str]:
    md = [f"## {a} x {b}: collision rate / mean depth [m]", ""]
    md.append(f"| {b} \\ {a} | " + " | ".join(_label(v) for v in levels_a) + " |")
    md.append("|---" * (len(levels_a) + 1) + "|")
    for j, vb in enumerate(levels_b):
        cells_md = [
            f"{grids['collision_rate'][j, i]:.2f} / {grids['depth_mean_m'][j, i]:.2f}"
            for i in range(len(levels_a))
        ]
        md.append(f"| {_label(vb)} | " + " | ".join(cells_md) + " |")
    md.append("")
    return md


def _cell_figure(
    plt: Any,
    a: str,
    b: str,
    levels_a: list[Any],
    levels_b: list[Any],
    grids: dict[str, np.ndarray],
    rdir: Path,
) -> Path:
    """Heatmaps of collision rate and mean depth over ``a`` x ``b``."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, (key, title, cmap) in zip(axes, _HEATMAPS, strict=True):
        g = grids[key]
        kw = {"vmin": 0.0, "vmax": 1.0} if key == "collision_rate" else {}
        im = ax.imshow(g, origin="lower", aspect="auto", cmap=cmap, **kw)
        ax.set_xticks(range(len(levels_a)), [_label(v) for v in levels_a], rotation=30)
        ax.set_yticks(range(len(levels_b)), [_label(v) for v in levels_b])
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_title(title)
        _annotate(ax, g, im, dark_high=key == "collision_rate")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    f = rdir / f"heatmap_{_safe(a)}_{_safe(b)}.png"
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


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in key)


def _pyplot() -> Any:
    try:
        import matplotlib

        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        return None
    return plt
