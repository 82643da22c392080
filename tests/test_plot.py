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


@pytest.fixture
def drawn(monkeypatch: pytest.MonkeyPatch) -> list:
    """The figures the plot functions save, kept (still saved) to read what they draw."""
    import hintik.plot

    figs: list = []
    save = hintik.plot._save

    def keep(fig, path):
        figs.append(fig)
        return save(fig, path)

    monkeypatch.setattr(hintik.plot, "_save", keep)
    return figs


def xy_lines(ax) -> list[np.ndarray]:
    """Every line's ``(N, 2)`` data on the axes."""
    return [np.asarray(ln.get_xydata(), dtype=float) for ln in ax.lines]


def has_line(ax, xy: np.ndarray, **props) -> bool:
    """A line on ``ax`` draws exactly the points ``xy`` (with the given properties)."""
    xy = np.asarray(xy, dtype=float)
    return any(ln.get_xydata().shape == xy.shape and np.allclose(ln.get_xydata(), xy, atol=1e-12)
               and all(getattr(ln, f"get_{k}")() == v for k, v in props.items())
               for ln in ax.lines)


def arm_lines(ax, frames: int) -> list[np.ndarray]:
    """The arm snapshots: lines of ``frames`` points drawn with round markers."""
    return [np.asarray(ln.get_xydata()) for ln in ax.lines
            if ln.get_marker() == "o" and len(ln.get_xydata()) == frames]


def check_space_panel(ax, ep: Episode, walls: np.ndarray) -> None:
    """Panel (a): every wall drawn as its segment, the arm at its first and last step and
    at nothing it did not take, the planned path; the walls and the poses come from the
    hand-built data, not from hintik."""
    for w in walls:
        assert has_line(ax, w[:, :2]), w
    poses = arm_lines(ax, ep.joints.shape[1])
    assert len(poses) >= 2
    for pts in poses:  # each snapshot is a recorded pose
        assert any(np.allclose(pts, j[:, :2], atol=1e-12) for j in ep.joints)
    assert np.allclose(poses[0], ep.joints[0, :, :2]) and any(
        np.allclose(p, ep.joints[-1, :, :2]) for p in poses)
    assert has_line(ax, ep.path[:, :2], linestyle="--")


def check_profiles(ax, ep: Episode) -> None:
    """The joint profiles: theta_j [deg] over the steps (hand values: theta1 = 0, theta2
    from 0 to 30 deg) and the hint 0.05 rad above it from step 2 (dotted)."""
    T = len(ep.theta)
    a = np.linspace(0.0, 30.0, T)
    solid = [ln for ln in ax.lines if ln.get_linestyle() == "-" and len(ln.get_xdata()) == T]
    assert np.allclose(solid[0].get_ydata(), 0.0) and np.allclose(solid[1].get_ydata(), a)
    assert np.allclose(solid[1].get_xdata(), np.arange(T))
    dotted = [ln for ln in ax.lines if ln.get_linestyle() == ":" and len(ln.get_xdata()) == T]
    y = np.asarray(dotted[1].get_ydata(), dtype=float)
    assert np.isnan(y[:2]).all() and np.allclose(y[2:], a[2:] + np.degrees(0.05))


@pytest.mark.parametrize("name", ["collided", "free"])
def test_the_episode_figure_draws_the_walls_the_arm_and_the_profiles(
        name: str, tmp_path: Path, drawn: list) -> None:
    ep = COLLIDED if name == "collided" else FREE
    plot_episode(ep, TUBE, tmp_path / f"{name}.png")
    a, b = drawn[-1].axes[:2]
    check_space_panel(a, ep, TUBE.walls)
    check_profiles(b, ep)
    # the first contact: the arm at step 4 in magenta, a cross where its tip meets the
    # wall y = 0.5 (hand: x = 1 + cos 30 deg)
    magenta = [ln for ln in a.lines if ln.get_color() == "magenta"]
    if ep is COLLIDED:
        assert np.allclose(magenta[0].get_xydata(), ep.joints[4, :, :2])
        assert np.allclose(magenta[1].get_xydata(), [[1 + np.cos(np.radians(30)), 0.5]])
    else:
        assert magenta == []


def test_a_long_title_is_drawn_whole(tmp_path: Path, drawn: list) -> None:
    plot_episode(FREE, TUBE, tmp_path / "t.png", title="a title " * 30)
    text = drawn[-1].axes[0].get_title()
    assert text.replace("\n", " ").split() == ("a title " * 30).split()
    assert len(text.splitlines()) > 1  # wrapped to the panel


def test_the_hints_figure_draws_the_profiles(tmp_path: Path, drawn: list) -> None:
    plot_hints(COLLIDED, tmp_path / "h.png")
    check_profiles(drawn[-1].axes[0], COLLIDED)


def test_the_grid_draws_each_run_in_its_panel(tmp_path: Path, drawn: list) -> None:
    eps = [COLLIDED, FREE, FREE]
    plot_grid(eps, [TUBE] * 3, tmp_path / "grid.png", cols=2)
    axes = drawn[-1].axes
    for ax, ep in zip(axes[:3], eps, strict=True):
        check_space_panel(ax, ep, TUBE.walls)
    assert not axes[3].axison and len(axes[3].lines) == 0  # the fourth cell stays empty


def test_example32_figure(tmp_path: Path, drawn: list) -> None:
    ex = Example32Result(
        case1=(5.15, 2.14), case2=(-5.24, -2.0), case1_z=31.1, case2_z=31.4,
        train_loss=0.01, hints="noisy", hint_noise=0.5, n_samples=10, epochs=1, seed=0,
    )
    plot_example32(ex, tmp_path / "ex.png")
    whole, one, two = drawn[-1].axes[:3]
    circle = [xy for xy in xy_lines(whole) if len(xy) > 100][0]
    assert np.allclose((circle**2).sum(1), 31.25)  # eq. (9): x^2 + y^2 = 31.25
    # the paper's hints (5, 2) and (-5, -2), the outputs given, the paper's (eq. 9 ff.)
    for ax, hint, out, paper in ((one, (5, 2), ex.case1, (5.2031, 2.0727)),
                                 (two, (-5, -2), ex.case2, (-5.1696, -2.1231))):
        for ax_ in (whole, ax):
            assert has_line(ax_, [hint], marker="+") and has_line(ax_, [out], marker="o")
            assert has_line(ax_, [paper], marker="x")
