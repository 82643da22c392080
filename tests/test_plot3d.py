"""Tests of the 3-D figures and the interactive page (hintik.plot3d).

The geometry is checked against independent references (the distance to the
centerline polyline, trimesh's closest points); the static figure by where its pixels
are (the arm's frame origins projected with matplotlib's own camera, coloured by
step); the page by its structure and, in a real headless Chromium (the system
package; skipped where there is none), by its console and its screenshot.
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import hintik
from hintik.errors import HintikError, OutputError, SpaceError
from hintik.plot3d import (
    ARM_HTML,
    bulkhead_surface,
    contact_point_3d,
    draw_episode_3d,
    episode_figure_html,
    figure_3d,
    plot_episode_3d,
    snapshot_steps,
    tube_surface,
    wall_quads,
    write_html,
)
from hintik.sim.metrics import EpisodeMetrics
from hintik.sim.result import Episode

sys.path.insert(0, str(Path(__file__).parent))
from headless import Browser, chromium  # noqa: E402
from pipe_reference import polyline_distance, random_centerline  # noqa: E402

pytest.importorskip("matplotlib")

#: a pipe of diameter 0.2 from the mouth (0.5, 0, 0) along +x, then a 90 deg left turn
PIPE = hintik.pipe([[0.5, 0.0, 0.0], [1.5, 0.0, 0.0], [1.5, 0.8, 0.0]], 0.2, name="ell")
#: a straight planar tube of diameter 1 along +x from x = 1
TUBE = hintik.tube([[1.0, 0.0], [6.0, 0.0]], 1.0, name="straight")
#: a unit cube's 12 triangles, as a mesh space would give them
CUBE = hintik.mesh(
    np.array([[x, y, z] for x in (1.0, 2.0) for y in (-0.5, 0.5) for z in (-0.5, 0.5)]),
    np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
              [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]),
    1.0, name="cube")


def _episode(joints: np.ndarray, clearance: np.ndarray, space: str = "ell") -> Episode:
    """An episode around hand-made frame origins ``(T+1, F, 3)``."""
    T = len(joints)
    theta = np.linspace(0.0, 1.0, T)[:, None] * np.arange(1, joints.shape[1])[None]
    collided = bool((clearance <= 0).any())
    m = EpisodeMetrics(collided=collided, min_clearance=float(clearance.min()),
                       tracking_max=0.0, tracking_rms=0.0, depth=0.3, max_joint_step=0.01,
                       psi_ratio_max=np.zeros(theta.shape[1]), steps=T - 1)
    return Episode(
        theta=theta, joints=joints, target=joints[:, -1].copy(),
        hint=np.full_like(theta, np.nan), iters=np.zeros(T), clearance=clearance,
        path=np.array([[0.4, 0.0, 0.0], [1.4, 0.0, 0.0], [1.5, 0.7, 0.0]]),
        status="collided" if collided else "blocked", reason="" if collided else "reach",
        metrics=m, robot="hand3", space=space, controller="pinv", hint_name="none",
        psi_e=0.0, frame_names=[f"f{k}" for k in range(joints.shape[1])],
    )


def _fan(steps: int = 5) -> np.ndarray:
    """A 2-link arm turned about z by 0, 20, ... deg: 0.5 m to the elbow, 0.4 m on (up
    by 0.2 m); every snapshot far from the others."""
    a = np.radians(20.0 * np.arange(steps))
    u = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
    j = np.zeros((steps, 3, 3))
    j[:, 1] = 0.5 * u
    j[:, 2] = 0.9 * u + [0.0, 0.0, 0.2]
    return j


def _reach(steps: int = 40) -> np.ndarray:
    """A 3-link arm whose tip goes from x = 0.3 to 1.3 along the pipe's axis; the
    elbows ride above it."""
    tip = np.linspace(0.3, 1.3, steps)
    j = np.zeros((steps, 4, 3))
    j[:, 1] = np.stack([0.3 * tip, 0 * tip, 0.25 + 0 * tip], 1)
    j[:, 2] = np.stack([0.7 * tip, 0 * tip, 0.1 + 0 * tip], 1)
    j[:, 3, 0] = tip
    return j


FAN = _episode(_fan(), np.full(5, 0.05))
REACH = _episode(_reach(), np.full(40, 0.04))


# ---------------------------------------------------------------- geometry
@pytest.mark.parametrize("seed", range(4))
def test_tube_surface_is_the_pipe_boundary(seed: int) -> None:
    """Every vertex lies at distance r from the centerline (the boundary of the free
    space, corners and cap included), and every boundary point is within the chord
    error of the surface (trimesh's closest points on its triangles)."""
    trimesh = pytest.importorskip("trimesh")
    rng = np.random.default_rng(seed)
    c = random_centerline(rng, 3 + seed % 2)
    r = float(rng.uniform(0.08, 0.14))
    s = tube_surface(c, r)
    assert polyline_distance(s.reshape(-1, 3), c) == pytest.approx(r, abs=1e-9)
    R, A = s.shape[:2]
    q = np.arange(R - 1)[:, None] * A + np.arange(A - 1)[None]
    tri = np.concatenate([np.stack([q, q + A, q + A + 1], -1).reshape(-1, 3),
                          np.stack([q, q + A + 1, q + 1], -1).reshape(-1, 3)])
    mesh = trimesh.Trimesh(s.reshape(-1, 3), tri, process=False)
    # boundary points: off a segment's axis square to it, and off a corner or the end
    k = rng.integers(len(c) - 1, size=2000)
    t = (c[k + 1] - c[k]) / np.linalg.norm(c[k + 1] - c[k], axis=1, keepdims=True)
    u = rng.normal(size=(2000, 3))
    u -= (u * t).sum(1, keepdims=True) * t
    side = c[k] + rng.uniform(size=(2000, 1)) * (c[k + 1] - c[k])
    u = np.concatenate([u, rng.normal(size=(2000, 3))])
    p = np.concatenate([side, c[rng.integers(1, len(c), size=2000)]])
    p = p + r * u / np.linalg.norm(u, axis=1, keepdims=True)
    past = (p - c[0]) @ (c[1] - c[0]) > 0
    p = p[past & (polyline_distance(p, c) >= r * (1 - 1e-12))][::4]
    assert len(p) > 300
    _, dist, _ = trimesh.proximity.closest_point_naive(mesh, p)
    assert dist.max() < 0.02 * r  # chords of 11.25 deg around, 10 deg along a turn


def test_bulkhead_and_walls() -> None:
    b = bulkhead_surface(np.array([0.5, 0.0, 0.0]), np.array([2.0, 0.0, 0.0]), 0.1)
    assert b.shape[0] == 2
    assert b[..., 0] == pytest.approx(0.5, abs=1e-12)  # the plane normal to the axis
    assert np.linalg.norm(b[0] - [0.5, 0, 0], axis=1) == pytest.approx(0.1, abs=1e-12)
    assert np.linalg.norm(b[1] - [0.5, 0, 0], axis=1) == pytest.approx(0.25, abs=1e-12)
    q = wall_quads(TUBE.walls, 0.2)
    assert q.shape == (len(TUBE.walls), 4, 3)
    assert q[:, :2, :2] == pytest.approx(TUBE.walls[:, :, :2])
    assert q[:, :, 2] == pytest.approx(np.array([-0.2, -0.2, 0.2, 0.2]) + TUBE.walls[:, :1, 2])


def test_snapshots_keep_the_first_and_the_last_step() -> None:
    assert snapshot_steps(5) == [0, 1, 2, 3, 4]
    s = snapshot_steps(301)
    assert s[0] == 0 and s[-1] == 300 and 24 <= len(s) <= 27
    assert snapshot_steps(10, every=4) == [0, 4, 8, 9]


def test_contact_point_in_a_pipe_is_the_deepest_point_of_the_arm() -> None:
    """A link from the axis out through the wall: its far end is deepest in the solid."""
    j = np.array([[[0.0, 0.0, 0.0], [0.7, 0.0, 0.0], [0.9, 0.0, 0.3]]])
    ep = _episode(j, np.zeros(1))
    assert contact_point_3d(ep, PIPE, 0) == pytest.approx([0.9, 0.0, 0.3], abs=1e-12)
    assert contact_point_3d(ep, CUBE, 0) is None
    planar = _episode(np.array([[[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [2.0, 0.7, 0.0]]]),
                      np.zeros(1))
    assert contact_point_3d(planar, TUBE, 0) == pytest.approx([2.0, 0.5, 0.0], abs=1e-9)


# ---------------------------------------------------------------- the static figure
def _pixel(fig: Any, ax: Any, point: np.ndarray) -> tuple[int, int]:
    """(row, column) in the canvas of a 3-D point, through the axes' own camera."""
    from mpl_toolkits.mplot3d import proj3d

    x, y, _ = proj3d.proj_transform(*point, ax.get_proj())
    dx, dy = ax.transData.transform((x, y))
    return int(round(fig.canvas.get_width_height()[1] - dy)), int(round(dx))


def _nearest(img: np.ndarray, rc: tuple[int, int], colour: np.ndarray) -> float:
    """The least colour distance to ``colour`` in the 5 x 5 pixels about ``rc``."""
    r, c = rc
    patch = img[r - 2:r + 3, c - 2:c + 3, :3].reshape(-1, 3)
    return float(np.linalg.norm(patch - colour, axis=1).min())


def test_the_arm_is_drawn_where_it_is_in_its_step_colour() -> None:
    """Each snapshot's link midpoints, projected by the axes' camera, show that
    snapshot's viridis colour, and no other snapshot's; hidden, the colour goes."""
    import matplotlib.pyplot as plt

    fig, ax = figure_3d(FAN, PIPE)
    fig.set_dpi(200)  # lines 3 px wide: their middle pixels are not blended
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba(), dtype=float)[..., :3] / 255.0
    cmap = plt.get_cmap("viridis")
    arm = [ln for ln in ax.lines if ln.get_marker() == "o" and len(ln.get_data_3d()[0]) == 3]
    assert len(arm) == 5
    for t, line in enumerate(arm):
        assert np.stack(line.get_data_3d(), 1) == pytest.approx(FAN.joints[t])
        for mid in (FAN.joints[t, :-1] + FAN.joints[t, 1:]) / 2:
            rc = _pixel(fig, ax, mid)
            # drawn with alpha 0.9: within 0.1 * sqrt(3) of the colour over any background
            d = [_nearest(img, rc, np.array(cmap(k / 4)[:3])) for k in range(5)]
            assert d[t] < 0.18 and int(np.argmin(d)) == t, (t, mid, d)
    rc = _pixel(fig, ax, (FAN.joints[4, 0] + FAN.joints[4, 1]) / 2)
    arm[4].set_visible(False)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba(), dtype=float)[..., :3] / 255.0
    assert _nearest(img, rc, np.array(cmap(1.0)[:3])) > 0.3
    plt.close(fig)


def test_axes_share_one_scale_and_hold_everything() -> None:
    import matplotlib.pyplot as plt

    for space in (PIPE, TUBE, CUBE):
        fig, ax = figure_3d(REACH, space)
        lims = np.array([ax.get_xlim(), ax.get_ylim(), ax.get_zlim()])
        span = lims[:, 1] - lims[:, 0]
        box = np.asarray(ax.get_box_aspect(), dtype=float)
        assert span / box == pytest.approx(np.full(3, span[0] / box[0]), rel=1e-9)
        pts = REACH.joints.reshape(-1, 3)
        assert (pts >= lims[:, 0]).all() and (pts <= lims[:, 1]).all()
        plt.close(fig)


def test_spaces_are_drawn() -> None:
    """The pipe as a surface of the tube's rings and the bulkhead, the cube's 12
    triangles, the planar walls' strips; an unknown kind is refused in one line."""
    import matplotlib.pyplot as plt
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure()
    for k, (space, polys) in enumerate(
            ((PIPE, None), (CUBE, 12), (TUBE, len(TUBE.walls)))):
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        draw_episode_3d(ax, REACH, space)
        fig.canvas.draw()
        coll = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
        if polys is None:
            rings = tube_surface(PIPE.centerline, PIPE.radius)
            assert len(coll) == 2  # the tube and the bulkhead
            assert len(coll[0].get_paths()) == (len(rings) - 1) * (len(rings[0]) - 1)
        else:
            assert [len(c.get_paths()) for c in coll] == [polys]
    plt.close(fig)
    with pytest.raises(SpaceError, match="kind 'voxels'"):
        contact_point_3d(REACH, SimpleNamespace(kind="voxels", name="v"), 0)


MAGIC = {"png": b"\x89PNG", "pdf": b"%PDF", "svg": b"<?xml"}


@pytest.mark.parametrize("ext", sorted(MAGIC))
def test_plot_episode_3d_writes_by_suffix(tmp_path: Path, ext: str) -> None:
    ep = _episode(_reach(), np.r_[np.full(30, 0.04), np.zeros(10)])  # collided at step 30
    p = plot_episode_3d(ep, PIPE, tmp_path / f"r.{ext}", title="a title " * 20)
    assert p.read_bytes().startswith(MAGIC[ext])
    if ext == "png":
        from PIL import Image

        img = np.asarray(Image.open(p).convert("RGB"))
        assert img.shape[1] > 1000 and len(np.unique(img.reshape(-1, 3), axis=0)) > 500
        magenta = (img[..., 0] > 230) & (img[..., 1] < 40) & (img[..., 2] > 230)
        assert magenta.sum() > 50  # the arm at its first contact, and the contact cross


def test_plot_episode_3d_unwritable_or_unknown_type(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match="cannot write"):
        plot_episode_3d(REACH, PIPE, tmp_path / "no" / "r.png")
    with pytest.raises(OutputError, match="unknown image type 'docx'; use one of: png"):
        plot_episode_3d(REACH, PIPE, tmp_path / "r.docx")


def test_a_run_of_one_state_draws(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An episode stopped before its first step (T = 0) still has a figure and a page."""
    pytest.importorskip("plotly")
    import hintik.plot3d

    ep = _episode(_reach()[:1], np.full(1, 0.04))
    figs, save = [], hintik.plot3d._save
    monkeypatch.setattr(hintik.plot3d, "_save", lambda fig, path: (figs.append(fig),
                                                                   save(fig, path))[1])
    assert plot_episode_3d(ep, PIPE, tmp_path / "r.png").read_bytes().startswith(MAGIC["png"])
    ax = figs[0].axes[0]
    arm = [np.stack(ln.get_data_3d(), 1) for ln in ax.lines if ln.get_marker() == "o"
           and len(ln.get_data_3d()[0]) == 4]
    assert len(arm) == 1 and np.allclose(arm[0], ep.joints[0])  # the one pose, as given
    fig = episode_figure_html(ep, PIPE)
    assert [f.name for f in fig.frames] == ["0"] and len(fig.layout.sliders[0].steps) == 1


# ---------------------------------------------------------------- the page
def test_page_structure() -> None:
    """Frames move the arm through its steps (evenly spread, first and last kept), the
    slider has a step per frame, and the scene has one scale on all axes."""
    pytest.importorskip("plotly")
    fig = episode_figure_html(REACH, PIPE, max_frames=10)
    names = [f.name for f in fig.frames]
    assert names[0] == "0" and names[-1] == "39" and len(names) == 10
    arm = [d for d in fig.data if d.name == "arm"]
    assert len(arm) == 1 and arm[0].line.color == ARM_HTML
    for f in fig.frames:
        (d,) = f.data
        xyz = np.stack([d.x, d.y, d.z], 1)
        assert xyz == pytest.approx(REACH.joints[int(f.name)])
    assert np.stack([arm[0].x, arm[0].y, arm[0].z], 1) == pytest.approx(REACH.joints[-1])
    (slider,) = fig.layout.sliders
    assert [list(s.args[0]) for s in slider.steps] == [[n] for n in names]
    scene = fig.layout.scene
    span = np.array([np.ptp(scene[f"{a}axis"].range) for a in "xyz"])
    ratio = np.array([scene.aspectratio[a] for a in "xyz"])
    assert span / ratio == pytest.approx(np.full(3, span[0] / ratio[0]))
    surf = [d for d in fig.data if d.type == "surface"]
    assert np.stack([surf[0].x, surf[0].y, surf[0].z], -1) == pytest.approx(
        tube_surface(PIPE.centerline, PIPE.radius))
    hit = _episode(_reach(), np.r_[np.full(30, 0.04), np.zeros(10)])  # contact at step 30
    contact = [d for d in episode_figure_html(hit, PIPE).data if d.name.startswith("arm at")]
    assert contact[0].name == "arm at contact (step 30)"
    assert np.stack([contact[0].x, contact[0].y, contact[0].z], 1) == pytest.approx(
        hit.joints[30])
    mesh = episode_figure_html(REACH, CUBE)
    m = [d for d in mesh.data if d.type == "mesh3d"]
    assert np.stack([m[0].i, m[0].j, m[0].k], 1).tolist() == CUBE.faces.tolist()


def test_page_is_self_contained(tmp_path: Path) -> None:
    pytest.importorskip("plotly")
    p = write_html(REACH, TUBE, tmp_path / "r.html")
    text = p.read_text()
    assert not re.search(r"<script[^>]*\bsrc\s*=", text)
    assert not re.search(r"<link[^>]*\bhref\s*=", text)
    assert "Plotly.newPlot" in text and p.stat().st_size < 12e6


def test_without_plotly_one_line_names_the_extra(monkeypatch: pytest.MonkeyPatch,
                                                 tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "plotly", None)
    monkeypatch.setitem(sys.modules, "plotly.graph_objects", None)
    with pytest.raises(HintikError) as e:
        write_html(REACH, PIPE, tmp_path / "r.html")
    assert str(e.value) == "interactive pages need plotly: pip install 'hintik[plot]'"
    assert not (tmp_path / "r.html").exists()


def test_write_html_unwritable(tmp_path: Path) -> None:
    pytest.importorskip("plotly")
    with pytest.raises(OutputError, match="cannot write"):
        write_html(REACH, PIPE, tmp_path / "no" / "r.html")


def test_a_simulated_spatial_run_draws() -> None:
    """A real run: spatial7 from just before the mouth of pipe_bend60."""
    pytest.importorskip("plotly")
    import matplotlib.pyplot as plt

    space = hintik.Space.load("pipe_bend60")
    theta0 = np.radians([15.0, 108.6, 15.0, 110.6, -9.8, 88.9, -36.8])
    cfg = hintik.RunConfig(controller="pinv", max_steps=20)
    ep = hintik.simulate(hintik.Arm("spatial7"), space, theta0, cfg).episode(0)
    assert ep.joints.shape[1:] == (9, 3)
    fig, ax = figure_3d(ep, space)
    assert len([ln for ln in ax.lines if ln.get_marker() == "o"]) >= len(snapshot_steps(21))
    plt.close(fig)
    assert len(episode_figure_html(ep, space).frames) == len(ep.theta)


# ---------------------------------------------------------------- in a browser
_GD = "document.querySelector('.js-plotly-plot')"
_FRAME = "new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"


def _arm_pixels(img: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the arm's colour (within 40 of 255 per channel)."""
    rgb = np.array([int(ARM_HTML[k:k + 2], 16) for k in (1, 3, 5)])
    return np.abs(img.astype(int) - rgb).max(-1) <= 40


@pytest.mark.slow  # 10-60 s: Chromium parses plotly.js and draws WebGL on the CPU
def test_page_in_a_headless_browser(tmp_path: Path) -> None:
    """The page loads from the file with no console error and no request off the file;
    its screenshot shows the arm (pixels of its colour, gone when the arm trace is
    hidden), and the arm moves when the page animates to step 0."""
    pytest.importorskip("plotly")
    exe = chromium()
    if exe is None:
        if os.environ.get("CI"):  # .ci/run installs it: a skip there would hide the test
            pytest.fail("no Chromium on PATH in CI (.ci/run installs Debian's chromium)")
        pytest.skip("no Chromium on PATH (apt-get install chromium)")
    p = write_html(REACH, PIPE, tmp_path / "r.html").resolve()
    # a liveness guard, not a measure: the page took 40 s to load on a loaded 2-core
    # AMD EPYC VM (10 s on the Xeon this was written on)
    with Browser(exe, 1200, 900, timeout=180.0) as b:
        b.open(p.as_uri())
        assert b.evaluate(f"!!({_GD} && {_GD}._fullLayout)")
        shown = _arm_pixels(b.screenshot())
        arm = b.evaluate(f"{_GD}.data.findIndex(t => t.name === 'arm')")
        b.evaluate(f"Plotly.restyle({_GD}, {{visible: 'legendonly'}}, [{arm}]).then(() => true)")
        b.evaluate(_FRAME)
        hidden = _arm_pixels(b.screenshot())
        b.evaluate(f"Plotly.restyle({_GD}, {{visible: true}}, [{arm}]).then(() => true)")
        b.evaluate(f"Plotly.animate({_GD}, ['0'], {{frame: {{duration: 0, redraw: true}}, "
                   "transition: {duration: 0}, mode: 'immediate'}).then(() => true)")
        b.evaluate(_FRAME)
        first = _arm_pixels(b.screenshot())
        label = b.evaluate("document.querySelector('.slider-group text').textContent")
        errors, requests = list(b.errors), list(b.requests)
    assert errors == []
    assert requests and all(u.startswith(("file:", "data:", "blob:")) for u in requests)
    assert shown.sum() > 400, "the arm is not on the screenshot"
    assert hidden.sum() < 0.1 * shown.sum(), "the arm's colour is not the arm"
    assert first.sum() > 200
    moved = np.abs(np.argwhere(first).mean(0) - np.argwhere(shown).mean(0)).max()
    assert moved > 20, "the arm did not move to step 0"
    assert label == "control step 0"  # the slider follows the animation


def test_hintik_run_draws_a_spatial_run_in_3d_and_writes_the_page(
        tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    """``hintik run snake PIPE --plot --html``: the 3-D figure (not the planar one) and the
    page, from the pipe's suggested start pose; a bad suffix is refused before the run."""
    import hintik.plot3d
    from hintik.cli import main

    png, page = tmp_path / "s.png", tmp_path / "s.html"
    figs, save = [], hintik.plot3d._save
    monkeypatch.setattr(hintik.plot3d, "_save", lambda fig, path: (figs.append(fig),
                                                                   save(fig, path))[1])
    assert main(["run", "snake", "pipe_bend30", "--max-steps", "20", "--plot", str(png),
                 "--html", str(page)]) == 0
    text = page.read_text()
    assert png.read_bytes().startswith(MAGIC["png"]) and "control step" in text
    # the 3-D figure (not the planar one): the snake's 35 frames, the first snapshot at
    # the pipe's suggested start pose, by forward kinematics written apart from hintik's
    import independent

    ax = figs[0].axes[0]
    assert ax.name == "3d"
    arm = [np.stack(ln.get_data_3d(), 1) for ln in ax.lines if ln.get_marker() == "o"
           and len(ln.get_data_3d()[0]) == 35]
    snake = hintik.Arm("snake")
    chain = independent.urdf_chain(Path(snake.source).read_text(), snake.frame_names)
    th0 = np.radians(hintik.Space.load("pipe_bend30").start_poses["snake"])
    assert np.allclose(arm[0], independent.chain_points(chain, th0[None])[0], atol=1e-9)
    assert text.count("\"traces\":[") >= 10  # a frame per recorded step (21 here)
    capsys.readouterr()
    assert main(["run", "snake", "pipe_bend30", "--plot", str(tmp_path / "s.xyz")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--plot" in err and "unknown image type 'xyz'" in err and len(err.splitlines()) == 1
