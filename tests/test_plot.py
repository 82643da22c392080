"""Tests of the figures (hintik.plot): angle wrapping, the contact marker, and every
figure function on a collided and a non-collided episode (hand-built, no simulation)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hintik
from hintik.plot import (
    _gaps,
    contact_point,
    episode_title,
    first_contact,
    plot_episode,
    plot_example32,
    plot_grid,
    plot_hints,
    wrap_deg,
)
from hintik.sim.example32 import Example32Result
from hintik.sim.metrics import EpisodeMetrics
from hintik.sim.result import Episode

pytest.importorskip("matplotlib")

#: a straight tube of diameter 1 along +x from x = 1: walls y = +-0.5 for x in [1, 6]
TUBE = hintik.tube([[1.0, 0.0], [6.0, 0.0]], 1.0, name="straight")


def _episode(clearance: list[float], collided: bool) -> Episode:
    """A two-link arm (1 m, 1 m) whose second link turns up from the x axis by 0.1 rad
    a step; in a collided run its tip (2 cos, sin) ends on the wall y = 0.5 at step 4
    (sin(0.5236) = 0.5)."""
    T = len(clearance)
    a = np.linspace(0.0, np.radians(30.0), T)
    theta = np.stack([np.zeros(T), a], 1)
    joints = np.zeros((T, 3, 3))
    joints[:, 1, 0] = 1.0
    joints[:, 2, 0] = 1.0 + np.cos(a)
    joints[:, 2, 1] = np.sin(a)
    hint = np.full_like(theta, np.nan)
    hint[2:] = theta[2:] + 0.05
    m = EpisodeMetrics(
        collided=collided,
        min_clearance=float(min(clearance)),
        tracking_max=1e-4,
        tracking_rms=1e-5,
        depth=0.9,
        max_joint_step=float(a[1] - a[0]),
        psi_ratio_max=np.zeros(2),
        steps=T - 1,
    )
    return Episode(
        theta=theta, joints=joints, target=joints[:, -1], hint=hint, iters=np.ones(T),
        clearance=np.asarray(clearance, dtype=float),
        path=np.array([[1.0, 0.0, 0.0], [3.0, 0.0, 0.0]]),
        status="collided" if collided else "blocked", reason="" if collided else "reach",
        metrics=m, robot="hand2", space="straight", controller="pinv", hint_name="path",
        psi_e=0.0, frame_names=["base", "elbow", "tip"],
    )


COLLIDED = _episode([0.5, 0.4, 0.25, 0.1, 0.0], collided=True)
FREE = _episode([0.5, 0.45, 0.4, 0.35, 0.3], collided=False)


def test_wrap_deg_hand_values() -> None:
    rad = np.radians([0.0, 180.0, -180.0, 190.0, -190.0, 270.0, -195.0, 540.0, 359.0, -0.5])
    expect = [0.0, 180.0, 180.0, -170.0, 170.0, -90.0, 165.0, 180.0, -1.0, -0.5]
    assert wrap_deg(rad) == pytest.approx(expect, abs=1e-9)
    out = wrap_deg(np.radians(np.linspace(-1000, 1000, 2001)))
    assert (out > -180).all() and (out <= 180).all()
    assert np.isnan(wrap_deg([np.nan])).all()


def test_wrapped_lines_break_at_a_wrap() -> None:
    t, y = _gaps(np.arange(4), np.array([170.0, 179.0, -178.0, -170.0]))
    assert np.isnan(y[2]) and np.isnan(t[2]) and len(y) == 5
    t, y = _gaps(np.arange(3), np.array([10.0, 20.0, 30.0]))
    assert not np.isnan(y).any()


def test_first_contact_is_the_first_step_with_zero_clearance() -> None:
    assert first_contact(COLLIDED) == 4
    assert first_contact(FREE) is None
    ep = _episode([0.5, 0.0, 0.2, 0.0, 0.0], collided=True)
    assert first_contact(ep) == 1


def test_contact_point_is_where_the_arm_meets_the_wall() -> None:
    c = contact_point(COLLIDED, TUBE, 4)
    assert c[:2] == pytest.approx([1.0 + np.cos(np.radians(30)), 0.5], abs=1e-9)


def test_titles_name_the_outcome_and_the_contact() -> None:
    t = episode_title(COLLIDED, TUBE)
    assert "pinv, path hint" in t and "collided" in t and "contact at step 4" in t
    t = episode_title(FREE, TUBE, "fig0: as written (no guard)")
    assert t.startswith("fig0: as written (no guard)\n") and "blocked (reach)" in t
    assert "contact" not in t


def test_figures_of_a_collided_and_a_free_episode(tmp_path: Path) -> None:
    for name, ep in (("collided", COLLIDED), ("free", FREE)):
        for p in (
            plot_episode(ep, TUBE, tmp_path / f"{name}.png"),
            plot_episode(ep, TUBE, tmp_path / f"{name}_t.png", title="a title " * 30),
            plot_hints(ep, tmp_path / f"{name}_hints.png"),
        ):
            assert p.stat().st_size > 0
    grid = plot_grid([COLLIDED, FREE, FREE], [TUBE] * 3, tmp_path / "grid.png", cols=2)
    assert grid.stat().st_size > 0


def test_example32_figure(tmp_path: Path) -> None:
    ex = Example32Result(
        case1=(5.15, 2.14), case2=(-5.24, -2.0), case1_z=31.1, case2_z=31.4,
        train_loss=0.01, hints="noisy", hint_noise=0.5, n_samples=10, epochs=1, seed=0,
    )
    assert plot_example32(ex, tmp_path / "ex.png").stat().st_size > 0
