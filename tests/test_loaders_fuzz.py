"""Property-based tests of the loaders: random and mutated input either loads or
raises a :class:`HintikError`, never anything else (issue 7); and of mutated input
a good share loads (see ``SHARE_*``), so that a loader rejecting everything fails.

Space files: random JSON values, valid files with one node replaced, and the text
of a valid file cut, spliced and garbled. URDFs: the bundled files with attribute
values replaced, text cut or spliced, and random chains of links and joints
(floating, planar, mimic, undefined links, bad origins, axes and limits). What
loads must be usable: finite, non-degenerate, of positive length.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hintik.cli.common import theta0 as _theta0
from hintik.errors import HintikError
from hintik.robot.arm import Arm, resolve_robot
from hintik.sim.spaces.tube import Space

FUZZ = settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


VALID_SPACE = {
    "name": "fuzz",
    "diameter": 1.0,
    "walls": [[[1.0, 0.5], [3.0, 0.5]], [[1.0, -0.5], [3.0, -0.5]], [[3.0, -0.5], [3.0, 0.5, 0.0]]],
    "centerline": [[1.0, 0.0], [3.0, 0.0]],
}

# JSON scalars, including the extension literals Python's json accepts and huge numbers
scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, -1, 10**400, 1e308, -1e308, 1e-320, math.inf, -math.inf, math.nan]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
)
json_values = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.sampled_from(["name", "diameter", "walls", "centerline", "x"]), inner),
    ),
    max_leaves=20,
)

# replacements that keep a file valid where they land on a coordinate or the diameter
benign_values = st.one_of(st.floats(0.1, 5.0), st.integers(1, 5))

# The least share of a mutated-input test's 100 examples that must load. Each test
# draws half its inputs from mutations that keep the input valid; over 11 runs the
# shares that loaded were (min-max): mutated dict 27-61 %, garbled space file 20-61 %,
# replaced URDF attributes 41-66 %, garbled URDF 36-69 %, random chains 24-44 %,
# --theta0 text 51-81 % (Hypothesis chooses the examples, hence the spread). Each
# threshold is about half the smallest share seen: a loader that rejects every input,
# or most valid ones, fails; the spread of Hypothesis's choices does not. Random JSON
# values and random bytes are almost never a valid file (0 of 100): no threshold there.
SHARE_MUTATED_DICT = 0.12
SHARE_GARBLED_SPACE = 0.08
SHARE_REPLACED_ATTRIBUTES = 0.2
SHARE_GARBLED_URDF = 0.15
SHARE_RANDOM_CHAINS = 0.1
SHARE_THETA0 = 0.25


def check_space(s: Space) -> None:
    """What loaded is usable: finite walls of positive length, a finite positive diameter."""
    assert isinstance(s.name, str)
    assert math.isfinite(s.diameter) and s.diameter > 0
    assert s.walls.ndim == 3 and s.walls.shape[1:] == (2, 3) and len(s.walls) >= 1
    assert np.all(np.isfinite(s.walls))
    assert np.all(np.linalg.norm(s.walls[:, 1] - s.walls[:, 0], axis=-1) > 0)
    if s.centerline is not None:
        assert np.all(np.isfinite(s.centerline))
    json.dumps(s.to_dict())  # it can be written back


def load_or_hintik_error(fn, *args, **kwargs):
    """``fn(*args)`` or ``None`` if it raised a HintikError; any other exception fails."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # overflow in numpy: a bug
            return fn(*args, **kwargs)
    except HintikError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and len(msg) < 400, msg
        return None


class Tally:
    """How many inputs a fuzz test tried, and how many of them loaded.

    A loader that rejects everything passes "loads or raises"; the share that loads
    is what tells it from one that works. Each threshold is set well below the share
    measured over repeated runs (noted at each test), so that Hypothesis's choice of
    examples does not make it flaky.
    """

    def __init__(self) -> None:
        self.tried = 0
        self.loaded = 0

    def __call__(self, result):
        self.tried += 1
        self.loaded += result is not None
        return result

    def check(self, least: float) -> None:
        if os.environ.get("HINTIK_FUZZ_SHARES"):
            print(f"\nloaded {self.loaded} of {self.tried} ({self.loaded / self.tried:.0%})")
        assert self.tried >= 50, self.tried
        assert self.loaded >= least * self.tried, f"{self.loaded} of {self.tried} loaded"


@FUZZ
@given(data=json_values)
def test_random_json_values_load_or_raise(data) -> None:
    s = load_or_hintik_error(Space.from_dict, data, "fuzz.json")
    if s is not None:
        check_space(s)


def _set(tree, path: list[int], value):
    """A copy of ``tree`` with the node at ``path`` (indices into lists/dicts) replaced."""
    if not path or not isinstance(tree, (list, dict)) or not tree:
        return value
    keys = list(tree) if isinstance(tree, dict) else list(range(len(tree)))
    k = keys[path[0] % len(keys)]
    out = dict(tree) if isinstance(tree, dict) else list(tree)
    out[k] = _set(tree[k], path[1:], value)
    return out


def _numbers(tree) -> int:
    if isinstance(tree, dict):
        return sum(_numbers(v) for v in tree.values())
    if isinstance(tree, list):
        return sum(_numbers(v) for v in tree)
    return int(isinstance(tree, float))


def _scale(tree, k: int, factor: float):
    """A copy of ``tree`` with its k-th number (mod their count) times ``factor``."""
    seen = [0]
    k %= _numbers(tree)

    def walk(node):
        if isinstance(node, dict):
            return {key: walk(v) for key, v in node.items()}
        if isinstance(node, list):
            return [walk(v) for v in node]
        if isinstance(node, float):
            seen[0] += 1
            return node * factor if seen[0] - 1 == k else node
        return node

    return walk(tree)


def test_mutated_space_dict_loads_or_raises() -> None:
    tally = Tally()

    @FUZZ
    @given(
        case=st.one_of(
            # a node replaced by any JSON value, a key dropped
            st.tuples(st.lists(st.integers(0, 10), min_size=1, max_size=5),
                      st.one_of(json_values, benign_values),
                      st.sampled_from([None, "name", "diameter", "walls", "centerline"])),
            # a number scaled by 0.5-1.5 (no wall becomes of zero length, the diameter stays
            # positive), an optional key dropped: these must load
            st.tuples(st.integers(0, 100), st.floats(0.5, 1.5),
                      st.sampled_from([None, "name", "centerline"])),
        ),
    )
    def one(case) -> None:
        where, value, drop = case
        if isinstance(where, list):
            data = _set(VALID_SPACE, where, value)
        else:
            data = _scale(VALID_SPACE, where, value)
        if isinstance(data, dict) and drop is not None:
            data = {k: v for k, v in data.items() if k != drop}
        s = tally(load_or_hintik_error(Space.from_dict, data, "fuzz.json"))
        if s is not None:
            check_space(s)

    one()
    tally.check(SHARE_MUTATED_DICT)


SPACE_TEXT = json.dumps(VALID_SPACE)
edits = st.lists(
    st.tuples(
        st.sampled_from(["cut", "insert", "delete", "replace"]),
        st.floats(0, 1),
        st.sampled_from(
            '[ ] { } , : " - 0 1e999 NaN Infinity null true "walls" [[0,0],[0,0]] \\u0000'.split()
            + ["", "9" * 5000, "[" * 3000]
        ),
    ),
    min_size=1,
    max_size=4,
)
# edits that keep the file valid: white space after a delimiter, another digit for a
# digit (a wall stays of positive length but for a chance in millions)
benign_edits = st.lists(
    st.one_of(st.tuples(st.just("space"), st.floats(0, 1), st.sampled_from([" ", "\n", "\t"])),
              st.tuples(st.just("digit"), st.floats(0, 1), st.sampled_from(["1", "2", "7"]))),
    min_size=1,
    max_size=4,
)


def _edit(text: str, ops) -> str:
    for kind, where, payload in ops:
        i = int(where * len(text))
        if kind == "cut":
            text = text[:i]
        elif kind == "insert":
            text = text[:i] + payload + text[i:]
        elif kind == "delete":
            text = text[:i] + text[i + 1 + len(payload) :]
        elif kind == "replace":
            text = text[:i] + payload + text[i + len(payload) :]
        elif kind == "space":  # after the next delimiter (JSON) or tag (XML)
            j = min((k for k in (text.find(c, i) for c in ",:[]{}>") if k >= 0), default=-1)
            if j >= 0:
                text = text[: j + 1] + payload + text[j + 1 :]
        else:  # "digit": the next digit becomes another one (payload, if a digit)
            j = next((k for k in range(i, len(text)) if text[k].isdigit()), -1)
            if j >= 0 and payload.isdigit():
                text = text[:j] + payload + text[j + 1 :]
    return text


def test_garbled_space_file_loads_or_raises(tmp_path: Path) -> None:
    tally = Tally()

    @FUZZ
    @given(case=st.one_of(st.tuples(edits, st.binary(max_size=8)),
                          st.tuples(benign_edits, st.sampled_from([b"", b" \n"]))))
    def one(case) -> None:
        ops, garbage = case
        p = tmp_path / "garbled.json"
        p.write_bytes(_edit(SPACE_TEXT, ops).encode("utf-8", "surrogatepass") + garbage)
        s = tally(load_or_hintik_error(Space.load, p))
        if s is not None:
            check_space(s)

    one()
    tally.check(SHARE_GARBLED_SPACE)


# ---------------------------------------------------------------- URDF

BUNDLED = {name: resolve_robot(name).read_text() for name in ("planar3", "spatial7")}
ATTR = re.compile(r'"[^"]*"')
values = st.sampled_from(
    "nan inf -inf 1e400 -1e308 1e308 abc 0 -1 floating planar prismatic continuous fixed "
    "revolute screw base_link link1 link2 tool joint1 &amp;".split()
    + ["", "0 0", "0 0 0", "0 0 0 0", "1 1 1", "0 0 1", "nan 0 0", "1e-320 0 0"]
)

# a number for a number: every number of the attribute times a factor (its sign, zeros
# and the order of a joint's limits -x < 0 < x are kept: the file stays valid)
scales = st.floats(0.5, 1.5)


def _scaled(value: str, factor: float) -> str:
    try:
        return " ".join(f"{float(x) * factor:.6g}" for x in value.split())
    except ValueError:  # not numbers (a name, a type): left as it is
        return value


def check_arm(arm: Arm) -> None:
    """What loaded is usable: at least one joint, a finite positive length, finite FK."""
    assert arm.dof >= 1
    assert math.isfinite(arm.reach) and arm.reach > 0
    lo, hi = arm.limits()
    assert bool((lo <= hi).all())
    th = torch.zeros(1, arm.dof, dtype=torch.float64).clamp(lo, hi)
    kin = arm.kinematics(th)
    assert bool(torch.isfinite(kin.points).all()) and bool(torch.isfinite(kin.jacobian).all())
    assert kin.points.shape == (1, arm.n_frames, 3)


def test_urdf_with_replaced_attributes_loads_or_raises() -> None:
    tally = Tally()

    @FUZZ
    @given(
        robot=st.sampled_from(sorted(BUNDLED)),
        subs=st.one_of(
            st.lists(st.tuples(st.integers(0, 10_000), values), min_size=1, max_size=3),
            st.lists(st.tuples(st.integers(0, 10_000), scales), min_size=1, max_size=3),
        ),
    )
    def one(robot: str, subs) -> None:
        text = BUNDLED[robot]
        for k, v in subs:
            spans = [m.span() for m in ATTR.finditer(text)]
            a, b = spans[k % len(spans)]
            new = _scaled(text[a + 1 : b - 1], v) if isinstance(v, float) else v
            text = text[:a] + f'"{new}"' + text[b:]
        arm = tally(load_or_hintik_error(Arm, text.encode()))
        if arm is not None:
            check_arm(arm)

    one()
    tally.check(SHARE_REPLACED_ATTRIBUTES)


FLOATING = '<joint name="x" type="floating"><parent link="base_link"/><child link="y"/></joint>'
urdf_edits = st.lists(
    st.tuples(
        st.sampled_from(["cut", "insert", "delete", "replace"]),
        st.floats(0, 1),
        st.sampled_from(
            '< > /> " </joint> </robot> <!-- &bogus; <robot> \x00 é'.split(" ")
            + ['<link name="link1"/>', '<mimic joint="joint1"/>', "", FLOATING]
        ),
    ),
    min_size=1,
    max_size=4,
)

# edits that keep the file valid: white space or a comment after a tag
benign_urdf_edits = st.lists(
    st.tuples(st.just("space"), st.floats(0, 1), st.sampled_from([" ", "\n", "<!-- fuzz -->"])),
    min_size=1,
    max_size=4,
)


def test_garbled_urdf_loads_or_raises(tmp_path: Path) -> None:
    tally = Tally()

    @FUZZ
    @given(robot=st.sampled_from(sorted(BUNDLED)), ops=st.one_of(urdf_edits, benign_urdf_edits))
    def one(robot: str, ops) -> None:
        p = tmp_path / "garbled.urdf"
        p.write_bytes(_edit(BUNDLED[robot], ops).encode("utf-8", "surrogatepass"))
        arm = tally(load_or_hintik_error(Arm, p))
        if arm is not None:
            check_arm(arm)

    one()
    tally.check(SHARE_GARBLED_URDF)


good_numbers = st.floats(-3, 3).map(lambda v: f"{v:.6g}")
bad_numbers = st.sampled_from(["nan", "inf", "1e308", "-1e400", "x", "", "1 2"])
any_numbers = st.integers(0, 29).flatmap(lambda k: bad_numbers if k == 0 else good_numbers)


@st.composite
def random_chains(draw):
    """URDF text of a random tree of links and joints, now and then broken.

    Joint i hangs link i + 1 from an earlier link (a tree: a chain when each hangs from
    the one before); then and again a parent is undefined or a later link (a loop).
    Half the chains are drawn from parts that are all valid (good numbers, ordered
    limits, no mimic, no floating or planar joint): most of those must load.
    """
    n_links = draw(st.integers(2, 7))
    links = [f"l{i}" for i in range(n_links)]
    body = [f'<link name="{name}"/>' for name in links]
    chain_only = draw(st.booleans())
    valid = draw(st.booleans())
    numbers = good_numbers if valid else any_numbers
    for i in range(n_links - 1):
        if chain_only:
            parent = links[i]
        else:
            parent = draw(st.sampled_from(links[: i + 1]))
        if not valid and draw(st.integers(0, 19)) == 0:
            parent = draw(st.sampled_from(["ghost", links[-1]]))
        kinds = ["revolute"] * 5 + ["continuous", "prismatic", "fixed"]
        kind = draw(st.sampled_from(kinds if valid else kinds + ["floating", "planar"]))
        xyz = " ".join(draw(numbers) for _ in range(3))
        rpy = " ".join(draw(good_numbers) if draw(st.booleans()) else "0" for _ in range(3))
        parts = [
            f'<parent link="{parent}"/>',
            f'<child link="{links[i + 1]}"/>',
            f'<origin xyz="{xyz}" rpy="{rpy}"/>',
        ]
        if draw(st.booleans()):
            parts.append(f'<axis xyz="{" ".join(draw(numbers) for _ in range(3))}"/>')
        if kind in ("revolute", "prismatic") or draw(st.booleans()):
            lo, hi = draw(numbers), draw(numbers)
            if valid:
                lo, hi = sorted((lo, hi), key=float)
            parts.append(f'<limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/>')
        if not valid and draw(st.integers(0, 19)) == 0:
            parts.append('<mimic joint="j0"/>')
        body.append(f'<joint name="j{i}" type="{kind}">{"".join(parts)}</joint>')
    end = draw(st.one_of(st.none(), st.none(), st.sampled_from(links + ["nowhere"])))
    return f'<robot name="fuzz">{"".join(body)}</robot>', end


def test_random_chains_load_or_raise() -> None:
    tally = Tally()

    @FUZZ
    @given(chain=random_chains())
    def one(chain) -> None:
        text, end_link = chain
        arm = tally(load_or_hintik_error(Arm, text.encode(), end_link=end_link))
        if arm is not None:
            check_arm(arm)
            assert arm.end_link == (end_link or arm.end_link)

    one()
    tally.check(SHARE_RANDOM_CHAINS)


@FUZZ
@given(data=st.binary(max_size=64))
def test_random_bytes_as_urdf_raise(data: bytes) -> None:
    assume(b"<robot" not in data)
    assert load_or_hintik_error(Arm, data) is None


# ---------------------------------------------------------------- --theta0


def test_theta0_text_parses_or_raises() -> None:
    tally = Tally()

    @FUZZ
    @given(
        case=st.one_of(
            st.tuples(
                st.one_of(
                    st.text(max_size=30),
                    st.lists(
                        st.one_of(st.floats(allow_nan=True).map(repr),
                                  st.sampled_from(["", "a", "1e999"])),
                        max_size=5,
                    ).map(",".join),
                ),
                st.integers(1, 4),
            ),
            # n finite numbers, by commas and/or spaces: these must parse
            st.integers(1, 4).flatmap(lambda n: st.tuples(
                st.lists(st.floats(-360, 360).map(repr), min_size=n, max_size=n).flatmap(
                    lambda xs: st.sampled_from([",", " ", ", "]).map(lambda sep: sep.join(xs))),
                st.just(n))),
        ),
    )
    def one(case: tuple[str, int]) -> None:
        text, n = case
        out = tally(load_or_hintik_error(_theta0, text, n))
        if out is not None:
            assert len(out) == n and all(math.isfinite(v) for v in out)

    one()
    tally.check(SHARE_THETA0)


@pytest.mark.parametrize("robot", ["planar3", "spatial7"])
def test_bundled_urdfs_still_load(robot: str) -> None:
    check_arm(Arm(BUNDLED[robot].encode()))
