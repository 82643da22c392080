"""Figures in the style of the paper's Figs. 8-10 (matplotlib, imported lazily).

Every figure explains itself: titles are wrapped to their panel, the planned path,
the target trail and the base have a legend, the time colouring of the arm
snapshots has a colour bar, a collided run marks the first contact, and joint
angles are shown wrapped to (-180, 180] deg (said in the axis label).
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hintik.errors import ConfigError, HintikError, OutputError
from hintik.sim.example32 import PAPER_CASES, PAPER_OUTPUTS

if TYPE_CHECKING:
    from hintik.sim.example32 import Example32Result
    from hintik.sim.result import Episode
    from hintik.sim.spaces.tube import AnySpace, Space

__all__ = [
    "check_image_type",
    "plot_episode",
    "draw_episode",
    "draw_joint_profiles",
    "profiles_panel",
    "plot_grid",
    "plot_hints",
    "plot_example32",
    "episode_title",
    "wrap_deg",
    "first_contact",
    "contact_point",
]

_TITLE_PT = 8
_CMAP = "viridis"
_WRAPPED = "joint angle [deg], wrapped to (-180, 180]"


def _plt() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
    except ImportError:
        raise HintikError("plots need matplotlib: pip install 'hintik[plot]'") from None
    return plt


def wrap_deg(theta: Any) -> np.ndarray:
    """Angles [rad] as degrees wrapped to (-180, 180] (NaN stays NaN).

    Wrapped rather than unwrapped: a joint's reading is then the angle it shows on
    the arm, whatever turns it made to get there.
    """
    d = np.degrees(np.asarray(theta, dtype=float))
    return 180.0 - np.mod(180.0 - d, 360.0)


def _gaps(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` with a NaN where a wrapped angle jumps by more than 180 deg, so that
    the line breaks there instead of crossing the whole panel."""
    j = np.flatnonzero(np.abs(np.diff(y)) > 180.0) + 1
    return np.insert(t.astype(float), j, np.nan), np.insert(y, j, np.nan)


def first_contact(ep: Episode) -> int | None:
    """The first step whose clearance is 0 (a link touched a wall), or None."""
    hit = np.flatnonzero(np.asarray(ep.clearance) <= 0.0)
    return int(hit[0]) if hit.size else None


def contact_point(ep: Episode, space: Space, step: int) -> np.ndarray:
    """``(3,)`` [m] the point of the arm at ``step`` nearest a wall (the contact): the
    space's :meth:`~hintik.sim.spaces.tube.Space.contact_point`."""
    return space.contact_point(np.asarray(ep.joints[step], dtype=float))


def _fill(text: str, ax: Any, fontsize: float = _TITLE_PT) -> str:
    """``text`` wrapped, line by line, to the width of ``ax``'s slot in its figure (its
    grid cell, the gaps to the neighbours included, less a margin)."""
    fig = ax.get_figure()
    spec = ax.get_subplotspec()
    if spec is None:
        width_in = ax.get_position().width * fig.get_figwidth()
    else:
        gs = spec.get_gridspec()
        ratios = gs.get_width_ratios() or [1] * gs.ncols
        share = sum(ratios[c] for c in spec.colspan) / sum(ratios)
        width_in = 0.9 * share * fig.get_figwidth()
    chars = max(24, int(width_in * 72 / (0.55 * fontsize)))
    return "\n".join(textwrap.fill(line, chars) for line in text.split("\n"))


def episode_title(ep: Episode, space: AnySpace, head: str | None = None) -> str:
    """``head`` (default: robot, space, controller and hint) over the run's outcome."""
    m = ep.metrics
    hint = f"{ep.hint_name} hint" if ep.hint_name not in ("", "none") else "no hint"
    head = head or f"{ep.robot} in {space.name}: {ep.controller}, {hint}"
    reason = f" ({ep.reason})" if ep.reason else ""
    k = first_contact(ep)
    contact = "" if k is None else f", contact at step {k}"
    return (
        f"{head}\n{ep.status}{reason}: depth {m.depth:.2f} m, "
        f"clearance {m.min_clearance * 1e3:.0f} mm{contact}"
    )


def draw_episode(
    ax: Any,
    ep: Episode,
    space: Space,
    *,
    every: int | None = None,
    title: str | None = None,
    legend: bool = False,
) -> Any:
    """Walls, successive arm configurations and the planned path on one axes (Fig. 8a).

    The snapshots are coloured by control step (viridis, start dark); a collided run
    draws the arm at its first contact in red with a cross at the contact point.
    ``legend``: a legend below the axes (the labelled lines are there either way, for
    a figure legend). Returns the colour mapping of the snapshots (a ScalarMappable)
    for a colour bar.
    """
    plt = _plt()
    for w in space.walls:
        ax.plot(w[:, 0], w[:, 1], color="0.15", lw=1.6)
    T = len(ep.theta)
    every = every or max(1, T // 25)
    idx = list(range(0, T, every)) + [T - 1]
    norm = plt.Normalize(0, max(1, T - 1))
    cmap = plt.get_cmap(_CMAP)
    for t in idx:
        pts = ep.joints[t]
        ax.plot(pts[:, 0], pts[:, 1], "-o", color=cmap(norm(t)), lw=0.9, ms=1.8, alpha=0.85)
    ax.plot(ep.path[:, 0], ep.path[:, 1], "--", color="tab:red", lw=1.0, label="planned path")
    ax.plot(
        ep.target[:, 0], ep.target[:, 1], color="tab:orange", lw=1.4, alpha=0.8,
        label="target trail p_d",
    )
    ax.plot([0], [0], "ks", ms=5, label="base")
    ax.plot([], [], "-o", color=cmap(0.5), lw=0.9, ms=1.8, label="arm (colour: step)")
    k = first_contact(ep)
    if k is not None:
        pts = ep.joints[k]
        ax.plot(pts[:, 0], pts[:, 1], "-o", color="magenta", lw=1.6, ms=2.5, zorder=5)
        c = contact_point(ep, space, k)
        ax.plot(
            c[0], c[1], "X", color="magenta", mec="black", ms=9, zorder=6,
            label=f"contact (step {k}; arm then: magenta)",
        )
    ax.set_aspect("equal")
    ax.set_title(_fill(title or episode_title(ep, space), ax), fontsize=_TITLE_PT)
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if legend:
        ax.legend(
            fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=3, frameon=False
        )
    return plt.cm.ScalarMappable(norm=norm, cmap=cmap)


#: beyond this many joints the profiles are coloured by joint with a colour bar (a legend
#: of one entry a joint would repeat its colours)
LEGEND_JOINTS = 10


def draw_joint_profiles(ax: Any, ep: Episode) -> None:
    """The joint angles theta (solid) and the hints theta_h (dotted, where any) over the
    control steps on one axes (Figs. 8b-10b), wrapped to (-180, 180] deg, with the first
    contact marked and a legend below the axes. Shared by the planar and 3-D figures.

    Up to :data:`LEGEND_JOINTS` joints, one legend entry a joint; beyond, the lines are
    coloured by joint number (``plasma``) and a colour bar labelled ``joint`` says which
    is which."""
    t = np.arange(len(ep.theta))
    n = ep.theta.shape[1]
    many = n > LEGEND_JOINTS
    if many:
        plt = _plt()
        norm = plt.Normalize(1, n)
        cmap = plt.get_cmap("plasma")
    for j in range(n):
        style: dict[str, Any] = ({"color": cmap(norm(j + 1)), "lw": 0.9} if many
                                 else {"lw": 1.2, "label": f"theta{j + 1}"})
        (line,) = ax.plot(*_gaps(t, wrap_deg(ep.theta[:, j])), **style)
        if np.isfinite(ep.hint[:, j]).any():
            ax.plot(*_gaps(t, wrap_deg(ep.hint[:, j])), ":", color=line.get_color(), lw=0.9)
    if many:
        bar = ax.figure.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax,
                                 pad=0.02, fraction=0.05)
        bar.set_label("joint (theta_j: colour)")
    if np.isfinite(ep.hint).any():
        ax.plot([], [], ":", color="0.3", lw=0.9, label="hint theta_h (dotted)")
    k = first_contact(ep)
    if k is not None:
        ax.axvline(k, color="magenta", lw=1.0, ls="-.", label=f"contact (step {k})")
    ax.set_ylim(-185, 185)
    ax.set_yticks(range(-180, 181, 60))
    ax.set_xlabel("control step")
    ax.set_ylabel(_WRAPPED)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.17), ncol=3,
                  frameon=False)
    ax.grid(alpha=0.3)


def profiles_panel(ax: Any, ep: Episode, label: str = "(b)") -> None:
    """Panel ``label`` of an episode figure: :func:`draw_joint_profiles` under a title
    that says which line is which."""
    draw_joint_profiles(ax, ep)
    key = "(solid: theta, dotted: hint theta_h)" if np.isfinite(ep.hint).any() else "(no hint)"
    ax.set_title(_fill(f"{label} joint angle profiles {key}", ax), fontsize=_TITLE_PT)


def _save(fig: Any, path: str | Path) -> Path:
    p = Path(path)
    try:
        fig.savefig(p, dpi=130, bbox_inches="tight")
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
    finally:
        _plt().close(fig)
    return p


def check_image_type(path: str | Path, label: str = "") -> None:
    """Raise if a figure cannot be written to ``path``: no matplotlib
    (:class:`~hintik.errors.ConfigError`), or a suffix matplotlib writes no image of
    (:class:`~hintik.errors.OutputError`); ``label`` (a flag) starts the message."""
    try:
        from matplotlib.backend_bases import FigureCanvasBase
    except ImportError:
        raise ConfigError(f"{label or 'figures'} need{'s' if label else ''} matplotlib: "
                          "pip install 'hintik[plot]'") from None
    kinds = FigureCanvasBase.get_supported_filetypes()
    ext = Path(path).suffix.lower().lstrip(".")
    if ext and ext not in kinds:
        where = f"{label} {path}" if label else str(path)
        raise OutputError(f"{where}: unknown image type {ext!r}; use one of: png, pdf, svg")


def plot_episode(ep: Episode, space: Space, path: str | Path, *, title: str | None = None) -> Path:
    """A figure like Figs. 8-10: (a) configurations in the space, (b) joint profiles.

    ``title`` (default: :func:`episode_title`) heads panel (a); it is wrapped to fit.
    """
    plt = _plt()
    fig, (a, b) = plt.subplots(
        1, 2, figsize=(12, 5.2), gridspec_kw={"width_ratios": [1.15, 1]}
    )
    sm = draw_episode(a, ep, space, title=title, legend=True)
    fig.colorbar(sm, ax=a, label="control step (arm snapshots)", shrink=0.75, pad=0.02)
    profiles_panel(b, ep)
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
    """Many runs side by side (the suite's figure grid), with one legend and one
    start-to-end colour key for all panels."""
    plt = _plt()
    rows = max(1, -(-len(episodes) // cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), squeeze=False)
    handles: dict[str, Any] = {}
    for k, ax in enumerate(axes.flat):
        if k < len(episodes):
            draw_episode(
                ax, episodes[k], spaces[k], legend=False,
                title=None if titles is None else titles[k],
            )
            ax.set_xlabel("")
            ax.set_ylabel("")
            for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
                handles.setdefault(lab.split(" (step")[0], h)  # one "contact" entry
        else:
            ax.axis("off")
    fig.tight_layout(rect=(0, 0.04, 0.94, 1))
    sm = plt.cm.ScalarMappable(norm=plt.Normalize(0, 1), cmap=_CMAP)
    cb = fig.colorbar(sm, cax=fig.add_axes((0.95, 0.15, 0.012, 0.7)), ticks=[0, 1])
    cb.ax.set_yticklabels(["start", "end"])
    cb.set_label("arm snapshot: time in the run")
    fig.legend(list(handles.values()), list(handles), loc="lower center", ncol=len(handles),
               fontsize=8, frameon=False)
    return _save(fig, path)


def plot_hints(ep: Episode, path: str | Path) -> Path:
    """The hint generator's profiles theta_h along a run beside the joints that followed."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    draw_joint_profiles(ax, ep)
    ax.set_title(
        _fill(
            f"hint {ep.hint_name} ({ep.robot} in {ep.space}, {ep.controller}): "
            "theta_h (dotted) and theta (solid)"
            if np.isfinite(ep.hint).any()
            else f"{ep.robot} in {ep.space}, {ep.controller}: no hint generator, theta only",
            ax,
        ),
        fontsize=_TITLE_PT,
    )
    fig.tight_layout()
    return _save(fig, path)


def _example32_panel(ax: Any, ex: Example32Result, case: int | None) -> None:
    r = math.sqrt(PAPER_CASES[0][0])
    t = np.linspace(0, 2 * np.pi, 2000)
    ax.plot(r * np.cos(t), r * np.sin(t), color="0.55", lw=1, label="solutions: x^2 + y^2 = 31.25")
    for c in (0, 1) if case is None else (case,):
        out = (ex.case1, ex.case2)[c]
        _, xh, yh = PAPER_CASES[c]
        p = PAPER_OUTPUTS[c]
        ax.plot(xh, yh, "k+", ms=11, mew=1.5, label="hint (x_h, y_h)")
        ax.plot(*out, "o", color="tab:blue", ms=6, label="hintik's output (x, y)")
        ax.plot(*p, "x", color="tab:red", ms=8, mew=2, label="the paper's output")
        if case is not None:
            cx, cy = (xh + out[0] + p[0]) / 3, (yh + out[1] + p[1]) / 3
            ax.set_xlim(cx - 0.45, cx + 0.45)
            ax.set_ylim(cy - 0.45, cy + 0.45)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.grid(alpha=0.3)


def plot_example32(ex: Example32Result, path: str | Path) -> Path:
    """Example 3.2: the circle of solutions, the two hints, hintik's and the paper's
    outputs; (a) the whole circle, (b) and (c) each case close up; legend below."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(12, 4.6), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    _example32_panel(axes[0], ex, None)
    axes[0].set_title(
        _fill("(a) Example 3.2 (eq. 9): z = 31.25; each hint selects a point of the circle\n"
              f"(trained on {ex.n_samples} samples, {ex.epochs} Rprop epochs, {ex.hints} hints "
              f"of sigma {ex.hint_noise:g}, seed {ex.seed})", axes[0]),
        fontsize=_TITLE_PT,
    )
    for c in (0, 1):
        _example32_panel(axes[c + 1], ex, c)
        (x, y), z, p = (ex.case1, ex.case2)[c], (ex.case1_z, ex.case2_z)[c], PAPER_OUTPUTS[c]
        axes[c + 1].set_title(
            _fill(f"({'bc'[c]}) case {c + 1}, hint ({PAPER_CASES[c][1]:g}, "
                  f"{PAPER_CASES[c][2]:g}), close up\nhintik ({x:.3f}, {y:.3f}), "
                  f"x^2 + y^2 = {z:.2f}\npaper ({p[0]}, {p[1]})", axes[c + 1]),
            fontsize=_TITLE_PT,
        )
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    h, lab = axes[0].get_legend_handles_labels()
    fig.legend(h[:4], lab[:4], loc="lower center", ncol=4, fontsize=8, frameon=False)
    return _save(fig, path)
