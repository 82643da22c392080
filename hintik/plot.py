"""Figures in the style of the paper's Figs. 8-10 (matplotlib, imported lazily)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hintik.errors import HintikError, OutputError

if TYPE_CHECKING:
    from hintik.result import Episode
    from hintik.space import Space

__all__ = ["plot_episode", "draw_episode", "plot_grid", "plot_hints"]


def _plt() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError:
        raise HintikError("plots need matplotlib: pip install 'hintik[plot]'") from None
    return plt


def draw_episode(
    ax: Any, ep: Episode, space: Space, *, every: int | None = None, title: str | None = None
) -> None:
    """Walls, successive arm configurations and the planned path on one axes (Fig. 8a)."""
    for w in space.walls:
        ax.plot(w[:, 0], w[:, 1], color="0.15", lw=1.6)
    T = len(ep.theta)
    every = every or max(1, T // 25)
    idx = list(range(0, T, every)) + [T - 1]
    cmap = _plt().get_cmap("viridis")
    for k, t in enumerate(idx):
        pts = ep.joints[t]
        ax.plot(
            pts[:, 0],
            pts[:, 1],
            "-o",
            color=cmap(k / max(1, len(idx) - 1)),
            lw=0.9,
            ms=1.8,
            alpha=0.85,
        )
    ax.plot(ep.path[:, 0], ep.path[:, 1], "--", color="tab:red", lw=1.0, label="planned path")
    ax.plot(ep.target[:, 0], ep.target[:, 1], color="tab:red", lw=0.6, alpha=0.5)
    ax.plot([0], [0], "ks", ms=5)
    ax.set_aspect("equal")
    m = ep.metrics
    ax.set_title(
        title
        or f"{ep.robot} in {space.name}: {ep.status}"
        f"{' (' + ep.reason + ')' if ep.reason else ''}\n"
        f"depth {m.depth:.2f} m, clearance {m.min_clearance * 1e3:.0f} mm",
        fontsize=8,
    )
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _joint_profiles(ax: Any, ep: Episode) -> None:
    t = np.arange(len(ep.theta))
    for j in range(ep.theta.shape[1]):
        (line,) = ax.plot(t, np.degrees(ep.theta[:, j]), lw=1.2, label=f"theta{j + 1}")
        if np.isfinite(ep.hint[:, j]).any():
            ax.plot(t, np.degrees(ep.hint[:, j]), ":", color=line.get_color(), lw=0.9)
    ax.set_xlabel("control step")
    ax.set_ylabel("joint angle [deg] (dotted: hint)")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title("joint angle profiles", fontsize=8)


def _save(fig: Any, path: str | Path) -> Path:
    p = Path(path)
    try:
        fig.savefig(p, dpi=130, bbox_inches="tight")
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
    finally:
        _plt().close(fig)
    return p


def plot_episode(ep: Episode, space: Space, path: str | Path, *, title: str | None = None) -> Path:
    """A figure like Figs. 8-10: (a) configurations in the space, (b) joint profiles."""
    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.4))
    draw_episode(a, ep, space, title=title)
    _joint_profiles(b, ep)
    fig.tight_layout()
    return _save(fig, path)


def plot_grid(
    episodes: Sequence[Episode],
    spaces: Sequence[Space],
    path: str | Path,
    *,
    cols: int = 4,
    titles: Sequence[str] | None = None,
) -> Path:
    """Many runs side by side (the suite's figure grid)."""
    plt = _plt()
    rows = max(1, -(-len(episodes) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.2 * rows), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k < len(episodes):
            draw_episode(ax, episodes[k], spaces[k], title=None if titles is None else titles[k])
            ax.set_xlabel("")
            ax.set_ylabel("")
        else:
            ax.axis("off")
    fig.tight_layout()
    return _save(fig, path)


def plot_hints(ep: Episode, path: str | Path) -> Path:
    """The hint generator's profiles theta_h along a run beside the joints that followed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    _joint_profiles(ax, ep)
    ax.set_title(f"hint {ep.hint_name}: theta_h (dotted) and theta", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)
