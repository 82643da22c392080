"""Results come back: ``Episode.load`` reads what ``Episode.to_npz`` wrote, every field
exactly, and ``hintik plot`` draws a saved run without running it again."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import hintik
from hintik.cli import main
from hintik.errors import ConfigError
from hintik.sim.result import Episode


@pytest.fixture(scope="module")
def planar_ep() -> Episode:
    arm = hintik.Arm("planar3")
    space = hintik.Space.load("planar3-bend45L")
    cfg = hintik.RunConfig(controller="hint-nn", hint="path", max_steps=12)
    return hintik.simulate(arm, space, np.radians([165, -153, -11]), cfg).episode(0)


@pytest.fixture(scope="module")
def pipe_ep() -> Episode:
    arm = hintik.Arm("spatial7")
    pipe = hintik.Space.load("pipe_bend60")
    th = np.radians([15.0, 108.6, 15.0, 110.6, -9.8, 88.9, -36.8])
    return hintik.simulate(arm, pipe, th, hintik.RunConfig(controller="pinv", max_steps=8)
                           ).episode(0)


def _same(a: object, b: object, where: str) -> None:
    """``a`` and ``b`` equal exactly: arrays in dtype, shape and every bit (NaN where
    NaN), floats as the same double, dataclasses field by field."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, float):
        assert isinstance(b, float), where
        assert (math.isnan(a) and math.isnan(b)) or a == b, where
    else:
        assert type(a) is type(b) and a == b, where


@pytest.mark.parametrize("which", ["planar_ep", "pipe_ep"])
def test_load_gives_back_every_field(which: str, tmp_path: Path,
                                     request: pytest.FixtureRequest) -> None:
    ep = request.getfixturevalue(which)
    path = ep.to_npz(tmp_path / "r.npz")
    back = hintik.Episode.load(path)
    _same(ep, back, "episode")
    assert {f.name for f in dataclasses.fields(Episode)} >= {"theta", "metrics", "psi_e"}
    # the hint of a spatial run is named by what ran
    assert back.hint_name == ("path" if which == "planar_ep" else "none")


def test_load_reads_a_file_from_before_the_episode_key(planar_ep: Episode, tmp_path: Path
                                                      ) -> None:
    p = tmp_path / "old.npz"
    np.savez_compressed(p, **{k: getattr(planar_ep, k) for k in
                              ("theta", "joints", "target", "hint", "iters", "clearance", "path")},
                        status=np.array(planar_ep.status), reason=np.array(planar_ep.reason),
                        frame_names=np.array(planar_ep.frame_names),
                        metrics=np.array(json.dumps(planar_ep.summary())))
    back = Episode.load(p)
    assert np.array_equal(back.theta, planar_ep.theta) and back.status == planar_ep.status
    assert back.metrics.min_clearance == planar_ep.metrics.min_clearance
    assert back.metrics.max_joint_step == pytest.approx(planar_ep.metrics.max_joint_step,
                                                        rel=1e-12)
    assert back.robot == "planar3" and back.frame_names == planar_ep.frame_names


@pytest.mark.parametrize(("make", "needle"), [
    (lambda d: d / "none.npz", "no such file"),
    (lambda d: (d / "t.txt").write_text("hello") and d / "t.txt", "not a .npz result"),
    (lambda d: np.savez(d / "x.npz", a=np.zeros(2)) or d / "x.npz", "not a hintik result"),
    (lambda d: d / "results.parquet", "read_results"),
])
def test_load_refuses_what_is_no_result(tmp_path: Path, make, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle) as exc:
        Episode.load(make(tmp_path))
    assert "\n" not in str(exc.value)


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        rc = main(list(args))
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return rc, out, err


def test_plot_command_draws_a_saved_planar_run(planar_ep: Episode, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    res = planar_ep.to_npz(tmp_path / "r.npz")
    seen = []
    real = plt.Figure.savefig

    def keep(fig, *args, **kw):  # what is drawn, before the figure is closed
        seen.append([[(np.asarray(ln.get_xdata(), float), np.asarray(ln.get_ydata(), float),
                       ln.get_label()) for ln in ax.lines] for ax in fig.axes])
        return real(fig, *args, **kw)

    plt.Figure.savefig = keep
    try:
        rc, out, err = _cli(capsys, "plot", str(res), "planar3-bend45L", str(tmp_path / "f.png"))
    finally:
        plt.Figure.savefig = real
    assert (rc, err) == (0, "") and "wrote" in out
    assert (tmp_path / "f.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the planar figure: the saved arm's start pose in (a), its joint angles in (b)
    (a, b, *_), = seen
    j0 = planar_ep.joints[0]
    assert any(x.shape == j0[:, 0].shape and np.allclose(x, j0[:, 0]) and np.allclose(y, j0[:, 1])
               for x, y, _ in a)
    labels = [lab for _, _, lab in b]
    assert [lab for lab in labels if lab.startswith("theta")] == ["theta1", "theta2", "theta3"]
    y1 = b[labels.index("theta1")][1]
    want = (np.degrees(planar_ep.theta[:, 0]) + 180.0) % 360.0 - 180.0
    assert np.allclose(np.abs(y1[np.isfinite(y1)][:1]), np.abs(want[:1]))


def test_plot_command_writes_3d_figures_and_pages(pipe_ep: Episode, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("plotly")
    res = pipe_ep.to_npz(tmp_path / "r.npz")
    rc, _, err = _cli(capsys, "plot", str(res), "pipe_bend60", str(tmp_path / "f.html"))
    assert (rc, err) == (0, "")
    page = (tmp_path / "f.html").read_text()
    assert "plotly" in page and "pipe_bend60" in page
    # the saved run's labels head it, one frame per step, the first and the last
    assert "spatial7 in pipe_bend60: pinv" in page
    T = len(pipe_ep.theta)
    assert all(f'"name":"{t}"' in page.replace(" ", "") for t in range(T))
    rc, _, err = _cli(capsys, "plot", str(res), "pipe_bend60", str(tmp_path / "f.svg"))
    assert (rc, err) == (0, "")
    assert "<svg" in (tmp_path / "f.svg").read_text()[:500]


@pytest.mark.parametrize(("args", "needle"), [
    (["missing.npz", "planar3-bend45L", "f.png"], "no such file"),
    (["RES", "nowhere-space", "f.png"], "nowhere-space"),
    (["RES", "planar3-bend45L", "f.xyz"], "unknown image type"),
    (["RES", "planar3-bend45L", "no/such/dir/f.png"], "does not exist"),
    (["RES"], "arguments are required"),
    (["results.parquet", "planar3-bend45L", "f.png"], "read_results"),
])
def test_plot_command_bad_input_is_one_line_and_exit_2(
        planar_ep: Episode, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch, args: list[str], needle: str) -> None:
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    planar_ep.to_npz(tmp_path / "r.npz")
    rc, out, err = _cli(capsys, "plot", *[a.replace("RES", "r.npz") for a in args])
    assert rc == 2 and out == "" and needle in err
    assert "Traceback" not in err and len(err.strip().splitlines()) <= 2
