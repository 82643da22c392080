"""``distance``: the map-aware reference controller. IT CHEATS: IT SEES THE WALLS.

Every other controller knows the space only through the sensor's plan and the hint.
This one gets the walls themselves (``needs_walls = True``) and does classical,
distance-based obstacle avoidance at the velocity level, in the spirit of the
paper's ref. [12] (Maciejewski and Klein, 1985): each control step it finds the
*critical point*, the point of the arm closest to any wall, and gives it a
velocity away from the wall through the null space of the task:

    dtheta = J^+ dp + h(d) (J_c N)^+ (v_c - J_c J^+ dp),   N = I - J^+ J

with J the end-effector Jacobian, J_c ``(B, m, n)`` the Jacobian of the critical
point, d its distance to the wall, v_c = gain (1 - d / d0) n_c the repulsive velocity
along the wall's outward normal n_c, and h(d) a smooth activation, 1 below ``d1``,
0 beyond ``d0``: far from every wall the step *is* the pseudoinverse step (eq. 8).
The null-space part is scaled to the loop's joint-step limit (``limit_redundancy``).

By default (``mode="normal"``) only the normal component is controlled (J_c, v_c
projected on n_c, one row), and only pushed, never pulled: the correction is
``max(0, v_n - n_c^T J_c J^+ dp)``, so a point already moving away is left alone and
the critical point may slide along the wall. ``mode="full"`` is the formula as
written above, the whole velocity of the point prescribed.

Null-space repulsion alone cannot keep an arm off the walls once the task uses up
the redundancy (near the end of the reach, a straightened arm at a bend's inner
corner). A velocity damper (Faverjon and Tournassoud, 1987) then takes priority over
the task: within ``d_damp`` the critical point may approach its wall at most at
``approach (d - d_safe) / (d_damp - d_safe)`` per step, and not at all below
``d_safe``. The end-effector then leaves p_d and the loop's guard stops the episode
``blocked`` (``tracking``, or ``joint_step``) instead of letting it collide.

It is the upper bound a map-free method is compared with, not a method of the paper;
the paper names its weaknesses (section 6: the cost of distance computation, links
"bouncing" between walls with a poor choice of the critical point velocity).

The critical point comes from the simulator's :class:`~hintik.sim.world.World`
(``World.critical_point``): exact against planar walls, among 33 samples per link in a
round pipe (the nearer of the pipe wall radially out from the nearest centerline
point, and the bulkhead's face), and in a mesh among the same samples by trimesh's
closest-point query. For a planar arm J_c's columns are
``z_j x (p_c - p_j)`` with z_j = +-z: joint j sits at frame ``joint_frames[j]`` of
``StepInput.points``; the default (frames 1..n, every axis +z) is the layout of the
bundled planar robots and is checked against the loop's Jacobian at the first step.
For a spatial arm (``m = 3``) the columns are :meth:`hintik.Arm.point_jacobian`'s,
from the arm's joint axes. Build it with :meth:`Distance.for_arm` (or call
:meth:`use_arm`; the loop does).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import torch

from hintik.errors import ConfigError
from hintik.robot.controllers.base import (
    Controller,
    StepInput,
    StepOutput,
    limit_redundancy,
    register,
)
from hintik.robot.linalg import damped_pinv
from hintik.sim.geometry import closest_points
from hintik.sim.nearest import CriticalPoint, critical_point
from hintik.sim.world import WallWorld, World

if TYPE_CHECKING:
    from hintik.robot.arm import Arm

__all__ = ["Distance", "CriticalPoint", "closest_points", "critical_point", "point_jacobian"]

_EPS = 1e-12
_MODES = ("normal", "full")


def point_jacobian(
    points: torch.Tensor,
    point: torch.Tensor,
    segment: torch.Tensor,
    joint_frames: torch.Tensor,
    axis_sign: torch.Tensor,
) -> torch.Tensor:
    """``(B, 3, n)`` [m/rad] Jacobian of a point on the arm, for a planar revolute chain.

    Column j is ``axis_sign[j] * z x (point - points[:, joint_frames[j]])`` where joint j
    moves the point's segment (``joint_frames[j] <= segment``), 0 otherwise.

    Args:
        points: ``(B, F, 3)`` [m]; point: ``(B, 3)`` [m]; segment: ``(B,)`` long.
        joint_frames: ``(n,)`` long; axis_sign: ``(n,)`` +-1.
    """
    r = point[:, None, :] - points[:, joint_frames]  # (B, n, 3)
    zc = torch.stack([-r[..., 1], r[..., 0], torch.zeros_like(r[..., 0])], -1)  # z x r
    moves = joint_frames[None, :] <= segment[:, None]  # (B, n)
    cols = torch.where(moves[..., None], axis_sign[None, :, None] * zc, torch.zeros_like(zc))
    return cols.transpose(1, 2)


def _activation(d: torch.Tensor, d1: float, d0: float) -> torch.Tensor:
    """h(d): 1 for d <= d1, 0 for d >= d0, a half cosine between (C^1)."""
    x = ((d - d1) / (d0 - d1)).clamp(0, 1)
    return 0.5 * (1 + torch.cos(math.pi * x))


@register
class Distance(Controller):
    """Map-aware reference (cheats: it sees the walls); critical-point repulsion in the
    null space, Maciejewski-Klein style (ref. [12]). See the module docstring.

    Args:
        d0: [m] activation distance: beyond it the controller is ``pinv``.
        d1: [m] below it the avoidance term is fully on (default ``d0 / 2``).
        gain: [m per control step] speed of the critical point away from the wall at d = 0;
            it falls linearly to 0 at ``d0``.
        damping: [m] lambda of the damped pseudoinverse of J_c N (singular near the base).
        mode: ``"normal"`` (only the normal velocity, pushed away only) or ``"full"``.
        d_safe: [m] the critical point never approaches its wall below this distance.
        d_damp: [m] the velocity damper's influence distance.
        approach: [m per control step] the damper's largest approach speed, at ``d_damp``.
        joint_frames: ``(n,)`` frame index of each joint in ``StepInput.points``
            (default 1..n); axis_sign: ``(n,)`` +-1, joint axis along +z or -z (default +1).
    """

    name = "distance"
    needs_walls = True
    per_episode = ("theta0",)
    world: World  #: the spaces (set by :meth:`reset`; it cheats)

    def keep(self, index: torch.Tensor) -> None:
        super().keep(index)
        self.world = self.world.rows(index)

    def __init__(
        self,
        d0: float = 0.3,
        d1: float | None = None,
        gain: float = 0.01,
        damping: float = 0.05,
        mode: str = "normal",
        d_safe: float = 0.01,
        d_damp: float = 0.1,
        approach: float = 0.01,
        joint_frames: list[int] | None = None,
        axis_sign: list[float] | None = None,
    ) -> None:
        self.d0 = float(d0)
        self.d1 = 0.5 * self.d0 if d1 is None else float(d1)
        self.gain = float(gain)
        self.damping = float(damping)
        self.d_safe = float(d_safe)
        self.d_damp = float(d_damp)
        self.approach = float(approach)
        if not 0 <= self.d_safe < self.d_damp:
            raise ConfigError(
                f"controller 'distance': need 0 <= d_safe < d_damp, got {d_safe!r}, {d_damp!r}"
            )
        if not (math.isfinite(self.approach) and self.approach >= 0):
            raise ConfigError(f"controller 'distance': approach must be >= 0, got {approach!r}")
        if not (math.isfinite(self.d0) and self.d0 > 0):
            raise ConfigError(f"controller 'distance': d0 must be > 0 [m], got {d0!r}")
        if not 0 <= self.d1 < self.d0:
            raise ConfigError(f"controller 'distance': d1 must be in [0, d0), got {d1!r}")
        if not (math.isfinite(self.gain) and self.gain >= 0):
            raise ConfigError(f"controller 'distance': gain must be >= 0, got {gain!r}")
        if not (math.isfinite(self.damping) and self.damping > 0):
            raise ConfigError(f"controller 'distance': damping must be > 0, got {damping!r}")
        if mode not in _MODES:
            raise ConfigError(f"controller 'distance': mode must be one of {_MODES}, got {mode!r}")
        self.mode = mode
        self.spatial_arm: Arm | None = None
        self.joint_frames_opt = None if joint_frames is None else [int(f) for f in joint_frames]
        self.axis_sign_opt = None if axis_sign is None else [float(s) for s in axis_sign]

    @classmethod
    def for_arm(cls, arm: Arm, **options: Any) -> Distance:
        """A ``distance`` controller with ``arm``'s joint frames and axis signs."""
        ctrl = cls(**options)
        ctrl.use_arm(arm)
        return ctrl

    def use_arm(self, arm: Arm) -> None:
        """Take the joint layout from ``arm``: its joint frames and z-axis signs (a planar
        arm), or the arm itself (a spatial arm: the critical point's Jacobian from its
        joint axes, :meth:`hintik.Arm.point_jacobian`)."""
        self.spatial_arm = None if arm.is_planar else arm
        self.joint_frames_opt = list(arm.joint_frames)
        self.axis_sign_opt = [float(s) for s in arm.axis_z_sign]

    def reset(
        self, *, batch: int, n: int, m: int, theta0: torch.Tensor, seed: int, walls: Any = None
    ) -> None:
        super().reset(batch=batch, n=n, m=m, theta0=theta0, seed=seed, walls=walls)
        if m != 2 and self.spatial_arm is None:
            raise ConfigError(
                f"controller 'distance': a spatial task (m = {m}) needs the arm: build it "
                "with Distance.for_arm(arm)"
            )
        if walls is None:
            raise ConfigError("controller 'distance' needs the walls (it is the map-aware one)")
        self.world = walls if isinstance(walls, World) else WallWorld(*walls)
        frames = self.joint_frames_opt or list(range(1, n + 1))
        signs = self.axis_sign_opt or [1.0] * n
        if len(frames) != n or len(signs) != n:
            raise ConfigError(
                f"controller 'distance': joint_frames / axis_sign need {n} values, "
                f"got {len(frames)} / {len(signs)}"
            )
        dev = theta0.device
        self.joint_frames = torch.tensor(frames, dtype=torch.long, device=dev)
        self.axis_sign = torch.tensor(signs, dtype=theta0.dtype, device=dev)
        self._checked = False

    def _check_layout(self, inp: StepInput) -> None:
        """The joint layout must reproduce the loop's end-effector Jacobian (a planar
        arm's; a spatial arm's columns come from the arm itself)."""
        if self.spatial_arm is not None:
            self._checked = True
            return
        F = inp.points.shape[1]
        if int(self.joint_frames.max()) >= F:
            raise ConfigError(
                f"controller 'distance': joint frame {int(self.joint_frames.max())} is beyond "
                f"the arm's {F} frames; build it with Distance.for_arm(arm)"
            )
        seg = torch.full_like(inp.active, F - 1, dtype=torch.long)
        Je = point_jacobian(inp.points, inp.points[:, -1], seg, self.joint_frames, self.axis_sign)
        err = float((Je[:, :2] - inp.jacobian[:, :2]).abs().max()) if Je.numel() else 0.0
        if err > 1e-6 * max(1.0, float(inp.points.abs().max())):
            raise ConfigError(
                "controller 'distance': its planar joint layout (joint_frames, axis_sign) does "
                "not reproduce the arm's Jacobian; build it with Distance.for_arm(arm)"
            )
        self._checked = True

    def step(self, inp: StepInput) -> StepOutput:
        if not self._checked:
            self._check_layout(inp)
        m = inp.jacobian.shape[1]
        J = inp.jacobian
        Jp = damped_pinv(J)
        task = (Jp @ inp.dp[..., None])[..., 0]  # eq. (8)
        N = torch.eye(J.shape[-1], dtype=J.dtype, device=J.device) - Jp @ J
        cp = self.world.critical_point(inp.points)
        d = cp.distance
        arm = self.spatial_arm
        if arm is None:
            Jc = point_jacobian(inp.points, cp.point, cp.segment, self.joint_frames,
                                self.axis_sign)
        else:
            Jc = arm.point_jacobian(arm.transforms(inp.theta), cp.point, cp.segment)
        Jc = Jc[:, :m]
        nrm = cp.normal[:, :m]
        Jn = nrm[:, None, :] @ Jc  # (B, 1, n) the critical point's normal velocity
        speed = self.gain * (1 - d / self.d0).clamp(0, 1)
        if self.mode == "normal":
            Jo = Jn
            corr = (speed - (Jn @ task[..., None])[..., 0, 0]).clamp_min(0)[:, None]
        else:
            Jo = Jc
            corr = speed[:, None] * nrm - (Jc @ task[..., None])[..., 0]
        extra = (damped_pinv(Jo @ N, self.damping) @ corr[..., None])[..., 0]
        h = torch.where(torch.isfinite(d), _activation(d, self.d1, self.d0), torch.zeros_like(d))
        dth = limit_redundancy(task, h[:, None] * extra, inp.max_step)
        # the velocity damper (Faverjon and Tournassoud): whatever the task needs, within
        # d_damp the critical point approaches its wall at most at
        # approach * (d - d_safe) / (d_damp - d_safe), and not at all below d_safe. This takes
        # priority over the task: where the task needs more, the loop's tracking (or
        # joint-step) guard stops the episode 'blocked'.
        vn = (Jn @ dth[..., None])[..., 0, 0]
        vmin = -self.approach * ((d - self.d_safe) / (self.d_damp - self.d_safe)).clamp(0, 1)
        fix = torch.isfinite(d) & (d < self.d_damp) & (vn < vmin)
        back = (damped_pinv(Jn, 1e-9) @ (vmin - vn).clamp_min(0)[:, None, None])[..., 0]
        dth = torch.where(fix[:, None], dth + back, dth)
        return self._out(dth)
