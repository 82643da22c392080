"""Property-based tests of the loaders: random and mutated input either loads or
raises a :class:`HintikError`, never anything else (issue 7).

Space files: random JSON values, valid files with one node replaced, and the text
of a valid file cut, spliced and garbled. URDFs: the bundled files with attribute
values replaced, text cut or spliced, and random chains of links and joints
(floating, planar, mimic, undefined links, bad origins, axes and limits). What
loads must be usable: finite, non-degenerate, of positive length.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hintik.arm import Arm, resolve_robot
from hintik.cli.common import theta0 as _theta0
from hintik.errors import HintikError
from hintik.space import Space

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


@FUZZ
@given(
    path=st.lists(st.integers(0, 10), min_size=1, max_size=5),
    value=json_values,
    drop=st.sampled_from([None, "name", "diameter", "walls", "centerline"]),
)
def test_mutated_space_dict_loads_or_raises(path, value, drop) -> None:
    data = _set(VALID_SPACE, path, value)
    if isinstance(data, dict) and drop is not None:
        data = {k: v for k, v in data.items() if k != drop}
    s = load_or_hintik_error(Space.from_dict, data, "fuzz.json")
    if s is not None:
        check_space(s)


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


def _edit(text: str, ops) -> str:
    for kind, where, payload in ops:
        i = int(where * len(text))
        if kind == "cut":
            text = text[:i]
        elif kind == "insert":
            text = text[:i] + payload + text[i:]
        elif kind == "delete":
            text = text[:i] + text[i + 1 + len(payload) :]
        else:
            text = text[:i] + payload + text[i + len(payload) :]
    return text


@FUZZ
@given(ops=edits, garbage=st.binary(max_size=8))
def test_garbled_space_file_loads_or_raises(tmp_path: Path, ops, garbage: bytes) -> None:
    p = tmp_path / "garbled.json"
    p.write_bytes(_edit(SPACE_TEXT, ops).encode("utf-8", "surrogatepass") + garbage)
    s = load_or_hintik_error(Space.load, p)
    if s is not None:
        check_space(s)


# ---------------------------------------------------------------- URDF

BUNDLED = {name: resolve_robot(name).read_text() for name in ("planar3", "spatial7")}
ATTR = re.compile(r'"[^"]*"')
values = st.sampled_from(
    "nan inf -inf 1e400 -1e308 1e308 abc 0 -1 floating planar prismatic continuous fixed "
    "revolute screw base_link link1 link2 tool joint1 &amp;".split()
    + ["", "0 0", "0 0 0", "0 0 0 0", "1 1 1", "0 0 1", "nan 0 0", "1e-320 0 0"]
)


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


@FUZZ
@given(
    robot=st.sampled_from(sorted(BUNDLED)),
    subs=st.lists(st.tuples(st.integers(0, 10_000), values), min_size=1, max_size=3),
)
def test_urdf_with_replaced_attributes_loads_or_raises(robot: str, subs) -> None:
    text = BUNDLED[robot]
    for k, v in subs:
        spans = [m.span() for m in ATTR.finditer(text)]
        a, b = spans[k % len(spans)]
        text = text[:a] + f'"{v}"' + text[b:]
    arm = load_or_hintik_error(Arm, text.encode())
    if arm is not None:
        check_arm(arm)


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


@FUZZ
@given(robot=st.sampled_from(sorted(BUNDLED)), ops=urdf_edits)
def test_garbled_urdf_loads_or_raises(tmp_path: Path, robot: str, ops) -> None:
    p = tmp_path / "garbled.urdf"
    p.write_bytes(_edit(BUNDLED[robot], ops).encode("utf-8", "surrogatepass"))
    arm = load_or_hintik_error(Arm, p)
    if arm is not None:
        check_arm(arm)


good_numbers = st.floats(-3, 3).map(lambda v: f"{v:.6g}")
bad_numbers = st.sampled_from(["nan", "inf", "1e308", "-1e400", "x", "", "1 2"])
numbers = st.integers(0, 29).flatmap(lambda k: bad_numbers if k == 0 else good_numbers)


@st.composite
def random_chains(draw):
    """URDF text of a random tree of links and joints, now and then broken.

    Joint i hangs link i + 1 from an earlier link (a tree: a chain when each hangs from
    the one before); then and again a parent is undefined or a later link (a loop).
    """
    n_links = draw(st.integers(2, 7))
    links = [f"l{i}" for i in range(n_links)]
    body = [f'<link name="{name}"/>' for name in links]
    chain_only = draw(st.booleans())
    for i in range(n_links - 1):
        if chain_only:
            parent = links[i]
        else:
            parent = draw(st.sampled_from(links[: i + 1]))
        if draw(st.integers(0, 19)) == 0:
            parent = draw(st.sampled_from(["ghost", links[-1]]))
        kind = draw(
            st.sampled_from(
                ["revolute"] * 5 + ["continuous", "prismatic", "fixed", "floating", "planar"]
            )
        )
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
            parts.append(f'<limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/>')
        if draw(st.integers(0, 19)) == 0:
            parts.append('<mimic joint="j0"/>')
        body.append(f'<joint name="j{i}" type="{kind}">{"".join(parts)}</joint>')
    end = draw(st.one_of(st.none(), st.none(), st.sampled_from(links + ["nowhere"])))
    return f'<robot name="fuzz">{"".join(body)}</robot>', end


@FUZZ
@given(chain=random_chains())
def test_random_chains_load_or_raise(chain) -> None:
    text, end_link = chain
    arm = load_or_hintik_error(Arm, text.encode(), end_link=end_link)
    if arm is not None:
        check_arm(arm)
        assert arm.end_link == (end_link or arm.end_link)


@FUZZ
@given(data=st.binary(max_size=64))
def test_random_bytes_as_urdf_raise(data: bytes) -> None:
    assume(b"<robot" not in data)
    assert load_or_hintik_error(Arm, data) is None


# ---------------------------------------------------------------- --theta0


@FUZZ
@given(
    text=st.one_of(
        st.text(max_size=30),
        st.lists(
            st.one_of(st.floats(allow_nan=True).map(repr), st.sampled_from(["", "a", "1e999"])),
            max_size=5,
        ).map(",".join),
    ),
    n=st.integers(1, 4),
)
def test_theta0_text_parses_or_raises(text: str, n: int) -> None:
    out = load_or_hintik_error(_theta0, text, n)
    if out is not None:
        assert len(out) == n and all(math.isfinite(v) for v in out)


@pytest.mark.parametrize("robot", ["planar3", "spatial7"])
def test_bundled_urdfs_still_load(robot: str) -> None:
    check_arm(Arm(BUNDLED[robot].encode()))
