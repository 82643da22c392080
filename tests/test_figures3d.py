"""Readable 3-D figures: tick labels apart, a colour bar for many joints, the view from
the pipe's bend plane, two orthographic views, spatial runs labelled with their hint.

What is drawn is read back from the axes (lines' data, labels, tick label boxes after a
draw), never judged by a file's size.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hintik
from hintik.plot3d import figure_3d
from hintik.sim.metrics import EpisodeMetrics
from hintik.sim.result import Episode

pytest.importorskip("matplotlib")


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _chain(n: int, T: int, mouth: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """``(T, n + 2, 3)`` frame origins: a chain from the origin to just before ``mouth``
    along ``axis``, wagging a little over the steps (not a run: a drawing's input)."""
    s = np.linspace(0.0, 1.0, n + 2)[:, None]
    out = []
    for t in range(T):
        end = mouth - (0.05 + 0.02 * t / max(1, T - 1)) * axis
        wag = 0.03 * math.sin(t) * np.sin(np.pi * s) * np.array([0.0, 0.0, 1.0])
        out.append(s * end + wag)
    return np.stack(out)


def _episode(joints: np.ndarray, space: str, n: int, *, hint: bool = False) -> Episode:
    T = len(joints)
    theta = np.linspace(-1.0, 1.0, n)[None] * np.linspace(0.1, 1.0, T)[:, None]
    m = EpisodeMetrics(collided=False, min_clearance=0.01, tracking_max=0.0,
                       tracking_rms=0.0, depth=-0.05, max_joint_step=0.01,
                       psi_ratio_max=np.zeros(n), steps=T - 1)
    return Episode(
        theta=theta, joints=joints, target=joints[:, -1].copy(),
        hint=theta + 0.1 if hint else np.full_like(theta, np.nan), iters=np.zeros(T),
        clearance=np.full(T, 0.01), path=joints[-1, -2:].copy(), status="max_steps",
        reason="", metrics=m, robot="chain", space=space, controller="pinv",
        hint_name="path3d" if hint else "none", psi_e=0.0,
        frame_names=[f"f{k}" for k in range(joints.shape[1])])


#: a pipe bent in the x-z plane (its bend plane's normal is y)
XZ = np.array([[0.6, 0.0, 0.6], [1.0, 0.0, 0.6], [1.3, 0.0, 0.9], [1.3, 0.0, 1.4]])


def _pipe(rot: np.ndarray, name: str = "bent") -> hintik.Pipe:
    return hintik.pipe(XZ @ rot.T, 0.2, name=name)


def _figure(ep: Episode, space):
    """The figure, drawn once; ``fig.drawn_boxes``: every text drawn -> its box on the
    canvas at the moment it was drawn (mplot3d moves tick labels while drawing)."""
    import matplotlib.pyplot as plt
    from matplotlib.text import Text

    fig, ax3 = figure_3d(ep, space)
    boxes: dict[int, object] = {}
    real = Text.draw

    def draw(self, renderer):
        real(self, renderer)
        if self.get_visible() and self.get_text():
            boxes[id(self)] = self.get_window_extent(renderer)

    Text.draw = draw
    try:
        fig.canvas.draw()
    finally:
        Text.draw = real
    fig.drawn_boxes = boxes
    return plt, fig, ax3


def _tick_boxes(fig, axis) -> list:
    """The boxes of the tick labels of ``axis`` as drawn."""
    return [fig.drawn_boxes[id(t.label1)] for t in axis.get_major_ticks()
            if id(t.label1) in fig.drawn_boxes]


#: bundled spaces whose y (or x) tick labels ran together before the ticks were spaced
#: by how long each side looks
CROWDED = ("pipe_deadend", "pipe_down90", "pipe_narrow", "pipe_up45", "mesh_duct")


@pytest.mark.parametrize("which", [0, 1, 2, *CROWDED])
def test_tick_labels_of_the_3d_axes_do_not_overlap(which: int | str) -> None:
    if isinstance(which, str):
        space = hintik.Space.load(which)
    else:
        rng = np.random.default_rng(which)
        space = _pipe(_rotation(rng.normal(size=3), rng.uniform(0, 0.6)))
    c = np.asarray(space.centerline)
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    ep = _episode(_chain(7, 6, c[0], u), space.name, 7)
    plt, fig, ax3 = _figure(ep, space)
    try:
        for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
            boxes = _tick_boxes(fig, axis)
            assert len(boxes) >= 2
            for i in range(len(boxes)):
                for j in range(i + 1, len(boxes)):
                    assert not boxes[i].overlaps(boxes[j]), (axis.axis_name, i, j)
    finally:
        plt.close(fig)


def test_many_joints_get_a_colour_bar_few_a_legend() -> None:
    space = _pipe(np.eye(3))
    c = np.asarray(space.centerline)
    for n, bar in ((32, True), (7, False)):
        ep = _episode(_chain(n, 5, c[0], np.array([1.0, 0, 0])), space.name, n, hint=True)
        plt, fig, _ = _figure(ep, space)
        try:
            # 3-D view, two orthographic views, profiles, the step colour bar (+ joints')
            assert len(fig.axes) == (6 if bar else 5)
            prof = next(a for a in fig.axes if a.get_title().startswith("(d)"))
            labels = prof.get_legend_handles_labels()[1]
            thetas = [lab for lab in labels if lab.startswith("theta")]
            joint_bars = [a for a in fig.axes if a.get_ylabel().startswith("joint (")]
            if bar:
                assert thetas == [] and len(joint_bars) == 1
                assert joint_bars[0].get_ylim() == pytest.approx((1, n))
                solid = [ln for ln in prof.lines if ln.get_linestyle() == "-"][:n]
                colours = {tuple(np.round(np.asarray(
                    __import__("matplotlib").colors.to_rgba(ln.get_color())), 6)) for ln in solid}
                assert len(colours) == n  # no colour repeats
                assert "hint theta_h (dotted)" in labels
            else:
                assert thetas == [f"theta{j + 1}" for j in range(n)] and joint_bars == []
        finally:
            plt.close(fig)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_view_looks_along_the_bend_planes_normal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rot = _rotation(rng.normal(size=3), rng.uniform(0, math.pi))
    space = _pipe(rot)
    normal = rot @ np.array([0.0, 1.0, 0.0])  # the bend plane was x-z before turning
    c = np.asarray(space.centerline)
    u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    ep = _episode(_chain(7, 4, c[0], u), space.name, 7)
    plt, fig, ax3 = _figure(ep, space)
    try:
        e, a = math.radians(ax3.elev), math.radians(ax3.azim)
        d = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        # along the normal, tilted 20 deg so that depth shows: never edge-on to the bends
        assert abs(float(d @ normal)) == pytest.approx(math.cos(math.radians(20.0)), abs=1e-6)
    finally:
        plt.close(fig)


def test_two_orthographic_views_show_the_arm_on_coordinate_planes() -> None:
    space = _pipe(np.eye(3))  # bends in x-z: first seen along y, then along the next axis
    ep = _episode(_chain(7, 4, XZ[0], np.array([1.0, 0, 0])), space.name, 7)
    plt, fig, _ = _figure(ep, space)
    try:
        views = [a for a in fig.axes if "orthographic" in a.get_title()]
        assert [v.get_title()[:3] for v in views] == ["(b)", "(c)"]
        assert "seen along y" in views[0].get_title()
        assert (views[0].get_xlabel(), views[0].get_ylabel()) == ("x [m]", "z [m]")
        for v in views:
            i, j = ("xyz".index(v.get_xlabel()[0]), "xyz".index(v.get_ylabel()[0]))
            drawn = [np.column_stack([ln.get_xdata(), ln.get_ydata()]) for ln in v.lines]
            for t in (0, len(ep.joints) - 1):  # the first and last snapshots, projected
                want = ep.joints[t][:, [i, j]]
                assert any(d.shape == want.shape and np.allclose(d, want) for d in drawn)
            assert v.get_aspect() == 1.0
    finally:
        plt.close(fig)


def test_spatial_runs_are_labelled_with_the_hint_that_ran() -> None:
    arm = hintik.Arm("spatial7")
    pipe = hintik.Space.load("pipe_bend60")
    th = np.radians([15.0, 108.6, 15.0, 110.6, -9.8, 88.9, -36.8])
    cfg = hintik.RunConfig(controller="hint-pinv", hint="path", max_steps=3)
    ep = hintik.simulate(arm, pipe, th, cfg).episode(0)
    assert ep.hint_name == "path3d"
    from hintik.plot import episode_title

    head = episode_title(ep, pipe).splitlines()[0]
    assert head.endswith("hint-pinv, path3d hint") and "(path hint)" not in head
    planar = hintik.simulate(hintik.Arm("planar3"), hintik.Space.load("planar3-bend45L"),
                             np.radians([165, -153, -11]), cfg).episode(0)
    assert planar.hint_name == "path"
