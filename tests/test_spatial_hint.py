"""The ``path3d`` hint (hintik.hints.spatial): follow-the-leader for spatial chains.

References: the frame Jacobians against torch.autograd through the forward kinematics
(and central differences); the follow-the-leader targets against a brute-force search
on a densely sampled path; distances to the path from :func:`hintik.planner.project`
(the planar hint's tested projection), with the hint driving the arm alone (each call's
theta_h becomes the next theta, as if the controller followed it exactly) while p_d
advances along straight, bent (in-plane, out-of-plane), random and the bundled pipes'
centerlines.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from hintik import Arm, Space
from hintik.errors import ConfigError
from hintik.hints import HINTS, HintContext, inside_from_arc, make_hint
from hintik.hints.spatial import SpatialPathHint, frame_jacobians, frame_targets
from hintik.planner import Path, Segments, new_path, project
from hintik.space import bundled_spaces
from hintik.spaces.pipe import turns_centerline

T = torch.float64
MOUTH = (0.6, 0.0, 0.6)
STEP = 0.005  # [m] p_d's advance per call


@pytest.fixture(scope="module")
def arms() -> dict[str, Arm]:
    return {name: Arm(name) for name in ("snake", "spatial7")}


def polyline_paths(lines: list[np.ndarray]) -> Path:
    """One planned path per episode through the points ``lines[b]`` ``(P_b, 3)``."""
    B, S = len(lines), max(len(c) for c in lines) - 1
    path = new_path(B, S + 1, torch.zeros(B, 3, dtype=T))
    count = []
    for b, c in enumerate(lines):
        seg = np.diff(c, axis=0)
        L = np.linalg.norm(seg, axis=1)
        path.vertices[b, : len(c)] = torch.as_tensor(c, dtype=T)
        path.vertices[b, len(c):] = torch.as_tensor(c[-1], dtype=T)
        path.dirs[b, : len(L)] = torch.as_tensor(seg / L[:, None], dtype=T)
        path.lengths[b, : len(L)] = torch.as_tensor(L, dtype=T)
        count.append(len(L))
    return replace(path, count=torch.tensor(count))


def at(path: Path, arc: torch.Tensor) -> Path:
    """``path`` with p_d at arc length ``arc`` ``(B,)`` (negative: before the mouth)."""
    cum = torch.cumsum(path.lengths, 1) - path.lengths
    seg = ((cum <= arc[:, None]) & (torch.arange(cum.shape[1]) < path.count[:, None])).sum(1)
    seg = (seg - 1).clamp_min(0)
    s = arc - cum.gather(1, seg[:, None])[:, 0]
    return replace(path, seg=seg, s=s, travelled=arc)


def context(arm: Arm, theta: torch.Tensor, path: Path, inside: torch.Tensor | None = None,
            previous: torch.Tensor | None = None) -> HintContext:
    """What the loop gives the hint: joints, tips projected, inside from the tips' arcs."""
    frames = arm.joint_frames + [arm.n_frames - 1]
    joints = arm.fk(theta)[:, frames]
    g = Segments.of(path)
    tips = project(g, joints[:, 1:])
    if inside is None:
        inside = inside_from_arc(tips.arc, previous, 0.01)
    n = arm.dof
    return HintContext(theta=theta, joints=joints, target=path.target, path=path,
                       inside=inside, link_lengths=torch.tensor(arm.link_lengths),
                       axis_sign=torch.ones(n, dtype=T), psi_max=torch.ones(len(theta), n,
                                                                           dtype=T),
                       tips=tips, segs=g)


def inside_frames(arm: Arm, inside: torch.Tensor) -> torch.Tensor:
    """``(B, F)`` bool: the frames of the links inside (from the first inside link's joint)."""
    jf = torch.tensor(arm.joint_frames)
    first = torch.where(inside.any(1), jf[inside.int().argmax(1)], arm.n_frames)
    return torch.arange(arm.n_frames)[None, :] >= first[:, None]


def path_distance(arm: Arm, theta: torch.Tensor, path: Path, inside: torch.Tensor
                  ) -> torch.Tensor:
    """``(B,)`` [m] the largest distance of an inside link's frame from the path."""
    d = project(path, arm.fk(theta)).dist
    return torch.where(inside_frames(arm, inside), d, 0.0).amax(1)


def follow(arm: Arm, hint: SpatialPathHint, theta: torch.Tensor, path: Path,
           depth: torch.Tensor, settle: int = 30) -> tuple[torch.Tensor, torch.Tensor, Path]:
    """p_d from the end-effector's arc to ``depth`` ``(B,)`` in STEP advances, the hint
    driving the arm alone, then ``settle`` calls at the end. Every call is checked
    against the joint limits and ``max_step``. Returns ``(theta, inside, path)``."""
    lo, hi = arm.limits()
    arc = project(path, arm.fk(theta)[:, -1:]).arc[:, 0]
    steps = int(math.ceil(float((depth - arc).max()) / STEP)) + settle
    inside = None
    for k in range(steps):
        p = at(path, torch.minimum(arc + k * STEP, depth))
        ctx = context(arm, theta, p, previous=inside)
        inside = ctx.inside
        new = hint(ctx)
        assert float((new - theta).abs().max()) <= hint.max_step + 1e-12
        assert bool(((new >= lo) & (new <= hi)).all())
        theta = new
    return theta, inside, p


def start_pose(robot: str, pipe: str = "pipe_bend30") -> torch.Tensor:
    """The pose a bundled pipe suggests for ``robot`` [rad] ``(1, n)``."""
    return torch.tensor(np.radians(Space.load(pipe).start_poses[robot]), dtype=T)[None]


# ------------------------------------------------------------------ frame Jacobians
PRISMATIC = """<robot name="slide"><link name="a"/><link name="b"/><link name="c"/>
<link name="d"/><link name="e"/>
<joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
 <origin xyz="0 0 0.3" rpy="0.1 0 0"/><axis xyz="0 0 1"/></joint>
<joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
 <origin xyz="0.2 0.05 0" rpy="0 0.4 0"/><axis xyz="1 1 0"/>
 <limit lower="-0.2" upper="0.4" effort="1" velocity="1"/></joint>
<joint name="j3" type="revolute"><parent link="c"/><child link="d"/>
 <origin xyz="0.3 0 0.1" rpy="0 0 0.3"/><axis xyz="0 1 1"/></joint>
<joint name="tool" type="fixed"><parent link="d"/><child link="e"/>
 <origin xyz="0.1 0.02 0" rpy="0 0 0"/></joint></robot>"""


def _ur5() -> Arm:
    meta = pytest.importorskip("importlib.metadata")
    try:
        dist = meta.distribution("example-robot-data")
    except meta.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    f = dist.locate_file("cmeel.prefix/share/example-robot-data/robots/"
                         "ur_description/urdf/ur5_robot.urdf")
    return Arm(str(f), end_link="tool0")


def _jacobian_arm(name: str) -> Arm:
    return {"snake": lambda: Arm("snake"), "spatial7": lambda: Arm("spatial7"),
            "slide": lambda: Arm(PRISMATIC), "ur5": _ur5}[name]()


@pytest.mark.parametrize("name", ["snake", "spatial7", "slide", "ur5"])
def test_frame_jacobians_equal_autograd_and_central_differences(name: str) -> None:
    arm = _jacobian_arm(name)
    gen = torch.Generator().manual_seed(3)
    theta = (torch.rand(4, arm.dof, generator=gen, dtype=T) - 0.5) * 2.0
    hint = SpatialPathHint(arm)
    J = frame_jacobians(arm.transforms(theta), torch.tensor(arm.joint_axes),
                        torch.tensor(arm.joint_frames), hint._prismatic)
    ref = torch.autograd.functional.jacobian(lambda th: arm.fk(th).sum(0), theta)
    ref = ref.permute(2, 0, 1, 3)  # (F, 3, B, n) -> (B, F, 3, n): rows are independent
    assert J.shape == (4, arm.n_frames, 3, arm.dof)
    assert float((J - ref).abs().max()) < 1e-10
    h = 1e-6
    for j in (0, arm.dof // 2, arm.dof - 1):
        e = torch.zeros(arm.dof, dtype=T)
        e[j] = h
        fd = (arm.fk(theta + e) - arm.fk(theta - e)) / (2 * h)
        assert float((J[..., j] - fd).abs().max()) < 1e-8
    reps = torch.tensor([arm.n_frames - 1, 2])
    assert torch.equal(frame_jacobians(arm.transforms(theta), torch.tensor(arm.joint_axes),
                                       torch.tensor(arm.joint_frames), hint._prismatic,
                                       reps), J[:, reps])


# ------------------------------------------------------------------ targets
def _brute_behind(xs: np.ndarray, arcs: np.ndarray, point: np.ndarray, arc: float,
                  length: float) -> np.ndarray:
    """The sample of the densely sampled path behind ``point`` (arc ``arc``) at distance
    ``length``: the last sign change of |x - point| - length below ``arc``, refined
    linearly between its two samples."""
    f = np.linalg.norm(xs - point, axis=1) - length
    ok = arcs < arc - 1e-9
    idx = np.nonzero(ok[1:] & ok[:-1] & (np.sign(f[1:]) != np.sign(f[:-1])))[0]
    i = idx[-1]
    t = f[i] / (f[i] - f[i + 1])
    return xs[i] + t * (xs[i + 1] - xs[i])


def test_frame_targets_equal_a_brute_force_search_on_a_dense_path() -> None:
    rng = np.random.default_rng(5)
    c = turns_centerline(MOUTH, [("z", 0.0, 0.3), ("z", 50.0, 0.25), ("x", 70.0, 0.0),
                                 ("z", -60.0, 0.3), ("y", 35.0, 0.5)])
    path = at(polyline_paths([c]), torch.tensor([1.2], dtype=T))
    lengths = torch.as_tensor(rng.uniform(0.03, 0.15, size=(1, 14)), dtype=T)
    q = frame_targets(path, path.target, path.travelled, lengths)[0].numpy()
    k = 40001
    d0 = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    s = np.linspace(-2.0, 0.0, k)
    xs, arcs, a0 = [c[0] + s[:, None] * d0], [s], 0.0
    for a, b in zip(c[:-1], c[1:], strict=True):
        L = np.linalg.norm(b - a)
        t = np.linspace(0, L, k)
        xs.append(a + t[:, None] * (b - a) / L)
        arcs.append(a0 + t)
        a0 += L
    xs_all, arcs_all = np.concatenate(xs), np.concatenate(arcs)
    point, arc = path.target[0].numpy(), 1.2
    assert np.allclose(q[-1], point)
    for i in range(13, -1, -1):
        ref = _brute_behind(xs_all, arcs_all, point, arc, float(lengths[0, i]))
        assert np.linalg.norm(q[i] - ref) < 1e-6, i
        assert abs(np.linalg.norm(q[i + 1] - q[i]) - float(lengths[0, i])) < 1e-12
        point = ref
        arc = float(project(path, torch.as_tensor(ref, dtype=T)[None, None]).arc[0, 0])


# ------------------------------------------------------------------ following paths
def bent_centerlines(seed: int = 11) -> dict[str, np.ndarray]:
    """In-plane and out-of-plane bends, a 3-D S-bend, a helix-like run and random turns,
    all from the bundled pipes' mouth along +x."""
    rng = np.random.default_rng(seed)
    lines = {
        "yaw45": [("z", 0.0, 0.4), ("z", 45.0, 1.0)],
        "pitch-40": [("z", 0.0, 0.35), ("y", -40.0, 1.0)],
        "down60": [("z", 0.0, 0.4), ("y", 60.0, 1.0)],
        "sbend3d": [("z", 0.0, 0.3), ("z", 35.0, 0.3), ("x", 90.0, 0.0), ("z", -35.0, 1.0)],
        "helix": [("z", 0.0, 0.3)] + [("x", 40.0, 0.0), ("z", 30.0, 0.2)] * 4,
    }
    for k in range(2):
        moves = [("z", 0.0, float(rng.uniform(0.25, 0.4)))]
        for _ in range(3):
            moves += [("x", float(rng.uniform(-180, 180)), 0.0),
                      ("z", float(rng.uniform(20, 50)), float(rng.uniform(0.2, 0.35)))]
        lines[f"random{k}"] = moves
    return {name: turns_centerline(MOUTH, moves) for name, moves in lines.items()}


def test_snake_frames_return_to_a_straight_path(arms: dict[str, Arm]) -> None:
    arm = arms["snake"]
    gen = torch.Generator().manual_seed(2)
    theta = torch.zeros(3, arm.dof, dtype=T) + math.radians(2.0) * (
        2 * torch.rand(3, arm.dof, generator=gen, dtype=T) - 1)
    line = np.array([MOUTH, [2.5, 0.0, 0.6]])
    path = polyline_paths([line] * 3)
    depth = torch.full((3,), 1.8 - 0.6, dtype=T)  # the straight snake's end: every frame fits
    theta, inside, p = follow(arm, SpatialPathHint(arm), theta, path, depth)
    assert bool(inside[:, 9:].all()) and not bool(inside[:, :8].any())  # tips past 0.61 m
    assert float(path_distance(arm, theta, p, inside).max()) < 1e-6
    # p_d is at the snake's full stretch, a singular pose: along the path the end-effector
    # converges slowly (measured 1e-5 m after 30 calls), across it fast
    assert float((p.target - arm.fk(theta)[:, -1]).norm(dim=-1).max()) < 1e-4


def test_snake_follows_bent_paths_from_its_start_pose(arms: dict[str, Arm]) -> None:
    arm = arms["snake"]
    lines = bent_centerlines()
    path = polyline_paths(list(lines.values()))
    B = path.batch
    theta = start_pose("snake").expand(B, -1)
    # while p_d advances the hint, moving at most max_step a call, lags (measured: 2 cm
    # at most, as the body outside uncoils); it settles within 45 calls
    theta, inside, p = follow(arm, SpatialPathHint(arm), theta, path,
                              torch.full((B,), 0.6, dtype=T), settle=60)
    assert bool(inside[:, -8:].all())  # well inside: the last 8 links (4 two-axis nodes)
    d = path_distance(arm, theta, p, inside)
    assert float(d.max()) < 1e-4, dict(zip(lines, d.tolist(), strict=True))
