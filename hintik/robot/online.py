"""The robot side of the paper's Fig. 3: what a real robot runs each control cycle.

:class:`OnlineIK` holds the planner, the hint generator, the controller and the guard
for a batch of episodes. It knows the space only through the scans it is given: each
cycle it may ask for one (:meth:`OnlineIK.scan_wanted`, taken from
:meth:`OnlineIK.sensor_pose`), and :meth:`OnlineIK.step` returns the joint command and
each episode's status. :func:`hintik.simulate` drives the same object, its simulator
supplying the scans by ray casting against walls the robot side never sees.

A cycle is, in order (each stage a function below, over one :class:`RobotState`):

1. :func:`plan_stage`: the episodes whose segment is done get the next one from their
   scan (or stop ``blocked``: ``no_opening`` at the mouth, ``dead_end`` inside);
2. :func:`advance_stage`: p_d moves along the path;
3. :func:`hint_stage`: which links are inside, and theta_h;
4. :func:`control_stage`: the controller proposes a joint step; :func:`propose_stage`
   says where it would take the arm (the arm's own model);
5. :func:`guard_stage`: the :class:`~hintik.robot.guard.Guard` accepts the step or stops the
   episode ``blocked`` with the reason of the first limit it breaks;
6. :func:`apply_stage`: accepted steps are taken; psi_j / psi_j,max, the entrance and
   the depth are booked.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import torch

from hintik._rows import Rows
from hintik.errors import ConfigError
from hintik.robot.arm import Arm, Kinematics
from hintik.robot.config import RunConfig
from hintik.robot.controllers.base import Controller, StepInput, StepOutput, make_controller
from hintik.robot.guard import Candidate, Guard, Limit, Seen, user_limits
from hintik.robot.hints import HintContext, HintGenerator, hint_for, inside_from_arc
from hintik.robot.planner import (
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
from hintik.robot.scan import Scan, Sensor, scan_directions
from hintik.robot.seen import SeenMemory
from hintik.robot.status import BLOCKED, DIVERGED, REACHED, REASONS, RUNNING, STATUS, reason_code

__all__ = ["OnlineIK", "Command", "RobotState", "Rows", "Setup", "measured_scan"]

_NO_OPENING, _DEAD_END = reason_code("no_opening"), reason_code("dead_end")
_SHARP_TURN = reason_code("sharp_turn")


@dataclass(frozen=True)
class Command:
    """The robot side's answer for one control cycle, one row per episode.

    Attributes:
        theta: ``(B, n)`` [rad] the joint angles to go to (theta + dtheta where accepted,
            theta where not: a step the guard refused is never commanded).
        dtheta: ``(B, n)`` [rad] the step (0 where not accepted); accepted: ``(B,)`` bool,
            the step was accepted (the others do not move: they have ended, or end now).
        status, reason: ``(B,)`` long codes (:data:`hintik.robot.status.STATUS`, ``REASONS``).
        target: ``(B, 3)`` [m] p_d; hint: ``(B, n)`` [rad] theta_h (NaN without hints).
        iters: ``(B,)`` the controller's online iterations.
        tracking: ``(B,)`` bool, the end-effector is meant to be on p_d (past the entrance).
        points: ``(B, F, 3)`` [m] the frame origins at ``theta`` (the arm's own model).
    """

    theta: torch.Tensor
    dtheta: torch.Tensor
    accepted: torch.Tensor
    status: torch.Tensor
    reason: torch.Tensor
    target: torch.Tensor
    hint: torch.Tensor
    iters: torch.Tensor
    tracking: torch.Tensor
    points: torch.Tensor

    def status_names(self) -> list[str]:
        """Each episode's status, by name."""
        return [STATUS[int(s)] for s in self.status]

    def reason_names(self) -> list[str]:
        """Each episode's reason of a block, by name (``''``: none)."""
        return [REASONS[int(r)] for r in self.reason]


def measured_scan(config: Any, ranges: torch.Tensor, origin: torch.Tensor,
                  rotation: torch.Tensor) -> Scan:
    """A :class:`~hintik.robot.scan.Scan` from ranges measured by a real sensor.

    Args:
        config: the :class:`~hintik.robot.scan.SensorConfig` whose angles the sensor swept
            (``elevation`` gamma_y planes, ``gamma_z`` in each).
        ranges: ``(B, Ny, Nz)`` [m] the measured ranges; a ray that returned nothing is
            ``config.max_range``.
        origin, rotation: ``(B, 3)``, ``(B, 3, 3)`` the sensor's pose when it scanned
            (:meth:`OnlineIK.sensor_pose`).
    """
    dt, dev = origin.dtype, origin.device
    gy = config.gamma_y.to(dtype=dt, device=dev)
    gz = config.gamma_z.to(dtype=dt, device=dev)
    local = scan_directions(gy, gz)
    if tuple(ranges.shape[1:]) != tuple(local.shape[:2]):
        raise ConfigError(f"the scan has ranges of shape {tuple(ranges.shape)}; the sensor's "
                          f"angles give (B, {local.shape[0]}, {local.shape[1]})")
    dirs = torch.einsum("bij,yzj->byzi", rotation, local)
    return Scan(ranges=ranges.to(dt).clamp(max=config.max_range), directions=dirs,
                origin=origin, gamma_y=gy, gamma_z=gz, max_range=config.max_range)


@dataclass(frozen=True)
class Bookmark:
    """Where the robot side's bookkeeping stood after a step (:meth:`OnlineIK.bookmark`).

    Attributes:
        length: ``(B,)`` long, steps taken; count: ``(B,)`` long, segments planned;
        travelled: ``(B,)`` [m] path length tracked.
    """

    length: torch.Tensor
    count: torch.Tensor
    travelled: torch.Tensor

    @classmethod
    def pick(cls, marks: Sequence[Bookmark], k: torch.Tensor) -> Bookmark:
        """Episode b's fields from ``marks[k[b]]`` (``k``: ``(B,)`` long)."""
        rows = torch.arange(k.shape[0], device=k.device)
        return cls(**{f: torch.stack([getattr(m, f) for m in marks])[k, rows]
                      for f in ("length", "count", "travelled")})


@dataclass(frozen=True)
class Setup:
    """What every cycle of a batch shares (nothing per episode).

    Attributes:
        arm, config, guard: the arm, the run settings, the composed guard.
        frames: ``(n + 1,)`` the frames of the joints, then the end link.
        link_lengths, axis_sign: ``(n,)`` per link.
        reach: [m] sum of the link lengths; needed: [m] the range a scan needs.
        task_dims: m, 2 (planar) or 3.
        samples: ``(9,)`` the points along a link the guard projects.
    """

    arm: Arm
    config: RunConfig
    guard: Guard
    frames: torch.Tensor
    link_lengths: torch.Tensor
    axis_sign: torch.Tensor
    reach: float
    needed: float
    task_dims: int
    samples: torch.Tensor

    @property
    def planner(self) -> PlannerConfig:
        return self.config.planner

    @classmethod
    def of(cls, arm: Arm, cfg: RunConfig, ctrl: Controller, dtype: torch.dtype,
           dev: torch.device, limits: Sequence[Limit] = ()) -> Setup:
        """The shared setup; ``limits``: a user's, checked after hintik's own."""
        a_len = torch.tensor(arm.link_lengths, dtype=dtype, device=dev)
        lo, hi = arm.limits(dtype, dev)
        s = cfg.safety
        if s.guard:
            guard = Guard.standard(
                max_step=s.max_joint_step, tol=s.tracking_tol, lower=lo, upper=hi,
                cone_margin=s.cone_margin if ctrl.guarded else None,
                seen_clearance=(cfg.sensor.max_range * cfg.sensor.step if s.scan_memory
                                else None), planar=arm.is_planar, extra=limits,
                backoff=s.backoff)
        else:
            guard = Guard.unguarded(extra=limits)
        return cls(
            arm=arm, config=cfg, guard=guard,
            frames=torch.tensor(arm.joint_frames + [arm.n_frames - 1], device=dev),
            link_lengths=a_len,
            axis_sign=torch.tensor(arm.axis_z_sign, dtype=dtype, device=dev),
            reach=float(a_len.sum()),
            needed=cfg.planner.segment_length + cfg.planner.standoff,
            task_dims=arm.task_dims,
            samples=torch.linspace(0, 1, 9, dtype=dtype, device=dev),
        )


class PathWindow:
    """The last segments of the path and their :class:`~hintik.robot.planner.Segments` table,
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
    """What the robot side knows and keeps, one row per episode.

    Attributes:
        theta: ``(B, n)`` [rad] joint angles; kin: their kinematics (the arm's model).
        path: the plan; window: its recent segments (cached).
        status, reason, length: ``(B,)`` long (:mod:`hintik.robot.status` codes; steps taken).
        entering, entrance_count: ``(B,)`` the entrance phase (reconfiguring toward the hint).
        inside: ``(B, n)`` bool links inside (None before the first step).
        psi_e: ``(B,)`` [rad] eq. (4); psi_ratio: ``(B, n)`` psi_j / psi_j,max (NaN outside).
        diameter: ``(B,)`` [m] d_r; psi_max: ``(B, n)`` eq. (3); base: ``(B, 3)`` the first joint.
        no_hint: ``(B, n)`` NaN, recorded where no hint is computed.
        controller, hints: the controller and the hint generator (None without hints).
        seen: the hit points of the start's survey (kept all episode long) and of the
            last scans, one per segment the links can still be beside (the guard's
            :class:`~hintik.robot.guard.Seen`; None without it).
        mouth: ``(B,)`` [m] the arc along the path where the first scans put the mouth
            (:func:`mouth_arc`; None: at the path's start).
    """

    theta: torch.Tensor
    kin: Kinematics
    path: Path
    window: PathWindow
    status: torch.Tensor
    reason: torch.Tensor
    length: torch.Tensor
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
    seen: SeenMemory | None = None
    mouth: torch.Tensor | None = None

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

    def remember(self, scan: Scan, index: torch.Tensor) -> None:
        """Keep the hits of ``scan`` (of the episodes ``index``) in place of the oldest."""
        if self.seen is not None:
            self.seen.remember(scan.points.reshape(index.shape[0], -1, 3),
                               scan.hit.reshape(index.shape[0], -1), index)


# ---------------------------------------------------------------- the stages


def scan_wanted(robot: RobotState) -> torch.Tensor:
    """``(B,)`` bool: the episodes whose segment is done (tracking phase only): they need
    a scan before their next step."""
    return robot.active & ~robot.entering & robot.path.segment_done


def plan_stage(fx: Setup, robot: RobotState, scan: Scan, index: torch.Tensor,
               sensor: Sensor) -> None:
    """Stage 1: the next segment of the episodes ``index`` from their ``scan``.

    No way on seen from inside the space stops the episode ``blocked`` with ``dead_end``;
    with ``PlannerConfig.corridor``, a way on that turns more sharply than the arm can
    follow inside its corridor with ``sharp_turn``."""
    robot.window.invalidate()  # the path changes
    robot.remember(scan, index)
    sub = robot.path.rows(index)
    head = sensor.heading(scan, sensor.config.frame(robot.kin.rotation[index]),
                          preferred=sub.current_dir,
                          needed=fx.needed)
    sub, fail_s, sharp_s = plan_segment(sub, fx.planner, head, scan, robot.diameter[index],
                                        link_lengths=fx.link_lengths)
    robot.path = robot.path.put_rows(index, sub)
    none = torch.zeros_like(robot.status, dtype=torch.bool)
    robot.stop(none.index_put((index,), fail_s & ~sharp_s), BLOCKED, _DEAD_END)
    robot.stop(none.index_put((index,), sharp_s), BLOCKED, _SHARP_TURN)


def advance_stage(
    fx: Setup, robot: RobotState, active: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Stage 2: p_d advances on the tracking episodes (``active``: ``(B,)`` running).
    Returns p_d ``(B, 3)`` and ``(B,)`` bool, p_d beyond the arm's reach."""
    robot.path = advance(robot.path, fx.planner, active & ~robot.entering)
    target = robot.path.target
    far = active & (torch.linalg.vector_norm(target - robot.base, dim=-1)
                    > fx.reach * (1 - 1e-9))
    return target, far


def hint_stage(
    fx: Setup, robot: RobotState, target: torch.Tensor, segs: Segments, win: Path
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
    """Stage 3: which links are inside, and theta_h. Returns theta_h ``(B, n)`` (NaN
    without hints), theta_h - theta (what the entrance settles on) and the hint error the
    controller is given (both None without hints;
    :meth:`~hintik.robot.hints.HintGenerator.error`: theta_h - theta, or for the ``path`` hint
    the descent direction of its links' angle errors)."""
    joints = robot.kin.points[:, fx.frames]  # (B, n+1, 3)
    tips = project(segs, joints[:, 1:])
    robot.inside = inside_from_arc(tips.arc, robot.inside, fx.config.hysteresis)
    if robot.hints is None:
        return robot.no_hint, None, None
    ctx = HintContext(theta=robot.theta, joints=joints, target=target, path=win,
                      inside=robot.inside, link_lengths=fx.link_lengths,
                      axis_sign=fx.axis_sign, psi_max=robot.psi_max, tips=tips, segs=segs)
    theta_h = robot.hints(ctx)
    dtheta_h = theta_h - robot.theta
    return theta_h, dtheta_h, robot.hints.error(ctx, dtheta_h)


def control_stage(
    fx: Setup, robot: RobotState, active: torch.Tensor, target: torch.Tensor,
    far: torch.Tensor, dtheta_h: torch.Tensor | None,
) -> tuple[StepOutput, torch.Tensor, torch.Tensor]:
    """Stage 4: the controller's joint step. Returns its output, dp and J (task rows)."""
    m = fx.task_dims
    dp = (target - robot.kin.ee)[:, :m]
    J = robot.kin.jacobian[:, :m]
    out = robot.controller.step(StepInput(
        theta=robot.theta, jacobian=J, dp=dp, dtheta_h=dtheta_h, points=robot.kin.points,
        active=active & ~far, max_step=fx.config.max_joint_step,
    ))
    return out, dp, J


@dataclass
class Proposal:
    """A candidate step as the robot side sees it, before the guard.

    Attributes:
        step: the guard's view (:class:`~hintik.robot.guard.Candidate`).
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
    fx: Setup, robot: RobotState, active: torch.Tensor, out: StepOutput, target: torch.Tensor,
    far: torch.Tensor, dp: torch.Tensor, J: torch.Tensor, segs: Segments,
) -> Proposal:
    """Where the controller's step would take the arm (the arm's own model)."""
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
                     seen=robot.seen, mouth=robot.mouth)
    return Proposal(step=step, kin=kin_c, links=jc, projection=pr, finite=finite)


def guard_stage(
    fx: Setup, robot: RobotState, active: torch.Tensor, prop: Proposal,
    propose: Callable[[torch.Tensor], Proposal],
) -> tuple[torch.Tensor, Proposal]:
    """Stage 5: stop the episodes whose step the guard refuses (``blocked``) or whose
    controller failed (``diverged``); where it refuses a step, first the backoff
    (:meth:`Guard.decide`, with ``propose``: the proposal of another joint step). Returns
    ``(B,)`` bool, the steps accepted, and the proposal they take."""
    finite = prop.finite  # a row whose controller failed keeps its flag in every try
    prop, why = fx.guard.decide(prop, active & finite,
                                lambda dth: replace(propose(dth), finite=finite))
    run_ok = active & prop.finite
    blocked = run_ok & (why > 0)
    robot.stop(blocked, BLOCKED, why)
    robot.stop(active & ~prop.finite, DIVERGED)
    return run_ok & (why == 0), prop


def apply_stage(
    fx: Setup, robot: RobotState, prop: Proposal, ok: torch.Tensor,
    dtheta_h: torch.Tensor | None, win: Path,
) -> None:
    """Stage 6: the accepted steps are taken (the robot executes them); psi_j / psi_j,max,
    the entrance and the depth are booked."""
    every = bool(ok.all())  # every episode takes its step (the common case)
    if every:
        robot.theta, robot.kin = prop.step.theta, prop.kin
    else:
        robot.theta = torch.where(ok[:, None], prop.step.theta, robot.theta)
        robot.kin = _select_kin(ok, prop.kin, robot.kin)
    robot.length = robot.length + ok
    ratio = _psi_ratio(fx, robot, prop, win)
    robot.psi_ratio = ratio if every else torch.where(ok[:, None], ratio, robot.psi_ratio)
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
    # a link of no length (two joints at one point: a spatial wrist) has no cone
    has_cone = ins_c & (fx.link_lengths > 1e-12)
    return torch.where(has_cone, torch.arccos(cosang.clamp(-1, 1)) / robot.psi_max, math.nan)


def _select_kin(mask: torch.Tensor, a: Kinematics, b: Kinematics) -> Kinematics:
    return Kinematics(
        points=torch.where(mask[:, None, None], a.points, b.points),
        jacobian=torch.where(mask[:, None, None], a.jacobian, b.jacobian),
        rotation=torch.where(mask[:, None, None], a.rotation, b.rotation),
    )



# ---------------------------------------------------------------- the object


def _components(
    arm: Arm, cfg: RunConfig, controller: Controller | None, hint: HintGenerator | None
) -> tuple[Controller, HintGenerator | None]:
    """The controller and hint generator for ``arm``, chosen and refused by the arms they
    declare they serve (``arms``), never by their names."""
    ctrl = controller or make_controller(cfg.controller, **cfg.controller_options)
    ctrl.check_arm(arm)
    hintgen = None
    if ctrl.uses_hint:
        hintgen = hint or hint_for(arm, cfg.hint, **cfg.hint_options)
    return ctrl, hintgen


class OnlineIK:
    """Online, sensor-guided IK for a batch of episodes: planner, hints, controller, guard.

    Each control cycle: if :meth:`scan_wanted` names episodes, scan from their
    :meth:`sensor_pose` and pass the scan to :meth:`step`; :meth:`step` returns the
    :class:`Command` (joint angles to go to, and each episode's status). The robot is
    assumed to execute accepted steps; pass the measured joint angles to :meth:`step`
    when they differ.

    Args:
        arm: the arm (its own model is all the robot side knows besides the scans).
        config: run settings (controller, hint, guard, planner and sensor settings).
        controller, hint: instances overriding ``config.controller`` / ``config.hint``.
        limits: limits of the user's own (:class:`~hintik.robot.guard.Limit` instances),
            checked on every candidate step after hintik's (also with
            ``config.guard=False``); an episode stopped by one ends ``blocked`` with its
            ``reason``.

    Example::

        ik = OnlineIK(arm, RunConfig())
        origin, rot = ik.sensor_pose(theta0)
        ik.reset(theta0, diameter=0.25, scan=my_scan(origin, rot))
        while not ik.done:
            scan = None
            if bool(ik.scan_wanted().any()):
                rows = torch.nonzero(ik.scan_wanted()).squeeze(1)
                scan = my_scan(*ik.sensor_pose(rows=rows))
            cmd = ik.step(scan)
            robot.move_to(cmd.theta)
    """

    def __init__(self, arm: Arm, config: RunConfig | None = None, *,
                 controller: Controller | None = None,
                 hint: HintGenerator | None = None,
                 limits: Sequence[Limit] | None = None) -> None:
        self.arm = arm
        self.limits = user_limits(limits)
        cfg = config or RunConfig()
        self.config = replace(cfg, sensor=cfg.sensor.for_arm(arm.is_planar))
        self.controller, self.hints = _components(arm, self.config, controller, hint)
        self._heading = Sensor(self.config.sensor)  # its bisector only
        self._fx: Setup | None = None
        self._state: RobotState | None = None
        self._wanted: torch.Tensor | None = None  # scan_wanted() until the state changes
        #: [s] wall time of the last :meth:`step` (on a GPU, without waiting for the device)
        self.last_step_s = math.nan

    # ---- what the robot asks and is told

    @property
    def state(self) -> RobotState:
        """The batch's robot-side state (after :meth:`reset`)."""
        if self._state is None:
            raise ConfigError("OnlineIK: call reset(theta0, diameter, scan) first")
        return self._state

    @property
    def done(self) -> bool:
        """Every episode has ended."""
        return not bool(self.state.active.any())

    def sensor_pose(self, theta: torch.Tensor | None = None, rows: torch.Tensor | None = None,
                    *, kinematics: Kinematics | None = None
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The sensor's origin ``(B, 3)`` [m] and orientation ``(B, 3, 3)`` (the end link's
        frame turned to ``config.sensor.axis``), at ``theta`` (or its ``kinematics``) or at
        the current state; ``rows``: those episodes only."""
        if kinematics is not None:
            kin = kinematics
        else:
            kin = self.arm.kinematics(theta) if theta is not None else self.state.kin
        frame = self.config.sensor.frame
        if rows is not None:
            return kin.ee[rows], frame(kin.rotation[rows])
        return kin.ee, frame(kin.rotation)

    def scan_wanted(self) -> torch.Tensor:
        """``(B,)`` bool: the episodes that need a scan before their next :meth:`step`."""
        if self._wanted is None:
            self._wanted = scan_wanted(self.state)
        return self._wanted

    def end(self, where: torch.Tensor, status: int, *, back_to: Bookmark | None = None
            ) -> None:
        """End the episodes ``where`` (``(B,)`` bool) from outside with ``status`` (the
        simulator's ``collided``, or ``max_steps``).

        Args:
            back_to: the :meth:`bookmark` of an earlier step: those episodes' steps taken,
                segments planned and path tracked are set back to it (an episode found,
                after the fact, to have ended at that step); their blocked reason is
                cleared.
        """
        robot = self.state
        robot.stop(where, status)
        if back_to is not None:
            robot.reason = robot.reason.masked_fill(where, 0)
            robot.length = torch.where(where, back_to.length, robot.length)
            robot.path = replace(robot.path,
                                 count=torch.where(where, back_to.count, robot.path.count),
                                 travelled=torch.where(where, back_to.travelled,
                                                       robot.path.travelled))
        self._wanted = None

    def bookmark(self) -> Bookmark:
        """Where each episode's bookkeeping stands now (for :meth:`end`'s ``back_to``)."""
        robot = self.state
        return Bookmark(length=robot.length, count=robot.path.count,
                        travelled=robot.path.travelled)

    def keep(self, index: torch.Tensor) -> None:
        """Keep only the episodes ``index`` (``(B',)`` long): the others are dropped."""
        self.state.keep(index)
        self._wanted = None

    # ---- the cycle

    def reset(self, theta0: torch.Tensor, diameter: Any, scan: Scan, *, seed: Any = None,
              walls: Any = None, kinematics: Kinematics | None = None,
              survey: Scan | None = None) -> None:
        """Start a batch at ``theta0`` ``(B, n)`` [rad] in spaces of diameter d_r
        (``(B,)`` or one number) [m], planning the first segment from ``scan`` (taken at
        ``theta0``; a scan showing no way in stops the episode ``blocked``,
        ``no_opening``).

        Args:
            seed: the controllers' seed (one int, or ``(B,)``); default ``config.seed``.
            walls: only for the map-aware ``distance`` controller (it cheats).
            kinematics: the arm's kinematics at ``theta0``, if already computed.
            survey: a wider scan taken at ``theta0`` (any directions, for example all
                round: ``sensor.survey``), whose hits the scan memory keeps all episode
                long (the walls beside and behind where the arm starts), and that
                ``locate_mouth`` needs; used only with ``scan_memory`` or ``locate_mouth``.
        """
        th = theta0
        B, n = th.shape
        dt, dev = th.dtype, th.device
        diam = torch.as_tensor(diameter, dtype=dt, device=dev).expand(B).clone()
        ctrl = self.controller
        ctrl.use_arm(self.arm)  # a controller that needs the arm's layout (distance)
        ctrl.reset(batch=B, n=n, m=self.arm.task_dims, theta0=th,
                   seed=self.config.seed if seed is None else seed,
                   walls=walls if ctrl.needs_walls else None)
        kin = kinematics if kinematics is not None else self.arm.kinematics(th)
        fx = Setup.of(self.arm, self.config, ctrl, dt, dev, self.limits)
        self._fx = fx
        self._wanted = None
        self._state = _start(fx, th, diam, ctrl, self.hints, self._heading, kin, scan,
                             survey)

    def step(self, scan: Scan | None = None, theta: torch.Tensor | None = None) -> Command:
        """One control cycle of every running episode.

        Args:
            scan: a scan of the episodes :meth:`scan_wanted` named, in their order.
            theta: ``(B, n)`` [rad] the measured joint angles, if not those commanded last.
        """
        t0 = time.perf_counter()
        robot, fx = self.state, self._fx
        assert fx is not None
        if theta is not None:
            robot.theta, robot.kin = theta, self.arm.kinematics(theta)
        wanted = self.scan_wanted()
        self._wanted = None
        if bool(wanted.any()):
            if scan is None:
                raise ConfigError("OnlineIK.step: episodes wait for a scan (scan_wanted())")
            plan_stage(fx, robot, scan, torch.nonzero(wanted).squeeze(1), self._heading)
        cmd = _cycle(fx, robot)
        self.last_step_s = time.perf_counter() - t0
        return cmd


def _cycle(fx: Setup, robot: RobotState) -> Command:
    """Stages 2-6 of a cycle, after the plan."""
    active = robot.active
    target, far = advance_stage(fx, robot, active)
    segs, win = robot.window.get(robot.path)
    # the entrance settles on theta_h - theta itself, whatever error the controller is given
    theta_h, dtheta_h, y = hint_stage(fx, robot, target, segs, win)
    out, dp, J = control_stage(fx, robot, active, target, far, y)
    prop = propose_stage(fx, robot, active, out, target, far, dp, J, segs)
    ok, prop = guard_stage(fx, robot, active, prop, lambda dth: propose_stage(
        fx, robot, active, replace(out, dtheta=dth), target, far, dp, J, segs))
    apply_stage(fx, robot, prop, ok, dtheta_h, win)
    # a refused step is not commanded: those rows stay where they are
    return Command(theta=robot.theta, dtheta=prop.step.dtheta.masked_fill(~ok[:, None], 0.0),
                   accepted=ok, status=robot.status, reason=robot.reason, target=target,
                   hint=theta_h, iters=out.iters.masked_fill(~active, 0),
                   tracking=active & ~robot.entering & ok, points=robot.kin.points)


def _start(
    fx: Setup, th: torch.Tensor, diam: torch.Tensor, ctrl: Controller,
    hintgen: HintGenerator | None, sensor: Sensor, kin: Kinematics, scan: Scan,
    survey: Scan | None = None,
) -> RobotState:
    """The state at the start, with the first scan's segment planned."""
    cfg, dev = fx.config, th.device
    B, n = th.shape
    zeros = torch.zeros(B, dtype=torch.long, device=dev)
    frame = sensor.config.frame(kin.rotation)  # the sensor's X_s is eq. (4)'s X_e
    xe = frame[:, :, 0]
    if survey is not None and survey.ranges.shape[0] != B:
        raise ConfigError(f"OnlineIK.reset: the survey holds {survey.ranges.shape[0]} "
                          f"episodes, theta0 {B}")
    # the start's aim, on the sides with no wall beside the start (it is not inside)
    aim = (open_sides(survey, kin.ee, xe, frame[:, :, 1], diam, sensor.config.step)
           if cfg.planner.aim and survey is not None else False)
    head = sensor.heading(scan, frame, needed=fx.needed, aim=aim)
    path, fail = append_segment(new_path(B, cfg.planner.max_segments, kin.ee), cfg.planner,
                                head, scan, diam)
    nan_n = torch.full((B, n), math.nan, dtype=th.dtype, device=dev)
    robot = RobotState(
        theta=th, kin=kin, path=path,
        window=PathWindow(int(math.ceil(fx.reach / cfg.planner.segment_length)) + 2),
        status=zeros, reason=zeros.clone(), length=zeros.clone(),
        entering=torch.full((B,), bool(cfg.entrance and ctrl.uses_hint), device=dev),
        entrance_count=zeros.clone(), inside=None,
        psi_e=torch.arccos((path.dirs[:, 0] * xe).sum(-1).clamp(-1, 1)),  # eq. (4)
        psi_ratio=nan_n, diameter=diam, psi_max=psi_max(diam, fx.link_lengths),
        base=kin.points[:, fx.frames[0]], no_hint=nan_n, controller=ctrl, hints=hintgen,
    )
    robot.stop(fail, BLOCKED, _NO_OPENING)
    if any(isinstance(lim, Seen) for lim in fx.guard.limits):
        K = robot.window.size  # the scans of the segments the links can still be beside
        H = scan.ranges[0].numel()
        robot.seen = SeenMemory.empty(
            B, K, H, len(fx.frames),
            survey=None if survey is None else survey.points.reshape(B, -1, 3),
            survey_hit=None if survey is None else survey.hit.reshape(B, -1),
            dtype=th.dtype, device=dev)
        robot.remember(scan, torch.arange(B, device=dev))
    if cfg.locate_mouth and survey is not None:
        # the forward scan alone cannot tell a start inside from one outside (its first
        # hits beside the way lie ahead of an inside start): without a survey the mouth
        # stays at the path's start
        robot.mouth = mouth_arc([scan, survey], kin.ee, path.dirs[:, 0], diam)
    return robot


def _along_way(scans: list[Scan], start: torch.Tensor, way: torch.Tensor
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The points of ``scans`` relative to ``start`` ``(B, 3)`` (``(B, H, 3)``), their arc
    along the unit ``way`` ``(B, 3)`` and distance from its line (``(B, H)`` each), and
    which are hits."""
    B = start.shape[0]
    rel = torch.cat([s.points.reshape(B, -1, 3) for s in scans], 1) - start[:, None]
    hit = torch.cat([s.hit.reshape(B, -1) for s in scans], 1)
    a = (rel * way[:, None]).sum(-1)
    r = torch.linalg.vector_norm(rel - a[..., None] * way[:, None], dim=-1)
    return rel, a, r, hit


def open_sides(survey: Scan, start: torch.Tensor, way: torch.Tensor, left: torch.Tensor,
               diameter: torch.Tensor, step: float) -> torch.Tensor:
    """``(B, 2)`` bool: no wall beside the start (``(B, 3)``) on its left and on its right
    (``left`` ``(B, 3)``, Y_e, across the unit ``way``, X_e): no survey hit within one
    diameter of the way's line that lies less than a diameter behind the start, or ahead
    of it by less than two ray spacings at half a diameter (``(d_r / 2) tan(2 step)``).
    From inside a tube, or at its mouth, the survey's rays across the way hit the wall
    beside the start on both sides; from a start in front of the mouth the walls begin
    ahead of it. In a round pipe the sides are those of Y_e (a hit above or below the
    start counts for the side it leans to)."""
    rel, a, r, hit = _along_way([survey], start, way)
    b = (rel * left[:, None]).sum(-1)
    ahead = diameter / 2 * math.tan(2 * step)
    near = hit & (a <= ahead[:, None]) & (a > -diameter[:, None]) & (r <= diameter[:, None])
    return torch.stack([~(near & (b > 0)).any(-1), ~(near & (b < 0)).any(-1)], dim=-1)


def mouth_arc(scans: list[Scan], start: torch.Tensor, way: torch.Tensor,
              diameter: torch.Tensor) -> torch.Tensor:
    """``(B,)`` [m] where the scans put the mouth along the way in: the nearest wall hit
    ahead of ``start`` (``(B, 3)``, the path's start) along the unit ``way`` ``(B, 3)``
    (its first segment) within one diameter of that line; 0 where none is (the mouth is
    then taken at the start, as without it).

    From a start outside, that hit is the rim of the mouth; from inside, a wall beside
    the start (with the survey, right beside it: the arc is about 0). Until the links
    pass it they are in front of the mouth, in the free space the scans saw, kept off
    the walls by the scan memory; the cone and the opening start there."""
    _, a, r, hit = _along_way(scans, start, way)
    near = hit & (a > 0) & (r <= diameter[:, None])
    m = a.masked_fill(~near, math.inf).amin(-1)
    return torch.where(torch.isfinite(m), m, torch.zeros_like(m))


