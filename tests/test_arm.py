"""Tests of hintik.robot.arm against independent references.

References written here, never the code under test: cumulative-angle planar
kinematics and its closed-form Jacobian, a numpy product of homogeneous
transforms (Rodrigues rotations) typed from the URDF numbers, central finite
differences, and the URDF specification (a missing ``<axis>`` is x).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from cases import joint, robot

from hintik.errors import RobotError
from hintik.robot.arm import Arm, bundled_robots

PLANAR = {"planar3": (3, 1.0), "planar4": (4, 1.0), "planar5": (5, 0.75)}
BATCHES = (1, 3, 6, 7)


# ---------------------------------------------------------------- references

def autograd_jacobian(arm: Arm, theta: torch.Tensor) -> torch.Tensor:
    """``(B, 3, n)`` the end link's positional Jacobian by torch.autograd through
    ``arm.fk`` (apart from pytorch-kinematics' analytic Jacobian)."""
    J = torch.autograd.functional.jacobian(lambda th: arm.fk(th)[:, -1].sum(0), theta,
                                           vectorize=True)  # (3, B, n)
    return J.permute(1, 0, 2)


def planar_points(theta: np.ndarray, a: float) -> np.ndarray:
    """``(B, n + 2, 3)``: base, joint 1 (at the base), joints 2..n, tool; cumulative angles."""
    phi = np.cumsum(theta, axis=1)
    x = np.concatenate([np.zeros((len(theta), 2)), np.cumsum(a * np.cos(phi), axis=1)], axis=1)
    y = np.concatenate([np.zeros((len(theta), 2)), np.cumsum(a * np.sin(phi), axis=1)], axis=1)
    return np.stack([x, y, np.zeros_like(x)], axis=-1)


def planar_jacobian(theta: np.ndarray, a: float) -> np.ndarray:
    """``(B, 3, n)``: d(x, y, z)/d theta_j = sum_{k >= j} a (-sin phi_k, cos phi_k, 0)."""
    phi = np.cumsum(theta, axis=1)
    sx = np.cumsum((-a * np.sin(phi))[:, ::-1], axis=1)[:, ::-1]
    sy = np.cumsum((a * np.cos(phi))[:, ::-1], axis=1)[:, ::-1]
    return np.stack([sx, sy, np.zeros_like(sx)], axis=1)


def rodrigues(axis: np.ndarray, q: float) -> np.ndarray:
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(q) * K + (1 - math.cos(q)) * K @ K


def rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    return (rodrigues([0, 0, 1], y) @ rodrigues([0, 1, 0], p) @ rodrigues([1, 0, 0], r))


def homog(R: np.ndarray, t) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = t
    return T


def chain_points(joints, q: np.ndarray) -> np.ndarray:
    """Frame origins of a serial chain: ``joints`` = [(xyz, rpy, axis or None)], None = fixed."""
    T = np.eye(4)
    pts = [T[:3, 3].copy()]
    k = 0
    for xyz, rpy, axis in joints:
        T = T @ homog(rpy_matrix(*rpy), xyz)
        if axis is not None:
            T = T @ homog(rodrigues(axis, q[k]), [0, 0, 0])
            k += 1
        pts.append(T[:3, 3].copy())
    return np.stack(pts), T


# spatial7, typed from robots/spatial7.urdf: (origin xyz, origin rpy, axis) per joint
SPATIAL7 = [
    ((0, 0, 0.34), (0, 0, 0), (0, 0, 1)),
    ((0, 0, 0), (0, 0, 0), (0, 1, 0)),
    ((0, 0, 0.40), (0, 0, 0), (0, 0, 1)),
    ((0, 0, 0), (0, 0, 0), (0, -1, 0)),
    ((0, 0, 0.40), (0, 0, 0), (0, 0, 1)),
    ((0, 0, 0), (0, 0, 0), (0, 1, 0)),
    ((0, 0, 0.126), (0, 0, 0), (0, 0, 1)),
    ((0, 0, 0.05), (0, -math.pi / 2, 0), None),
]
SPATIAL7_LOWER = [-2.96, -2.09, -2.96, -2.09, -2.96, -2.09, -3.05]

# a chain with non-zero rpy everywhere and skew, non-unit axes (exercises the conventions)
SKEW = [
    ((0.1, -0.2, 0.3), (0.3, -0.4, 0.5), (1, 2, 3)),
    ((0.25, 0.05, -0.1), (-0.7, 0.2, 1.1), (0, 0, 2)),
    ((0.0, 0.3, 0.2), (0.0, 0.0, 0.0), None),
    ((-0.15, 0.2, 0.35), (1.2, 0.9, -0.3), (-1, 1, 0)),
    ((0.4, 0.0, 0.0), (0.1, 0.2, 0.3), None),
]


def urdf_text(name: str, joints, *, with_axis: bool = True) -> bytes:
    """A serial URDF from the table above (links l0..lN)."""
    out = [f'<?xml version="1.0"?>\n<robot name="{name}">']
    out += [f'  <link name="l{i}"/>' for i in range(len(joints) + 1)]
    for i, (xyz, rpy, axis) in enumerate(joints):
        kind = "fixed" if axis is None else "revolute"
        body = (f'    <parent link="l{i}"/><child link="l{i + 1}"/>\n'
                f'    <origin xyz="{" ".join(repr(float(v)) for v in xyz)}" '
                f'rpy="{" ".join(repr(float(v)) for v in rpy)}"/>')
        if axis is not None:
            if with_axis:
                body += f'\n    <axis xyz="{" ".join(repr(float(v)) for v in axis)}"/>'
            body += '\n    <limit lower="-3" upper="3" effort="1" velocity="1"/>'
        out.append(f'  <joint name="j{i}" type="{kind}">\n{body}\n  </joint>')
    out.append("</robot>\n")
    return "\n".join(out).encode()


def rand_theta(rng: np.random.Generator, B: int, n: int) -> np.ndarray:
    return rng.uniform(-math.pi, math.pi, size=(B, n))


# ---------------------------------------------------------------- planar FK / Jacobian
@pytest.mark.parametrize("robot", sorted(PLANAR))
@pytest.mark.parametrize("B", BATCHES)
def test_planar_fk_matches_closed_form(robot: str, B: int) -> None:
    n, a = PLANAR[robot]
    arm = Arm(robot)
    rng = np.random.default_rng(100 * n + B)
    th = rand_theta(rng, B, n)
    pts = arm.fk(torch.tensor(th))
    assert pts.shape == (B, n + 2, 3)
    assert pts.dtype == torch.float64
    np.testing.assert_allclose(pts.numpy(), planar_points(th, a), rtol=0, atol=1e-12)


@pytest.mark.parametrize("robot", sorted(PLANAR))
@pytest.mark.parametrize("B", BATCHES)
def test_planar_jacobian_matches_closed_form_and_autograd(robot: str, B: int) -> None:
    n, a = PLANAR[robot]
    arm = Arm(robot)
    rng = np.random.default_rng(7 + 10 * n + B)
    th = rand_theta(rng, B, n)
    kin = arm.kinematics(torch.tensor(th))
    ref = planar_jacobian(th, a)
    assert kin.jacobian.shape == (B, 3, n)
    np.testing.assert_allclose(kin.jacobian.numpy(), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(arm.jacobian(torch.tensor(th)).numpy(), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(autograd_jacobian(arm, torch.tensor(th)).numpy(), ref, rtol=0,
                               atol=1e-12)
    # the same pass's points and rotation: end-effector x axis at the cumulative angle
    np.testing.assert_allclose(kin.ee.numpy(), planar_points(th, a)[:, -1], atol=1e-12)
    phi = th.sum(1)
    Rz = np.stack([np.stack([np.cos(phi), -np.sin(phi), 0 * phi], -1),
                   np.stack([np.sin(phi), np.cos(phi), 0 * phi], -1),
                   np.stack([0 * phi, 0 * phi, 1 + 0 * phi], -1)], axis=1)
    np.testing.assert_allclose(kin.rotation.numpy(), Rz, atol=1e-12)


def test_unbatched_theta_is_promoted() -> None:
    arm = Arm("planar3")
    th = np.array([0.3, -0.2, 1.1])
    pts = arm.fk(torch.tensor(th))
    assert pts.shape == (1, 5, 3)
    np.testing.assert_allclose(pts.numpy(), planar_points(th[None], 1.0), atol=1e-12)


def test_wrong_theta_shape_raises() -> None:
    arm = Arm("planar3")
    with pytest.raises(ValueError, match=r"\(B, 3\)"):
        arm.fk(torch.zeros(2, 4, dtype=torch.float64))


def test_caller_tensor_not_modified() -> None:
    arm = Arm("planar4")
    th = torch.tensor([[0.1, 0.2, 0.3, 0.4]], dtype=torch.float64)
    keep = th.clone()
    arm.kinematics(th)
    autograd_jacobian(arm, th)
    assert torch.equal(th, keep)


# ---------------------------------------------------------------- spatial
@pytest.mark.parametrize("B", BATCHES)
def test_spatial7_fk_matches_homogeneous_product(B: int) -> None:
    arm = Arm("spatial7")
    assert arm.dof == 7
    rng = np.random.default_rng(B)
    th = rng.uniform(-2.0, 2.0, size=(B, 7))
    pts = arm.fk(torch.tensor(th)).numpy()
    kin = arm.kinematics(torch.tensor(th))
    assert pts.shape == (B, 9, 3)
    for b in range(B):
        ref, T = chain_points(SPATIAL7, th[b])
        np.testing.assert_allclose(pts[b], ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(kin.rotation[b].numpy(), T[:3, :3], atol=1e-12)


def test_spatial7_tool_x_axis_along_last_link_at_zero() -> None:
    # at zero pose the chain points up (+z); the tool's rpy pitch of -pi/2 turns x to +z
    kin = Arm("spatial7").kinematics(torch.zeros(1, 7, dtype=torch.float64))
    np.testing.assert_allclose(kin.ee[0].numpy(), [0, 0, 0.34 + 0.4 + 0.4 + 0.126 + 0.05],
                               atol=1e-12)
    np.testing.assert_allclose(kin.rotation[0, :, 0].numpy(), [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize("B", (1, 3, 7))
def test_spatial7_jacobian_vs_finite_differences(B: int) -> None:
    arm = Arm("spatial7")
    rng = np.random.default_rng(50 + B)
    th = rng.uniform(-2.0, 2.0, size=(B, 7))
    J = arm.jacobian(torch.tensor(th)).numpy()
    Ja = autograd_jacobian(arm, torch.tensor(th)).numpy()
    h = 1e-6
    for b in range(B):
        fd = np.zeros((3, 7))
        for j in range(7):
            e = np.zeros(7)
            e[j] = h
            fd[:, j] = (chain_points(SPATIAL7, th[b] + e)[0][-1]
                        - chain_points(SPATIAL7, th[b] - e)[0][-1]) / (2 * h)
        np.testing.assert_allclose(J[b], fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(Ja[b], fd, rtol=0, atol=1e-8)


def test_skew_chain_with_rpy_and_unnormalised_axes() -> None:
    arm = Arm(urdf_text("skew", SKEW))
    assert arm.dof == 3 and not arm.is_planar
    rng = np.random.default_rng(3)
    th = rng.uniform(-3, 3, size=(6, 3))
    pts = arm.fk(torch.tensor(th)).numpy()
    J = arm.jacobian(torch.tensor(th)).numpy()
    h = 1e-6
    for b in range(len(th)):
        np.testing.assert_allclose(pts[b], chain_points(SKEW, th[b])[0], rtol=0, atol=1e-12)
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            fd = (chain_points(SKEW, th[b] + e)[0][-1]
                  - chain_points(SKEW, th[b] - e)[0][-1]) / (2 * h)
            np.testing.assert_allclose(J[b, :, j], fd, rtol=0, atol=1e-8)


# ---------------------------------------------------------------- dtype, precision, axis
@pytest.mark.parametrize("robot", ["planar3", "spatial7"])
def test_float32_in_float32_out(robot: str) -> None:
    arm = Arm(robot)
    th64 = torch.tensor(np.random.default_rng(0).uniform(-1, 1, size=(3, arm.dof)))
    th32 = th64.float()
    pts = arm.fk(th32)
    kin = arm.kinematics(th32)
    assert pts.dtype == torch.float32
    assert kin.points.dtype == kin.jacobian.dtype == kin.rotation.dtype == torch.float32
    # and float32 is still the same kinematics (to float32 precision)
    np.testing.assert_allclose(pts.double().numpy(), arm.fk(th64).numpy(), atol=1e-5)
    np.testing.assert_allclose(kin.jacobian.double().numpy(), arm.jacobian(th64).numpy(),
                               atol=1e-5)
    # float64 still works after a float32 call (chains are cached per dtype)
    assert arm.fk(th64).dtype == torch.float64


def test_missing_axis_rotates_about_x() -> None:
    urdf = b"""<?xml version="1.0"?>
<robot name="noaxis">
  <link name="a"/><link name="b"/><link name="c"/>
  <joint name="j" type="revolute">
    <parent link="a"/><child link="b"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/>
  </joint>
  <joint name="tip" type="fixed">
    <parent link="b"/><child link="c"/><origin xyz="0 1 0"/>
  </joint>
</robot>"""
    arm = Arm(urdf)
    q = 0.7
    ee = arm.fk(torch.tensor([[q]], dtype=torch.float64))[0, -1].numpy()
    # about x: (0, 1, 0) -> (0, cos q, sin q); about z it would be (-sin q, cos q, 0)
    np.testing.assert_allclose(ee, [0.0, math.cos(q), math.sin(q)], atol=1e-12)
    # and the same through the generic table-driven URDF (no <axis> written)
    arm2 = Arm(urdf_text("noaxis2", [((0, 0, 0), (0, 0, 0), (1, 0, 0)),
                                     ((0, 1, 0), (0, 0, 0), None)], with_axis=False))
    np.testing.assert_allclose(arm2.fk(torch.tensor([[q]], dtype=torch.float64))[0, -1].numpy(),
                               [0.0, math.cos(q), math.sin(q)], atol=1e-12)


def test_origins_kept_in_float64() -> None:
    x1, x2 = 0.1234567890123, 0.9876543210987
    arm = Arm(urdf_text("precise", [((x1, 0, 0), (0, 0, 0), (0, 0, 1)),
                                    ((x2, 0, 0), (0, 0, 0), None)]))
    pts = arm.fk(torch.zeros(1, 1, dtype=torch.float64))[0].numpy()
    assert abs(pts[1, 0] - x1) < 1e-13
    assert abs(pts[2, 0] - (x1 + x2)) < 1e-13
    q = 0.3
    pts = arm.fk(torch.tensor([[q]], dtype=torch.float64))[0].numpy()
    assert abs(pts[2, 0] - (x1 + x2 * math.cos(q))) < 1e-13
    assert abs(pts[2, 1] - x2 * math.sin(q)) < 1e-13
    assert abs(arm.link_lengths[0] - x2) < 1e-13


# ---------------------------------------------------------------- properties
@pytest.mark.parametrize("robot", sorted(PLANAR))
def test_planar_properties(robot: str) -> None:
    n, a = PLANAR[robot]
    arm = Arm(robot)
    assert arm.dof == n
    assert arm.is_planar
    assert arm.task_dims == 2
    np.testing.assert_allclose(arm.link_lengths, [a] * n, atol=1e-12)
    assert abs(arm.reach - n * a) < 1e-12
    lo, hi = arm.limits()
    np.testing.assert_allclose(lo.numpy(), [-2 * math.pi] * n, atol=1e-12)
    np.testing.assert_allclose(hi.numpy(), [2 * math.pi] * n, atol=1e-12)
    # reach bounds |ee - base| over random poses, and is attained fully stretched
    th = rand_theta(np.random.default_rng(1), 50, n)
    ee = arm.fk(torch.tensor(th))[:, -1].numpy()
    assert np.all(np.linalg.norm(ee, axis=1) <= arm.reach + 1e-12)
    assert abs(np.linalg.norm(arm.fk(torch.zeros(1, n, dtype=torch.float64))[0, -1].numpy())
               - arm.reach) < 1e-12


def test_spatial7_properties() -> None:
    arm = Arm("spatial7")
    assert arm.dof == 7
    assert not arm.is_planar
    assert arm.task_dims == 3
    # a_j: from movable joint j's frame to the next one's (or the tool), from the reference
    pts, _ = chain_points(SPATIAL7, np.zeros(7))
    joint_pts = pts[1:8]  # child frames of joints 1..7
    nxt = np.concatenate([joint_pts[1:], pts[8:9]])
    np.testing.assert_allclose(arm.link_lengths, np.linalg.norm(nxt - joint_pts, axis=1),
                               atol=1e-12)
    np.testing.assert_allclose(arm.link_lengths, [0, 0.4, 0, 0.4, 0, 0.126, 0.05], atol=1e-12)
    assert abs(arm.reach - (0.34 + 0.4 + 0.4 + 0.126 + 0.05)) < 1e-12
    lo, hi = arm.limits()
    np.testing.assert_allclose(lo.numpy(), SPATIAL7_LOWER, atol=1e-12)
    np.testing.assert_allclose(hi.numpy(), -np.asarray(SPATIAL7_LOWER), atol=1e-12)


def test_bundled_robots_found_by_name() -> None:
    names = bundled_robots()
    for name in ("planar3", "planar4", "planar5", "spatial7"):
        assert name in names
        arm = Arm(name)
        assert arm.name == name
        assert arm.root_link == "base_link" and arm.end_link == "tool"
    path = Path(Arm("planar3").source)
    assert path.is_file() and path.name == "planar3.urdf"
    # a path works as well as the name
    assert Arm(path).dof == 3


# ---------------------------------------------------------------- chains
# (bad URDFs: the table of tests/cases.py, run by test_errors.py and test_cli.py)
def test_branch_below_the_end_link_is_allowed() -> None:
    # a -> b -> c is the chain; c's own children (d, e) lie beyond the end link
    urdf = robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "c", "d"),
                 joint("j4", "c", "e"), links=("a", "b", "c", "d", "e"))
    arm = Arm(urdf, end_link="c")
    assert arm.end_link == "c" and arm.dof == 2
    assert arm.frame_names == ["a", "b", "c"]


def _mimic(name: str, parent: str, child: str, of: str) -> str:
    return joint(name, parent, child, extra=f'<mimic joint="{of}" multiplier="1"/>')


def test_branches_off_the_chain_are_ignored() -> None:
    # a world link above the base, a sensor frame on b, fingers on c (one a mimic, one
    # floating), a tool frame beyond: only a -> b -> c -> tool is the chain
    plain = robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("t", "c", "tool", "fixed"),
                  links=("a", "b", "c", "tool"))
    urdf = robot(
        joint("w", "world", "a", "fixed"), joint("j1", "a", "b"),
        joint("s", "b", "sensor", "fixed"), joint("j2", "b", "c"),
        joint("f1", "c", "finger1", "prismatic"),
        _mimic("f2", "c", "finger2", "f1"), joint("loose", "c", "thing", "floating"),
        joint("t", "c", "tool", "fixed"), joint("t2", "tool", "tip", "planar"),
        links=("world", "a", "b", "sensor", "c", "finger1", "finger2", "thing", "tool", "tip"),
    )  # fmt: skip
    arm = Arm(urdf, end_link="tool")
    assert arm.root_link == "world" and arm.end_link == "tool"
    assert arm.frame_names == ["world", "a", "b", "c", "tool"]
    assert arm.joint_names == ["j1", "j2"]
    ref = Arm(plain)
    theta = torch.tensor([[0.3, -1.1], [2.0, 0.4]], dtype=torch.float64)
    # the world joint adds one 1 m segment before a: same chain, shifted by it
    np.testing.assert_allclose(arm.fk(theta)[:, 1:] - torch.tensor([1.0, 0, 0]), ref.fk(theta),
                               atol=1e-15)
    np.testing.assert_allclose(arm.jacobian(theta), ref.jacobian(theta), atol=1e-15)
    # from a given root the world link is off the chain too
    assert Arm(urdf, end_link="tool", root_link="a").frame_names == ["a", "b", "c", "tool"]


def test_end_link_finds_its_root_beside_other_trees() -> None:
    # a second tree (x -> y) and a closed loop beside the chain (e has parents c and d)
    urdf = robot(joint("j1", "a", "b"), joint("j2", "b", "c"), joint("j3", "b", "d"),
                 joint("j4", "c", "e"), joint("j5", "d", "e"), joint("k", "x", "y"),
                 links=("a", "b", "c", "d", "e", "x", "y"))
    arm = Arm(urdf, end_link="c")
    assert arm.root_link == "a" and arm.frame_names == ["a", "b", "c"]
    assert Arm(urdf, end_link="y").frame_names == ["x", "y"]


def test_several_leaves_list_the_ones_that_can_end_the_chain() -> None:
    # d: two joints, one a mimic; e: one joint; f: two; g: fixed only
    urdf = robot(joint("j1", "a", "b"), _mimic("m", "b", "d", "j1"), joint("j2", "a", "e"),
                 joint("j3", "b", "f"), joint("g0", "a", "g", "fixed"),
                 links=("a", "b", "d", "e", "f", "g"))
    with pytest.raises(RobotError, match=r"\(leaves: f, e\); name the end link"):
        Arm(urdf)
