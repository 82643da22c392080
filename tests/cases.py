"""Bad robot and space input, one table each, for the Python API's test
(``test_errors.py``: the matching HintikError, one short line naming file and field)
and the command line's (``test_cli.py``: exit status 2, one line, no traceback).

A case is a file's content and the words its message must contain (besides the
file's name). Cases that need a keyword the command line has no option for are
marked ``cli=False``; ``cli_needles`` are words only the command line adds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parent.parent
PLANAR3 = (ROOT / "robots" / "planar3.urdf").read_bytes()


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


def _bad_joint(origin: str, axis: str, lower: str, upper: str) -> bytes:
    j = (
        f'<joint name="bad" type="revolute"><parent link="a"/><child link="b"/>'
        f'<origin xyz="{origin}"/><axis xyz="{axis}"/>'
        f'<limit lower="{lower}" upper="{upper}" effort="1" velocity="1"/></joint>'
    )
    return robot(j, links=("a", "b"))


def _j2(extra: str) -> bytes:
    j2 = (
        f'<joint name="j2" type="revolute"><parent link="b"/><child link="c"/>{extra}'
        f'<axis xyz="0 0 1"/></joint>'
    )
    return robot(joint("j1", "a", "b"), j2, links=("a", "b", "c"))


CHAIN = robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "c", "d"))
BRANCH = robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "b", "d"))
ZERO = robot("".join(
    f'<joint name="j{i}" type="revolute"><parent link="{p}"/><child link="{c}"/>'
    f'<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    for i, (p, c) in enumerate([("a", "b"), ("b", "c"), ("c", "d")])
))  # fmt: skip
LEAVES = tuple(f"leaf_with_a_long_name_{i}" for i in range(60))
MANY_LEAVES = robot(joint("j0", "a", "b"), *(joint(f"j{i + 1}", "b", n) for i, n in
                                             enumerate(LEAVES)), links=("a", "b") + LEAVES)


@dataclass(frozen=True)
class Case:
    """Bad input: ``content`` of a file, the words of its message, keyword arguments."""

    id: str
    content: Any
    needles: tuple[str, ...]
    kwargs: dict[str, Any] = field(default_factory=dict)
    cli: bool = True
    cli_needles: tuple[str, ...] = ()

    @property
    def param(self) -> Any:
        return pytest.param(self, id=self.id)


URDF_CASES = [
    Case("not well-formed", b"<robot name='x'><link name='a'></robot>", ("XML", "line")),
    Case("binary garbage", bytes(range(256)), ("XML",)),
    Case("empty", b"", ("XML",)),
    *(Case(f"truncated at {cut}", PLANAR3[: int(len(PLANAR3) * cut)], ()) for cut in
      (0.3, 0.5, 0.6, 0.95)),
    Case("root not robot", b'<link name="a"/>', ("<link>", "<robot>")),
    # example-robot-data's ur3.urdf is such a file: a <robot> with a comment in it
    Case("robot without a name", b'<robot><link name="a"/></robot>', ("<robot>", "no name")),
    Case("no links", b'<robot name="x"><!-- nothing --></robot>', ("no links",)),
    Case("branches", BRANCH, ("branches", "leaves: c, d", "end"), cli_needles=("--end-link",)),
    # with an end link, branches off its chain are ignored (tests/test_arm.py); what
    # lies on the chain still counts
    Case("end link not below the root", CHAIN, ("'b'", "not below", "'c'"),
         {"end_link": "b", "root_link": "c"}, cli=False),
    Case("mimic on the chain, beside a branch", robot(
        joint("j1", "a", "b"), joint("copy", "b", "c", extra='<mimic joint="j1" multiplier="1"/>'),
        joint("j3", "b", "d")), ("'copy'", "mimic", "chain"), {"end_link": "c"}),
    *(Case(f"{kind} on the chain, beside a branch", robot(
        joint("j1", "a", "b"), joint("odd", "b", "c", kind), joint("j3", "b", "d")),
        ("'odd'", kind), {"end_link": "c"}) for kind in ("floating", "planar")),
    Case("closed loop on the chain", robot(joint("j1", "a", "b"), joint("j2", "b", "c"),
                                           joint("j3", "a", "d"), joint("j4", "d", "c")),
         ("'c'", "two parent joints", "j2", "j4", "loop"), {"end_link": "c"}),
    Case("branches, many leaves", MANY_LEAVES, ("branches", "more")),
    Case("unknown end link, many leaves", MANY_LEAVES, ("'nowhere'", "more"),
         {"end_link": "nowhere"}),
    Case("unknown end link", CHAIN, ("end link", "'nowhere'", "a, b, c, d"),
         {"end_link": "nowhere"}),
    Case("unknown root link", CHAIN, ("root link", "'nowhere'"), {"root_link": "nowhere"},
         cli=False),
    Case("end link not text", CHAIN, ("end_link",), {"end_link": 3}, cli=False),
    *(Case(kind, robot(joint("j1", "a", "b"), joint("odd", "b", "c", kind),
                       links=("a", "b", "c")), ("'odd'", kind)) for kind in ("floating", "planar")),
    Case("mimic", robot(joint("j1", "a", "b"),
                        joint("copy", "b", "c", extra='<mimic joint="j1" multiplier="1"/>'),
                        links=("a", "b", "c")), ("'copy'", "mimic")),
    Case("zero length", ZERO, ("zero length",)),
    Case("no movable joint", robot(joint("f1", "a", "b", "fixed"), joint("f2", "b", "c", "fixed"),
                                   links=("a", "b", "c")), ("no movable joint", "'a'", "'c'")),
    Case("origin of 2 numbers", _j2('<origin xyz="1 0"/>'), ("'j2'", "origin xyz", "3 numbers")),
    Case("origin not a number", _j2('<origin xyz="1 zero 0"/>'), ("'j2'", "origin xyz")),
    Case("limit not a number", _j2('<limit lower="low" upper="1" effort="1" velocity="1"/>'),
         ("'j2'", "limit lower")),
    Case("origin NaN", _bad_joint("nan 0 0", "0 0 1", "-1", "1"), ("'bad'", "origin")),
    Case("origin far", _bad_joint("1e300 0 0", "0 0 1", "-1", "1"), ("'bad'", "origin")),
    Case("axis zero", _bad_joint("1 0 0", "0 0 0", "-1", "1"), ("'bad'", "axis")),
    Case("axis NaN", _bad_joint("1 0 0", "0 nan 1", "-1", "1"), ("'bad'", "axis")),
    Case("limit NaN", _bad_joint("1 0 0", "0 0 1", "nan", "1"), ("'bad'", "limit")),
    Case("limits reversed", _bad_joint("1 0 0", "0 0 1", "1", "-1"), ("'bad'", "limit")),
    Case("limits both infinite", _bad_joint("1 0 0", "0 0 1", "inf", "inf"), ("'bad'", "limits")),
    Case("undefined link", robot(joint("j1", "a", "ghost")), ("'ghost'",)),
    Case("joint twice", robot(joint("j1", "a", "b"), joint("j1", "b", "c")), ("twice",)),
    Case("link twice", robot(links=("a", "a")), ("twice",)),
    Case("two parents", robot(joint("j1", "a", "b"), joint("j2", "c", "b")),
         ("two parent joints",)),
    Case("joint without a name",
         b'<robot name="x"><link name="a"/><joint type="revolute"/></robot>', ("no name",)),
]


# ---------------------------------------------------------------- spaces
WALLS = [[[1.0, 0.5], [3.0, 0.5]], [[1.0, -0.5], [3.0, -0.5]]]
GOOD_SPACE = {"diameter": 1.0, "walls": WALLS}


def _d(walls: Any) -> dict[str, Any]:
    return {"diameter": 1.0, "walls": walls}


# content: a str or bytes is the file's text; anything else is written with json.dumps
# (NaN and inf as JSON's extension literals) and also given to Space.from_dict
SPACE_CASES = [
    *(Case(f"not JSON: {name}", text, ("not JSON",)) for name, text in [
        ("garbled", "{not json"), ("empty", ""), ("truncated", '{"walls": [1, 2'),
        ("deep", "[" * 100_000), ("long int", "1" * 5000), ("trailing comma", '{"diameter": 1,}'),
        ("list cut", "[1, 2"), ("single quotes", "{'single': 'quotes'}")]),
    Case("not JSON, with its line", "{\n not json", ("not JSON", "line")),
    Case("not UTF-8", '{"name": "caf\xe9"}'.encode("latin-1"), ("UTF-8",)),
    *(Case(f"not an object: {text}", text, ("object",)) for text in ("42", '"walls"', "null")),
    Case("not an object: a list", [GOOD_SPACE], ("object",)),
    Case("no walls", {"diameter": 1.0}, ("'walls'",)),
    Case("empty walls", _d([]), ("'walls'",)),
    Case("walls a dict", _d({"a": 1}), ("'walls'",)),
    Case("wall not a pair", _d([[[0, 0], [1, 0], [2, 0]]]), ("walls[0]",)),
    Case("wall a number", _d([[[0, 0], [1, 0]], 7]), ("walls[1]",)),
    Case("point 1-D", _d([[[0], [1]]]), ("walls[0][0]",)),
    Case("point 1-D in the second wall", _d([[[0, 0], [1, 0]], [[0], [1]]]), ("walls[1][0]",)),
    Case("point 4-D", _d([[[0, 0, 0, 0], [1, 0, 0, 0]]]), ("walls[0][0]",)),
    Case("point text", _d([[[0, 0], [1, "y"]]]), ("walls[0][1]",)),
    Case("point bool", _d([[[0, True], [1, 0]]]), ("walls[0][0]",)),
    Case("point null", _d([[[0, None], [1, 0]]]), ("walls[0][0]",)),
    Case("point NaN", _d([[[0, 0], [math.nan, 0]]]), ("walls[0][1]", "finite")),
    Case("point inf", _d([[[0, 0], [1, -math.inf]]]), ("walls[0][1]", "finite")),
    Case("point 1e999", '{"diameter": 1, "walls": [[[0, 0], [1e999, 0]]]}',
         ("walls[0][1]", "finite")),
    Case("point huge int", _d([[[0, 0], [10**400, 0]]]), ("walls[0][1]",)),
    Case("point far", _d([[[0, 0], [1e300, 0]]]), ("walls[0][1]",)),
    Case("zero-length wall", _d([[[0, 0], [1, 0]], [[2, 2], [2, 2]]]), ("walls[1]", "zero")),
    Case("zero-length 3-D wall", _d([[[2, 2, 1], [2, 2, 1]]]), ("walls[0]", "zero")),
    Case("no diameter", {"walls": WALLS}, ("'diameter'",)),
    *(Case(f"diameter {name}", {"diameter": value, "walls": WALLS}, ("'diameter'",))
      for name, value in [("NaN", math.nan), ("inf", math.inf), ("zero", 0), ("negative", -0.5),
                          ("text", "1.0"), ("bool", True), ("null", None),
                          ("huge int", 10**400)]),
    Case("name not text", {"name": 3, **GOOD_SPACE}, ("name",)),
    Case("centerline of one point", {**GOOD_SPACE, "centerline": [[0, 0]]}, ("centerline",)),
    Case("start_poses a list", {**GOOD_SPACE, "start_poses": [[0, 0, 0]]}, ("'start_poses'",)),
    *(Case(f"start pose {name}", {**GOOD_SPACE, "start_poses": {"planar3": pose}},
           ("start_poses['planar3']", "[deg]"), cli=name == "text")
      for name, pose in [("text", "165,-153,-11"), ("empty", []), ("null", None),
                         ("a string in it", [165, "x", 0]), ("NaN", [math.nan, 0, 0]),
                         ("bool", [True, 0, 0]), ("huge int", [10**400, 0, 0])]),
]


def file_bytes(case: Case) -> bytes:
    """What a file of this case holds."""
    c = case.content
    if isinstance(c, bytes):
        return c
    return (c if isinstance(c, str) else json.dumps(c)).encode()


# ---------------------------------------------------------------- paths
def _unreadable(suffix: str, content: bytes) -> Callable[[Path, pytest.MonkeyPatch], str]:
    def make(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
        p = tmp_path / f"locked{suffix}"
        p.write_bytes(content)
        real = Path.read_bytes

        def denied(self: Path) -> bytes:
            if self.name == p.name:
                raise PermissionError(13, "Permission denied", str(self))
            return real(self)

        monkeypatch.setattr(Path, "read_bytes", denied)
        return str(p)

    return make


def _folder(name: str) -> Callable[[Path, pytest.MonkeyPatch], str]:
    def make(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
        (tmp_path / name).mkdir()
        return str(tmp_path / name)

    return make


# (id, make(tmp_path, monkeypatch) -> the argument, needles)
ROBOT_PATHS = [
    ("missing", lambda t, m: str(t / "absent.urdf"), ("absent.urdf", "no such")),
    ("folder", _folder("dir.urdf"), ("dir.urdf", "folder")),
    ("unreadable", _unreadable(".urdf", CHAIN),
     ("locked.urdf", "cannot read", "Permission denied")),
    ("unknown bundled", lambda t, m: "planar9", ("planar9", "planar3")),
]
SPACE_PATHS = [
    ("missing", lambda t, m: str(t / "absent.json"), ("absent.json", "no such")),
    ("folder", _folder("dir.json"), ("dir.json", "folder")),
    ("unreadable", _unreadable(".json", json.dumps(GOOD_SPACE).encode()),
     ("locked.json", "cannot read", "Permission denied")),
    ("unknown bundled", lambda t, m: "nowhere-tube", ("'nowhere-tube'", "bundled", "hintik list")),
]
