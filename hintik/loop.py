"""The closed loop of the paper's Fig. 3, batched over episodes.

Per control step: (re)plan from a scan when a segment is done, advance p_d,
compute the hint, ask the controller for a joint step, let the guard accept it
or stop the episode ``blocked``, apply it, and let the evaluation (which knows
the walls) stop an episode that touched a wall. An episode that finishes is
masked; once a quarter of the rows have finished, they are cut out of every tensor
of the loop (the controller's and the sensor's state included), so a batch costs
what its running episodes cost.

The guard decides from the arm's own model, the plan and d_r only:

* ``reach``: p_d farther from the first joint than the arm can reach;
* ``tracking``: the step would leave the end-effector more than ``tracking_tol`` from p_d;
* ``joint_step``: a joint would move more than ``max_joint_step`` in one step;
* ``joint_limit``: a joint would leave its limits;
* ``cone`` (hint controllers): a link inside would leave its cone, generalised
  from eq. (3): a link of length a_j pivoting on the path at psi_j,max reaches
  ``d_r / 2`` from it, so the guard keeps every point of an inside link within
  ``cone_margin * d_r / 2`` of the planned path, and a link crossing the mouth
  (the path's start) must cross it within ``cone_margin * d_r / 2`` of the start;
* ``no_opening`` / ``dead_end``: the scan shows no way on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from hintik.arm import Arm, Kinematics
from hintik.controllers.base import Controller, StepInput, make_controller
from hintik.errors import ConfigError, PoseError
from hintik.hints import HintContext, HintGenerator, inside_from_arc, make_hint
from hintik.linalg import damped_pinv
from hintik.metrics import clearance, swept_clearance
from hintik.planner import (
    PlannerConfig,
    Segments,
    advance,
    append_segment,
    new_path,
    project,
    psi_max,
    window,
)
from hintik.sensor import ExploringSensor, SensorConfig
from hintik.space import Space, SpaceBatch

if TYPE_CHECKING:
    from hintik.result import Episode

__all__ = ["RunConfig", "Rollout", "simulate", "STATUS", "REASONS"]

STATUS = ("running", "reached", "blocked", "collided", "diverged", "max_steps")
REASONS = ("", "reach", "tracking", "joint_step", "joint_limit", "cone", "no_opening", "dead_end")
_RUN, _REACHED, _BLOCKED, _COLLIDED, _DIVERGED, _MAXSTEPS = range(6)


@dataclass(frozen=True)
class RunConfig:
    """Settings of an episode (or a batch of them).

    Attributes:
        controller: registry name (``hintik.controllers.CONTROLLERS``).
        controller_options: keyword options of the controller.
        hint: hint generator name (``hintik.hints.HINTS``); used by hint controllers.
        hint_options: keyword options of the hint generator.
        sensor, planner: their settings.
        max_steps: control steps at most (entrance included).
        entrance: reconfigure toward the hint, holding the end-effector, before going in.
        entrance_tol: [rad] the entrance ends when max |theta_h - theta| is below this.
        entrance_steps: the entrance ends after this many steps at most.
        max_joint_step: [rad] the guard's limit on one joint step.
        tracking_tol: [m] the guard's limit on |p_d - p| after a step.
        cone_margin: fraction of d_r / 2 an inside link may stray from the path (guard).
        hysteresis: [m] of the inside/outside decision (r of the paper).
        guard: apply the guard (``tracking``, ``joint_step``, ``joint_limit``, ``cone``);
            ``False`` runs a controller as it is, ended only by reach, divergence,
            collision or the step limit: how the paper's variants are measured.
        seed: seed of the controller's initial weights and the sensor noise.
    """

    controller: str = "hint-nn"
    controller_options: dict[str, Any] = field(default_factory=dict)
    hint: str = "path"
    hint_options: dict[str, Any] = field(default_factory=dict)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    max_steps: int = 2000
    entrance: bool = True
    entrance_tol: float = 1e-3
    entrance_steps: int = 400
    max_joint_step: float = math.radians(2.0)
    tracking_tol: float = 1e-3
    cone_margin: float = 0.9
    hysteresis: float = 0.01
    guard: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or not (
            0 <= self.seed < 2**63
        ):
            raise ConfigError(f"seed must be an integer in [0, 2**63), got {self.seed!r}")
        if self.max_steps < 1:
            raise ConfigError(f"max_steps must be >= 1, got {self.max_steps}")
        for name in ("max_joint_step", "tracking_tol", "cone_margin"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a finite positive number, got {v!r}")


@dataclass
class Rollout:
    """The recorded batch. Arrays are ``(B, T + 1, ...)``; episode b is valid up to
    ``length[b]`` (later rows repeat its last state).

    Attributes:
        theta: ``(B, T+1, n)`` [rad]; joints: ``(B, T+1, F, 3)`` [m]; target: ``(B, T+1, 3)`` [m].
        hint: ``(B, T+1, n)`` [rad] theta_h (NaN where none was computed).
        iters: ``(B, T+1)`` online iterations per step.
        tracking: ``(B, T+1)`` bool, the end-effector was meant to be on p_d.
        clearance: ``(B, T+1)`` [m] smallest clearance sampled in the motion into each step
            (0 where the certified check found contact).
        psi_ratio: ``(B, T+1, n)`` psi_j / psi_j,max for links inside (NaN outside).
        status, reason: ``(B,)`` strings; length: ``(B,)`` steps run.
        path_vertices: ``(B, S+1, 3)``, path_count: ``(B,)``; psi_e: ``(B,)`` [rad] (eq. 4).
        travelled: ``(B,)`` [m] path length tracked.
        ended: ``(B,)`` the row (time index) of the step each episode ended at; it ran
            (was computed) in steps ``0 .. ended - 1``; its later rows repeat row ``ended``.
    """

    arm: Arm
    spaces: tuple[Space, ...]
    config: RunConfig
    theta: np.ndarray
    joints: np.ndarray
    target: np.ndarray
    hint: np.ndarray
    iters: np.ndarray
    tracking: np.ndarray
    clearance: np.ndarray
    psi_ratio: np.ndarray
    status: list[str]
    reason: list[str]
    length: np.ndarray
    path_vertices: np.ndarray
    path_count: np.ndarray
    psi_e: np.ndarray
    travelled: np.ndarray
    ended: np.ndarray
    hint_used: bool = True
    wall_s: float = 0.0

    @property
    def batch(self) -> int:
        return self.theta.shape[0]

    def episode(self, b: int = 0) -> Episode:
        """Episode ``b`` alone, cut to its own length."""
        from hintik.result import Episode

        return Episode.from_rollout(self, b)

    def episodes(self) -> list[Episode]:
        return [self.episode(b) for b in range(self.batch)]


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
    import time

    t_start = time.perf_counter()
    cfg = config or RunConfig()
    dev = torch.device(device)
    if batch is None:
        batch = len(space) if isinstance(space, list) else None
    th = _as_theta0(arm, theta0, batch, dtype, dev)
    B, n = th.shape
    sb = SpaceBatch.build(space, B, dtype, dev)
    walls, wmask, diam = sb.walls, sb.mask, sb.diameter
    ctrl = controller or make_controller(cfg.controller, **cfg.controller_options)
    hintgen = None
    if ctrl.uses_hint:
        if not arm.is_planar:
            raise ConfigError(
                f"controller {ctrl.name!r} uses hints, which need a planar arm; "
                f"{arm.name} is spatial"
            )
        hintgen = hint or make_hint(cfg.hint, **cfg.hint_options)
    m = arm.task_dims
    if seeds is not None:
        seeds = [int(x) for x in np.asarray(seeds).reshape(-1)]
        if len(seeds) != B:
            raise ConfigError(f"got {len(seeds)} seeds for a batch of {B}")
    if hasattr(ctrl, "use_arm"):  # controllers that need the arm's layout (distance)
        ctrl.use_arm(arm)
    ctrl.reset(
        batch=B,
        n=n,
        m=m,
        theta0=th,
        seed=seeds if seeds is not None else cfg.seed,
        walls=(walls, wmask) if ctrl.needs_walls else None,
    )
    sensor = ExploringSensor(cfg.sensor, seed=seeds if seeds is not None else cfg.seed)
    pcfg = cfg.planner
    jf = torch.tensor(arm.joint_frames + [arm.n_frames - 1], device=dev)
    a_len = torch.tensor(arm.link_lengths, dtype=dtype, device=dev)
    sign = torch.tensor(arm.axis_z_sign, dtype=dtype, device=dev)
    radius = torch.tensor(arm.sweep_radius, dtype=dtype, device=dev)
    lo, hi = arm.limits(dtype, dev)
    pmax = psi_max(diam, a_len)  # (B, n)
    reach = float(a_len.sum())
    base = None

    kin = arm.kinematics(th)
    # a planar arm among walls in z = 0: clearance in 2-D (same distances, fewer operations)
    planar = arm.is_planar and bool((walls[..., 2] == 0).all())
    c0 = clearance(kin.points, walls, wmask, planar=planar)
    if check_start and bool((c0 <= 0).any()):
        b = int(torch.nonzero(c0 <= 0)[0])
        raise PoseError(
            f"the start pose of episode {b} already touches a wall of {sb.spaces[b].name!r}"
        )
    base = kin.points[:, jf[0]]

    status = torch.zeros(B, dtype=torch.long, device=dev)
    reason = torch.zeros(B, dtype=torch.long, device=dev)
    length = torch.zeros(B, dtype=torch.long, device=dev)
    path = new_path(B, pcfg.max_segments, kin.ee)
    scan = sensor.scan(kin.ee, kin.rotation, walls, wmask)
    needed = pcfg.segment_length + pcfg.standoff
    head = sensor.heading(scan, kin.rotation, needed=needed)
    path, fail = append_segment(
        path, pcfg, head, scan, diam, torch.ones(B, dtype=torch.bool, device=dev)
    )
    status = torch.where(fail, torch.full_like(status, _BLOCKED), status)
    reason = torch.where(fail, torch.full_like(reason, REASONS.index("no_opening")), reason)
    xe = kin.rotation[:, :, 0]
    psi_e = torch.arccos((path.dirs[:, 0] * xe).sum(-1).clamp(-1, 1))  # eq. (4)
    entering = torch.full((B,), bool(cfg.entrance and ctrl.uses_hint), device=dev)
    entrance_count = torch.zeros(B, dtype=torch.long, device=dev)
    inside = None

    nan_n = torch.full((B, n), math.nan, dtype=dtype, device=dev)
    rec: dict[str, list[torch.Tensor]] = {
        k: []
        for k in ("theta", "joints", "target", "hint", "iters", "tracking", "clearance", "psi")
    }
    # rec_rows[t]: the episodes (global indices) of the rows recorded at step t
    rows = torch.arange(B, device=dev)
    rec_rows: list[torch.Tensor] = []
    # what a finished episode leaves behind when its row is cut out
    final = _Final(B, pcfg.max_segments, torch.empty(0, dtype=dtype).numpy().dtype)

    def record(
        theta_h: torch.Tensor,
        iters: torch.Tensor,
        tracking: torch.Tensor,
        clr: torch.Tensor,
        psi_r: torch.Tensor,
        target: torch.Tensor,
    ) -> None:
        rec_rows.append(rows)
        rec["theta"].append(th)
        rec["joints"].append(kin.points)
        rec["target"].append(target)
        rec["hint"].append(theta_h)
        rec["iters"].append(iters)
        rec["tracking"].append(tracking)
        rec["clearance"].append(clr)
        rec["psi"].append(psi_r)

    zeros_l = torch.zeros(B, dtype=torch.long, device=dev)
    psi_r = torch.full((B, n), math.nan, dtype=dtype, device=dev)
    record(nan_n, zeros_l, torch.zeros(B, dtype=torch.bool, device=dev), c0, psi_r, path.target)
    ended = torch.where(status != _RUN, 0, -1)  # record index of each episode's end
    samples = torch.linspace(0, 1, 9, dtype=dtype, device=dev)
    why_rank = torch.arange(1, 6, device=dev)[:, None]
    why_codes = torch.tensor([0] + [REASONS.index(r) for r in
                                    ("cone", "tracking", "joint_limit", "joint_step", "reach")],
                             device=dev)
    n_win = int(math.ceil(reach / pcfg.segment_length)) + 2  # segments within the arm's reach
    c_cur = c0  # clearance of the current configuration
    segs: Segments | None = None

    for _step in range(cfg.max_steps):
        active = status == _RUN
        n_run = int(active.sum())
        if n_run == 0:
            break
        if 4 * (active.numel() - n_run) >= active.numel():
            # a quarter of the rows have finished: cut them out of every tensor
            keep = torch.nonzero(active).squeeze(1)
            done = torch.nonzero(~active).squeeze(1)
            final.store(rows[done], status[done], reason[done], length[done], path.rows(done),
                        psi_e[done], ended[done])
            rows = rows[keep]
            th, c_cur, psi_r, psi_e = th[keep], c_cur[keep], psi_r[keep], psi_e[keep]
            kin = kin.rows(keep)
            walls, wmask, diam, pmax, base = (walls[keep], wmask[keep], diam[keep], pmax[keep],
                                              base[keep])
            status, reason, length, ended = status[keep], reason[keep], length[keep], ended[keep]
            entering, entrance_count = entering[keep], entrance_count[keep]
            inside = None if inside is None else inside[keep]
            path = path.rows(keep)
            ctrl.keep(keep)
            if hintgen is not None:
                hintgen.keep(keep)
            segs = None
            sensor.keep(keep)
            B = int(keep.numel())
            nan_n = nan_n[:B]
            active = status == _RUN
        joints = kin.points[:, jf]  # (B, n+1, 3)
        # ---- plan: a new segment where the last one is done (tracking phase only)
        need = active & ~entering & path.segment_done
        if bool(need.any()):
            segs = None  # the path changes
            # only the episodes that replan scan and plan (the others would be masked)
            idx = torch.nonzero(need).squeeze(1)
            sub = path.rows(idx)
            rot = kin.rotation[idx]
            scan = sensor.scan(kin.ee[idx], rot, walls[idx], wmask[idx], rows=idx)
            head = sensor.heading(scan, rot, preferred=sub.current_dir, needed=needed)
            every = torch.ones_like(idx, dtype=torch.bool)
            sub, fail_s = append_segment(sub, pcfg, head, scan, diam[idx], every)
            path = path.put_rows(idx, sub)
            fail = torch.zeros_like(need).index_put((idx,), fail_s)
            # no way on seen from inside the space: a dead end (the first scan's failure,
            # at the mouth, is 'no_opening')
            status = torch.where(fail, torch.full_like(status, _BLOCKED), status)
            reason = torch.where(fail, torch.full_like(reason, REASONS.index("dead_end")), reason)
            active = status == _RUN
        # ---- advance p_d
        go = active & ~entering
        path = advance(path, pcfg, go)
        target = path.target
        if segs is None:  # the window's segments change only when the path does
            win0 = window(path, n_win)
            segs = Segments.of(win0)  # shared by every projection until then
        win = win0.follow(path)
        far = active & (torch.linalg.vector_norm(target - base, dim=-1) > reach * (1 - 1e-9))
        # ---- hint
        tips = project(segs, joints[:, 1:])
        inside = inside_from_arc(tips.arc, inside, cfg.hysteresis)
        theta_h = nan_n
        dth_h = None
        if hintgen is not None:
            ctx = HintContext(
                theta=th,
                joints=joints,
                target=target,
                path=win,
                inside=inside,
                link_lengths=a_len,
                axis_sign=sign,
                psi_max=pmax,
                tips=tips,
                segs=segs,
            )
            theta_h = hintgen(ctx)
            dth_h = theta_h - th
        # ---- controller
        dp = (target - kin.ee)[:, :m]
        J = kin.jacobian[:, :m]
        out = ctrl.step(
            StepInput(
                theta=th,
                jacobian=J,
                dp=dp,
                dtheta_h=dth_h,
                points=kin.points,
                active=active & ~far,
                max_step=cfg.max_joint_step,
            )
        )
        # ---- guard
        finite = torch.isfinite(out.dtheta).all(-1) & ~out.diverged
        dth = out.dtheta.masked_fill(~(active & finite)[:, None], 0.0)
        cand = th + dth
        kin_c = arm.kinematics(cand)
        jc = kin_c.points[:, jf]
        pts = jc[:, :-1, None] + samples[None, None, :, None] * (jc[:, 1:] - jc[:, :-1])[:, :, None]
        pr = project(segs, pts.reshape(B, -1, 3))  # 9 points per link, the tip last
        tip_arc = pr.arc.reshape(B, n, -1)[..., -1]
        ins_c = inside_from_arc(tip_arc, inside, cfg.hysteresis)
        big = dth.abs().amax(-1) > cfg.max_joint_step
        if cfg.guard:
            err = torch.linalg.vector_norm(target - kin_c.ee, dim=-1)
            track_bad = err > cfg.tracking_tol
            out_lim = ((cand < lo) | (cand > hi)).any(-1)
        else:
            big = out_lim = track_bad = torch.zeros_like(big)
        if bool((big | track_bad).any()):
            # a step too big, or a target missed, because the task alone needs more than
            # one step allows: the end of the reach (near a singular configuration), told
            # apart from a controller's own large step
            task_only = (damped_pinv(J) @ dp[..., None])[..., 0]
            far = far | ((big | track_bad) & (task_only.abs().amax(-1) > cfg.max_joint_step))
        cone_bad = torch.zeros_like(big)
        if ctrl.guarded and cfg.guard:
            # every part of a link past the mouth (arc > 0) must be in the corridor: inside
            # the space, or it is beside the tube, where only its walls' backs are
            dist = pr.dist.masked_fill(pr.arc <= 0, 0.0).reshape(B, n, -1).amax(-1)
            lim = cfg.cone_margin * diam[:, None] / 2
            cone_bad = (dist > lim).any(-1)
            # and a link that crosses the mouth (arc 0) must cross it through the opening:
            # the walls start there, d_r / 2 to each side of the path's start
            arc = pr.arc.reshape(B, n, -1)
            side = pr.side.reshape(B, n, -1)
            a0, a1 = arc[..., :-1], arc[..., 1:]
            crosses = (a0 <= 0) != (a1 <= 0)
            f = (-a0 / torch.where(crosses, a1 - a0, torch.ones_like(a0))).clamp(0, 1)
            lateral = side[..., :-1] + f * (side[..., 1:] - side[..., :-1])
            cone_bad = cone_bad | (crosses & (lateral.abs() > lim[..., None])).flatten(1).any(-1)
        # the reason of a block: the last of these that holds (reach outranks the rest)
        conds = torch.stack([cone_bad, track_bad, out_lim, big, far])  # (5, B)
        why = why_codes[(conds * why_rank).amax(0)]
        run_ok = active & finite
        blocked = run_ok & (why > 0)
        diverged = active & ~finite
        ok = run_ok & (why == 0)
        status = status.masked_fill(blocked, _BLOCKED).masked_fill(diverged, _DIVERGED)
        reason = torch.where(blocked, why, reason)
        # ---- apply, then the evaluation's collision check of the motion
        c_b = clearance(kin_c.points, walls, wmask, planar=planar)
        swept = swept_clearance(arm.fk, th, cand, c_cur, c_b, radius, walls, wmask,
                                planar=planar)
        hit = ok & (swept.lower <= 0)  # certified: a link touched a wall during the motion
        clr = torch.where(ok, swept.sampled, c_cur).masked_fill(hit, 0.0)
        status = status.masked_fill(hit, _COLLIDED)
        if bool(ok.all()):  # every episode takes its step (the common case)
            th, kin, c_cur = cand, kin_c, c_b
        else:
            th = torch.where(ok[:, None], cand, th)
            kin = _select_kin(ok, kin_c, kin)
            c_cur = torch.where(ok, c_b, c_cur)
        length = length + ok
        # psi_j / psi_j,max of the links inside (the paper's cone angle, eq. 3), new pose
        seg_dir = win.dirs.gather(1, pr.seg.reshape(B, n, -1)[..., -1:].expand(B, n, 3))
        v = jc[:, 1:] - jc[:, :-1]
        cosang = (v * seg_dir).sum(-1) / torch.linalg.vector_norm(v, dim=-1).clamp_min(1e-12)
        psi_new = torch.where(ins_c, torch.arccos(cosang.clamp(-1, 1)) / pmax, math.nan)
        psi_r = torch.where(ok[:, None], psi_new, psi_r)
        # ---- entrance / depth bookkeeping
        if bool(entering.any()):
            entrance_count = entrance_count + entering.long()
            settled = (dth_h.abs().amax(-1) < cfg.entrance_tol) if dth_h is not None else entering
            entering = entering & ~(settled | (entrance_count >= cfg.entrance_steps))
        if math.isfinite(pcfg.depth):
            reached = (status == _RUN) & (path.travelled >= pcfg.depth - 1e-12)
            status = status.masked_fill(reached, _REACHED)
        tracking = active & ~entering & ok
        record(theta_h, out.iters.masked_fill(~active, 0), tracking, clr, psi_r, target)
        # the record index at which each episode ended (its later rows repeat this one)
        ended = torch.where((ended < 0) & (status != _RUN), _step + 1, ended)
        if on_step is not None:
            on_step(_step)
    status = torch.where(status == _RUN, torch.full_like(status, _MAXSTEPS), status)
    final.store(rows, status, reason, length, path, psi_e,
                torch.where(ended < 0, len(rec_rows) - 1, ended))
    B = final.batch
    # every row recorded at step t goes to its episode's slot t; after the step an episode
    # ended at, its slots repeat that step's row (whether or not its row was cut out)
    T1 = len(rec_rows)
    where_b = torch.cat(rec_rows).cpu().numpy()
    where_t = np.repeat(np.arange(T1), [len(r) for r in rec_rows])
    last = final.ended  # every episode was recorded up to its end
    src = np.minimum(np.arange(T1)[None, :], last[:, None])
    ar = np.arange(B)[:, None]

    def stack(key: str) -> np.ndarray:
        vals = torch.cat(rec[key]).detach().cpu().numpy()
        out = np.empty((B, T1) + vals.shape[1:], dtype=vals.dtype)
        out[where_b, where_t] = vals
        return out[ar, src]

    return Rollout(
        arm=arm,
        spaces=sb.spaces,
        config=cfg,
        theta=stack("theta"),
        joints=stack("joints"),
        target=stack("target"),
        hint=stack("hint"),
        iters=stack("iters"),
        tracking=stack("tracking"),
        clearance=stack("clearance"),
        psi_ratio=stack("psi"),
        status=[STATUS[int(s)] for s in final.status],
        reason=[REASONS[int(r)] for r in final.reason],
        length=final.length,
        path_vertices=final.vertices,
        path_count=final.count,
        psi_e=final.psi_e,
        travelled=final.travelled,
        hint_used=hintgen is not None,
        wall_s=time.perf_counter() - t_start,
        ended=final.ended,
    )


class _Final:
    """Per-episode results of a rollout, filled as rows finish (global episode order)."""

    def __init__(self, batch: int, max_segments: int, dtype: np.dtype) -> None:
        self.batch = batch
        self.status = np.zeros(batch, dtype=np.int64)
        self.reason = np.zeros(batch, dtype=np.int64)
        self.length = np.zeros(batch, dtype=np.int64)
        self.vertices = np.zeros((batch, max_segments + 1, 3), dtype=dtype)
        self.count = np.zeros(batch, dtype=np.int64)
        self.psi_e = np.zeros(batch, dtype=dtype)
        self.travelled = np.zeros(batch, dtype=dtype)
        self.ended = np.zeros(batch, dtype=np.int64)

    def store(self, rows, status, reason, length, path, psi_e, ended) -> None:
        if rows.numel() == 0:
            return
        r = rows.cpu().numpy()
        self.status[r] = status.cpu().numpy()
        self.reason[r] = reason.cpu().numpy()
        self.length[r] = length.cpu().numpy()
        self.vertices[r] = _path_points(path)
        self.count[r] = path.count.cpu().numpy()
        self.psi_e[r] = psi_e.cpu().numpy()
        self.travelled[r] = path.travelled.cpu().numpy()
        self.ended[r] = ended.cpu().numpy()


def _path_points(path) -> np.ndarray:
    ar = torch.arange(path.batch)
    S = path.lengths.shape[1]
    v = path.vertices.clone()
    k = path.count.clamp(max=S)
    last = (k - 1).clamp_min(0)
    end = path.vertices[ar, last] + path.lengths[ar, last, None] * path.dirs[ar, last]
    v[ar, k] = end
    return v.cpu().numpy()


def _select_kin(mask: torch.Tensor, a, b):
    return Kinematics(
        points=torch.where(mask[:, None, None], a.points, b.points),
        jacobian=torch.where(mask[:, None, None], a.jacobian, b.jacobian),
        rotation=torch.where(mask[:, None, None], a.rotation, b.rotation),
    )
