"""Start poses: :func:`start_pose` for any space, and the pipe's and mesh's own search.

:func:`start_pose` is the one public entry point (``hintik.start_pose``): it asks the
space for its own search (``space.start_pose``, the space protocol): a planar tube's puts
the arm at its mouth (:func:`hintik.sim.spaces.tube_pose.start_pose`), a round pipe's and
a triangle mesh duct's in front of it (:func:`round_start_pose`, below); it always
returns radians.

Suggested start poses for a spatial arm in front of a round pipe (issue 14).

The pose puts the arm on its side of the bulkhead, clear of the bulkhead and of the
opening's rim, with its end-effector ``standoff`` before the mouth on the pipe's axis
and its sensor axis (the end link's x axis by default) pointing into the pipe. It is
found by minimising a smooth penalty from several seeded random guesses with L-BFGS
(joint limits by construction: ``theta = mid + half * tanh(phi)``) and checked with
the pipe's own clearance (:func:`~hintik.sim.spaces.pipe_geometry.pipe_clearance`)
afterwards; :func:`pipe_start_pose` raises :class:`~hintik.errors.PoseError` when no
guess gives a pose that passes.

A mesh duct (:class:`~hintik.sim.spaces.mesh.Mesh`) needs its ``centerline``: the mouth is
its first point and the axis its first segment, and the smooth search runs on the round
pipe of the mesh's diameter around that centerline (the walls near the mouth: the
bulkhead and the rim); the pose is then checked against the mesh's own triangles
(:func:`~hintik.sim.spaces.mesh_geometry.mesh_clearance`).

``scripts/pipe_start_poses.py`` writes these poses into the bundled pipes' files
(``start_poses``, [deg]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hintik.errors import PoseError
from hintik.robot.arm import Arm
from hintik.sim.spaces.centerline import AlongCenterline
from hintik.sim.spaces.pipe_geometry import pipe_point_clearance

__all__ = ["StartPoseCheck", "check_start_pose", "pipe_start_pose", "round_start_pose",
           "start_pose"]

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class StartPoseCheck:
    """How a start pose sits in front of a pipe.

    Attributes:
        behind: [m] the least distance of any frame origin but the end link's behind
            the bulkhead plane (positive: on the arm's side).
        clearance: [m] the arm's certified clearance from the pipe's walls
            (:func:`~hintik.sim.spaces.pipe_geometry.pipe_clearance`; the bulkhead and rim).
        ee_error: [m] the end-effector's distance from ``mouth - standoff * axis``.
        heading_error: [rad] the angle between the sensor axis and the pipe's axis.
        within_limits: every joint within its limits.
        self_distance: [m] the least distance between non-adjacent links (sampled).
    """

    behind: float
    clearance: float
    ee_error: float
    heading_error: float
    within_limits: bool
    self_distance: float


def _samples(points: torch.Tensor, k: int) -> torch.Tensor:
    """``(B, F, 3)`` -> ``(B, F - 1, k, 3)`` points along every segment."""
    s = torch.linspace(0.0, 1.0, k, dtype=points.dtype, device=points.device)[:, None]
    a, b = points[:, :-1, None], points[:, 1:, None]
    return a + s * (b - a)


def _distinct(arm: Arm) -> list[int]:
    """The frames with an origin of their own (after a non-zero segment), root first."""
    seg = arm.segment_lengths
    return [0] + [f for f in range(1, arm.n_frames) if seg[f - 1] > 1e-12]


def _self_distance(points: torch.Tensor, k: int = 6) -> torch.Tensor:
    """``(B,)`` [m] the least distance between sampled points of non-adjacent segments."""
    x = _samples(points, k)  # (B, S, k, 3)
    S = x.shape[1]
    if S < 3:
        return torch.full(points.shape[:1], math.inf, dtype=points.dtype)
    d = torch.cdist(x.flatten(1, 2), x.flatten(1, 2))  # (B, S k, S k)
    seg = torch.arange(S).repeat_interleave(k)
    far = (seg[:, None] - seg[None, :]).abs() >= 2
    return torch.where(far, d, math.inf).flatten(1).amin(-1)


@dataclass(frozen=True)
class _Round(AlongCenterline):
    """The round pipe a start pose is searched in (its name, centerline, radius)."""

    name: str
    centerline: np.ndarray
    radius: float


def _geometry(arm: Arm, theta: torch.Tensor, pipe: _Round, axis: int
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Distinct frame origins ``(B, K, 3)``, the signed distances of the frames past the
    bulkhead ``(B, K)`` and the sensor axis ``(B, 3)`` at ``theta``."""
    T = arm.transforms(theta)
    pts = T[:, _distinct(arm), :3, 3]
    mouth = torch.as_tensor(pipe.mouth, dtype=theta.dtype)
    u = torch.as_tensor(pipe.axis, dtype=theta.dtype)
    return pts, (pts - mouth) @ u, T[:, -1, :3, axis]


def _penalty(arm: Arm, theta: torch.Tensor, pipe: _Round, axis: int, standoff: float,
             margin: float) -> torch.Tensor:
    """``(B,)`` the smooth cost a start pose minimises (zero at a pose that fits)."""
    dt = theta.dtype
    pts, s, heading = _geometry(arm, theta, pipe, axis)
    mouth = torch.as_tensor(pipe.mouth, dtype=dt)
    u = torch.as_tensor(pipe.axis, dtype=dt)
    ee = ((pts[:, -1] - (mouth - standoff * u)) ** 2).sum(-1)
    head = ((heading - u) ** 2).sum(-1)
    behind = torch.relu(s[:, :-1] + margin).pow(2).sum(-1)
    c = torch.as_tensor(pipe.centerline, dtype=dt)[None].expand(len(theta), -1, -1)
    x = _samples(pts, 5).flatten(1, 2)
    wall = torch.relu(margin - pipe_point_clearance(x, c, None, pipe.radius)).pow(2).sum(-1)
    own = torch.relu(margin - _self_distance(pts)).pow(2)
    return 100 * ee + head + 10 * behind + 10 * wall + 10 * own + 1e-4 * (theta ** 2).sum(-1)


def _round(space: Any) -> _Round:
    """The round pipe a start pose is searched in: the pipe of the space's diameter about
    its guide line (a pipe's own; a mesh's centerline: module docstring)."""
    c = space.guide_line()
    if c is None:
        raise PoseError(f"start_pose: {space.kind} {space.name!r} has no centerline (its "
                        "first point is the mouth: add \"centerline\" to its file)")
    return _Round(name=space.name, centerline=np.asarray(c, dtype=np.float64),
                  radius=float(space.diameter) / 2.0)


def _wall_clearance(space: Any, points: torch.Tensor) -> float:
    """[m] the certified clearance of the arm ``points`` ``(1, F, 3)`` from the space's
    walls: the clearance of its own world (``world_batch``)."""
    world = type(space).world_batch([space], points.dtype, points.device)
    return float(world.clearance(points)[0])


def check_start_pose(arm: Arm, pipe: Any, theta: torch.Tensor, *, sensor_axis: str = "x",
                     standoff: float = 0.03) -> StartPoseCheck:
    """Measure a start pose ``theta`` ``(n,)`` [rad] in front of ``pipe`` (a
    :class:`~hintik.sim.spaces.pipe.Pipe`, or a :class:`~hintik.sim.spaces.mesh.Mesh` with a
    centerline: its clearance is then from its triangles)."""
    space, pipe = pipe, _round(pipe)
    th = torch.as_tensor(theta, dtype=torch.float64).reshape(1, -1)
    pts, s, heading = _geometry(arm, th, pipe, _AXES[sensor_axis])
    u = torch.as_tensor(pipe.axis, dtype=torch.float64)
    mouth = torch.as_tensor(pipe.mouth, dtype=torch.float64)
    lo, hi = arm.limits()
    return StartPoseCheck(
        behind=float(-s[0, :-1].max()),
        clearance=_wall_clearance(space, arm.fk(th)),
        ee_error=float(torch.linalg.vector_norm(pts[0, -1] - (mouth - standoff * u))),
        heading_error=float(torch.arccos(torch.clamp(heading[0] @ u, -1.0, 1.0))),
        within_limits=bool(((th[0] >= lo) & (th[0] <= hi)).all()),
        self_distance=float(_self_distance(pts)[0]),
    )


def _fits(check: StartPoseCheck, margin: float) -> bool:
    return (check.within_limits and check.behind >= margin / 2
            and check.clearance >= margin / 2 and check.ee_error <= 1e-3
            and check.heading_error <= math.radians(1.0) and check.self_distance >= margin / 2)


def pipe_start_pose(arm: Arm, pipe: Any, *, sensor_axis: str = "x", standoff: float = 0.03,
                    margin: float = 0.05, guesses: int = 12, seed: int = 0,
                    max_iter: int = 400) -> np.ndarray:
    """A start pose [deg] ``(n,)`` for ``arm`` in front of ``pipe`` (module docstring):
    a :class:`~hintik.sim.spaces.pipe.Pipe`, or a :class:`~hintik.sim.spaces.mesh.Mesh` with a
    centerline.

    Args:
        sensor_axis: the end link's axis that must point into the pipe (``x``, ``y``, ``z``).
        standoff: [m] the end-effector's distance before the mouth, on the axis.
        margin: [m] the clearance wanted from the bulkhead, the rim and between links;
            a pose is accepted with half of it.
        guesses, seed, max_iter: the random starts and L-BFGS's iterations (per run;
            two runs).

    Raises:
        PoseError: no guess fits (the arm cannot reach, or not clear of the walls).
    """
    if sensor_axis not in _AXES:
        raise PoseError(f"pipe_start_pose: sensor_axis must be x, y or z, got {sensor_axis!r}")
    space, pipe = pipe, _round(pipe)
    lo, hi = arm.limits()
    lo = torch.where(torch.isfinite(lo), lo, torch.full_like(lo, -math.pi))
    hi = torch.where(torch.isfinite(hi), hi, torch.full_like(hi, math.pi))
    mid, half = (hi + lo) / 2, (hi - lo) / 2 * (1 - 1e-9)
    gen = torch.Generator().manual_seed(seed)
    phi = (0.5 * torch.randn(guesses, arm.dof, generator=gen, dtype=torch.float64))
    phi.requires_grad_(True)
    opt = torch.optim.LBFGS([phi], max_iter=max_iter, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-12, tolerance_change=1e-15)
    axis = _AXES[sensor_axis]

    def closure() -> torch.Tensor:
        opt.zero_grad()
        cost = _penalty(arm, mid + half * torch.tanh(phi), pipe, axis, standoff, margin).sum()
        cost.backward()
        return cost

    for _ in range(2):  # a second run from the first's end: L-BFGS restarts its history
        opt.step(closure)
    with torch.no_grad():
        theta = mid + half * torch.tanh(phi)
        cost = _penalty(arm, theta, pipe, axis, standoff, margin)
    for k in torch.argsort(cost).tolist():
        check = check_start_pose(arm, space, theta[k], sensor_axis=sensor_axis, standoff=standoff)
        if _fits(check, margin):
            return np.degrees(theta[k].numpy())
    raise PoseError(f"pipe_start_pose: no clear start pose of {arm.name} found in front of "
                    f"{space.kind} {pipe.name!r} ({guesses} guesses)")


def start_pose(arm: Arm, space: Any, depth: float | None = None,
               seed: int | np.random.Generator = 0, **options: Any) -> np.ndarray:
    """A clear start pose ``(n,)`` [rad] of ``arm`` at the mouth of ``space``, any kind:
    the space's own search, ``space.start_pose(arm, depth, seed, **options)``.

    ``depth`` [m] is where the end-effector goes along the space's axis from the mouth
    (> 0 inside, < 0 outside); the sensor axis points along the axis, into the space.

    * a planar tube: :func:`hintik.sim.spaces.tube_pose.start_pose`
      (damped least squares from ``seed``-ed random poses, the clearest kept); default
      depth a quarter of the tube's diameter before the mouth;
    * a round pipe or a triangle mesh with a centerline: :func:`round_start_pose`, that is
      :func:`pipe_start_pose` (the arm behind the bulkhead, clear of it and of the
      rim, ``standoff = -depth``); default depth 0.03 m before the mouth. ``seed`` must
      be an integer here.

    ``options`` go to that function (planar: ``guess``, ``tries``, ``iters``,
    ``heading_tol``, ``min_clearance``; pipe and mesh: ``sensor_axis``, ``margin``,
    ``guesses``, ``max_iter``).

    Example::

        import hintik
        arm = hintik.Arm("spatial7")
        pipe = hintik.Space.load("pipe_bend60")        # or a planar tube, or a mesh
        theta0 = hintik.start_pose(arm, pipe)          # [rad], 0.03 m before the mouth
        ep = hintik.simulate(arm, pipe, theta0).episode(0)

    Raises:
        PoseError: no clear pose was found, the space has no centerline (the mouth and
            the axis come from it), or ``space`` is no space.
    """
    if not callable(getattr(space, "start_pose", None)):
        raise PoseError(f"start_pose: expected a space (of the space protocol): a planar "
                        f"space, a pipe or a mesh, got {type(space).__name__}")
    return space.start_pose(arm, depth, seed, **options)  # type: ignore[no-any-return]


def round_start_pose(arm: Arm, space: Any, depth: float | None, seed: Any,
                     options: dict[str, Any]) -> np.ndarray:
    """The start pose [rad] of a round pipe or a mesh duct (``space.start_pose``):
    :func:`pipe_start_pose` with ``standoff = -depth`` (default 0.03 m before the mouth)
    and an integer ``seed``."""
    if not isinstance(seed, (int, np.integer)):
        raise PoseError(f"start_pose: for a {space.kind} the seed must be an integer, "
                        f"got {type(seed).__name__}")
    standoff = 0.03 if depth is None else -float(depth)
    deg = pipe_start_pose(arm, space, standoff=standoff, seed=int(seed), **options)
    return np.radians(deg)
