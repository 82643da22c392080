"""A newcomer's first commands: what the README says of them holds.

The as-written network is refused on spatial arms; ``hintik --help`` and ``hintik list``
start without torch, and ``list`` shows each space's kind and each robot's joints and
end link (checked against the full loaders); a command needing an extra says which
``pip install`` fixes it before any work; ``hintik bench`` takes a vendor URDF's end link
and sensor axis as ``hintik run`` does; help texts speak of the package, not its history.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import hintik
from hintik.catalog import robot_info
from hintik.cli import _parser, main
from hintik.cli import names as cli_names
from hintik.errors import ConfigError
from hintik.extras import missing
from hintik.robot.arm import Arm
from hintik.sim.spaces.tube import Space, bundled_spaces

ROOT = Path(__file__).resolve().parent.parent


def _one_line_error(capsys: pytest.CaptureFixture[str], rc: int, *needles: str) -> str:
    out, err = capsys.readouterr()
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hintik: error: "), err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# ---------------------------------------------------------------- the as-written network
def test_the_readme_s_refusal_of_the_as_written_network_on_spatial_arms(
        capsys: pytest.CaptureFixture[str]) -> None:
    text = " ".join((ROOT / "README.md").read_text().split())
    m = re.search(r"`(hintik run (\S+) (\S+) --controller hint-nn-paper)` is refused in one "
                  r"line \(exit status 2\)", text)
    assert m, "the README's sentence on hint-nn-paper and spatial arms"
    rc = main(m.group(1).split()[1:])
    _one_line_error(capsys, rc, "'hint-nn-paper'", "planar arms", "spatial", "'hint-nn'")
    # the Python API refuses it the same way, for any spatial arm; planar arms keep it
    for robot in ("snake", "spatial7"):
        with pytest.raises(ConfigError, match="hint-nn-paper"):
            hintik.OnlineIK(Arm(robot), hintik.RunConfig(controller="hint-nn-paper"))
    ik = hintik.OnlineIK(Arm("planar3"), hintik.RunConfig(controller="hint-nn-paper"))
    assert ik.controller.name == "hint-nn-paper"


def test_a_sweep_refuses_the_as_written_network_on_a_spatial_arm_before_any_batch(
        tmp_path: Path) -> None:
    from hintik.sweeps.spec import parse_sweep

    grid = {"controller": ["hint-nn", "hint-nn-paper"]}
    spatial = parse_sweep({"fixed": {"robot": "snake", "space": "pipe_helix"}, "grid": grid})
    with pytest.raises(ConfigError, match="'hint-nn-paper' is for planar arms .* snake is "
                                          "spatial"):
        hintik.sweep(spatial, tmp_path / "o", progress=False)
    assert not (tmp_path / "o" / "results.parquet").exists()
    planar = parse_sweep({"fixed": {"robot": "planar3", "space": "planar3-bend45L"},
                          "grid": grid})
    assert hintik.sweep(planar, None, dry_run=True, progress=False).ran == 2


# ---------------------------------------------------------------- a fast start
@pytest.mark.parametrize("argv", [["--help"], ["list"], ["list", "--json"], ["run", "--help"],
                                  ["bench", "--help"], ["sweep", "--help"]])
def test_help_and_list_start_without_torch(argv: list[str]) -> None:
    code = (
        "import contextlib, io, sys\n"
        "from hintik.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        f"        rc = main({argv!r})\n"
        "    except SystemExit as e:\n"
        "        rc = e.code\n"
        "print(rc, 'torch' in sys.modules, 'numpy' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                       timeout=60, env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["0", "False", "False"], (r.stdout, r.stderr)


def test_the_help_s_names_are_the_registries() -> None:
    from hintik.robot.controllers import CONTROLLERS
    from hintik.robot.hints import HINTS, make_hint
    from hintik.robot.planner import PLANNERS

    make_hint("path")  # registers the fuzzy generators
    assert cli_names.CONTROLLERS == tuple(sorted(CONTROLLERS))
    assert cli_names.HINTS == tuple(sorted(HINTS))
    assert cli_names.PLANNERS == tuple(sorted(PLANNERS))


# ---------------------------------------------------------------- hintik list
def test_list_shows_joints_end_links_and_kinds_as_the_loaders_find_them(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    for name in info["robots"]:  # the URDF's XML against pytorch-kinematics' chain
        arm = Arm(name)
        assert info["robot_info"][name] == {"joints": arm.dof, "end_link": arm.frame_names[-1]}
    assert info["robot_info"]["snake"]["joints"] == 32
    assert info["spaces"] == bundled_spaces()
    for name in info["spaces"]:
        space = Space.load(name)
        assert info["space_kinds"][name] == space.kind, name
        assert info["start_poses"].get(name, {}) == {r: list(p) for r, p in
                                                     space.start_poses.items()}, name
    kinds = set(info["space_kinds"].values())
    assert kinds == {"planar", "pipe", "mesh"}
    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "  snake: 32 joints, end link tool" in out
    assert "  spatial7: 7 joints, end link tool" in out
    line = next(x for x in out.splitlines() if x.startswith("  pipe ("))
    assert "pipe_helix" in line and "planar3-bend45L" not in line
    assert any(x.startswith("  planar tube (") and "planar3-bend45L" in x
               for x in out.splitlines())
    assert any(x.startswith("  mesh (1): mesh_duct") for x in out.splitlines())


def _branched_urdf(tmp_path: Path) -> Path:
    """planar3 with a camera on a fixed joint beside its tool: two leaves, as vendor
    URDFs have (fingers, flanges, sensor frames)."""
    text = (ROOT / "robots" / "planar3.urdf").read_text()
    extra = ('  <link name="camera"/>\n  <joint name="camera_joint" type="fixed">\n'
             '    <parent link="link3"/>\n    <child link="camera"/>\n'
             '    <origin xyz="0.5 0.1 0" rpy="0 0 0"/>\n  </joint>\n</robot>')
    path = tmp_path / "branched.urdf"
    path.write_text(text.replace("</robot>", extra))
    return path


def test_robot_info_of_a_tree_names_no_end_link(tmp_path: Path) -> None:
    info = robot_info(_branched_urdf(tmp_path))
    assert (info.name, info.joints, info.end_link) == ("planar3", None, None)
    assert robot_info(ROOT / "robots" / "planar3.urdf").joints == 3


# ---------------------------------------------------------------- extras up front
@pytest.mark.parametrize(
    ("argv", "gone", "needles"),
    [
        (["sweep", "examples/sweep.toml", "--out", "{tmp}/o"], "pyarrow",
         ("hintik sweep needs pyarrow", "pip install 'hintik[sweep]'")),
        (["sweep", "examples/sweep.toml", "--out", "{tmp}/o", "--backend", "ray"], "ray",
         ("--backend ray needs ray", "pip install 'hintik[ray]'")),
        (["sweep-report", "{tmp}/o"], "pyarrow", ("pip install 'hintik[sweep]'",)),
        (["reproduce", "--out", "{tmp}/o"], "matplotlib", ("pip install 'hintik[plot]'",)),
    ],
)
def test_a_missing_extra_is_named_before_any_work(
        argv: list[str], gone: str, needles: tuple[str, ...], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(ROOT)
    monkeypatch.setitem(sys.modules, gone, None)  # as if it were not installed
    assert missing([gone]) == [gone]
    rc = main([a.format(tmp=tmp_path) for a in argv])
    _one_line_error(capsys, rc, *needles)
    assert not (tmp_path / "o").exists()  # nothing was done


def test_extras_that_are_installed_are_not_missing() -> None:
    assert missing(["json", "argparse"]) == []
    assert missing(["no_such_module_hintik", "json"]) == ["no_such_module_hintik"]


# ---------------------------------------------------------------- words for users
def test_help_texts_speak_of_the_package_not_its_history(
        capsys: pytest.CaptureFixture[str]) -> None:
    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))
    texts = [_parser().format_help()] + [p.format_help() for p in sub.choices.values()]
    for text in texts:
        flat = " ".join(text.split())
        assert not re.search(r"\bissues? #?\d+", flat, flags=re.I), flat
        assert "before them" not in flat and "as hintik ran" not in flat


# ---------------------------------------------------------------- bench takes a vendor URDF
def test_bench_takes_end_link_and_sensor_axis_as_run_does(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import hintik.timing

    urdf = str(_branched_urdf(tmp_path))
    base = ["bench", urdf, "planar3-bend45L", "--theta0=165,-153,-11", "--controller", "pinv",
            "--batch", "2", "--steps", "2"]
    # several leaves and no --end-link: refused in one line naming the candidates
    _one_line_error(capsys, main(base), "camera", "tool")
    seen = {}
    real = hintik.timing.bench

    def spy(arm, space, theta, cfg, **kw):  # what the command hands the timing
        seen.update(end=arm.frame_names[-1], dof=arm.dof, axis=cfg.sensor.axis)
        return real(arm, space, theta, cfg, **kw)

    monkeypatch.setattr(hintik.timing, "bench", spy)
    rc = main([*base, "--end-link", "tool", "--sensor-axis", "z", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert seen == {"end": "tool", "dof": 3, "axis": "z"}
    assert json.loads(out.strip().splitlines()[-1])["batch"] == 2
    # the same flags as `hintik run`: one definition serves both commands
    sub = next(a for a in _parser()._actions if isinstance(a, argparse._SubParsersAction))

    def flags(cmd: str) -> dict[str, tuple]:
        return {a.dest: (a.option_strings, a.help, a.choices, a.default)
                for a in sub.choices[cmd]._actions}

    run, bench = flags("run"), flags("bench")
    for dest in ("robot", "space", "theta0", "end_link", "sensor_axis"):
        assert run[dest] == bench[dest], dest


# ---------------------------------------------------------------- batched as alone
def test_the_readme_s_planar_batch_runs_each_episode_as_alone_to_rounding() -> None:
    """The README's batch of three planar tubes (seeds 0, 1, 2), cut to 60 steps: each
    episode ends as its run alone does (status, reason, steps), its joints within rounding
    of them (the BLAS may round a batched product differently in its last bit: measured
    5.1e-15 rad at most here on an AMD EPYC; the bound is 1e-12 rad, far below any step)."""
    import numpy as np

    text = " ".join((ROOT / "README.md").read_text().split())
    assert '("planar3-bend30L", "planar3-bend45R", "planar3-narrow")' in text
    assert "In a batch an episode runs as it runs alone to rounding, not bit for bit" in text
    arm = hintik.Arm("planar3")
    names = ("planar3-bend30L", "planar3-bend45R", "planar3-narrow")
    spaces = [hintik.Space.load(n) for n in names]
    th = np.radians([165, -153, -11])
    cfg = hintik.RunConfig(controller="hint-nn", hint="path", max_steps=60)
    batch = hintik.simulate(arm, spaces, th, cfg, batch=3, seeds=[0, 1, 2])
    for i, space in enumerate(spaces):
        alone = hintik.simulate(arm, space, th, cfg, seeds=[i]).episode(0)
        ep = batch.episode(i)
        assert (ep.status, ep.reason, len(ep.theta)) == (alone.status, alone.reason,
                                                         len(alone.theta))
        np.testing.assert_array_equal(ep.iters, alone.iters)
        for key in ("theta", "joints", "target", "clearance"):
            np.testing.assert_allclose(getattr(ep, key), getattr(alone, key), rtol=0,
                                       atol=1e-12, err_msg=key)


def test_the_sweep_api_checks_its_extra_before_any_work(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pyarrow", None)
    with pytest.raises(ConfigError, match=r"a sweep needs pyarrow: pip install 'hintik\[sweep\]'"):
        hintik.sweep(ROOT / "examples" / "sweep.toml", tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists()
    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(ConfigError, match=r"Ray backend needs ray, pyarrow: pip install "
                                          r"'hintik\[ray\]'"):
        hintik.sweep(ROOT / "examples" / "sweep.toml", tmp_path / "o", backend="ray")
