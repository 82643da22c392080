"""Bad input raises the matching HintikError with a short message naming what and
where; faults at run time end the episode with a truthful status (issue 7).

The bad robot and space files are the tables of ``cases.py``; the CLI's answer to
each of them is in ``test_cli.py``; random and mutated input to the loaders is in
``test_loaders_fuzz.py``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from cases import (
    CHAIN,
    GOOD_SPACE,
    ROBOT_PATHS,
    SPACE_CASES,
    SPACE_PATHS,
    URDF_CASES,
    Case,
    file_bytes,
)

import hintik
from hintik import Arm, RunConfig, Space
from hintik.errors import (
    OutputError,
    PoseError,
    RobotError,
    SpaceError,
    UnknownNameError,
    short_list,
)
from hintik.robot.controllers import Controller, StepInput, StepOutput, damped_pinv, make_controller
from hintik.robot.hints import make_hint
from hintik.robot.planner import PlannerConfig
from hintik.sim.loop import simulate

START = np.radians([165.0, -153.0, -11.0])  # planar3 at the mouth of the bundled tubes


def short(exc: pytest.ExceptionInfo, *needles: str, file: Path | None = None) -> str:
    """The message: one line, short, naming each of ``needles``; ``file``'s folder, the
    test's own temporary one, does not count toward its length."""
    msg = str(exc.value)
    own = msg.replace(str(file.parent), "") if file is not None else msg
    assert "\n" not in msg and len(own) <= 200, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


# ---------------------------------------------------------------- robots


def write(tmp_path: Path, name: str, data: bytes | str) -> Path:
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return p


def test_valid_chain_loads_from_bytes_text_and_file(tmp_path: Path) -> None:
    for src in (CHAIN, CHAIN.decode(), write(tmp_path, "chain.urdf", CHAIN)):
        arm = Arm(src)
        assert arm.dof == 3 and arm.end_link == "d" and arm.reach == pytest.approx(3.0)


@pytest.mark.parametrize("case", [c.param for c in URDF_CASES])
def test_bad_urdf_names_file_and_field(tmp_path: Path, case: Case) -> None:
    """Every case of tests/cases.py (the CLI's test runs the same table)."""
    p = write(tmp_path, "bad.urdf", file_bytes(case))
    with pytest.raises(RobotError) as exc:
        Arm(p, **case.kwargs)
    short(exc, "bad.urdf", *case.needles, file=p)
    with pytest.raises(RobotError) as exc:  # the same text, given as bytes
        Arm(file_bytes(case), **case.kwargs)
    short(exc, *case.needles)


@pytest.mark.parametrize(("make", "needles"), [pytest.param(m, n, id=i) for i, m, n in ROBOT_PATHS])
def test_robot_path_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, make, needles) -> None:
    src = make(tmp_path, monkeypatch)
    sources = [src, Path(src)] if os.sep in src else [src]
    for s in sources:
        with pytest.raises(RobotError) as exc:
            Arm(s)
        short(exc, *needles)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads any file")
def test_unreadable_urdf_by_mode(tmp_path: Path) -> None:
    p = write(tmp_path, "mode000.urdf", CHAIN)
    p.chmod(0)
    try:
        with pytest.raises(RobotError) as exc:
            Arm(p)
        short(exc, "mode000.urdf", "cannot read")
    finally:
        p.chmod(0o644)


def test_not_a_robot_object() -> None:
    with pytest.raises(RobotError) as exc:
        Arm(42)  # type: ignore[arg-type]
    short(exc, "int")


def test_end_link_selects_a_shorter_chain() -> None:
    arm = Arm(CHAIN, end_link="c")
    assert arm.end_link == "c" and arm.dof == 2


# ---------------------------------------------------------------- spaces


@pytest.mark.parametrize("case", [c.param for c in SPACE_CASES])
def test_bad_space_names_file_and_field(tmp_path: Path, case: Case) -> None:
    """Every case of tests/cases.py (the CLI's test runs the same table)."""
    p = write(tmp_path, "bad_space.json", file_bytes(case))
    with pytest.raises(SpaceError) as exc:
        Space.load(p)
    short(exc, "bad_space.json", *case.needles, file=p)
    if not isinstance(case.content, (str, bytes)):
        with pytest.raises(SpaceError) as exc:
            Space.from_dict(case.content)
        short(exc, *case.needles)


@pytest.mark.parametrize(("make", "needles"), [pytest.param(m, n, id=i) for i, m, n in SPACE_PATHS])
def test_space_path_errors(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, make, needles) -> None:
    src = make(tmp_path, monkeypatch)
    sources = [src, Path(src)] if os.sep in src else [src]
    for s in sources:
        with pytest.raises(SpaceError) as exc:
            Space.load(s)
        short(exc, *needles)


def test_space_with_utf8_bom_loads(tmp_path: Path) -> None:
    p = write(tmp_path, "bom.json", b"\xef\xbb\xbf" + json.dumps(GOOD_SPACE).encode())
    assert len(Space.load(p).walls) == 2


def test_3d_walls_load(tmp_path: Path) -> None:
    data = {"diameter": 1, "walls": [[[0, 0, 0], [1, 0, 0.5]], [[0, 1], [1, 1]]]}
    s = Space.load(write(tmp_path, "three_d.json", json.dumps(data)))
    assert s.walls.shape == (2, 2, 3) and s.walls[0, 1, 2] == 0.5


# ---------------------------------------------------------------- start poses


@pytest.fixture(scope="module")
def planar3() -> Arm:
    return Arm("planar3")


@pytest.fixture(scope="module")
def bend45() -> Space:
    return Space.load("planar3-bend45L")


def test_theta0_wrong_length(planar3: Arm, bend45: Space) -> None:
    for theta0 in ([0.1, 0.2], np.zeros(4), np.zeros((2, 2))):
        with pytest.raises(PoseError) as exc:
            simulate(planar3, bend45, theta0)
        short(exc, "3", "joint1")


def test_theta0_not_finite(planar3: Arm, bend45: Space) -> None:
    for bad in (math.nan, math.inf):
        with pytest.raises(PoseError) as exc:
            simulate(planar3, bend45, [START[0], bad, START[2]])
        short(exc, "finite")


@pytest.mark.parametrize("theta0", [["a", "b", "c"], [[1.0, 2.0], [3.0]], "1,2,3"])
def test_theta0_not_numbers(planar3: Arm, bend45: Space, theta0) -> None:
    with pytest.raises(PoseError):
        simulate(planar3, bend45, theta0)


def test_theta0_outside_limits(planar3: Arm, bend45: Space) -> None:
    with pytest.raises(PoseError) as exc:
        simulate(planar3, bend45, [START[0], 7.0, START[2]])
    short(exc, "'joint2'", "limits")


def test_start_pose_touching_a_wall(planar3: Arm) -> None:
    across = Space.from_dict({"name": "across", "diameter": 1, "walls": [[[1.5, -1], [1.5, 1]]]})
    with pytest.raises(PoseError) as exc:
        simulate(planar3, across, np.zeros(3))
    short(exc, "touches", "'across'")
    # one episode of a batch is enough
    with pytest.raises(PoseError) as exc:
        simulate(planar3, across, np.radians([[90.0, 0, 0], [0, 0, 0]]))
    short(exc, "episode 1")


def test_start_pose_crossing_a_wall_at_an_angle(planar3: Arm, bend45: Space) -> None:
    with pytest.raises(PoseError):  # the stretched arm crosses the slanted lower wall
        simulate(planar3, bend45, np.zeros(3), RunConfig(controller="dls", max_steps=2))


# ---------------------------------------------------------------- names and outputs


def test_unknown_controller_lists_the_valid_ones(planar3: Arm, bend45: Space) -> None:
    with pytest.raises(UnknownNameError) as exc:
        make_controller("hint-nnn")
    short(exc, "'hint-nnn'", "hint-nn", "pinv")
    with pytest.raises(UnknownNameError):
        simulate(planar3, bend45, START, RunConfig(controller="hint-nnn"))


def test_unknown_hint_and_planner_list_the_valid_ones(planar3: Arm, bend45: Space) -> None:
    with pytest.raises(UnknownNameError) as exc:
        make_hint("fuzzy")
    short(exc, "'fuzzy'", "fuzzy-paper", "path")
    with pytest.raises(UnknownNameError):
        simulate(planar3, bend45, START, RunConfig(hint="fuzzy"))
    with pytest.raises(UnknownNameError) as exc:
        PlannerConfig(kind="straight")
    short(exc, "'straight'", "centered")


def test_unknown_name_message_stays_short() -> None:
    exc = UnknownNameError("controller", "x" * 500, [f"controller-{i}" for i in range(100)])
    msg = str(exc)
    assert len(msg) <= 200 and "\n" not in msg and "hintik list" in msg, msg
    assert short_list(["a", "b"]) == "a, b"
    assert short_list(list("abcdef"), 2) == "a, b, ... (4 more)"
    assert short_list(["x" * 50, "y" * 50, "z"], width=60) == f"{'x' * 50}, ... (2 more)"


@pytest.fixture(scope="module")
def straight() -> Space:
    return hintik.tube([[1.0, 0.0], [6.0, 0.0]], 1.0, name="straight")


@pytest.fixture(scope="module")
def short_episode(planar3: Arm, straight: Space):
    r = simulate(planar3, straight, np.radians([30, -60, 30]), RunConfig(controller="pinv"))
    return r.episode(0)


def test_output_paths_that_cannot_be_written(tmp_path: Path, short_episode, straight) -> None:
    (tmp_path / "taken.npz").mkdir()
    for target in (tmp_path / "no" / "such" / "r.npz", tmp_path / "taken.npz"):
        with pytest.raises(OutputError) as exc:
            short_episode.to_npz(target)
        short(exc, target.name)
    with pytest.raises(OutputError) as exc:
        straight.save(tmp_path / "no" / "such.json")
    short(exc, "such.json")


def test_plot_path_that_cannot_be_written(tmp_path: Path, short_episode, straight) -> None:
    pytest.importorskip("matplotlib")
    from hintik.plot import plot_episode

    with pytest.raises(OutputError) as exc:
        plot_episode(short_episode, straight, tmp_path / "no" / "such.png")
    short(exc, "such.png")


# ---------------------------------------------------------------- faults at run time


def assert_finite_where_run(rollout) -> None:
    """theta, joints and target hold no NaN over the steps each episode ran."""
    for b in range(rollout.batch):
        ep = rollout.episode(b)
        assert ep.status in ("reached", "blocked", "collided", "diverged", "max_steps")
        for key in ("theta", "joints", "target"):
            a = getattr(ep, key)
            assert a.shape[0] == rollout.length[b] + 1
            assert np.all(np.isfinite(a)), (b, ep.status, key)
        assert math.isfinite(ep.metrics.min_clearance)


class Faulty(Controller):
    """Damped least squares, except that episode ``bad`` goes wrong at step ``at``."""

    name = "faulty-test"

    def __init__(self, bad: int, at: int, how: str) -> None:
        self.bad, self.at, self.how, self.k = bad, at, how, 0

    def keep(self, index: torch.Tensor) -> None:
        # finished rows are cut out: follow the faulty episode to its new row
        super().keep(index)
        rows = index.tolist()
        self.bad = rows.index(self.bad) if self.bad in rows else -1

    def step(self, inp: StepInput) -> StepOutput:
        dth = (damped_pinv(inp.jacobian, 0.05) @ inp.dp[..., None])[..., 0]
        diverged = torch.zeros(dth.shape[0], dtype=torch.bool)
        self.k += 1
        if self.k >= self.at and self.bad >= 0:
            dth = dth.clone()
            if self.how == "nan":
                dth[self.bad, 1] = math.nan
            elif self.how == "inf":
                dth[self.bad] = math.inf
            else:
                diverged[self.bad] = True
        return self._out(dth, diverged=diverged)


@pytest.mark.parametrize("how", ["nan", "inf", "flag"])
def test_a_faulty_episode_ends_diverged_and_the_batch_goes_on(
    planar3: Arm, bend45: Space, how: str
) -> None:
    cfg = RunConfig(controller="dls", max_steps=30)
    clean = simulate(planar3, bend45, START, cfg, batch=3, controller=Faulty(-1, 10**9, how))
    r = simulate(planar3, bend45, START, cfg, batch=3, controller=Faulty(1, 5, how))
    assert r.status == ["max_steps", "diverged", "max_steps"]
    assert r.length.tolist() == [30, 4, 30]  # the faulty step is not applied
    for b in (0, 2):
        np.testing.assert_array_equal(r.theta[b], clean.theta[b])
    assert_finite_where_run(r)


def test_a_network_that_diverges_says_so(planar3: Arm, bend45: Space) -> None:
    r = simulate(planar3, bend45, START, RunConfig(controller_options={"eta": 1e6}))
    assert r.status == ["diverged"]
    assert_finite_where_run(r)


def test_dead_end_is_blocked_dead_end(planar3: Arm) -> None:
    r = simulate(planar3, Space.load("planar3-deadend"), START)
    assert (r.status, r.reason) == (["blocked"], ["dead_end"])
    assert r.length[0] > 0
    assert_finite_where_run(r)


@pytest.mark.parametrize("controller", ["hint-nn", "pinv"])
def test_reach_exhausted_is_blocked_reach(planar3: Arm, straight: Space, controller) -> None:
    r = simulate(planar3, straight, np.radians([30, -60, 30]), RunConfig(controller=controller))
    assert (r.status, r.reason) == (["blocked"], ["reach"])
    ep = r.episode(0)
    assert np.linalg.norm(ep.target[-1]) > 0.99 * planar3.reach
    assert_finite_where_run(r)


def test_reach_exhausted_is_reach_not_tracking(planar3: Arm, straight: Space) -> None:
    r = simulate(planar3, straight, np.radians([20, -20, 0]), RunConfig(controller="dls"))
    assert (r.status, r.reason) == (["blocked"], ["reach"])


BOX = {
    "name": "box",
    "diameter": 1.2,
    "walls": [
        [[3.0, -0.6], [3.0, 0.6]],
        [[-0.5, 0.6], [3.0, 0.6]],
        [[-0.5, -0.6], [3.0, -0.6]],
        [[-0.5, -0.6], [-0.5, 0.6]],
    ],
}


def test_sensor_seeing_no_opening_is_blocked(planar3: Arm) -> None:
    r = simulate(planar3, Space.from_dict(BOX), np.radians([20, -40, 20]))
    assert (r.status, r.reason) == (["blocked"], ["no_opening"])
    assert_finite_where_run(r)


def test_one_batch_each_fault_truthful(planar3: Arm, straight: Space) -> None:
    spaces = [Space.load("planar3-deadend"), Space.from_dict(BOX), straight]
    theta0 = np.stack([START, np.radians([20, -40, 20]), np.radians([30, -60, 30])])
    r = simulate(planar3, spaces, theta0, RunConfig(controller="pinv"))
    assert r.status == ["blocked"] * 3
    assert r.reason == ["dead_end", "no_opening", "reach"]
    assert_finite_where_run(r)


@pytest.mark.parametrize("controller", ["pinv", "hint-pinv", "nullspace"])
def test_singular_start_pose_does_not_crash(planar3: Arm, straight: Space, controller) -> None:
    r = simulate(planar3, straight, np.zeros(3), RunConfig(controller=controller, max_steps=20))
    assert r.status[0] in ("blocked", "diverged", "max_steps")
    assert_finite_where_run(r)


def test_a_long_path_is_cut_in_its_folders_never_its_name(tmp_path: Path) -> None:
    """A message names the file even where its folders are long (a deep temporary folder,
    a network share): the middle of the folders goes, the name stays."""
    from hintik.errors import shown_path

    deep = tmp_path.joinpath(*(["a_long_folder_name"] * 12))
    deep.mkdir(parents=True)
    p = write(deep, "bad_space.json", "{not json")
    assert len(str(p)) > 200
    with pytest.raises(SpaceError) as exc:
        Space.load(p)
    msg = short(exc, "bad_space.json", "not JSON", file=p)
    assert msg.startswith(str(tmp_path)[:20]) and "/.../" in msg
    assert shown_path("/x/" + "y" * 200) == "..." + ("/x/" + "y" * 200)[-77:]
    assert shown_path("short.json") == "short.json"
    assert len(shown_path("/" + "d/" * 100 + "name.urdf", 60)) == 60
