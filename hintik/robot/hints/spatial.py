"""The ``path3d`` hint: follow-the-leader for any serial chain in 3-D (section 3.1).

The planar ``path`` hint (:mod:`hintik.robot.hints.path`) places the joints of the links
inside on the planned path, from p_d backward, each a link length from the next, and
turns the links into those directions. A spatial chain cannot be posed by link
angles: its joints turn about axes of any direction, and its frame origins may be
offset from one another (UR's shoulder and elbow offsets, Panda's). This hint works
with the chain's frame origins instead (the points :attr:`hintik.Kinematics.points`
holds, the polyline the evaluation checks):

1. **Targets.** From p_d backward, each distinct frame origin gets the point of the
   path at its segment's length behind the next one (:func:`~hintik.robot.hints.place_behind`,
   the first segment extended backward past the mouth), as the planar hint does for
   joints. Frames whose origins always coincide (a two-axis joint, a wrist with
   intersecting axes) are one point.
2. **Weights.** A frame counts with the weight of the link it belongs to: 1 for a link
   inside, and for a link outside the smoothstep of the planar hint, rising from 0
   when the link's tip is ``approach * a_j`` before the mouth to 1 at the mouth, so
   the hint has no jump when a tip crosses the mouth. Frames of links further out
   have no target. The end link's origin always has weight 1 on p_d itself, where
   the controller puts it (before the mouth too: on the first segment's backward
   extension).
3. **Fit.** A few damped least-squares (Levenberg-Marquardt) iterations from the
   current theta minimise::

       sum_k w_k |p_k(theta) - q_k|^2 + sum_j hold^2 (1 - w_j) (theta_j - theta0_j)^2

   (the positional part of eq. (6) for every frame: column j of frame k is
   ``z_j x (p_k - p_j)`` for a revolute joint j before k, ``z_j`` for a prismatic one,
   :func:`frame_jacobians`): frames of the links inside go on the path, or as near as
   the chain allows when it cannot put them there (the least-squares optimum), and
   the joints of links outside stay near their current angles (``hold``).
4. **Continuity and limits.** Every iterate is clipped to ``theta0 +- max_step`` and
   to the joint limits: the hint is never more than ``max_step`` from the arm's
   current configuration, so from one call to the next it moves by the arm's own
   motion plus at most ``2 max_step``.

It never sees the walls: only the arm's own model (the :class:`~hintik.Arm` it is
built with) and the plan.

How it is called: ``SpatialPathHint(arm)(ctx)`` (or ``make_hint("path3d", arm=arm)``)
with a :class:`~hintik.robot.hints.HintContext` whose fields it reads are

* ``theta`` ``(B, n)``: the current joint angles (the fit starts there; it computes
  every frame's transform from them with ``arm.transforms``);
* ``target`` ``(B, 3)``: p_d, on ``path`` at arc length ``path.travelled``;
* ``path`` (or ``segs``, its :class:`~hintik.robot.planner.Segments` when the loop built
  them once for the step): the planned path in 3-D;
* ``joints`` ``(B, n + 1, 3)``: the origins of the joint frames and, last, the end
  link's (``Kinematics.points[:, arm.joint_frames + [F - 1]]``), whose arc lengths
  along the path (``tips``, when the loop has them) drive the entrance ramp;
* ``inside`` ``(B, n)`` bool: the links inside.

``link_lengths``, ``axis_sign`` and ``psi_max`` are not used (the arm gives the
lengths; axis signs are a planar notion). The result is theta_h ``(B, n)`` [rad],
batched over B without a loop over the batch.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from hintik.errors import ConfigError
from hintik.robot.arm import Arm
from hintik.robot.hints.base import HintContext, HintGenerator, register_hint
from hintik.robot.hints.path import place_behind
from hintik.robot.planner import Path, Segments

__all__ = ["SpatialPathHint", "frame_jacobians", "frame_targets"]

#: [m] segments shorter than this at the zero pose (and not prismatic) join their frames
_SAME = 1e-12


def frame_jacobians(transforms: torch.Tensor, axes: torch.Tensor, joint_frames: torch.Tensor,
                    prismatic: torch.Tensor | None = None,
                    frames: torch.Tensor | None = None) -> torch.Tensor:
    """Positional Jacobians of frame origins (eq. (6) for every frame, not only the end).

    Column j of frame k is ``z_j x (p_k - p_j)`` for a revolute joint j at or before k
    and ``z_j`` for a prismatic one (zero for joints after k), with ``z_j`` joint j's
    axis and ``p_j`` its origin in base coordinates (its child frame's). Computed as one
    batched product: ``z_j x (p_k - p_j) = sum_a p_k,a (z_j x e_a) - z_j x p_j``.

    Args:
        transforms: ``(B, F, 4, 4)`` every frame's pose (:meth:`hintik.Arm.transforms`).
        axes: ``(n, 3)`` joint axes in their own frames (:attr:`hintik.Arm.joint_axes`).
        joint_frames: ``(n,)`` long, the frame of each joint (:attr:`hintik.Arm.joint_frames`).
        prismatic: ``(n,)`` bool, True for prismatic joints (None: all revolute).
        frames: ``(K,)`` long, the frames wanted (None: all F).

    Returns:
        ``(B, K, 3, n)`` [m/rad or m/m].
    """
    B, F = transforms.shape[:2]
    frames = torch.arange(F, device=transforms.device) if frames is None else frames
    Tj = transforms[:, joint_frames]  # (B, n, 4, 4)
    z = (Tj[..., :3, :3] @ axes.to(transforms)[:, :, None])[..., 0]  # (B, n, 3)
    zx, zy, zz = z.unbind(-1)
    zero = torch.zeros_like(zx)
    # rows a = x, y, z: z_j x e_a; last row: -(z_j x p_j); each (B, 3, n) over (i, j)
    W = torch.stack([torch.stack([zero, zz, -zy], 1), torch.stack([-zz, zero, zx], 1),
                     torch.stack([zy, -zx, zero], 1),
                     -torch.linalg.cross(z, Tj[..., :3, 3], dim=-1).mT], dim=1)
    n = z.shape[1]
    pk = transforms[:, frames, :, 3]  # (B, K, 4): [p_k, 1]
    J = torch.bmm(pk, W.reshape(B, 4, 3 * n)).reshape(B, -1, 3, n)
    if prismatic is not None:
        J = torch.where(prismatic, z.mT[:, None], J)
    after = frames[:, None] >= joint_frames[None, :]  # (K, n): joint j moves frame k
    return J * after[:, None, :].to(J.dtype)


def frame_targets(path: Path | Segments, target: torch.Tensor, arc: torch.Tensor,
                  lengths: torch.Tensor) -> torch.Tensor:
    """Follow-the-leader targets: points of the path behind p_d at the given spacings.

    Args:
        path: the planned path (or its segments).
        target: ``(B, 3)`` [m] p_d, the last point's target, at arc length ``arc`` ``(B,)``.
        lengths: ``(B, K - 1)`` [m] the distance from each point to the next.

    Returns:
        ``(B, K, 3)`` [m]: point K - 1 is ``target``, point k lies ``lengths[:, k]``
        behind point k + 1 along the path (:func:`~hintik.robot.hints.place_behind`).
    """
    g = path if isinstance(path, Segments) else Segments.of(path)
    out = [target]
    q, a = target, arc
    for k in range(lengths.shape[1] - 1, -1, -1):
        q, a = place_behind(g, q, a, lengths[:, k])
        out.append(q)
    return torch.stack(out[::-1], dim=1)


def _groups(arm: Arm) -> tuple[list[int], list[list[int]]]:
    """The distinct frame origins from the first joint on: ``(representatives, members)``.

    Frames after a zero-length segment (not a prismatic joint's) share the previous
    frame's origin in every pose; each group is represented by its first frame.
    """
    seg = arm.segment_lengths
    first = arm.joint_frames[0]
    sliding = {f for f, t in zip(arm.joint_frames, arm.joint_types, strict=True)
               if t == "prismatic"}
    reps: list[int] = [first]
    members: list[list[int]] = [[first]]
    for f in range(first + 1, arm.n_frames):
        if seg[f - 1] <= _SAME and f not in sliding:
            members[-1].append(f)
        else:
            reps.append(f)
            members.append([f])
    return reps, members


def _owners(arm: Arm) -> np.ndarray:
    """``(F,)`` the link (movable joint index) each frame belongs to; n before the first joint."""
    owner = np.full(arm.n_frames, arm.dof)
    for j, f in enumerate(arm.joint_frames):
        owner[f:] = j
    return owner


def _ramp_lengths(arm: Arm) -> np.ndarray:
    """``(n,)`` [m] each link's length, or for a zero-length one the next non-zero link's."""
    a = arm.link_lengths
    out = a.copy()
    nxt = float(a[a > _SAME][-1]) if (a > _SAME).any() else 1.0
    for j in range(arm.dof - 1, -1, -1):
        if a[j] > _SAME:
            nxt = float(a[j])
        out[j] = nxt
    return out


@register_hint
class SpatialPathHint(HintGenerator):
    """Follow-the-leader on the planned path for any serial chain in 3-D (``path3d``).

    See :mod:`hintik.robot.hints.spatial` for the method and what it reads from the context.

    Args:
        arm: the arm whose model the hint uses (its frames, axes, limits).
        iterations: damped least-squares iterations per call (>= 1).
        damping: lambda [m] of each iteration's step.
        hold: [m/rad] how strongly the joints of links outside keep their angles.
        max_step: [rad] the most any joint of the hint differs from the current theta.
        approach: fraction of its length a_j before the mouth at which a link starts
            turning toward the entry direction (as the planar ``path`` hint).
    """

    name = "path3d"
    takes_arm = True

    def __init__(self, arm: Arm, *, iterations: int = 4, damping: float = 0.01,
                 hold: float = 0.02, max_step: float = math.radians(3.0),
                 approach: float = 0.5, relax: float = math.radians(0.5)) -> None:
        if not isinstance(arm, Arm):
            raise ConfigError(f"path3d hint: arm must be a hintik.Arm, not {type(arm).__name__}")
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise ConfigError(
                f"path3d hint: iterations must be an integer >= 1, got {iterations!r}")
        for what, value in (("damping", damping), ("max_step", max_step),
                            ("approach", approach)):
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"path3d hint: {what} must be positive, got {value!r}")
        if not (math.isfinite(relax) and relax >= 0):
            raise ConfigError(f"path3d hint: relax must be >= 0, got {relax!r}")
        self.relax = float(relax)
        if not (math.isfinite(hold) and hold >= 0):
            raise ConfigError(f"path3d hint: hold must be >= 0, got {hold!r}")
        self.arm = arm
        self.iterations = iterations
        self.damping, self.hold = float(damping), float(hold)
        self.max_step, self.approach = float(max_step), float(approach)
        reps, members = _groups(arm)
        width = max(len(m) for m in members)
        owner = _owners(arm)
        member_owner = [[int(owner[f]) for f in m] + [arm.dof] * (width - len(m))
                        for m in members]
        self._reps = torch.tensor(reps)
        self._member_owner = torch.tensor(member_owner)  # (G, width); n pads (weight 0)
        self._joint_frames = torch.tensor(arm.joint_frames)
        self._prismatic = torch.tensor([t == "prismatic" for t in arm.joint_types])
        self._axes = torch.tensor(arm.joint_axes)
        self._ramp = torch.tensor(_ramp_lengths(arm))
        lo, hi = arm.limits()
        self._lo, self._hi = lo, hi

    def link_targets(self, ctx: HintContext) -> torch.Tensor:
        """Not used: a spatial chain is not posed by planar link angles; call the hint."""
        raise NotImplementedError("path3d gives joint angles directly (call it)")

    def weights(self, ctx: HintContext) -> torch.Tensor:
        """``(B, n)`` each link's weight: 1 inside, the entrance smoothstep outside."""
        arc = ctx.tip_projection().arc  # (B, n) tips of the links
        ramp = self.approach * self._ramp.to(arc)
        x = ((arc + ramp) / ramp).clamp(0.0, 1.0)
        w = x * x * torch.rsub(2 * x, 3.0)  # smoothstep 3x^2 - 2x^3: C1 in the tip's position
        return torch.where(ctx.inside, torch.ones_like(w), w)

    def _setup(self, ctx: HintContext) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor,
                                                 torch.Tensor]:
        """The fit's data: link weights ``(B, n)``, square-rooted point weights
        ``(B, G, 1)``, targets ``(B, G, 3)`` and the transforms at ``ctx.theta``."""
        dev = ctx.theta.device
        w_link = self.weights(ctx)  # (B, n)
        padded = torch.cat([w_link, torch.zeros_like(w_link[:, :1])], dim=1)
        w = padded[:, self._member_owner.to(dev)].amax(-1)  # (B, G)
        w = torch.cat([w[:, :-1], torch.ones_like(w[:, -1:])], dim=1)  # the end link: p_d
        sw = w.sqrt()[..., None]  # (B, G, 1)
        T = self.arm.transforms(ctx.theta)
        p = T[:, self._reps.to(dev), :3, 3]
        q = frame_targets(ctx.segments(), ctx.target, ctx.path.travelled,
                          torch.linalg.vector_norm(p[:, 1:] - p[:, :-1], dim=-1))
        return w_link, sw, q, T

    def objective(self, ctx: HintContext, theta: torch.Tensor) -> torch.Tensor:
        """``(B,)`` [m^2] ``sum_k w_k |p_k(theta) - q_k|^2``: how far ``theta`` ``(B, n)``
        puts the frames from their targets (the fit's cost without its hold term)."""
        _, sw, q, _ = self._setup(ctx)
        p = self.arm.transforms(theta)[:, self._reps.to(theta.device), :3, 3]
        return (((p - q) * sw) ** 2).sum((-1, -2))

    def _residual(self, T: torch.Tensor, theta: torch.Tensor, theta0: torch.Tensor,
                  q: torch.Tensor, sw: torch.Tensor, hold: torch.Tensor
                  ) -> tuple[torch.Tensor, torch.Tensor]:
        """At ``theta`` (its transforms ``T``): the weighted residual ``(B, 3G)`` and the
        cost ``(B,)`` of the fit (the hold term included)."""
        r = ((q - T[:, self._reps.to(theta.device), :3, 3]) * sw).flatten(1)
        return r, (r * r).sum(-1) + (hold * (theta - theta0) ** 2).sum(-1)

    def _jacobian(self, T: torch.Tensor, sw: torch.Tensor) -> torch.Tensor:
        """``(B, 3G, n)`` the weighted Jacobian of the residual's points."""
        dev, dt = T.device, T.dtype
        J = frame_jacobians(T, self._axes.to(device=dev, dtype=dt), self._joint_frames.to(dev),
                            self._prismatic.to(dev), self._reps.to(dev))
        return (J * sw[..., None]).flatten(1, 2)

    def __call__(self, ctx: HintContext) -> torch.Tensor:
        """theta_h ``(B, n)`` [rad]: the fit of :mod:`hintik.robot.hints.spatial` from
        ``ctx.theta``.

        Levenberg-Marquardt, batched: an episode's step is kept only where it lowers the
        cost (its damping then falls), else the step is dropped and the damping raised,
        so the hint's cost is never above the current configuration's.
        """
        theta0 = ctx.theta
        dev, dt = theta0.device, theta0.dtype
        w_link, sw, q, T = self._setup(ctx)
        hold = self.hold ** 2 * (1.0 - w_link)
        lo, hi = self._lo.to(device=dev, dtype=dt), self._hi.to(device=dev, dtype=dt)
        box_lo = (theta0 - self.max_step).clamp(lo, hi)
        box_hi = (theta0 + self.max_step).clamp(lo, hi)
        theta = torch.minimum(torch.maximum(theta0, box_lo), box_hi)  # within the limits
        if bool((theta != theta0).any()):
            T = self.arm.transforms(theta)
        # the joints of links outside are held at their angle moved ``relax`` toward the
        # middle of their range (joint-limit avoidance: a coiled body uncoils as it
        # enters); the hold weighs nothing on the links inside
        rest = theta0 + (0.5 * (lo + hi) - theta0).clamp(-self.relax, self.relax)
        r, cost = self._residual(T, theta, rest, q, sw, hold)
        fit0 = (r * r).sum(-1)  # the frames' fit where it starts: no step may worsen it
        J = self._jacobian(T, sw)
        lam2 = torch.full_like(cost, self.damping ** 2)
        for it in range(self.iterations):
            A = J.mT @ J
            A.diagonal(dim1=-2, dim2=-1).add_(hold + lam2[:, None])
            b = (J.mT @ r[..., None])[..., 0] - hold * (theta - rest)
            L, _ = torch.linalg.cholesky_ex(A)
            step = torch.cholesky_solve(b[..., None], L)[..., 0]
            trial = torch.minimum(torch.maximum(theta + step, box_lo), box_hi)
            T_t = self.arm.transforms(trial)
            r_t, cost_t = self._residual(T_t, trial, rest, q, sw, hold)
            ok = (cost_t <= cost) & ((r_t * r_t).sum(-1) <= fit0)
            theta = torch.where(ok[:, None], trial, theta)
            r = torch.where(ok[:, None], r_t, r)
            cost = torch.where(ok, cost_t, cost)
            lam2 = torch.where(ok, lam2 * (1 / 9), lam2 * 16).clamp(1e-12, 1e6)
            if it + 1 < self.iterations:  # the Jacobian at the episodes' accepted theta
                T = torch.where(ok[:, None, None, None], T_t, T)
                J = self._jacobian(T, sw)
        return theta
