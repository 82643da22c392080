"""The report of a sweep folder (:func:`report`): a Markdown table per swept parameter
and per heatmap pair, their figures (matplotlib, when installed) and notes.

Controllers are not pooled (one series, one table block, one heatmap row per
controller); rates and means carry 95 % intervals (:mod:`hintik.sweeps.intervals`);
a parameter that does not apply to a controller is ``n/a``. What is computed is
:mod:`hintik.sweeps.report_data`, the figures :mod:`hintik.sweeps.report_figures`.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hintik.errors import ConfigError, OutputError
from hintik.sweeps.params import PARAMS
from hintik.sweeps.report_data import NA, bins, by_level, groups, label, stats
from hintik.sweeps.report_figures import cell_figure, level_figure, pyplot
from hintik.sweeps.store import MANIFEST, RESULTS, read_results

__all__ = ["ReportResult", "report", "REPORT_DIR"]

REPORT_DIR = "report"


@dataclass(frozen=True)
class ReportResult:
    """Files written by :func:`report`: the Markdown table and the figures."""

    markdown: Path
    figures: tuple[Path, ...]


def report(
    out: str | Path,
    *,
    params: Sequence[str] | None = None,
    heatmaps: Sequence[tuple[str, str]] | None = None,
    dest: str | Path | None = None,
) -> ReportResult:
    """Plots and a Markdown table of a sweep folder's results.

    For every swept parameter (the manifest's, seed excluded; or ``params``): collision
    rate, mean depth (and the network's iterations per step) against it, one series
    per controller, with 95 % intervals; a heatmap of both for each pair in
    ``heatmaps`` (default: the first two swept parameters), a row per controller; notes
    on reading them. Writes ``DIR/report/report.md`` and ``DIR/report/*.png``.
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
    plt = pyplot()
    for k in swept:
        levels, per_group = by_level(rows, k)
        md += _level_table(k, levels, per_group)
        if plt is not None:
            figures.append(level_figure(plt, k, levels, per_group, rdir, f"{_safe(k)}.png"))
    for a, b in heatmaps:
        levels_a, levels_b, grids = _cells(rows, a, b)
        md += _cell_table(a, b, levels_a, levels_b, grids)
        if plt is not None:
            figures.append(cell_figure(plt, a, b, levels_a, levels_b, grids, rdir,
                                       f"heatmap_{_safe(a)}_{_safe(b)}.png"))
    if plt is None:
        md += ["*No figures: matplotlib is not installed (pip install 'hintik[plot]').*", ""]
    md += _notes(rows, swept)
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


def _ci(s: dict[str, Any], key: str, digits: int = 3, scale: float = 1.0) -> str:
    """A statistic with its 95 % interval: ``0.417 [0.245, 0.612]`` (n/a where undefined)."""
    v = s[key] * scale
    if not math.isfinite(v):
        return NA
    lo, hi = (x * scale for x in s[f"{key}_ci"])
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _num(v: float, fmt: str) -> str:
    return format(v, fmt) if math.isfinite(v) else NA


def _summary(d: Path, man: dict[str, Any], rows: list[dict[str, Any]]) -> list[str]:
    """The report's title and its lines over every episode, and over each controller."""
    partial = not (d / RESULTS).is_file()
    total = stats(rows)
    md = [f"# Sweep {man.get('name', d.name)}", ""]
    if partial:
        md += ["*Partial: the sweep has not finished (read from its chunks).*", ""]
    md += [
        f"{total['episodes']} episodes"
        + (f" of {man['episodes']}" if "episodes" in man else "")
        + f"; smallest clearance {_num(total['min_clearance_m'] * 1e3, '.1f')} mm. "
        "Brackets: 95 % confidence intervals (Wilson for collision rates, Student's t "
        "for means).",
        "",
        "| controller | episodes | collision rate | mean depth [m] | deepest [m] | status |",
        "|---|---|---|---|---|---|",
    ]
    for g, grows in groups(rows, "").items():
        s = stats(grows)
        md.append(f"| {g or 'all'} | {s['episodes']} | {_ci(s, 'collision_rate')} | "
                  f"{_ci(s, 'depth_mean_m')} | {_num(s['depth_max_m'], '.3f')} | "
                  f"{_status(s)} |")
    md.append("")
    return md


def _status(s: dict[str, Any]) -> str:
    return ", ".join(f"{a} {b}" for a, b in sorted(s["status"].items()))


def _level_table(k: str, levels: list[Any],
                 per_group: dict[str, list[dict[str, Any] | None]]) -> list[str]:
    """The table of parameter ``k``: a row per (controller, level) with episodes."""
    split = len(per_group) > 1
    first = "| controller " if split else ""
    md = [
        f"## {k}",
        "",
        f"{first}| {k} | episodes | collision rate | mean depth [m] | max depth [m] "
        "| min clearance [mm] | iterations per step | status |",
        "|---" * (8 + split) + "|",
    ]
    for g, series in per_group.items():
        for lv, s in zip(levels, series, strict=True):
            if s is None:
                continue
            md.append(
                (f"| {g} " if split else "")
                + f"| {label(lv)} | {s['episodes']} | {_ci(s, 'collision_rate')} | "
                f"{_ci(s, 'depth_mean_m')} | {_num(s['depth_max_m'], '.3f')} | "
                f"{_num(s['min_clearance_m'] * 1e3, '.1f')} | {_ci(s, 'nn_iters', 1)} | "
                f"{_status(s)} |"
            )
    md.append("")
    return md


def _cells(
    rows: list[dict[str, Any]], a: str, b: str
) -> tuple[list[Any], list[Any], dict[str, dict[str, np.ndarray]]]:
    """The levels of ``a`` and ``b`` and, per controller, the statistics' grids
    (rows: b, columns: a; one grid for all when ``a`` or ``b`` is the controller)."""
    la, levels_a = bins([r[a] for r in rows])
    lb, levels_b = bins([r[b] for r in rows])
    at = {id(r): (va, vb) for r, va, vb in zip(rows, la, lb, strict=True)}
    split = groups(rows, "controller" if "controller" in (a, b) else "")
    out = {}
    for g, grows in split.items():
        cells: dict[tuple[Any, Any], list[dict[str, Any]]] = {}
        for r in grows:
            cells.setdefault(at[id(r)], []).append(r)
        st = {key: stats(v) for key, v in cells.items()}
        out[g] = {
            key: np.array([[st[(va, vb)][key] if (va, vb) in st else
                            (0 if key == "episodes" else math.nan)
                            for va in levels_a] for vb in levels_b], dtype=float)
            for key in ("collision_rate", "depth_mean_m", "episodes")
        }
    return levels_a, levels_b, out


def _cell_table(a: str, b: str, levels_a: list[Any], levels_b: list[Any],
                grids: dict[str, dict[str, np.ndarray]]) -> list[str]:
    md = []
    for g, grid in grids.items():
        md += [f"## {a} x {b}{': ' + g if g else ''}: collision rate / mean depth [m] "
               "(episodes)", ""]
        md.append(f"| {b} \\ {a} | " + " | ".join(label(v) for v in levels_a) + " |")
        md.append("|---" * (len(levels_a) + 1) + "|")
        for j, vb in enumerate(levels_b):
            cells_md = [
                f"{_num(grid['collision_rate'][j, i], '.2f')} / "
                f"{_num(grid['depth_mean_m'][j, i], '.2f')} ({int(grid['episodes'][j, i])})"
                for i in range(len(levels_a))
            ]
            md.append(f"| {label(vb)} | " + " | ".join(cells_md) + " |")
        md.append("")
    return md


#: what the report says about a swept parameter of the network (the note's text)
_NETWORK_NOTE = (
    "**Why `{k}` hardly changes where `hint-nn` goes.** The default network is trained, "
    "every control step, toward eq. (7)'s damped-pseudoinverse step with a normalised "
    "(Levenberg-Marquardt) update, and iterates until its output equals that step to "
    "0.1 mm (docs/network.md). It converges to the same joint step whatever `{k}` is, "
    "so depth, clearance and collisions are (nearly) the same at every level; `{k}` "
    "changes how many online iterations that takes (the column and panel *iterations "
    "per step*), i.e. the cost of a step. The as-written `hint-nn-paper` (trained "
    "through J^T with no reference output) is where `{k}` changes the motion itself."
)


def _notes(rows: list[dict[str, Any]], swept: Sequence[str]) -> list[str]:
    """How to read the report: intervals, n/a, and why a network parameter does not
    change the outcome of the default controller."""
    md = ["## Notes", "",
          "* Intervals are 95 %: Wilson score intervals for collision rates (not empty at "
          "0 or 1), Student's t for means (none for a single episode).",
          "* Controllers are not pooled: each has its own rows, series and heatmap row.",
          "* *iterations per step*: the median number of online training iterations of "
          "the network per control step, averaged over episodes (0 for closed-form "
          "controllers)."]
    controllers = {str(r.get("controller")) for r in rows}
    na = [k for k in swept if any(r[k] is None for r in rows)]
    if na:
        md.append(f"* `n/a`: {', '.join(f'`{k}`' for k in na)} does not apply to some "
                  "controllers (the network's settings, such as `eta`, to the closed-form ones, "
                  "such as `pinv`); in the figures such a controller is "
                  "a dotted line at its overall value, with its interval shaded.")
    for k in swept:
        if k in ("eta", "alpha") and "hint-nn" in controllers:
            md += ["", _NETWORK_NOTE.format(k=k)]
    md.append("")
    return md


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in key)
