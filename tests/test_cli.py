"""The command line's answer to bad input: exit status 2 and at most three short
lines on stderr, no traceback, no file left behind (issue 7); and that good input
still runs.

``main`` is called in-process (fast); one test runs ``python -m hintik.cli`` in a
subprocess to see what a user's terminal sees.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cases import ROBOT_PATHS, SPACE_CASES, SPACE_PATHS, URDF_CASES, Case, file_bytes, joint, robot

from hintik.cli import _parser, main
from hintik.robot.controllers import CONTROLLERS
from hintik.robot.hints import HINTS
from hintik.sim.spaces.tube import Space

ROOT = Path(__file__).resolve().parent.parent
START = "--theta0=165,-153,-11"  # planar3 at the mouth of the bundled tubes
TUBE = "planar3-bend45L"


def run_cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``hintik ARGS`` in-process: (exit status, stdout, stderr)."""
    try:
        rc = main(list(args))
    except SystemExit as exc:  # argparse's usage errors
        rc = exc.code if isinstance(exc.code, int) else 2
    out, err = capsys.readouterr()
    return rc, out, err


def assert_bad_input(rc: int, err: str, *needles: str) -> None:
    """Exit 2, at most three short lines on stderr, no traceback, naming ``needles``."""
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert 1 <= len(lines) <= 3, err
    assert all(len(line) <= 200 for line in lines), err
    assert "Traceback" not in err, err
    assert lines[0].startswith("hintik"), err
    for n in needles:
        assert n in err, (n, err)


def write(tmp_path: Path, name: str, data: str | bytes) -> str:
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return str(p)


CHAIN3 = [joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "c", "d")]
PLANAR3 = (ROOT / "robots" / "planar3.urdf").read_text()


def assert_one_line(rc: int, out: str, err: str, *needles: str, tmp: Path) -> None:
    """Bad input files: exit 2, one short line on stderr naming ``needles``, nothing on
    stdout; the test's temporary folder ``tmp`` does not count toward the line's length."""
    assert_bad_input(rc, err.replace(str(tmp), ""), *needles)
    assert len(err.strip().splitlines()) == 1, err
    assert out == ""


@pytest.mark.parametrize("case", [c.param for c in URDF_CASES if c.cli])
def test_bad_urdf(tmp_path: Path, capsys, case: Case) -> None:
    """Every case of tests/cases.py that the command line can express."""
    urdf = write(tmp_path, "bad.urdf", file_bytes(case))
    extra = ["--end-link", case.kwargs["end_link"]] if "end_link" in case.kwargs else []
    rc, out, err = run_cli(capsys, "run", urdf, TUBE, "--theta0=0,0,0", *extra)
    assert_one_line(rc, out, err, "bad.urdf", *case.needles, *case.cli_needles, tmp=tmp_path)


@pytest.mark.parametrize(("make", "needles"), [pytest.param(m, n, id=i) for i, m, n in ROBOT_PATHS])
def test_robot_path_errors(tmp_path: Path, capsys, monkeypatch, make, needles) -> None:
    rc, out, err = run_cli(capsys, "run", make(tmp_path, monkeypatch), TUBE, START)
    assert_one_line(rc, out, err, *needles, tmp=tmp_path)


def test_end_link(tmp_path: Path, capsys) -> None:
    hand = robot(*CHAIN3, joint("f1", "d", "e", "fixed"), joint("f2", "d", "f", "fixed"),
                 links=("a", "b", "c", "d", "e", "f"))  # fmt: skip
    urdf = write(tmp_path, "hand.urdf", hand)
    rc, _, err = run_cli(capsys, "run", urdf, TUBE, START)
    assert_bad_input(rc, err, "branches", "--end-link")
    rc, _, err = run_cli(capsys, "run", urdf, TUBE, START, "--end-link", "nowhere")
    assert_bad_input(rc, err, "'nowhere'", "end link")
    for end in ("d", "e"):  # e: f2 (d -> f) branches off the chain, and is ignored
        rc, out, err = run_cli(
            capsys, "run", urdf, "planar3-deadend", START, "--end-link", end, "--controller",
            "dls", "--max-steps", "3", "--json",
        )  # fmt: skip
        assert rc == 0, err
        assert json.loads(out.strip().splitlines()[-1])["steps"] <= 3


@pytest.mark.parametrize("case", [c.param for c in SPACE_CASES if c.cli])
def test_bad_space(tmp_path: Path, capsys, case: Case) -> None:
    """Every case of tests/cases.py."""
    space = write(tmp_path, "bad.json", file_bytes(case))
    rc, out, err = run_cli(capsys, "run", "planar3", space, START)
    assert_one_line(rc, out, err, "bad.json", *case.needles, tmp=tmp_path)


@pytest.mark.parametrize(("make", "needles"), [pytest.param(m, n, id=i) for i, m, n in SPACE_PATHS])
def test_space_path_errors(tmp_path: Path, capsys, monkeypatch, make, needles) -> None:
    rc, out, err = run_cli(capsys, "run", "planar3", make(tmp_path, monkeypatch), START)
    assert_one_line(rc, out, err, *needles, tmp=tmp_path)


THETA0 = {
    "too few": ("--theta0=165,-153", ("3 joints", "joint1", "got 2")),
    "too many": ("--theta0=1,2,3,4", ("3 joints", "got 4")),
    "empty": ("--theta0=", ("empty",)),
    "trailing comma": ("--theta0=1,2,3,", ("value 4", "empty")),
    "not a number": ("--theta0=165,abc,-11", ("value 2", "'abc'", "not a number")),
    "NaN": ("--theta0=165,nan,-11", ("value 2", "not finite")),
    "inf": ("--theta0=165,-153,1e999", ("value 3", "not finite")),
    "outside limits": ("--theta0=165,-400,-11", ("'joint2'", "-400 deg", "limits [-360, 360]")),
    "touching a wall": ("--theta0=0,0,0", ("touches a wall", TUBE, "link")),
    "crossing the mouth": ("--theta0=90,-90,0", ("touches a wall",)),
}


@pytest.mark.parametrize("case", sorted(THETA0))
def test_bad_theta0(tmp_path: Path, capsys, case: str) -> None:
    arg, needles = THETA0[case]
    out_file = tmp_path / "r.npz"
    rc, out, err = run_cli(capsys, "run", "planar3", TUBE, arg, "--out", str(out_file))
    assert_bad_input(rc, err, "--theta0", *needles)
    assert not out_file.exists()


def test_theta0_spaces_and_prismatic_metres(tmp_path: Path, capsys) -> None:
    slider = robot(
        joint("j1", "a", "b"),
        joint("j2", "b", "c"),
        '<joint name="slide" type="prismatic"><parent link="c"/><child link="d"/>'
        '<origin xyz="1 0 0"/><axis xyz="1 0 0"/>'
        '<limit lower="0" upper="0.5" effort="1" velocity="1"/></joint>',
    )
    urdf = write(tmp_path, "slider.urdf", slider)
    rc, _, err = run_cli(capsys, "run", urdf, TUBE, "--theta0=0 0 2", "--controller", "dls")
    assert_bad_input(rc, err, "'slide'", "2 m", "[0, 0.5] m")
    rc, _, err = run_cli(
        capsys, "run", urdf, "planar3-deadend", "--theta0=170, -160, 0.25", "--controller", "dls",
        "--max-steps", "2",
    )  # fmt: skip
    assert rc == 0, err


@pytest.mark.parametrize(
    ("option", "value", "needles"),
    [
        ("--controller", "hint-nnn", ("unknown controller", "'hint-nnn'", "hint-nn", "pinv")),
        ("--hint", "fuzzy", ("unknown hint generator", "'fuzzy'", "fuzzy-paper", "path")),
        ("--planner", "straight", ("unknown planner", "'straight'", "centered")),
        ("--device", "gpu9", ("--device", "'gpu9'")),
        ("--device", "cuda:7", ("--device", "'cuda:7'")),
        ("--max-steps", "0", ("--max-steps must be >= 1",)),
        ("--noise", "-1", ("noise",)),
        ("--depth", "nan", ("depth",)),
    ],
)
def test_bad_option_values(tmp_path: Path, capsys, option: str, value: str, needles) -> None:
    out_file = tmp_path / "r.npz"
    rc, _, err = run_cli(
        capsys, "run", "planar3", TUBE, START, option, value, "--out", str(out_file)
    )
    assert_bad_input(rc, err, *needles)
    assert not out_file.exists()


def test_output_paths_that_cannot_be_written(tmp_path: Path, capsys) -> None:
    (tmp_path / "folder").mkdir()
    cases = [
        ("--out", str(tmp_path / "no" / "r.npz"), "does not exist"),
        ("--out", str(tmp_path / "folder"), "folder"),
        ("--plot", str(tmp_path / "no" / "r.png"), "does not exist"),
        ("--plot", str(tmp_path / "folder"), "folder"),
        ("--plot", str(tmp_path / "r.xyz"), "'xyz'"),
    ]
    for option, path, needle in cases:
        if option == "--plot":
            pytest.importorskip("matplotlib")
        rc, out, err = run_cli(capsys, "run", "planar3", TUBE, START, option, path)
        assert_bad_input(rc, err, option, needle)
        assert out == ""  # it failed before running
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder"]


def test_plot_without_matplotlib(tmp_path: Path, capsys, monkeypatch) -> None:
    for mod in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.setitem(sys.modules, mod, None)
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    rc, out, err = run_cli(capsys, "run", "planar3", TUBE, START, "--plot", str(tmp_path / "r.png"))
    assert_bad_input(rc, err, "--plot", "matplotlib", "pip install")
    assert out == ""


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        ((), ("required",)),
        (("run",), ("required", "robot", "space")),
        # --theta0 may be left out where the space suggests a pose for the robot
        (("run", "planar4", TUBE), ("--theta0 is needed", "only for planar3", "'planar4'")),
        (("run", "planar3", TUBE, "--theta0", "-165,153,11"), ("--theta0=-10,20,30",)),
        (("run", "planar3", TUBE, START, "--seed", "x"), ("--seed",)),
        (("run", "planar3", TUBE, START, "--seed", str(2**70)), ("--seed",)),
        (("run", "planar3", TUBE, START, "--max-steps", "1.5"), ("--max-steps",)),
        (("run", "planar3", TUBE, START, "--bogus"), ("--bogus",)),
        (("fly",), ("'fly'",)),
    ],
)
def test_usage_errors_are_short(capsys, args, needles) -> None:
    rc, _, err = run_cli(capsys, *args)
    assert_bad_input(rc, err, *needles)


def test_internal_error_is_two_lines_not_a_traceback(capsys, monkeypatch) -> None:
    import hintik.sim.loop

    def broken(*args, **kwargs):
        raise RuntimeError("something\ninside broke")

    monkeypatch.setattr(hintik.sim.loop, "simulate", broken)
    monkeypatch.delenv("HINTIK_DEBUG", raising=False)
    rc, _, err = run_cli(capsys, "run", "planar3", TUBE, START)
    lines = err.strip().splitlines()
    assert rc == 1 and len(lines) == 2 and "Traceback" not in err, err
    assert "RuntimeError: something inside broke" in lines[0] and "HINTIK_DEBUG" in lines[1]
    monkeypatch.setenv("HINTIK_DEBUG", "1")
    with pytest.raises(RuntimeError, match="inside broke"):
        main(["run", "planar3", TUBE, START])


# ---------------------------------------------------------------- good input


def test_list(capsys) -> None:
    rc, out, _ = run_cli(capsys, "list", "--json")
    assert rc == 0
    info = json.loads(out)
    assert "planar3" in info["robots"] and "hint-nn" in info["controllers"]
    assert "path" in info["hints"] and TUBE in info["spaces"]


def test_a_run_that_goes_wrong_exits_0_with_a_truthful_status(tmp_path: Path, capsys) -> None:
    out_file = tmp_path / "r.npz"
    rc, out, err = run_cli(
        capsys, "run", "planar3", "planar3-deadend", START, "--controller", "pinv",
        "--out", str(out_file), "--json",
    )  # fmt: skip
    assert rc == 0 and err == "", err
    s = json.loads(out.strip().splitlines()[-1])
    assert (s["status"], s["reason"]) == ("blocked", "dead_end")
    with np.load(out_file) as z:
        assert str(z["status"]) == "blocked" and str(z["reason"]) == "dead_end"
        for key in ("theta", "joints", "target"):
            assert np.all(np.isfinite(z[key])), key


def test_a_run_with_a_plot(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("matplotlib")
    straight = {
        "name": "straight",
        "diameter": 1.0,
        "walls": [[[1.0, 0.5], [6.0, 0.5]], [[1.0, -0.5], [6.0, -0.5]]],
    }
    space = write(tmp_path, "straight.json", json.dumps(straight))
    plot = tmp_path / "r.png"
    import hintik.plot

    figs, save = [], hintik.plot._save
    monkeypatch.setattr(hintik.plot, "_save", lambda fig, path: (figs.append(fig),
                                                                 save(fig, path))[1])
    rc, out, err = run_cli(
        capsys, "run", "planar3", space, "--theta0=30,-60,30", "--controller", "pinv",
        "--plot", str(plot),
    )  # fmt: skip
    assert rc == 0, err
    assert "blocked (reach)" in out and plot.read_bytes().startswith(b"\x89PNG")
    # what is drawn: the file's two walls, and the arm first at the start pose, by hand
    # (planar3: three 1 m links, absolute angles 30, -30 and 0 deg)
    ax = figs[0].axes[0]
    lines = [np.asarray(ln.get_xydata()) for ln in ax.lines]
    for w in straight["walls"]:
        assert any(xy.shape == (2, 2) and np.allclose(xy, w) for xy in lines), w
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    start = [[0, 0], [0, 0], [c, s], [2 * c, 0], [2 * c + 1, 0]]
    arm = [xy for xy in lines if xy.shape == (5, 2)]
    assert np.allclose(arm[0], start, atol=1e-12)


def test_subprocess_bad_input_exits_2_without_traceback(tmp_path: Path) -> None:
    """What a terminal sees: no traceback, no warnings from numpy or yourdfpy."""
    urdf = write(tmp_path, "nan.urdf", PLANAR3.replace('xyz="1.0 0 0"', 'xyz="nan 0 0"', 1))
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    env.pop("HINTIK_DEBUG", None)
    p = subprocess.run(
        [sys.executable, "-m", "hintik.cli", "run", urdf, TUBE, START],
        capture_output=True,
        text=True,
        env=env,
        cwd=tmp_path,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    assert p.stdout == ""
    assert p.stderr.count("\n") == 1, p.stderr
    assert "Traceback" not in p.stderr and "Warning" not in p.stderr
    assert p.stderr.startswith("hintik: error: ") and "nan.urdf" in p.stderr
    assert "'joint2'" in p.stderr and "origin" in p.stderr


# ---------------------------------------------------------------- a newcomer's first commands
def test_run_without_theta0_uses_the_space_s_start_pose(capsys) -> None:
    rc, out, err = run_cli(capsys, "run", "planar3", TUBE, "--controller", "pinv",
                           "--max-steps", "3", "--json")
    assert rc == 0, err
    assert json.loads(out.strip().splitlines()[-1])["steps"] <= 3
    rc, out, err = run_cli(capsys, "bench", "planar3", TUBE, "--controller", "pinv",
                           "--batch", "2", "--steps", "2", "--json")
    assert rc == 0, err
    rc, out, err = run_cli(capsys, "list")
    assert rc == 0 and "planar3 --theta0=165,-153,-11: " in out and TUBE in out
    rc, out, _ = run_cli(capsys, "list", "--json")
    assert json.loads(out)["start_poses"][TUBE] == {"planar3": [165.0, -153.0, -11.0]}


@pytest.mark.parametrize(
    ("args", "needles"),
    [
        (("run", "planar33", TUBE, START), ("did you mean 'planar3'",)),
        (("run", "Planar3", TUBE, START), ("did you mean 'planar3'?",)),
        (("run", "planar3", "planar3-bend45", START), ("did you mean", "'planar3-bend45L'")),
        (("run", "planar3", TUBE, START, "--controller", "pinvv"),
         ("--controller:", "did you mean 'pinv'")),
        (("run", "planar3", TUBE, START, "--hint", "fuzy-paper"),
         ("--hint:", "did you mean 'fuzzy-paper'")),
        (("run", "planar3", TUBE, START, "--planner", "centred"), ("did you mean 'centered'",)),
        (("run", "planar3", TUBE, START, "--noise", "-1"), ("--noise must be >= 0",)),
        (("run", "planar3", TUBE, START, "--depth", "-2"), ("--depth must be positive",)),
        (("sweep", "examples/sweep.toml", "--dry-run", "--batch-size", "0"),
         ("--batch-size must be >= 1",)),
    ],
)
def test_names_get_suggestions_and_errors_use_flag_names(capsys, args, needles) -> None:
    rc, _, err = run_cli(capsys, *args)
    assert_bad_input(rc, err, *needles)
    assert "max_steps" not in err and "noise_std" not in err and "batch_size" not in err


def test_every_option_has_help_and_run_help_lists_every_name(capsys) -> None:
    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name in sub.choices:
        for action in sub.choices[name]._actions:
            assert action.help, f"hintik {name} {'/'.join(action.option_strings)} has no help"
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for n in (*HINTS, *CONTROLLERS, "bisector", "centered"):
        assert n in text, n
    for flag in ("--max-steps", "--device"):
        assert flag in text


@pytest.mark.parametrize(
    ("pose", "needles"),
    [([165, -153], ("3 joints", "got 2")), ([0, 0, 0], ("touches a wall",)),
     ([400, 0, 0], ("outside its limits",))],
)
def test_a_suggested_start_pose_that_does_not_fit(tmp_path: Path, capsys, pose, needles) -> None:
    data = json.loads(Space.load(TUBE).save(tmp_path / "t.json").read_text())
    data["start_poses"] = {"planar3": pose}
    space = write(tmp_path, "posed.json", json.dumps(data).encode())
    rc, _, err = run_cli(capsys, "run", "planar3", space)
    assert_bad_input(rc, err, "posed.json", "start_poses['planar3']", "--theta0", *needles)


def test_no_safety_runs_without_the_safety_settings(capsys) -> None:
    """``--no-safety`` is ``RunConfig.without_safety()``: the same episode as simulate with
    it, and not the default's."""
    import numpy as np

    import hintik
    rc, out, err = run_cli(capsys, "run", "planar3", "planar3-deadend", START, "--no-safety",
                           "--max-steps", "300", "--json")
    assert rc == 0, err
    got = json.loads(out.strip().splitlines()[-1])
    th = np.radians([float(v) for v in START.split("=", 1)[1].split(",")])
    ref = hintik.simulate(hintik.Arm("planar3"), hintik.Space.load("planar3-deadend"), th,
                          hintik.RunConfig(max_steps=300).without_safety()
                          ).episode(0).summary()
    plain = hintik.simulate(hintik.Arm("planar3"), hintik.Space.load("planar3-deadend"), th,
                            hintik.RunConfig(max_steps=300)).episode(0).summary()
    assert (got["status"], got["reason"], got["steps"]) == (ref["status"], ref["reason"],
                                                            ref["steps"])
    assert (plain["status"], plain["reason"], plain["steps"]) != (got["status"], got["reason"],
                                                                  got["steps"])
