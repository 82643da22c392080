"""The arm's bodies (hintik.robot.bodies): every capsule contains its collision geometry,
judged by points sampled on the geometry and a point-segment distance written here;
mesh files are found as URDFs name them, and a missing one is one clear error."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh

from hintik.errors import RobotError
from hintik.robot.arm import Arm
from hintik.robot.bodies import arm_bodies, fit_capsule


def point_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points ``(N, 3)`` to the segment a-b (closed form, clamped)."""
    d = b - a
    L2 = float(d @ d)
    t = np.zeros(len(p)) if L2 == 0 else np.clip((p - a) @ d / L2, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * d), axis=1)


def _rpy(rng: np.random.Generator) -> str:
    return " ".join(f"{x:.6f}" for x in rng.uniform(-math.pi, math.pi, 3))


def _urdf(collisions: list[str], rng: np.random.Generator) -> str:
    """A 3-joint chain whose links carry the given <collision> bodies (one each)."""
    links, joints = [], []
    for i, col in enumerate(collisions):
        links.append(f'<link name="l{i}"><collision><origin xyz="{0.1 * i} 0.05 -0.02" '
                     f'rpy="{_rpy(rng)}"/><geometry>{col}</geometry></collision></link>')
        if i:
            joints.append(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                          f'<child link="l{i}"/><origin xyz="0.4 0 0" rpy="0 0 0.3"/>'
                          f'<axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" '
                          f'velocity="1"/></joint>')
    return f'<robot name="bodies">{"".join(links)}{"".join(joints)}</robot>'


def _surface_points(kind: str, dims: tuple[float, ...], rng: np.random.Generator) -> np.ndarray:
    """Points on the primitive's surface in its own frame (corners and rims included)."""
    if kind == "sphere":
        u = rng.normal(size=(400, 3))
        return dims[0] * u / np.linalg.norm(u, axis=1, keepdims=True)
    if kind == "cylinder":
        r, L = dims
        ang = rng.uniform(0, 2 * math.pi, 400)
        z = np.concatenate([rng.uniform(-L / 2, L / 2, 200), np.full(100, L / 2),
                            np.full(100, -L / 2)])
        return np.stack([r * np.cos(ang), r * np.sin(ang), z], 1)
    half = np.asarray(dims) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return np.concatenate([corners * half, rng.uniform(-1, 1, (300, 3)) * half])


def _in_base(arm: Arm, theta: np.ndarray, frame: int, origin_rpy_xyz: np.ndarray,
             pts: np.ndarray) -> np.ndarray:
    T = arm.transforms(torch.as_tensor(theta)[None])[0, frame].numpy() @ origin_rpy_xyz
    return pts @ T[:3, :3].T + T[:3, 3]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_primitive_capsules_contain_and_touch_their_geometry(seed: int) -> None:
    rng = np.random.default_rng(seed)
    r, L = rng.uniform(0.02, 0.1), rng.uniform(0.05, 0.5)
    box = tuple(rng.uniform(0.02, 0.4, 3))
    arm = Arm(_urdf([f'<sphere radius="{r}"/>', f'<cylinder radius="{r}" length="{L}"/>',
                     f'<box size="{box[0]} {box[1]} {box[2]}"/>'], rng).encode())
    bodies = arm_bodies(arm)
    assert bodies.link == ("l0", "l1", "l2") and bodies.without == ()
    theta = rng.uniform(-2, 2, arm.dof)
    a, b = (x[0].numpy() for x in bodies.place(arm.transforms(torch.as_tensor(theta)[None])))
    for k, (kind, dims) in enumerate([("sphere", (r,)), ("cylinder", (r, L)), ("box", box)]):
        origin = arm._links[f"l{k}"].collisions[0].origin
        pts = _in_base(arm, theta, k, origin, _surface_points(kind, dims, rng))
        d = point_segment(pts, a[k], b[k])
        assert d.max() <= bodies.radius[k] + 1e-12  # contains
        assert d.max() >= bodies.radius[k] - 1e-9  # and no wider than it must be


def test_a_fitted_capsule_holds_every_vertex_of_random_meshes() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        m = trimesh.creation.box(extents=rng.uniform(0.01, 0.5, 3))
        m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        m.apply_translation(rng.uniform(-1, 1, 3))
        v = np.concatenate([m.vertices, rng.normal(size=(50, 3)) * 0.1])
        a, b, r = fit_capsule(v)
        assert point_segment(v, a, b).max() <= r + 1e-12


def _mesh_robot(tmp_path, name: str, scale: str = "1 1 1") -> Arm:
    rng = np.random.default_rng(3)
    pkg = tmp_path / "mypkg"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "urdf").mkdir()
    m = trimesh.creation.cylinder(radius=0.04, height=0.3)
    m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    m.export(pkg / "meshes" / "link.stl")
    urdf = _urdf([f'<mesh filename="{name}" scale="{scale}"/>', '<sphere radius="0.02"/>'],
                 rng)
    path = pkg / "urdf" / "r.urdf"
    path.write_text(urdf)
    return Arm(path)


@pytest.mark.parametrize("name", ["package://mypkg/meshes/link.stl", "../meshes/link.stl"])
def test_mesh_files_are_found_and_their_vertices_contained(tmp_path, name: str) -> None:
    arm = _mesh_robot(tmp_path, name, scale="1.5 1 2")
    bodies = arm_bodies(arm)
    verts = trimesh.load(tmp_path / "mypkg" / "meshes" / "link.stl").vertices * [1.5, 1, 2]
    origin = arm._links["l0"].collisions[0].origin
    theta = np.array([0.7])
    pts = _in_base(arm, theta, 0, origin, verts)
    a, b = (x[0].numpy() for x in bodies.place(arm.transforms(torch.as_tensor(theta)[None])))
    assert point_segment(pts, a[0], b[0]).max() <= bodies.radius[0] + 1e-12


def test_a_missing_mesh_is_one_clear_error_or_the_default_radius(tmp_path) -> None:
    arm = _mesh_robot(tmp_path, "package://mypkg/meshes/gone.stl")
    with pytest.raises(RobotError, match=r"link 'l0': collision mesh "
                                         r"'package://mypkg/meshes/gone.stl' not found"):
        arm_bodies(arm)
    with pytest.warns(UserWarning, match="default radius 0.05"):
        bodies = arm_bodies(arm, missing="default", radius=0.05)
    assert bodies.without == ("l0",) and bodies.radius[0] == 0.05


def test_links_without_geometry_are_their_lines_with_the_default_radius() -> None:
    arm = Arm("planar3")  # no <collision> elements
    theta = torch.tensor([[0.3, -0.5, 0.9]], dtype=torch.float64)
    bodies = arm_bodies(arm, radius=0.03)
    assert set(bodies.without) == set(arm.frame_names) and (bodies.radius == 0.03).all()
    a, b = bodies.place(arm.transforms(theta))
    pts = arm.fk(theta)[0].numpy()  # the chain's frame origins: hintik's line links
    np.testing.assert_allclose(a[0].numpy(), pts, atol=1e-12)
    np.testing.assert_allclose(b[0, :-1].numpy(), pts[1:], atol=1e-12)
    some = arm_bodies(arm, radius={"link2": 0.07})
    assert some.radius[arm.frame_names.index("link2")] == 0.07 and some.radius.sum() == 0.07


def _candidate(theta: torch.Tensor):
    from hintik.robot.guard import Candidate

    B, n = theta.shape
    z3 = torch.zeros(B, 3, dtype=theta.dtype)
    return Candidate(dtheta=torch.zeros_like(theta), theta=theta, ee=z3, target=z3,
                     jacobian=torch.zeros(B, 2, n, dtype=theta.dtype), dp=z3[:, :2],
                     out_of_reach=torch.zeros(B, dtype=torch.bool))


def _brute_pair_distance(a1, b1, a2, b2) -> float:
    s = np.linspace(0, 1, 2001)[:, None]
    p, q = a1 + s * (b1 - a1), a2 + s * (b2 - a2)
    return float(min(point_segment(p, a2, b2).min(), point_segment(q, a1, b1).min()))


def test_a_folded_arm_touches_itself_and_a_straight_one_does_not() -> None:
    from hintik.robot.bodies import SelfCollision

    arm = Arm("planar4")
    folded = torch.tensor([[0.0, math.pi - 0.1, math.pi - 0.1, 0.0]], dtype=torch.float64)
    straight = torch.zeros(1, 4, dtype=torch.float64)
    lim = SelfCollision(arm, arm_bodies(arm, radius=0.02), margin=0.005)
    names = [(lim.bodies.link[i], lim.bodies.link[j]) for i, j in lim.pairs]
    assert ("link1", "link2") not in names and ("link1", "link3") in names  # no parent-child
    both = torch.cat([folded, straight])
    assert lim.violated(_candidate(both)).tolist() == [True, False]
    # the distances against sampled segments: the samples lie on the segments, so the
    # sampled distance is never below the exact one, and above it by at most half a
    # sample spacing (links of 1 m, 2000 intervals)
    d = lim.distances(arm.transforms(both))
    a, b = (x.numpy() for x in lim.bodies.place(arm.transforms(both)))
    for k, (i, j) in enumerate(lim.pairs):
        for row in range(2):
            ref = _brute_pair_distance(a[row, i], b[row, i], a[row, j], b[row, j]) - 0.04
            assert -1e-12 <= ref - float(d[row, k]) <= 0.5 / 2000 + 1e-12
    # an SRDF may allow the pair that touches
    srdf = ('<robot name="planar4"><disable_collisions link1="link1" link2="link3" '
            'reason="test"/></robot>')
    assert not bool(SelfCollision(arm, arm_bodies(arm, radius=0.02), 0.005,
                                  srdf=srdf).violated(_candidate(folded))[0])


def test_zero_length_links_do_not_make_touching_neighbours() -> None:
    from hintik.robot.bodies import self_pairs

    arm = Arm("spatial7")  # a wrist whose joints meet: zero-length links between them
    bodies = arm_bodies(arm)
    seg = arm.segment_lengths
    for i, j in self_pairs(arm, bodies):
        fi, fj = sorted((int(bodies.frame[i]), int(bodies.frame[j])))
        assert fj - fi >= 2 and seg[fi + 1:fj].sum() > 0


def test_self_collision_as_a_users_limit_changes_nothing_where_it_holds() -> None:
    from hintik.robot.bodies import SelfCollision
    from hintik.robot.config import RunConfig
    from hintik.sim.loop import simulate
    from hintik.sim.spaces.tube import Space

    arm, space = Arm("planar3"), Space.load("planar3-bend45L")
    start, cfg = np.radians([165.0, -153.0, -11.0]), RunConfig(max_steps=120)
    free = simulate(arm, space, start, cfg)
    kept = simulate(arm, space, start, cfg,
                    limits=[SelfCollision(arm, arm_bodies(arm, radius=0.01), margin=0.01)])
    np.testing.assert_array_equal(kept.theta, free.theta)
    assert kept.status == free.status and kept.reason == free.reason


def test_hintik_show_prints_the_bodies_and_refuses_a_missing_mesh(tmp_path, capsys) -> None:
    import json

    from hintik.cli import main

    _mesh_robot(tmp_path, "package://mypkg/meshes/link.stl")
    urdf = str(tmp_path / "mypkg" / "urdf" / "r.urdf")
    assert main(["show", urdf, "--json"]) == 0
    got = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [b["link"] for b in got["bodies"]] == ["l0", "l1"] and got["without_geometry"] == []
    assert got["bodies"][1]["radius_m"] == 0.02  # the sphere
    gone = _mesh_robot(tmp_path / "x", "package://mypkg/meshes/gone.stl")
    assert main(["show", gone.source]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "link 'l0'" in err[0] and "gone.stl" in err[0]


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF's rpy: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
            @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
            @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))


@pytest.mark.parametrize("urdf, end", [("ur_description/urdf/ur5_robot.urdf", "tool0"),
                                       ("panda_description/urdf/panda.urdf", "panda_hand")])
def test_vendor_collision_meshes_are_inside_their_capsules(urdf: str, end: str) -> None:
    """example-robot-data's UR5 and Panda with their own collision meshes: every vertex of
    every mesh, placed by the URDF's <origin> and scale as read here (ElementTree, not
    yourdfpy), lies inside its link's capsule."""
    import importlib.metadata
    from xml.etree import ElementTree

    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed (the test extra)")
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    arm = Arm(root / urdf, end_link=end)
    bodies = arm_bodies(arm)
    xml = ElementTree.parse(root / urdf).getroot()
    checked = 0
    for link in xml.iter("link"):
        name = link.get("name")
        if name not in arm.frame_names:
            continue
        cols = link.findall("collision")
        ks = [k for k in range(len(bodies)) if bodies.link[k] == name]
        assert len(ks) == len(cols) or (not cols and name in bodies.without)
        for col, k in zip(cols, ks, strict=False):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            o = col.find("origin")
            attr = {} if o is None else o.attrib
            xyz = np.array([float(v) for v in attr.get("xyz", "0 0 0").split()])
            rpy = [float(v) for v in attr.get("rpy", "0 0 0").split()]
            scale = np.array([float(v) for v in (mesh.get("scale") or "1 1 1").split()])
            path = root / mesh.get("filename").split("/robots/", 1)[1]
            v = np.asarray(trimesh.load(path, force="mesh").vertices) * scale
            v = v @ _rpy_matrix(*rpy).T + xyz
            assert point_segment(v, bodies.a[k], bodies.b[k]).max() <= bodies.radius[k] + 1e-9
            checked += 1
    assert checked >= 6
