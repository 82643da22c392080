"""The closed loop of the paper's Fig. 3, batched over episodes, as named stages.

One control step is, in order (each stage a function below, over one state):

1. :func:`plan_stage` (robot side): where the current segment is done, the robot asks
   for a scan, and the planner turns it into the next segment (or stops the episode
   ``blocked``: ``no_opening`` at the mouth, ``dead_end`` inside);
2. :func:`advance_stage`: p_d moves along the path;
3. :func:`hint_stage`: the hint generator proposes theta_h;
4. :func:`control_stage`: the controller proposes a joint step;
5. :func:`guard_stage`: the :class:`~hintik.guard.Guard` accepts the step or stops the
   episode ``blocked`` with a reason;
6. :func:`evaluate_stage` (simulator side): the motion is checked against the walls;
   an episode that touched one is ``collided``;
7. :func:`apply_stage`: accepted steps are taken, the entrance and the depth are
   booked;
8. :class:`~hintik.rollout.Recorder`: the step is recorded.

The robot side (stages 1-5 and 7, in :class:`RobotState`) knows the space only through
the scans it asks for; the simulator side (:class:`WorldState`: the walls, the
sensor's ray casting, the clearance) answers them and evaluates. Every per-episode
tensor lives in one of the two states; once a quarter of the rows have finished, they
are cut out of both by one ``keep(index)`` (:class:`Rows`), so a batch costs what its
running episodes cost.

The guard's limits, their reasons and their order are in :mod:`hintik.guard`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

from hintik.arm import Arm, Kinematics
from hintik.config import RunConfig
from hintik.controllers.base import Controller, StepInput, StepOutput, make_controller
from hintik.errors import ConfigError, PoseError
from hintik.guard import Candidate, Guard, Seen
from hintik.hints import HintContext, HintGenerator, inside_from_arc, make_hint
from hintik.metrics import clearance, swept_clearance
from hintik.planner import (
    Path,
    PlannerConfig,
    Projection,
    Segments,
    advance,
    append_segment,
    new_path,
    plan_segment,
    project,
    psi_max,
    window,
)
from hintik.rollout import Outcomes, Recorder, Rollout
from hintik.sensor import ExploringSensor, Scan
from hintik.space import Space, SpaceBatch
from hintik.status import (
    BLOCKED,
    COLLIDED,
    DIVERGED,
    MAX_STEPS,
    REACHED,
    REASONS,
    RUNNING,
    STATUS,
    reason_code,
)

__all__ = ["RunConfig", "Rollout", "simulate", "STATUS", "REASONS", "RobotState",
           "WorldState", "Rows"]

_NO_OPENING, _DEAD_END = reason_code("no_opening"), reason_code("dead_end")
_SHARP_TURN = reason_code("sharp_turn")


class Rows:
    """A dataclass of per-episode state whose rows are cut together by :meth:`keep`.

    Every field holds one row per episode of the batch: a tensor (its first dimension),
    an object with ``rows(index)`` returning the kept rows (:class:`~hintik.arm.Kinematics`,
    :class:`~hintik.planner.Path`), an object with an in-place ``keep(index)`` (a
    controller, a hint generator, the sensor, a cache), or ``None``. Anything else is an
    error, so a forgotten piece of state cannot silently keep the rows of finished
    episodes.
    """

    def keep(self, index: torch.Tensor) -> None:
        """Keep the rows ``index`` (``(B',)`` long) of every field."""
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if v is None:
                continue
            if isinstance(v, torch.Tensor):
                setattr(self, f.name, v[index])
            elif hasattr(v, "rows"):
                setattr(self, f.name, v.rows(index))
            elif hasattr(v, "keep"):
                v.keep(index)
            else:
                raise TypeError(f"{type(self).__name__}.{f.name}: cannot cut the rows of a "
                                f"{type(v).__name__}")


class PathWindow:
    """The last segments of the path and their :class:`~hintik.planner.Segments` table,
    rebuilt only when the path changes (a replan, a cut)."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._win: Path | None = None
        self._segs: Segments | None = None

    def invalidate(self) -> None:
        self._win = self._segs = None

    def keep(self, index: torch.Tensor) -> None:
        self.invalidate()

    def get(self, path: Path) -> tuple[Segments, Path]:
        """The window's segment table and the window following ``path``'s progress."""
        if self._win is None or self._segs is None:
            self._win = window(path, self.size)
            self._segs = Segments.of(self._win)  # shared by every projection until then
        return self._segs, self._win.follow(path)


@dataclass
class RobotState(Rows):
    """What the robot side knows and keeps, one row per running episode.

    Attributes:
        theta: ``(B, n)`` [rad] joint angles; kin: their kinematics (the arm's model).
        path: the plan; window: its recent segments (cached).
        status, reason, length, ended: ``(B,)`` long (:mod:`hintik.status` codes; steps
            taken; the record index each episode ended at, -1 while running).
        entering, entrance_count: ``(B,)`` the entrance phase (reconfiguring toward the hint).
        inside: ``(B, n)`` bool links inside (None before the first step).
        psi_e: ``(B,)`` [rad] eq. (4); psi_ratio: ``(B, n)`` psi_j / psi_j,max (NaN outside).
        diameter: ``(B,)`` [m] d_r; psi_max: ``(B, n)`` eq. (3); base: ``(B, 3)`` the first joint.
        no_hint: ``(B, n)`` NaN, recorded where no hint is computed.
        controller, hints: the controller and the hint generator (None without hints).
        seen, seen_mask, seen_count: ``(B, K * H, 3)`` [m] the hit points of the last K
            scans (H rays each), ``(B, K * H)`` bool valid, ``(B,)`` scans kept so far
            (the guard's :class:`~hintik.guard.Seen`; None without it).
    """

    def remember(self, scan: Scan, index: torch.Tensor) -> None:
        """Keep the hits of ``scan`` (of the episodes ``index``) in place of the oldest."""
        if self.seen is None or self.seen_mask is None or self.seen_count is None:
            return
        pts = scan.points.reshape(index.shape[0], -1, 3)
        hit = scan.hit.reshape(index.shape[0], -1)
        H = pts.shape[1]
        K = self.seen.shape[1] // H
        slot = (self.seen_count[index] % K)[:, None] * H + torch.arange(H, device=index.device)
        rows = index[:, None].expand(-1, H)
        self.seen = self.seen.index_put((rows, slot), pts)
        self.seen_mask = self.seen_mask.index_put((rows, slot), hit)
        self.seen_count = self.seen_count.index_add(0, index, torch.ones_like(index))

    theta: torch.Tensor
    kin: Kinematics
    path: Path
    window: PathWindow
    status: torch.Tensor
    reason: torch.Tensor
    length: torch.Tensor
    ended: torch.Tensor
    entering: torch.Tensor
    entrance_count: torch.Tensor
    inside: torch.Tensor | None
    psi_e: torch.Tensor
    psi_ratio: torch.Tensor
    diameter: torch.Tensor
    psi_max: torch.Tensor
    base: torch.Tensor
    no_hint: torch.Tensor
    controller: Controller
    hints: HintGenerator | None
    seen: torch.Tensor | None = None
    seen_mask: torch.Tensor | None = None
    seen_count: torch.Tensor | None = None

    @property
    def active(self) -> torch.Tensor:
        """``(B,)`` bool, episodes still running."""
        return self.status == RUNNING

    def stop(self, where: torch.Tensor, status: int, reason: torch.Tensor | int = 0) -> None:
        """End the episodes ``where`` with ``status`` (and a blocked ``reason``)."""
        self.status = self.status.masked_fill(where, status)
        if isinstance(reason, int):
            if reason:
                self.reason = self.reason.masked_fill(where, reason)
        else:
            self.reason = torch.where(where, reason, self.reason)


@dataclass
class WorldState(Rows):
    """The simulator's side: the walls, the sensor that scans them, the clearance.

    Attributes:
        rows: ``(B,)`` long, the global episode index of each row.
        walls: ``(B, W, 2, 3)`` [m]; wall_mask: ``(B, W)`` bool.
        clearance: ``(B,)`` [m] of the current configuration.
        sensor: the simulated exploring sensor (its noise counters are per episode).
    """

    rows: torch.Tensor
    walls: torch.Tensor
    wall_mask: torch.Tensor
    clearance: torch.Tensor
    sensor: ExploringSensor

    def scan(self, kin: Kinematics, index: torch.Tensor | None = None) -> Scan:
        """A scan from the end-effector of the episodes ``index`` (default: all)."""
        if index is None:
            return self.sensor.scan(kin.ee, kin.rotation, self.walls, self.wall_mask)
        return self.sensor.scan(kin.ee[index], kin.rotation[index], self.walls[index],
                                self.wall_mask[index], rows=index)


@dataclass(frozen=True)
class Setup:
    """What every step of a rollout shares (nothing per episode).

    Attributes:
        arm, config, guard: the arm, the run settings, the composed guard.
        frames: ``(n + 1,)`` the frames of the joints, then the end link.
        link_lengths, axis_sign, radius: ``(n,)`` per link (radius: the sweep bound).
        reach: [m] sum of the link lengths; needed: [m] the range a scan needs.
        task_dims: m, 2 (planar) or 3; planar: the 2-D clearance kernel applies.
        samples: ``(9,)`` the points along a link the guard projects.
    """

    arm: Arm
    config: RunConfig
    guard: Guard
    frames: torch.Tensor
    link_lengths: torch.Tensor
    axis_sign: torch.Tensor
    radius: torch.Tensor
    reach: float
    needed: float
    task_dims: int
    planar: bool
    samples: torch.Tensor

    @property
    def planner(self) -> PlannerConfig:
        return self.config.planner


# ---------------------------------------------------------------- the stages


def plan_stage(fx: Setup, robot: RobotState, world: WorldState, sensor: ExploringSensor) -> None:
    """Stage 1: a new segment where the last one is done (tracking phase only).

    Only the episodes that replan scan and plan. No way on seen from inside the space
    stops the episode ``blocked`` with ``dead_end``; a way on that turns more sharply
    than the arm can follow inside its corridor, with ``sharp_turn``."""
    need = robot.active & ~robot.entering & robot.path.segment_done
    if not bool(need.any()):
        return
    robot.window.invalidate()  # the path changes
    idx = torch.nonzero(need).squeeze(1)
    sub = robot.path.rows(idx)
    scan = world.scan(robot.kin, idx)
    robot.remember(scan, idx)
    head = sensor.heading(scan, robot.kin.rotation[idx], preferred=sub.current_dir,
                          needed=fx.needed)
    every = torch.ones_like(idx, dtype=torch.bool)
    sub, fail_s, sharp_s = plan_segment(sub, fx.planner, head, scan, robot.diameter[idx],
                                        every, fx.link_lengths)
    robot.path = robot.path.put_rows(idx, sub)
    fail = torch.zeros_like(need).index_put((idx,), fail_s & ~sharp_s)
    robot.stop(fail, BLOCKED, _DEAD_END)
    sharp = torch.zeros_like(need).index_put((idx,), sharp_s)
    robot.stop(sharp, BLOCKED, _SHARP_TURN)


def advance_stage(fx: Setup, robot: RobotState) -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 2: p_d advances on the tracking episodes. Returns p_d ``(B, 3)`` and
    ``(B,)`` bool, p_d beyond the arm's reach."""
    active = robot.active
    robot.path = advance(robot.path, fx.planner, active & ~robot.entering)
    target = robot.path.target
    far = active & (torch.linalg.vector_norm(target - robot.base, dim=-1)
                    > fx.reach * (1 - 1e-9))
    return target, far


def hint_stage(
    fx: Setup, robot: RobotState, target: torch.Tensor, segs: Segments, win: Path
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Stage 3: which links are inside, and theta_h. Returns theta_h ``(B, n)`` (NaN
    without hints) and theta_h - theta (None without hints)."""
    joints = robot.kin.points[:, fx.frames]  # (B, n+1, 3)
    tips = project(segs, joints[:, 1:])
    robot.inside = inside_from_arc(tips.arc, robot.inside, fx.config.hysteresis)
    if robot.hints is None:
        return robot.no_hint, None
    ctx = HintContext(theta=robot.theta, joints=joints, target=target, path=win,
                      inside=robot.inside, link_lengths=fx.link_lengths,
                      axis_sign=fx.axis_sign, psi_max=robot.psi_max, tips=tips, segs=segs)
    theta_h = robot.hints(ctx)
    return theta_h, theta_h - robot.theta


def control_stage(
    fx: Setup, robot: RobotState, target: torch.Tensor, far: torch.Tensor,
    dtheta_h: torch.Tensor | None,
) -> tuple[StepOutput, torch.Tensor, torch.Tensor]:
    """Stage 4: the controller's joint step. Returns its output, dp and J (task rows)."""
    m = fx.task_dims
    dp = (target - robot.kin.ee)[:, :m]
    J = robot.kin.jacobian[:, :m]
    out = robot.controller.step(StepInput(
        theta=robot.theta, jacobian=J, dp=dp, dtheta_h=dtheta_h, points=robot.kin.points,
        active=robot.active & ~far, max_step=fx.config.max_joint_step,
    ))
    return out, dp, J


@dataclass
class Proposal:
    """A candidate step as the robot side sees it, before the guard.

    Attributes:
        step: the guard's view (:class:`~hintik.guard.Candidate`).
        kin: the kinematics after the step; links: ``(B, n + 1, 3)`` its joint positions.
        projection: the 9 points per link the guard checks, on the path.
        finite: ``(B,)`` bool, the controller's step is usable.
    """

    step: Candidate
    kin: Kinematics
    links: torch.Tensor
    projection: Projection
    finite: torch.Tensor


def propose_stage(
    fx: Setup, robot: RobotState, out: StepOutput, target: torch.Tensor, far: torch.Tensor,
    dp: torch.Tensor, J: torch.Tensor, segs: Segments,
) -> Proposal:
    """Where the controller's step would take the arm (the arm's own model)."""
    active = robot.active
    finite = torch.isfinite(out.dtheta).all(-1) & ~out.diverged
    dth = out.dtheta.masked_fill(~(active & finite)[:, None], 0.0)
    cand = robot.theta + dth
    kin_c = fx.arm.kinematics(cand)
    jc = kin_c.points[:, fx.frames]
    s = fx.samples[None, None, :, None]
    pts = jc[:, :-1, None] + s * (jc[:, 1:] - jc[:, :-1])[:, :, None]
    B = cand.shape[0]
    pr = project(segs, pts.reshape(B, -1, 3))  # 9 points per link, the tip last
    step = Candidate(dtheta=dth, theta=cand, ee=kin_c.ee, target=target, jacobian=J, dp=dp,
                     out_of_reach=far, links=pr, diameter=robot.diameter, joints=jc,
                     seen=robot.seen, seen_mask=robot.seen_mask)
    return Proposal(step=step, kin=kin_c, links=jc, projection=pr, finite=finite)


def guard_stage(fx: Setup, robot: RobotState, prop: Proposal) -> torch.Tensor:
    """Stage 5: stop the episodes whose step the guard refuses (``blocked``) or whose
    controller failed (``diverged``). Returns ``(B,)`` bool, the steps accepted."""
    active = robot.active
    why = fx.guard.check(prop.step)
    run_ok = active & prop.finite
    blocked = run_ok & (why > 0)
    robot.stop(blocked, BLOCKED, why)
    robot.stop(active & ~prop.finite, DIVERGED)
    return run_ok & (why == 0)


def evaluate_stage(
    fx: Setup, robot: RobotState, world: WorldState, prop: Proposal, ok: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 6 (simulator side): certify the accepted motions against the walls; a motion
    that touched one ends its episode ``collided``. Returns the clearance to record and
    that of the candidate pose, both ``(B,)`` [m]."""
    c_b = clearance(prop.kin.points, world.walls, world.wall_mask, planar=fx.planar)
    swept = swept_clearance(fx.arm.fk, robot.theta, prop.step.theta, world.clearance, c_b,
                            fx.radius, world.walls, world.wall_mask, planar=fx.planar)
    hit = ok & (swept.lower <= 0)  # certified: a link touched a wall during the motion
    robot.stop(hit, COLLIDED)
    clr = torch.where(ok, swept.sampled, world.clearance).masked_fill(hit, 0.0)
    return clr, c_b


def apply_stage(
    fx: Setup, robot: RobotState, world: WorldState, prop: Proposal, ok: torch.Tensor,
    c_b: torch.Tensor, dtheta_h: torch.Tensor | None, win: Path,
) -> None:
    """Stage 7: the accepted steps are taken; psi_j / psi_j,max, the entrance and the
    depth are booked."""
    if bool(ok.all()):  # every episode takes its step (the common case)
        robot.theta, robot.kin, world.clearance = prop.step.theta, prop.kin, c_b
    else:
        robot.theta = torch.where(ok[:, None], prop.step.theta, robot.theta)
        robot.kin = _select_kin(ok, prop.kin, robot.kin)
        world.clearance = torch.where(ok, c_b, world.clearance)
    robot.length = robot.length + ok
    robot.psi_ratio = torch.where(ok[:, None], _psi_ratio(fx, robot, prop, win),
                                  robot.psi_ratio)
    if bool(robot.entering.any()):
        robot.entrance_count = robot.entrance_count + robot.entering.long()
        settled = ((dtheta_h.abs().amax(-1) < fx.config.entrance_tol) if dtheta_h is not None
                   else robot.entering)
        robot.entering = robot.entering & ~(
            settled | (robot.entrance_count >= fx.config.entrance_steps))
    depth = fx.planner.depth
    if math.isfinite(depth):
        robot.stop(robot.active & (robot.path.travelled >= depth - 1e-12), REACHED)


def _psi_ratio(fx: Setup, robot: RobotState, prop: Proposal, win: Path) -> torch.Tensor:
    """psi_j / psi_j,max of the links inside after the step (eq. 3; NaN outside)."""
    B, n = robot.theta.shape
    pr = prop.projection
    tip_arc = pr.arc.reshape(B, n, -1)[..., -1]
    ins_c = inside_from_arc(tip_arc, robot.inside, fx.config.hysteresis)
    jc = prop.links
    seg_dir = win.dirs.gather(1, pr.seg.reshape(B, n, -1)[..., -1:].expand(B, n, 3))
    v = jc[:, 1:] - jc[:, :-1]
    cosang = (v * seg_dir).sum(-1) / torch.linalg.vector_norm(v, dim=-1).clamp_min(1e-12)
    return torch.where(ins_c, torch.arccos(cosang.clamp(-1, 1)) / robot.psi_max, math.nan)


def _select_kin(mask: torch.Tensor, a: Kinematics, b: Kinematics) -> Kinematics:
    return Kinematics(
        points=torch.where(mask[:, None, None], a.points, b.points),
        jacobian=torch.where(mask[:, None, None], a.jacobian, b.jacobian),
        rotation=torch.where(mask[:, None, None], a.rotation, b.rotation),
    )


# ---------------------------------------------------------------- the rollout


def _step(fx: Setup, robot: RobotState, world: WorldState, sensor: ExploringSensor,
          rec: Recorder) -> None:
    """One control step of every running episode (the stages in order), recorded."""
    plan_stage(fx, robot, world, sensor)
    active = robot.active
    target, far = advance_stage(fx, robot)
    segs, win = robot.window.get(robot.path)
    theta_h, dtheta_h = hint_stage(fx, robot, target, segs, win)
    out, dp, J = control_stage(fx, robot, target, far, dtheta_h)
    prop = propose_stage(fx, robot, out, target, far, dp, J, segs)
    ok = guard_stage(fx, robot, prop)
    clr, c_b = evaluate_stage(fx, robot, world, prop, ok)
    apply_stage(fx, robot, world, prop, ok, c_b, dtheta_h, win)
    rec.record(world.rows, theta=robot.theta, joints=robot.kin.points, target=target,
               hint=theta_h, iters=out.iters.masked_fill(~active, 0),
               tracking=active & ~robot.entering & ok, clearance=clr,
               psi=robot.psi_ratio)


def _cut_finished(robot: RobotState, world: WorldState, outcomes: Outcomes) -> None:
    """Store the finished episodes' outcomes and cut their rows out of both states."""
    active = robot.active
    keep = torch.nonzero(active).squeeze(1)
    done = torch.nonzero(~active).squeeze(1)
    outcomes.store(world.rows[done], status=robot.status[done], reason=robot.reason[done],
                   length=robot.length[done], path=robot.path.rows(done),
                   psi_e=robot.psi_e[done], ended=robot.ended[done])
    robot.keep(keep)
    world.keep(keep)


def _run(fx: Setup, robot: RobotState, world: WorldState, sensor: ExploringSensor,
         on_step: Callable[[int], None] | None) -> tuple[Recorder, Outcomes]:
    """The rollout's steps until every episode has ended or ``max_steps``."""
    cfg = fx.config
    B = robot.theta.shape[0]
    outcomes = Outcomes(B, cfg.planner.max_segments,
                        torch.empty(0, dtype=robot.theta.dtype).numpy().dtype)
    rec = Recorder()
    rec.record(world.rows, theta=robot.theta, joints=robot.kin.points,
               target=robot.path.target, hint=robot.no_hint,
               iters=torch.zeros_like(robot.length),
               tracking=torch.zeros_like(robot.entering), clearance=world.clearance,
               psi=robot.psi_ratio)
    for t in range(cfg.max_steps):
        active = robot.active
        n_run = int(active.sum())
        if n_run == 0:
            break
        if 4 * (active.numel() - n_run) >= active.numel():
            _cut_finished(robot, world, outcomes)  # a quarter of the rows have finished
        _step(fx, robot, world, sensor, rec)
        # the record index at which each episode ended (its later rows repeat this one)
        robot.ended = torch.where((robot.ended < 0) & ~robot.active, t + 1, robot.ended)
        if on_step is not None:
            on_step(t)
    robot.stop(robot.active, MAX_STEPS)
    outcomes.store(world.rows, status=robot.status, reason=robot.reason, length=robot.length,
                   path=robot.path, psi_e=robot.psi_e,
                   ended=torch.where(robot.ended < 0, rec.steps - 1, robot.ended))
    return rec, outcomes


# ---------------------------------------------------------------- setting up


def _components(
    arm: Arm, cfg: RunConfig, controller: Controller | None, hint: HintGenerator | None
) -> tuple[Controller, HintGenerator | None]:
    ctrl = controller or make_controller(cfg.controller, **cfg.controller_options)
    hintgen = None
    if ctrl.uses_hint:
        if not arm.is_planar:
            raise ConfigError(
                f"controller {ctrl.name!r} uses hints, which need a planar arm; "
                f"{arm.name} is spatial"
            )
        hintgen = hint or make_hint(cfg.hint, **cfg.hint_options)
    return ctrl, hintgen


def _setup(arm: Arm, cfg: RunConfig, ctrl: Controller, planar: bool, dtype: torch.dtype,
           dev: torch.device) -> Setup:
    a_len = torch.tensor(arm.link_lengths, dtype=dtype, device=dev)
    lo, hi = arm.limits(dtype, dev)
    if cfg.guard:
        guard = Guard.standard(
            max_step=cfg.max_joint_step, tol=cfg.tracking_tol, lower=lo, upper=hi,
            cone_margin=cfg.cone_margin if ctrl.guarded else None,
            seen_clearance=(cfg.sensor.max_range * cfg.sensor.step if cfg.scan_memory
                            else None))
    else:
        guard = Guard.unguarded()
    return Setup(
        arm=arm, config=cfg, guard=guard,
        frames=torch.tensor(arm.joint_frames + [arm.n_frames - 1], device=dev),
        link_lengths=a_len,
        axis_sign=torch.tensor(arm.axis_z_sign, dtype=dtype, device=dev),
        radius=torch.tensor(arm.sweep_radius, dtype=dtype, device=dev),
        reach=float(a_len.sum()),
        needed=cfg.planner.segment_length + cfg.planner.standoff,
        task_dims=arm.task_dims, planar=planar,
        samples=torch.linspace(0, 1, 9, dtype=dtype, device=dev),
    )


def _start(
    fx: Setup, th: torch.Tensor, sb: SpaceBatch, ctrl: Controller,
    hintgen: HintGenerator | None, sensor: ExploringSensor, kin: Kinematics, c0: torch.Tensor,
) -> tuple[RobotState, WorldState]:
    """Both states at the start, with the first scan's segment planned (a scan that shows
    no way in stops the episode ``blocked``, ``no_opening``)."""
    cfg, dev = fx.config, th.device
    B, n = th.shape
    world = WorldState(rows=torch.arange(B, device=dev), walls=sb.walls, wall_mask=sb.mask,
                       clearance=c0, sensor=sensor)
    zeros = torch.zeros(B, dtype=torch.long, device=dev)
    scan = world.scan(kin)
    head = sensor.heading(scan, kin.rotation, needed=fx.needed)
    path, fail = append_segment(new_path(B, cfg.planner.max_segments, kin.ee), cfg.planner,
                                head, scan, sb.diameter,
                                torch.ones(B, dtype=torch.bool, device=dev))
    xe = kin.rotation[:, :, 0]
    nan_n = torch.full((B, n), math.nan, dtype=th.dtype, device=dev)
    robot = RobotState(
        theta=th, kin=kin, path=path,
        window=PathWindow(int(math.ceil(fx.reach / cfg.planner.segment_length)) + 2),
        status=zeros, reason=zeros.clone(), length=zeros.clone(), ended=zeros.clone(),
        entering=torch.full((B,), bool(cfg.entrance and ctrl.uses_hint), device=dev),
        entrance_count=zeros.clone(), inside=None,
        psi_e=torch.arccos((path.dirs[:, 0] * xe).sum(-1).clamp(-1, 1)),  # eq. (4)
        psi_ratio=nan_n, diameter=sb.diameter, psi_max=psi_max(sb.diameter, fx.link_lengths),
        base=kin.points[:, fx.frames[0]], no_hint=nan_n, controller=ctrl, hints=hintgen,
    )
    robot.stop(fail, BLOCKED, _NO_OPENING)
    robot.ended = torch.where(robot.status != RUNNING, 0, -1)
    if any(isinstance(lim, Seen) for lim in fx.guard.limits):
        K = robot.window.size  # the scans of the segments the links can still be beside
        H = scan.ranges[0].numel()
        robot.seen = torch.zeros(B, K * H, 3, dtype=th.dtype, device=dev)
        robot.seen_mask = torch.zeros(B, K * H, dtype=torch.bool, device=dev)
        robot.seen_count = torch.zeros(B, dtype=torch.long, device=dev)
        robot.remember(scan, torch.arange(B, device=dev))
    return robot, world


def _as_theta0(
    arm: Arm, theta0: Any, batch: int | None, dtype: torch.dtype, device: torch.device
) -> torch.Tensor:
    try:
        arr = np.asarray(theta0, dtype=np.float64)
    except (ValueError, TypeError):
        raise PoseError(f"theta0 must be {arm.dof} numbers per episode (joints "
                        f"{', '.join(arm.joint_names)})") from None
    t = torch.as_tensor(arr, dtype=dtype, device=device)
    if t.ndim == 1:
        t = t.unsqueeze(0)
    if t.ndim != 2 or t.shape[1] != arm.dof:
        raise PoseError(
            f"theta0 must have {arm.dof} values (joints "
            f"{', '.join(arm.joint_names)}), got shape {tuple(t.shape)}"
        )
    if not bool(torch.isfinite(t).all()):
        raise PoseError("theta0 has a value that is not finite")
    lo, hi = arm.limits(dtype, device)
    bad = (t < lo) | (t > hi)
    if bool(bad.any()):
        j = int(torch.nonzero(bad)[0, 1])
        v = math.degrees(float(t[bad][0]))
        raise PoseError(
            f"theta0: joint {arm.joint_names[j]!r} = {v:.3f}"
            f" deg is outside its limits [{math.degrees(float(lo[j])):.3f}, "
            f"{math.degrees(float(hi[j])):.3f}] deg"
        )
    if batch is not None and t.shape[0] == 1 and batch > 1:
        t = t.expand(batch, -1)
    return t.clone()


def simulate(
    arm: Arm,
    space: Space | list[Space],
    theta0: Any,
    config: RunConfig | None = None,
    *,
    batch: int | None = None,
    controller: Controller | None = None,
    hint: HintGenerator | None = None,
    device: str | torch.device = "cpu",
    dtype: torch.dtype = torch.float64,
    check_start: bool = True,
    seeds: Any = None,
    on_step: Callable[[int], None] | None = None,
    inference: bool = True,
) -> Rollout:
    """Run episodes of the closed loop.

    Args:
        arm: the arm.
        space: one space for all episodes or one per episode.
        theta0: ``(n,)`` or ``(B, n)`` [rad] start poses.
        config: run settings.
        batch: number of episodes when ``theta0`` and ``space`` are shared.
        controller, hint: instances overriding ``config.controller`` / ``config.hint``.
        check_start: raise :class:`PoseError` if an arm starts touching a wall.
        seeds: ``(B,)`` per-episode seeds of the controller's initial weights (default: every
            episode ``config.seed``); episode b then runs exactly as alone with its seed.
        on_step: called with the step index after every control step (timing, progress).
        inference: run under ``torch.inference_mode()`` (nothing in the loop needs
            gradients; small operations cost about a fifth less). Tensors made during the
            rollout (the controller's state, what a hook keeps) are then inference
            tensors: clone them outside to train on them, or pass ``False`` for a
            controller or hint generator that uses autograd inside its step.

    Returns:
        A :class:`Rollout`.
    """
    with torch.inference_mode(inference):
        return _simulate(arm, space, theta0, config, batch=batch, controller=controller,
                         hint=hint, device=device, dtype=dtype, check_start=check_start,
                         seeds=seeds, on_step=on_step)




def _simulate(
    arm: Arm,
    space: Space | list[Space],
    theta0: Any,
    config: RunConfig | None,
    *,
    batch: int | None,
    controller: Controller | None,
    hint: HintGenerator | None,
    device: str | torch.device,
    dtype: torch.dtype,
    check_start: bool,
    seeds: Any,
    on_step: Callable[[int], None] | None,
) -> Rollout:
    t_start = time.perf_counter()
    cfg = config or RunConfig()
    dev = torch.device(device)
    if batch is None:
        batch = len(space) if isinstance(space, list) else None
    th = _as_theta0(arm, theta0, batch, dtype, dev)
    B, n = th.shape
    sb = SpaceBatch.build(space, B, dtype, dev)
    ctrl, hintgen = _components(arm, cfg, controller, hint)
    seed = _seeds(seeds, B, cfg.seed)
    if hasattr(ctrl, "use_arm"):  # controllers that need the arm's layout (distance)
        ctrl.use_arm(arm)
    ctrl.reset(batch=B, n=n, m=arm.task_dims, theta0=th, seed=seed,
               walls=(sb.walls, sb.mask) if ctrl.needs_walls else None)
    sensor = ExploringSensor(cfg.sensor, seed=seed)
    kin = arm.kinematics(th)
    # a planar arm among walls in z = 0: clearance in 2-D (same distances, fewer operations)
    planar = arm.is_planar and bool((sb.walls[..., 2] == 0).all())
    c0 = clearance(kin.points, sb.walls, sb.mask, planar=planar)
    if check_start and bool((c0 <= 0).any()):
        b = int(torch.nonzero(c0 <= 0)[0])
        raise PoseError(
            f"the start pose of episode {b} already touches a wall of {sb.spaces[b].name!r}"
        )
    fx = _setup(arm, cfg, ctrl, planar, dtype, dev)
    robot, world = _start(fx, th, sb, ctrl, hintgen, sensor, kin, c0)
    rec, outcomes = _run(fx, robot, world, sensor, on_step)
    arrays = rec.stack(outcomes.batch, outcomes.ended)
    return Rollout(
        arm=arm, spaces=sb.spaces, config=cfg,
        theta=arrays["theta"], joints=arrays["joints"], target=arrays["target"],
        hint=arrays["hint"], iters=arrays["iters"], tracking=arrays["tracking"],
        clearance=arrays["clearance"], psi_ratio=arrays["psi"],
        status=[STATUS[int(s)] for s in outcomes.status],
        reason=[REASONS[int(r)] for r in outcomes.reason],
        length=outcomes.length, path_vertices=outcomes.vertices, path_count=outcomes.count,
        psi_e=outcomes.psi_e, travelled=outcomes.travelled, ended=outcomes.ended,
        hint_used=hintgen is not None, wall_s=time.perf_counter() - t_start,
    )


def _seeds(seeds: Any, batch: int, default: int) -> Any:
    """Per-episode seeds as a list of ints, or the run's one seed (an int)."""
    if seeds is None:
        return default
    out = [int(x) for x in np.asarray(seeds).reshape(-1)]
    if len(out) != batch:
        raise ConfigError(f"got {len(out)} seeds for a batch of {batch}")
    return out
