"""``hintik reproduce``: the paper's scenarios (Figs. 8-10) and example 3.2, with figures.

Each scenario runs with the default controller and, beside it, the paper's
network and fuzzy hints as written (``hint-nn-paper`` with ``fuzzy-paper``) for
comparison. ``summary.json`` holds, for ``fig8``, ``fig9``, ``fig10``, the
default run's status, collided, minimum clearance, tracking error, depth and
steps, and the as-written run's under ``as_written``; for ``example32`` the
outputs of ``case1`` and ``case2``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hintik.errors import OutputError

__all__ = ["reproduce", "as_written_config"]


def as_written_config() -> Any:
    """The paper as written: its network, its fuzzy hints, the bisector planner, no guard."""
    from hintik.loop import RunConfig
    from hintik.planner import PlannerConfig

    return RunConfig(
        controller="hint-nn-paper",
        hint="fuzzy-paper",
        planner=PlannerConfig(kind="bisector", corridor=None),
        guard=False,
    )


def _scenario_metrics(ep: Any) -> dict[str, Any]:
    s = ep.summary()
    return {
        k: s[k]
        for k in (
            "status",
            "reason",
            "collided",
            "min_clearance_m",
            "tracking_max_m",
            "tracking_rms_m",
            "depth_m",
            "steps",
            "max_joint_step_deg",
            "nn_iters_median",
            "controller",
            "hint",
        )
    }


def reproduce(out: Path, *, quick: bool = False, progress: bool = False) -> dict[str, Any]:
    """Run the paper's scenarios and example 3.2; write figures and ``summary.json`` to ``out``."""
    from hintik.arm import Arm
    from hintik.example32 import run_example32
    from hintik.loop import RunConfig, simulate
    from hintik.plot import plot_episode
    from hintik.scenarios import PAPER_SCENARIOS
    from hintik.space import Space

    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create folder ({exc.strerror})") from None
    summary: dict[str, Any] = {}
    items = list(PAPER_SCENARIOS.items())
    bar = _bar(len(items) + 1, progress)
    for key, sc in items:
        arm = Arm(sc.robot)
        space = Space.load(sc.space)
        th0 = np.radians(sc.theta0_deg)
        ep = simulate(arm, space, th0, RunConfig()).episode(0)
        plot_episode(
            ep,
            space,
            out / f"{key}.png",
            title=f"{key}: {sc.robot} in enclosed space {sc.space} ({ep.controller}, "
            f"{ep.hint_name} hint): {ep.status}"
            f"{' (' + ep.reason + ')' if ep.reason else ''}, depth "
            f"{ep.metrics.depth:.2f} m, clearance "
            f"{ep.metrics.min_clearance * 1e3:.0f} mm",
        )
        paper = simulate(arm, space, th0, as_written_config()).episode(0)
        plot_episode(paper, space, out / f"{key}_as_written.png")
        entry = _scenario_metrics(ep)
        entry["as_written"] = _scenario_metrics(paper)
        summary[key] = entry
        bar(key)
    ex = run_example32(epochs=150, n_samples=1000) if quick else run_example32()
    summary["example32"] = {
        "case1": {
            "input": [31.25, 5.0, 2.0],
            "output": list(ex.case1),
            "x2_plus_y2": ex.case1_z,
            "paper_output": [5.2031, 2.0727],
        },
        "case2": {
            "input": [31.25, -5.0, -2.0],
            "output": list(ex.case2),
            "x2_plus_y2": ex.case2_z,
            "paper_output": [-5.1696, -2.1231],
        },
        "hints": ex.hints,
        "hint_noise": ex.hint_noise,
        "epochs": ex.epochs,
        "n_samples": ex.n_samples,
        "seed": ex.seed,
    }
    _plot_example32(ex, out / "example32.png")
    bar("example32")
    clean = json.loads(json.dumps(summary, default=float), parse_constant=lambda c: None)
    (out / "summary.json").write_text(json.dumps(clean, indent=1, allow_nan=False) + "\n")
    return clean


def _plot_example32(ex: Any, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.6, 4.4))
    r = math.sqrt(31.25)
    t = np.linspace(0, 2 * np.pi, 400)
    ax.plot(r * np.cos(t), r * np.sin(t), color="0.6", lw=1, label="x^2 + y^2 = 31.25")
    for h, o, p, name in (
        ((5, 2), ex.case1, (5.2031, 2.0727), "case 1"),
        ((-5, -2), ex.case2, (-5.1696, -2.1231), "case 2"),
    ):
        ax.plot(*h, "k+", ms=10)
        ax.plot(*o, "o", color="tab:blue", label=f"{name}: hintik ({o[0]:.3f}, {o[1]:.3f})")
        ax.plot(*p, "x", color="tab:red", label=f"{name}: paper ({p[0]}, {p[1]})")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("Example 3.2: the hint selects the solution (+: hints)", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def _bar(total: int, enabled: bool):
    if not enabled:
        return lambda label: None
    try:
        from tqdm import tqdm
    except ImportError:
        return lambda label: None
    t = tqdm(total=total, desc="reproduce", unit="scenario")

    def step(label: str) -> None:
        t.set_postfix_str(label)
        t.update(1)
        if t.n >= total:
            t.close()

    return step
