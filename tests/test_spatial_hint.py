"""The ``path3d`` hint (hintik.robot.hints.spatial): follow-the-leader for spatial chains.

References: the frame Jacobians against torch.autograd through the forward kinematics
(and central differences); the follow-the-leader targets against a brute-force search
on a densely sampled path; distances to the path from :func:`hintik.robot.planner.project`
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
from hintik.robot.arm import resolve_robot
from hintik.robot.hints import HINTS, HintContext, inside_from_arc, make_hint
from hintik.robot.hints.spatial import SpatialPathHint, frame_jacobians, frame_targets
from hintik.robot.planner import Path, Segments, new_path, project
from hintik.sim.spaces.pipe import turns_centerline
from hintik.sim.spaces.tube import bundled_spaces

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


def _panda() -> Arm:
    meta = pytest.importorskip("importlib.metadata")
    try:
        dist = meta.distribution("example-robot-data")
    except meta.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    f = dist.locate_file("cmeel.prefix/share/example-robot-data/robots/"
                         "panda_description/urdf/panda.urdf")
    return Arm(str(f), end_link="panda_hand_tcp")


def _jacobian_arm(name: str) -> Arm:
    return {"snake": lambda: Arm("snake"), "spatial7": lambda: Arm("spatial7"),
            "slide": lambda: Arm(PRISMATIC), "ur5": _ur5, "panda": _panda}[name]()


@pytest.mark.parametrize("name", ["snake", "spatial7", "slide", "ur5", "panda"])
def test_frame_jacobians_equal_autograd_and_central_differences(name: str) -> None:
    arm = _jacobian_arm(name)
    gen = torch.Generator().manual_seed(3)
    theta = (torch.rand(4, arm.dof, generator=gen, dtype=T) - 0.5) * 2.0
    prismatic = torch.tensor([t == "prismatic" for t in arm.joint_types])
    J = frame_jacobians(arm.transforms(theta), torch.tensor(arm.joint_axes),
                        torch.tensor(arm.joint_frames), prismatic)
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
    sub = frame_jacobians(arm.transforms(theta), torch.tensor(arm.joint_axes),
                          torch.tensor(arm.joint_frames), prismatic, reps)
    assert float((sub - J[:, reps]).abs().max()) < 1e-14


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
    theta, inside, p = follow(arm, SpatialPathHint(arm, relax=0.0), theta, path, depth)
    assert bool(inside[:, 9:].all()) and not bool(inside[:, :8].any())  # tips past 0.61 m
    assert float(path_distance(arm, theta, p, inside).max()) < 1e-6
    # p_d is at the snake's full stretch, a singular pose: along the path the end-effector
    # converges slowly (measured 1e-5 m after 30 calls), across it fast
    assert float((p.target - arm.fk(theta)[:, -1]).norm(dim=-1).max()) < 1e-4


def pipes_and_bends(robot: str) -> tuple[list[str], list[np.ndarray], torch.Tensor]:
    """Every bundled pipe's centerline with its start pose for ``robot``, and the bent
    centerlines of :func:`bent_centerlines` with pipe_bend30's (the same mouth and axis)."""
    names, lines, poses = [], [], []
    for name in bundled_spaces():
        sp = Space.load(name)
        if sp.kind == "pipe":
            names.append(name)
            lines.append(sp.centerline)
            poses.append(start_pose(robot, name))
    for name, c in bent_centerlines().items():
        names.append(name)
        lines.append(c)
        poses.append(start_pose(robot))
    return names, lines, torch.cat(poses)


def _depths(lines: list[np.ndarray], deepest: float) -> torch.Tensor:
    """``(B,)`` [m] ``deepest``, or 5 cm short of a shorter centerline's end."""
    return torch.tensor([min(deepest, float(np.linalg.norm(np.diff(c, axis=0), axis=1).sum())
                             - 0.05) for c in lines], dtype=T)


#: the bundled pipes whose centerline turns by 90 deg at one vertex
SHARP = ("pipe_bend90", "pipe_down90")


def test_snake_follows_pipes_and_bent_paths_from_its_start_poses(arms: dict[str, Arm]) -> None:
    """One batch: an episode per bundled pipe (its own centerline, start pose and segment
    count) and per bent path, 0.6 m deep (0.45 m in the 0.5 m dead end). A 90 deg corner
    asks a node to turn by up to 90 deg, beyond the snake's 75 deg: there the frames stay
    within 1 cm (measured 8-10 mm)."""
    arm = arms["snake"]
    names, lines, theta = pipes_and_bends("snake")
    path = polyline_paths(lines)
    # while p_d advances the hint, moving at most max_step a call, lags (measured: 2 cm
    # at most, as the body outside uncoils); it settles within 45 calls. relax = 0: the
    # fit alone (the joint-limit avoidance moves the body outside on, call after call)
    theta, inside, p = follow(arm, SpatialPathHint(arm, relax=0.0), theta, path,
                              _depths(lines, 0.6), settle=60)
    assert bool(inside[:, -8:].all())  # well inside: the last 8 links (4 two-axis nodes)
    d = dict(zip(names, path_distance(arm, theta, p, inside).tolist(), strict=True))
    assert max(v for k, v in d.items() if k not in SHARP) < 1e-4, d
    assert max(d[k] for k in SHARP) < 1e-2, d
    ee = (p.target - arm.fk(theta)[:, -1]).norm(dim=-1)
    assert max(v for k, v in zip(names, ee.tolist(), strict=True) if k not in SHARP) < 1e-4


def test_a_snake_with_wider_limits_follows_the_sharp_corners_too() -> None:
    """The same snake with 100 deg limits lays its frames on the 90 deg corners'
    centerlines (what keeps the bundled snake 1 cm off there is its 75 deg limits)."""
    limit = f"{math.radians(75.0)!r}"
    wide = Arm(resolve_robot("snake").read_text().replace(limit, f"{math.radians(100.0)!r}"))
    names, lines, _ = pipes_and_bends("snake")
    sharp = [names.index(k) for k in SHARP]
    theta, inside, p = follow(wide, SpatialPathHint(wide, relax=0.0),
                              start_pose("snake").expand(2, -1),
                              polyline_paths([lines[i] for i in sharp]),
                              _depths(lines, 0.6)[sharp], settle=60)
    assert float(path_distance(wide, theta, p, inside).max()) < 1e-4


def test_spatial7_is_never_worse_than_where_it_starts(arms: dict[str, Arm]) -> None:
    """spatial7's shoulder is fixed 0.34 m above its base and its last 0.18 m are rigid:
    with p_d 0.28 m past the mouth its frames fit the pipes' axis exactly (elbow, wrist and
    tool on it), anywhere else only as near as its links allow. Every call's fit is no
    further from the targets than the configuration it starts from."""
    arm = arms["spatial7"]
    names, lines, theta = pipes_and_bends("spatial7")
    path = polyline_paths(lines)
    hint = SpatialPathHint(arm)
    arc = project(path, arm.fk(theta)[:, -1:]).arc[:, 0]
    inside = None
    for k in range(int(0.31 / STEP) + 30):
        p = at(path, torch.clamp(arc + k * STEP, max=0.28))
        ctx = context(arm, theta, p, previous=inside)
        inside = ctx.inside
        new = hint(ctx)
        assert bool((hint.objective(ctx, new) <= hint.objective(ctx, theta) + 1e-15).all())
        theta = new
    assert bool(inside[:, -3:].all())
    d = path_distance(arm, theta, p, inside)
    straight = [i for i, c in enumerate(lines)
                if np.linalg.norm(c[1] - c[0]) >= 0.35 and c[0][2] == MOUTH[2]]
    assert len(straight) >= 10
    assert float(d[straight].max()) < 1e-4, dict(zip(names, d.tolist(), strict=True))


# ------------------------------------------------------------------ batch, limits, steps
def _random_case(arm: Arm, seed: int, B: int) -> HintContext:
    """B episodes: random seeded bent paths from the mouth, configurations near the start
    pose, p_d somewhere on the first 0.4 m."""
    rng = np.random.default_rng(seed)
    lines = []
    for _ in range(B):
        moves = [("z", 0.0, float(rng.uniform(0.2, 0.4)))]
        moves += [("x", float(rng.uniform(-180, 180)), 0.0),
                  ("z", float(rng.uniform(10, 60)), float(rng.uniform(0.3, 1.0)))]
        lines.append(turns_centerline(MOUTH, moves))
    path = at(polyline_paths(lines), torch.as_tensor(rng.uniform(0.0, 0.4, B), dtype=T))
    theta = start_pose(arm.name) + torch.as_tensor(rng.normal(0, 0.1, (B, arm.dof)), dtype=T)
    lo, hi = arm.limits()
    return context(arm, torch.clamp(theta, lo, hi), path)


@pytest.mark.parametrize("robot", ["snake", "spatial7"])
def test_a_batch_equals_its_episodes_one_by_one(arms: dict[str, Arm], robot: str) -> None:
    arm = arms[robot]
    ctx = _random_case(arm, 7, 6)
    hint = SpatialPathHint(arm)
    batch = hint(ctx)
    for b in range(6):
        one = context(arm, ctx.theta[b:b + 1], ctx.path.rows(torch.tensor([b])),
                      inside=ctx.inside[b:b + 1])
        assert float((hint(one) - batch[b:b + 1]).abs().max()) < 1e-12, b
    assert bool((batch != ctx.theta).any())


@pytest.mark.parametrize("robot", ["snake", "spatial7"])
def test_limits_and_max_step_hold_from_any_start(arms: dict[str, Arm], robot: str) -> None:
    """Started at, beyond and near the limits, with big and small max_step."""
    arm = arms[robot]
    ctx = _random_case(arm, 8, 8)
    lo, hi = arm.limits()
    theta = ctx.theta.clone()
    theta[0] = hi
    theta[1] = lo
    theta[2] = hi + 0.05  # beyond the limits: the hint comes back within them
    theta[3, ::2] = hi[::2] - 1e-3
    ctx = context(arm, theta, ctx.path)
    for max_step in (math.radians(0.5), math.radians(3.0), 0.5):
        h = SpatialPathHint(arm, max_step=max_step)(ctx)
        assert bool(((h >= lo) & (h <= hi)).all()), max_step
        inside_limits = ((theta >= lo) & (theta <= hi)).all(1)
        step = (h - theta).abs().amax(1)
        assert float(step[inside_limits].max()) <= max_step + 1e-15, max_step
        assert float(step[2]) <= 0.05 + max_step + 1e-15


def test_weights_ramp_as_the_planar_hint_and_frames_outside_keep_their_angles(
        arms: dict[str, Arm]) -> None:
    """Links inside weigh 1; a link outside weighs smoothstep((arc + r) / r), r = approach *
    a_j (the next link's a for a zero-length one); far out nothing pulls its joints."""
    arm = arms["snake"]
    path = at(polyline_paths([np.array([MOUTH, [2.5, 0.0, 0.6]])]), torch.tensor([0.3],
                                                                                    dtype=T))
    theta = torch.zeros(1, arm.dof, dtype=T)
    ctx = context(arm, theta, path)
    hint = SpatialPathHint(arm, approach=1.5)
    w = hint.weights(ctx)[0].numpy()
    tips = arm.fk(theta)[0, arm.joint_frames[1:] + [arm.n_frames - 1], 0].numpy() - 0.6
    for j, arc in enumerate(tips):
        if ctx.inside[0, j]:
            assert w[j] == 1.0
        else:
            r = 1.5 * 0.1
            x = min(max((arc + r) / r, 0.0), 1.0)
            assert abs(w[j] - (3 * x * x - 2 * x ** 3)) < 1e-12, j
    assert w[4] == 0.0 and 0.0 < w[5] < 1.0  # link 5's tip is 0.1 m before the mouth
    # the straight snake already lies on this path: the hint does not move it
    assert float((hint(ctx) - theta).abs().max()) < 1e-12


def test_path3d_is_registered_and_refuses_bad_options(arms: dict[str, Arm]) -> None:
    arm = arms["spatial7"]
    assert HINTS["path3d"] is SpatialPathHint
    assert isinstance(make_hint("path3d", arm=arm), SpatialPathHint)
    with pytest.raises(ConfigError, match="path3d"):
        make_hint("path3d")
    for bad in ({"iterations": 0}, {"damping": 0.0}, {"max_step": -1.0}, {"hold": -1.0},
                {"approach": math.nan}, {"iterations": 2.5}):
        with pytest.raises(ConfigError, match="path3d hint"):
            SpatialPathHint(arm, **bad)
    with pytest.raises(ConfigError, match="hintik.Arm"):
        SpatialPathHint("spatial7")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["ur5", "panda", "spatial7"])
def test_chains_that_cannot_fit_get_the_nearest_configuration(name: str) -> None:
    """UR5 (shoulder and elbow offsets), Panda (offsets at the elbow and the wrist) and
    spatial7 cannot lay their frames on a bent path through their tool. With every link
    inside (every frame weighs 1, the targets fixed) the hint, called until it settles,
    is no further from the targets than scipy's bounded least squares from the same
    start, and on the way every call comes nearer; limits and max_step hold."""
    scipy_opt = pytest.importorskip("scipy.optimize")
    arm = _jacobian_arm(name)
    lo, hi = arm.limits()
    lo = torch.where(torch.isfinite(lo), lo, -math.pi)
    hi = torch.where(torch.isfinite(hi), hi, math.pi)
    gen = torch.Generator().manual_seed(4)
    theta = lo + (hi - lo) * (0.35 + 0.3 * torch.rand(2, arm.dof, generator=gen, dtype=T))
    Tf = arm.transforms(theta)
    tool, d = Tf[:, -1, :3, 3].numpy(), Tf[:, -1, :3, 2].numpy()
    lines = [np.stack([p - 0.6 * u, p, p + 0.3 * u + 0.2 * np.cross(u, [0.0, 0.0, 1.0])])
             for p, u in zip(tool, d, strict=True)]
    path = at(polyline_paths(lines), torch.full((2,), 0.65, dtype=T))
    inside = torch.ones(2, arm.dof, dtype=torch.bool)
    hint = SpatialPathHint(arm, max_step=0.2, iterations=10)
    start = theta
    for _ in range(30):
        ctx = context(arm, theta, path, inside=inside)
        new = hint(ctx)
        assert bool((hint.objective(ctx, new) <= hint.objective(ctx, theta) + 1e-15).all())
        assert float((new - theta).abs().max()) <= 0.2 + 1e-12
        assert bool(((new >= lo) & (new <= hi)).all())
        theta = new
    ctx = context(arm, start, path, inside=inside)
    for b in range(2):
        one = replace(ctx, theta=start[b:b + 1], joints=ctx.joints[b:b + 1],
                      target=ctx.target[b:b + 1], path=path.rows(torch.tensor([b])),
                      inside=inside[:1], tips=None, segs=None, psi_max=ctx.psi_max[:1])

        def cost(x: np.ndarray, one: HintContext = one) -> float:
            th = torch.as_tensor(x, dtype=T)[None]
            return float(hint.objective(one, th)[0])

        ref = scipy_opt.minimize(cost, start[b].numpy(), method="L-BFGS-B",
                                 bounds=list(zip(lo.tolist(), hi.tolist(), strict=True)),
                                 options={"maxiter": 2000, "ftol": 1e-15, "gtol": 1e-12})
        ours = float(hint.objective(one, theta[b:b + 1])[0])
        assert ours <= ref.fun + 1e-9, (b, ours, ref.fun)  # measured: equal to 1e-13
        assert ref.fun < cost(start[b].numpy()) - 1e-3  # there was something to gain
