"""Bad input raises the matching HintikError with a short message naming what and
where; faults at run time end the episode with a truthful status (issue 7).

The CLI's answer to each of these is in ``test_cli.py``; random and mutated input
to the loaders is in ``test_loaders_fuzz.py``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
import torch

import hintik
from hintik import Arm, RunConfig, Space
from hintik.controllers import Controller, StepInput, StepOutput, damped_pinv, make_controller
from hintik.errors import (
    ConfigError,
    HintikError,
    OutputError,
    PoseError,
    RobotError,
    SpaceError,
    UnknownNameError,
    short_list,
)
from hintik.hints import make_hint
from hintik.loop import simulate
from hintik.planner import PlannerConfig

START = np.radians([165.0, -153.0, -11.0])  # planar3 at the mouth of the bundled tubes


def short(exc: pytest.ExceptionInfo, *needles: str) -> str:
    """The message: one line, short, naming each of ``needles``."""
    msg = str(exc.value)
    assert "\n" not in msg and len(msg) <= 200, msg
    for n in needles:
        assert n in msg, (n, msg)
    return msg


# ---------------------------------------------------------------- URDF text


def joint(name: str, parent: str, child: str, kind: str = "revolute", extra: str = "") -> str:
    limit = '<limit lower="-3" upper="3" effort="1" velocity="1"/>' if kind == "revolute" else ""
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="1 0 0"/><axis xyz="0 0 1"/>{limit}{extra}</joint>'
    )


def robot(*joints: str, links: tuple[str, ...] = ("a", "b", "c", "d")) -> bytes:
    body = "".join(f'<link name="{n}"/>' for n in links) + "".join(joints)
    return f'<?xml version="1.0"?>\n<robot name="test">\n{body}\n</robot>\n'.encode()


CHAIN = robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "c", "d"))


def write(tmp_path: Path, name: str, data: bytes | str) -> Path:
    p = tmp_path / name
    p.write_bytes(data if isinstance(data, bytes) else data.encode())
    return p


def test_every_error_is_a_hintik_error() -> None:
    for cls in (RobotError, SpaceError, PoseError, ConfigError, UnknownNameError, OutputError):
        assert issubclass(cls, HintikError)


def test_valid_chain_loads_from_bytes_text_and_file(tmp_path: Path) -> None:
    for src in (CHAIN, CHAIN.decode(), write(tmp_path, "chain.urdf", CHAIN)):
        arm = Arm(src)
        assert arm.dof == 3 and arm.end_link == "d" and arm.reach == pytest.approx(3.0)


# ---------------------------------------------------------------- robots: files


def test_missing_urdf_file(tmp_path: Path) -> None:
    with pytest.raises(RobotError) as exc:
        Arm(tmp_path / "absent.urdf")
    short(exc, "absent.urdf", "no such")


def test_urdf_path_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "dir.urdf").mkdir()
    with pytest.raises(RobotError) as exc:
        Arm(tmp_path / "dir.urdf")
    short(exc, "dir.urdf", "folder")


def test_unreadable_urdf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = write(tmp_path, "locked.urdf", CHAIN)
    real = Path.read_bytes

    def denied(self: Path) -> bytes:
        if self.name == "locked.urdf":
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(RobotError) as exc:
        Arm(p)
    short(exc, "locked.urdf", "cannot read", "Permission denied")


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


def test_unknown_bundled_robot_lists_them() -> None:
    with pytest.raises(RobotError) as exc:
        Arm("planar9")
    short(exc, "planar9", "planar3")


def test_not_a_robot_object() -> None:
    with pytest.raises(RobotError) as exc:
        Arm(42)  # type: ignore[arg-type]
    short(exc, "int")


# ---------------------------------------------------------------- robots: content


def test_xml_not_well_formed(tmp_path: Path) -> None:
    p = write(tmp_path, "broken.urdf", b"<robot name='x'><link name='a'></robot>")
    with pytest.raises(RobotError) as exc:
        Arm(p)
    short(exc, "broken.urdf", "XML", "line")


def test_binary_garbage_is_not_xml(tmp_path: Path) -> None:
    p = write(tmp_path, "garbage.urdf", bytes(range(256)))
    with pytest.raises(RobotError) as exc:
        Arm(p)
    short(exc, "garbage.urdf", "XML")


@pytest.mark.parametrize("cut", [0.3, 0.6, 0.95])
def test_truncated_urdf(tmp_path: Path, cut: float) -> None:
    text = Path(hintik.arm.resolve_robot("planar3")).read_bytes()
    p = write(tmp_path, "truncated.urdf", text[: int(len(text) * cut)])
    with pytest.raises(RobotError) as exc:
        Arm(p)
    short(exc, "truncated.urdf")


def test_root_element_not_robot() -> None:
    with pytest.raises(RobotError) as exc:
        Arm(b'<link name="a"/>')
    short(exc, "<link>", "<robot>")


def test_chain_branches_between_root_and_end() -> None:
    urdf = robot(
        joint("j1", "a", "b"),
        joint("j2", "b", "c"),
        joint("j3", "b", "d"),
    )
    with pytest.raises(RobotError) as exc:
        Arm(urdf)
    short(exc, "branches", "end")
    with pytest.raises(RobotError) as exc:
        Arm(urdf, end_link="c", root_link="a")
    short(exc, "branches", "'b'")
    # a branch below the end link is not in the chain
    assert (
        Arm(
            robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "b", "d")), end_link="b"
        ).dof
        == 1
    )


def test_branching_message_stays_short_with_many_links() -> None:
    leaves = tuple(f"leaf_with_a_long_name_{i}" for i in range(60))
    joints = [joint("j0", "a", "b")] + [joint(f"j{i + 1}", "b", n) for i, n in enumerate(leaves)]
    with pytest.raises(RobotError) as exc:
        Arm(robot(*joints, links=("a", "b") + leaves))
    short(exc, "branches", "more")
    with pytest.raises(RobotError) as exc:
        Arm(robot(*joints, links=("a", "b") + leaves), end_link="nowhere")
    short(exc, "'nowhere'", "more")


def test_unknown_end_link() -> None:
    with pytest.raises(RobotError) as exc:
        Arm(CHAIN, end_link="nowhere")
    short(exc, "end link", "'nowhere'", "a, b, c, d")
    with pytest.raises(RobotError) as exc:
        Arm(CHAIN, root_link="nowhere")
    short(exc, "root link", "'nowhere'")
    with pytest.raises(RobotError) as exc:
        Arm(CHAIN, end_link=3)  # type: ignore[arg-type]
    short(exc, "end_link")


def test_end_link_selects_a_shorter_chain() -> None:
    arm = Arm(CHAIN, end_link="c")
    assert arm.end_link == "c" and arm.dof == 2


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_floating_and_planar_joints(kind: str) -> None:
    with pytest.raises(RobotError) as exc:
        Arm(robot(joint("j1", "a", "b"), joint("odd", "b", "c", kind), links=("a", "b", "c")))
    short(exc, "'odd'", kind)


def test_mimic_joint() -> None:
    urdf = robot(
        joint("j1", "a", "b"),
        joint("copy", "b", "c", extra='<mimic joint="j1"/>'),
        links=("a", "b", "c"),
    )
    with pytest.raises(RobotError) as exc:
        Arm(urdf)
    short(exc, "'copy'", "mimic")


def test_arm_of_zero_length() -> None:
    body = "".join(
        f'<joint name="j{i}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
        f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
        for i, (p, c) in enumerate([("a", "b"), ("b", "c"), ("c", "d")])
    )
    with pytest.raises(RobotError) as exc:
        Arm(robot(body))
    short(exc, "zero length")


def test_no_movable_joint() -> None:
    with pytest.raises(RobotError) as exc:
        Arm(robot(joint("weld", "a", "b", "fixed"), links=("a", "b")))
    short(exc, "no movable joint")


@pytest.mark.parametrize(
    ("extra", "needles"),
    [
        ('<origin xyz="1 0"/>', ("'j2'", "origin xyz", "3 numbers")),
        ('<origin xyz="1 zero 0"/>', ("'j2'", "origin xyz")),
        ('<limit lower="low" upper="1" effort="1" velocity="1"/>', ("'j2'", "limit lower")),
    ],
)
def test_bad_numbers_name_the_joint(extra: str, needles: tuple[str, ...]) -> None:
    j2 = (
        f'<joint name="j2" type="revolute"><parent link="b"/><child link="c"/>{extra}'
        f'<axis xyz="0 0 1"/></joint>'
    )
    with pytest.raises(RobotError) as exc:
        Arm(robot(joint("j1", "a", "b"), j2, links=("a", "b", "c")))
    short(exc, *needles)


@pytest.mark.parametrize(
    ("origin", "axis", "limit", "needle"),
    [
        ("nan 0 0", "0 0 1", ("-1", "1"), "origin"),
        ("1e300 0 0", "0 0 1", ("-1", "1"), "origin"),
        ("1 0 0", "0 0 0", ("-1", "1"), "axis"),
        ("1 0 0", "0 nan 1", ("-1", "1"), "axis"),
        ("1 0 0", "0 0 1", ("nan", "1"), "limit"),
        ("1 0 0", "0 0 1", ("1", "-1"), "limit"),
    ],
)
def test_non_finite_or_degenerate_joint_data(origin, axis, limit, needle: str) -> None:
    j = (
        f'<joint name="bad" type="revolute"><parent link="a"/><child link="b"/>'
        f'<origin xyz="{origin}"/><axis xyz="{axis}"/>'
        f'<limit lower="{limit[0]}" upper="{limit[1]}" effort="1" velocity="1"/></joint>'
    )
    with pytest.raises(RobotError) as exc:
        Arm(robot(j, links=("a", "b")))
    short(exc, "'bad'", needle)


@pytest.mark.parametrize(
    ("urdf", "needle"),
    [
        (robot(joint("j1", "a", "ghost")), "'ghost'"),
        (robot(joint("j1", "a", "b"), joint("j1", "b", "c")), "twice"),
        (robot(links=("a", "a")), "twice"),
        (robot(joint("j1", "a", "b"), joint("j2", "c", "b")), "two parent joints"),
        (b'<robot name="x"><link name="a"/><joint type="revolute"/></robot>', "no name"),
    ],
)
def test_inconsistent_structure(urdf: bytes, needle: str) -> None:
    with pytest.raises(RobotError) as exc:
        Arm(urdf)
    short(exc, needle)


# ---------------------------------------------------------------- spaces

GOOD = {"diameter": 1.0, "walls": [[[1.0, 0.5], [3.0, 0.5]], [[1.0, -0.5], [3.0, -0.5]]]}


def space_file(tmp_path: Path, data: object, name: str = "bad_space.json") -> Path:
    return write(tmp_path, name, json.dumps(data) if not isinstance(data, str) else data)


def test_missing_space_file(tmp_path: Path) -> None:
    with pytest.raises(SpaceError) as exc:
        Space.load(tmp_path / "absent.json")
    short(exc, "absent.json", "no such")


def test_space_path_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(SpaceError) as exc:
        Space.load(tmp_path / "dir.json")
    short(exc, "dir.json", "folder")


def test_unreadable_space_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    p = space_file(tmp_path, GOOD, "locked.json")
    real = Path.read_bytes

    def denied(self: Path) -> bytes:
        if self.name == "locked.json":
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", denied)
    with pytest.raises(SpaceError) as exc:
        Space.load(p)
    short(exc, "locked.json", "cannot read", "Permission denied")


def test_unknown_bundled_space() -> None:
    with pytest.raises(SpaceError) as exc:
        Space.load("nowhere-tube")
    short(exc, "nowhere-tube", "hintik list")


@pytest.mark.parametrize(
    "text",
    ["{not json", "", '{"walls": [1, 2', "[" * 100_000, "1" * 5000, '{"diameter": 1,}'],
    ids=["garbled", "empty", "truncated", "deep", "long-int", "trailing-comma"],
)
def test_space_not_json(tmp_path: Path, text: str) -> None:
    with pytest.raises(SpaceError) as exc:
        Space.load(space_file(tmp_path, text))
    short(exc, "bad_space.json", "not JSON")


def test_space_not_utf8(tmp_path: Path) -> None:
    p = write(tmp_path, "latin.json", '{"name": "caf\xe9"}'.encode("latin-1"))
    with pytest.raises(SpaceError) as exc:
        Space.load(p)
    short(exc, "latin.json", "UTF-8")


def test_space_with_utf8_bom_loads(tmp_path: Path) -> None:
    p = write(tmp_path, "bom.json", b"\xef\xbb\xbf" + json.dumps(GOOD).encode())
    assert len(Space.load(p).walls) == 2


BAD_SPACES = {
    "no walls": ({"diameter": 1.0}, "'walls'"),
    "empty walls": ({"diameter": 1.0, "walls": []}, "'walls'"),
    "walls a dict": ({"diameter": 1.0, "walls": {"a": 1}}, "'walls'"),
    "wall not a pair": ({"diameter": 1.0, "walls": [[[0, 0], [1, 0], [2, 0]]]}, "walls[0]"),
    "wall a number": ({"diameter": 1.0, "walls": [[[0, 0], [1, 0]], 7]}, "walls[1]"),
    "point 1-D": ({"diameter": 1.0, "walls": [[[0], [1]]]}, "walls[0][0]"),
    "point 4-D": ({"diameter": 1.0, "walls": [[[0, 0, 0, 0], [1, 0, 0, 0]]]}, "walls[0][0]"),
    "point text": ({"diameter": 1.0, "walls": [[[0, 0], [1, "y"]]]}, "walls[0][1]"),
    "point null": ({"diameter": 1.0, "walls": [[[0, None], [1, 0]]]}, "walls[0][0]"),
    "point NaN": ({"diameter": 1.0, "walls": [[[0, 0], [math.nan, 0]]]}, "walls[0][1]"),
    "point inf": ({"diameter": 1.0, "walls": [[[0, 0], [1, -math.inf]]]}, "walls[0][1]"),
    "point huge int": ({"diameter": 1.0, "walls": [[[0, 0], [10**400, 0]]]}, "walls[0][1]"),
    "point far": ({"diameter": 1.0, "walls": [[[0, 0], [1e300, 0]]]}, "walls[0][1]"),
    "zero-length wall": (
        {"diameter": 1.0, "walls": [[[0, 0], [1, 0]], [[2, 2], [2, 2]]]},
        "walls[1]",
    ),
    "zero-length 3-D wall": ({"diameter": 1.0, "walls": [[[2, 2, 1], [2, 2, 1]]]}, "walls[0]"),
    "no diameter": ({"walls": GOOD["walls"]}, "'diameter'"),
    "diameter NaN": ({"diameter": math.nan, "walls": GOOD["walls"]}, "'diameter'"),
    "diameter inf": ({"diameter": math.inf, "walls": GOOD["walls"]}, "'diameter'"),
    "diameter zero": ({"diameter": 0, "walls": GOOD["walls"]}, "'diameter'"),
    "diameter negative": ({"diameter": -0.5, "walls": GOOD["walls"]}, "'diameter'"),
    "diameter text": ({"diameter": "1.0", "walls": GOOD["walls"]}, "'diameter'"),
    "diameter bool": ({"diameter": True, "walls": GOOD["walls"]}, "'diameter'"),
    "diameter null": ({"diameter": None, "walls": GOOD["walls"]}, "'diameter'"),
    "diameter huge int": ({"diameter": 10**400, "walls": GOOD["walls"]}, "'diameter'"),
    "not an object": ([GOOD], "object"),
}


@pytest.mark.parametrize("case", sorted(BAD_SPACES))
def test_bad_space_names_file_and_field(tmp_path: Path, case: str) -> None:
    data, field = BAD_SPACES[case]
    with pytest.raises(SpaceError) as exc:
        Space.load(space_file(tmp_path, data))
    short(exc, "bad_space.json", field)
    with pytest.raises(SpaceError):
        Space.from_dict(data)


def test_3d_walls_load(tmp_path: Path) -> None:
    data = {"diameter": 1, "walls": [[[0, 0, 0], [1, 0, 0.5]], [[0, 1], [1, 1]]]}
    s = Space.load(space_file(tmp_path, data, "three_d.json"))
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
