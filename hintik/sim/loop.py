"""``simulate``: the robot side of Fig. 3 driven by a simulator that knows the space.

The robot side is :class:`~hintik.robot.online.OnlineIK` (planner, hints, controller, guard:
what a real robot runs each control cycle, knowing the space only through its scans).
The simulator side, here, holds what only a simulation has, in a :class:`WorldState`:
the walls, the exploring sensor's ray casting against them (the scans the robot side
asks for), and the evaluation. Each control step:

1. the simulator scans for the episodes whose segment is done
   (:meth:`~hintik.robot.online.OnlineIK.scan_wanted`);
2. the robot side runs its cycle (:meth:`~hintik.robot.online.OnlineIK.step`: plan, advance,
   hint, control, guard, apply) and returns the joint command;
3. :func:`evaluate_stage` certifies the accepted motions against the walls: an episode
   that touched one ends ``collided``;
4. the :class:`~hintik.sim.rollout.Recorder` records the step.

Every per-episode tensor lives in the robot's :class:`~hintik.robot.online.RobotState` or in
the :class:`WorldState`, and each side writes only its own: the loop hands the robot side
scans and reads its commands and state, and what it decides for the robot (an episode
``collided`` at an earlier step, ``max_steps``) it asks of it
(:meth:`~hintik.robot.online.OnlineIK.end`). Once a quarter of the rows have finished, they
are cut out of both by one ``keep(index)`` (:class:`~hintik.robot.online.Rows`), so a batch
costs what its running episodes cost.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hintik.errors import ConfigError, PoseError, SpaceError
from hintik.progress import Meter, step_hook
from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig
from hintik.robot.controllers.base import Controller
from hintik.robot.guard import Limit
from hintik.robot.hints import HintGenerator
from hintik.robot.online import Bookmark, Command, OnlineIK, Rows
from hintik.robot.status import COLLIDED, MAX_STEPS, REASONS, RUNNING, STATUS
from hintik.sim.metrics import swept_clearance
from hintik.sim.rollout import Outcomes, Recorder, Rollout
from hintik.sim.sensor import ExploringSensor, Scan
from hintik.sim.spaces.tube import AnySpace
from hintik.sim.world import World, world_of

__all__ = ["RunConfig", "Rollout", "simulate", "STATUS", "REASONS", "WorldState"]


@dataclass
class WorldState(Rows):
    """The simulator's side: the space, the sensor that scans it, the clearance, and
    the record's bookkeeping, one row per running episode.

    Attributes:
        rows: ``(B,)`` long, the global episode index of each row.
        world: the spaces' :class:`~hintik.sim.world.World` (planar walls, pipes, meshes).
        clearance: ``(B,)`` [m] of the current configuration.
        ended: ``(B,)`` long, the record index each episode ended at (-1 while running).
        sensor: the simulated exploring sensor (its noise counters are per episode).
    """

    rows: torch.Tensor
    world: World
    clearance: torch.Tensor
    ended: torch.Tensor
    sensor: ExploringSensor

    def scan(self, pose: tuple[torch.Tensor, torch.Tensor], index: torch.Tensor | None = None
             ) -> Scan:
        """A scan from the sensor pose ``(origin (B, 3), rotation (B, 3, 3))`` of the
        episodes ``index`` (default: all; ``pose`` then holds those rows only)."""
        origin, rotation = pose
        if index is None:
            return self.sensor.scan(origin, rotation, self.world)
        return self.sensor.scan(origin, rotation, self.world.rows(index), rows=index)

    def survey(self, pose: tuple[torch.Tensor, torch.Tensor]) -> Scan | None:
        """The start's survey from the sensor pose of every episode (``sensor.survey``;
        None without one)."""
        if self.sensor.config.survey is None:
            return None
        return self.sensor.survey(*pose, self.world)


@dataclass(frozen=True)
class Simulator:
    """What the simulator side shares over a rollout: the arm's forward kinematics for
    the check between steps and its links' sweep radius ``(n,)`` [m]."""

    arm: Arm
    radius: torch.Tensor


@dataclass
class Motion:
    """A control step's motions awaiting the certified check, and the robot's bookkeeping
    after the step (what an episode found to have touched a wall is set back to).

    Attributes:
        index: the step's record index.
        theta: ``(B, n)`` [rad] the configuration before the step; cmd: the command.
        mark: the robot side's bookkeeping after the step (:meth:`OnlineIK.bookmark`).
    """

    index: int
    theta: torch.Tensor
    cmd: Command
    mark: Bookmark


def evaluate_stage(sim: Simulator, world: WorldState, motions: list[Motion]
                   ) -> tuple[list[torch.Tensor], torch.Tensor]:
    """Certify the accepted motions of K steps against the space, as one batched check.

    The clearance of every step's configuration comes from one call over the K x B rows,
    and the check between steps (:func:`~hintik.sim.metrics.swept_clearance`) from another;
    step k's motion starts where the last accepted one before it ended. The robot side
    never sees the walls, so checking K steps at once changes nothing but the cost.

    Returns:
        The K clearances ``(B,)`` to record (0 where a link touched the solid during the
        step's motion), and ``(K, B)`` bool, the motions that touched it.
    """
    K, B = len(motions), world.rows.numel()
    ok = torch.stack([m.cmd.accepted for m in motions])  # (K, B)
    pts = torch.cat([m.cmd.points for m in motions])
    rep = world.world.repeat(K)
    c_b = rep.clearance(pts).reshape(K, B)
    cur, before = world.clearance, []
    for k in range(K):  # the clearance where each step's motion starts
        before.append(cur)
        cur = torch.where(ok[k], c_b[k], cur)
    c_a = torch.stack(before)
    swept = swept_clearance(sim.arm.fk, torch.cat([m.theta for m in motions]),
                            torch.cat([m.cmd.theta for m in motions]), c_a.reshape(-1),
                            c_b.reshape(-1), sim.radius, rep)
    hit = ok & (swept.lower.reshape(K, B) <= 0)  # certified: a link touched a wall
    clr = torch.where(ok, swept.sampled.reshape(K, B), c_a).masked_fill(hit, 0.0)
    world.clearance = cur
    return list(clr.unbind(0)), hit


def _settle(sim: Simulator, ik: OnlineIK, world: WorldState, rec: Recorder,
            motions: list[Motion]) -> None:
    """Evaluate the pending steps; an episode that touched a wall ends ``collided`` at its
    first contact, its bookkeeping set back to that step (its later steps, run before
    the check, are not part of it)."""
    if not motions:
        return
    clr, hit = evaluate_stage(sim, world, motions)
    for m, c in zip(motions, clr, strict=True):
        rec.amend(m.index, clearance=c)
    touched = hit.any(0)
    if bool(touched.any()):
        k = hit.int().argmax(0)  # each episode's first contact (0 where none)
        # the robot side sets its own state back to that step
        ik.end(touched, COLLIDED, back_to=Bookmark.pick([m.mark for m in motions], k))
        index = torch.tensor([m.index for m in motions], device=k.device)
        world.ended = torch.where(touched, index[k], world.ended)
    motions.clear()


def _step(ik: OnlineIK, world: WorldState, rec: Recorder, motions: list[Motion]) -> None:
    """One control step of every running episode: scans, the robot's cycle, the record;
    its motions join those awaiting the evaluation."""
    robot = ik.state
    wanted = ik.scan_wanted()
    if bool(wanted.any()):
        index = torch.nonzero(wanted).squeeze(1)
        scan = world.scan(ik.sensor_pose(rows=index), index)
    else:
        scan = None
    theta = robot.theta
    cmd = ik.step(scan)
    rec.robot_step_s.append(ik.last_step_s)
    rec.record(world.rows, theta=robot.theta, joints=robot.kin.points, target=cmd.target,
               hint=cmd.hint, iters=cmd.iters, tracking=cmd.tracking,
               clearance=world.clearance, psi=robot.psi_ratio)  # amended by _settle
    motions.append(Motion(index=rec.steps - 1, theta=theta, cmd=cmd, mark=ik.bookmark()))


def _cut_finished(ik: OnlineIK, world: WorldState, outcomes: Outcomes) -> None:
    """Store the finished episodes' outcomes and cut their rows out of both sides."""
    robot = ik.state
    active = robot.active
    keep = torch.nonzero(active).squeeze(1)
    done = torch.nonzero(~active).squeeze(1)
    outcomes.store(world.rows[done], status=robot.status[done], reason=robot.reason[done],
                   length=robot.length[done], path=robot.path.rows(done),
                   psi_e=robot.psi_e[done], ended=world.ended[done])
    ik.keep(keep)
    world.keep(keep)


def _run(sim: Simulator, ik: OnlineIK, world: WorldState,
         on_step: Callable[[int], None] | None) -> tuple[Recorder, Outcomes]:
    """The rollout's steps until every episode has ended or ``max_steps``; the motions are
    certified every ``eval_block`` steps (and before rows are cut or the rollout ends)."""
    cfg = ik.config
    robot = ik.state
    B = robot.theta.shape[0]
    outcomes = Outcomes(B, cfg.planner.max_segments,
                        torch.empty(0, dtype=robot.theta.dtype).numpy().dtype)
    rec = Recorder()
    rec.record(world.rows, theta=robot.theta, joints=robot.kin.points,
               target=robot.path.target, hint=robot.no_hint,
               iters=torch.zeros_like(robot.length),
               tracking=torch.zeros_like(robot.entering), clearance=world.clearance,
               psi=robot.psi_ratio)
    motions: list[Motion] = []
    block = cfg.eval_block or (16 if B < 256 else 1)
    for t in range(cfg.max_steps):
        active = ik.state.active
        n_run = int(active.sum())
        if n_run == 0:
            break
        if 4 * (active.numel() - n_run) >= active.numel():  # a quarter have finished:
            _settle(sim, ik, world, rec, motions)  # their motions certified, then cut out
            _cut_finished(ik, world, outcomes)
            if not bool(ik.state.active.any()):
                break
        _step(ik, world, rec, motions)
        # the record index at which each episode ended (its later rows repeat this one)
        world.ended = torch.where((world.ended < 0) & ~ik.state.active, t + 1, world.ended)
        if len(motions) >= block:
            _settle(sim, ik, world, rec, motions)
        if on_step is not None:
            on_step(t)
    _settle(sim, ik, world, rec, motions)
    ik.end(ik.state.active, MAX_STEPS)
    robot = ik.state
    outcomes.store(world.rows, status=robot.status, reason=robot.reason, length=robot.length,
                   path=robot.path, psi_e=robot.psi_e,
                   ended=torch.where(world.ended < 0, rec.steps - 1, world.ended))
    return rec, outcomes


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
    space: AnySpace | Sequence[AnySpace],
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
    progress: bool = False,
    limits: Sequence[Limit] | None = None,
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
        progress: show the control steps on stderr, out of ``max_steps``: a bar on a
            terminal, a log line every 10 s otherwise (the rollout ends early when every
            episode has ended).
        limits: limits of the user's own (:class:`~hintik.robot.guard.Limit` instances),
            added to hintik's guard (:class:`~hintik.robot.online.OnlineIK`): an episode
            whose step breaks one ends ``blocked`` with its ``reason``.

    Returns:
        A :class:`Rollout`.
    """
    meter = Meter((config or RunConfig()).max_steps, "hintik simulate", "steps", True,
                  short_note="every episode ended") if progress else None
    hook = step_hook(meter, on_step) if meter is not None else on_step
    try:
        with torch.inference_mode(inference):
            return _simulate(arm, space, theta0, config, batch=batch, controller=controller,
                             hint=hint, device=device, dtype=dtype, check_start=check_start,
                             seeds=seeds, on_step=hook, limits=limits)
    finally:
        if meter is not None:
            meter.close()




def _simulate(
    arm: Arm,
    space: AnySpace | Sequence[AnySpace],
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
    limits: Sequence[Limit] | None = None,
) -> Rollout:
    t_start = time.perf_counter()
    cfg = config or RunConfig()
    dev = torch.device(device)
    if batch is None:
        batch = len(space) if isinstance(space, list) else None
    th = _as_theta0(arm, theta0, batch, dtype, dev)
    B = th.shape[0]
    spaces = _spaces(space, B)
    wb = world_of(spaces, dtype, dev, planar_arm=arm.is_planar)
    diameter = torch.tensor([s.diameter for s in spaces], dtype=dtype, device=dev)
    ik = OnlineIK(arm, cfg, controller=controller, hint=hint, limits=limits)
    seed = _seeds(seeds, B, cfg.seed)
    kin = arm.kinematics(th)
    sim = Simulator(arm=arm, radius=torch.tensor(arm.sweep_radius, dtype=dtype, device=dev))
    c0 = wb.clearance(kin.points)
    if check_start and bool((c0 <= 0).any()):
        b = int(torch.nonzero(c0 <= 0)[0])
        raise PoseError(
            f"the start pose of episode {b} already touches a wall of {spaces[b].name!r}"
        )
    world = WorldState(rows=torch.arange(B, device=dev), world=wb, clearance=c0,
                       ended=torch.full((B,), -1, device=dev),
                       sensor=ExploringSensor(ik.config.sensor, seed=seed))
    pose = ik.sensor_pose(kinematics=kin)
    ik.reset(th, diameter, world.scan(pose), seed=seed, walls=wb, kinematics=kin,
             survey=(world.survey(pose) if ik.config.scan_memory or ik.config.locate_mouth
                     else None))
    world.ended = torch.where(ik.state.status != RUNNING, 0, -1)
    rec, outcomes = _run(sim, ik, world, on_step)
    arrays = rec.stack(outcomes.batch, outcomes.ended)
    return Rollout(
        arm=arm, spaces=spaces, config=ik.config,
        theta=arrays["theta"], joints=arrays["joints"], target=arrays["target"],
        hint=arrays["hint"], iters=arrays["iters"], tracking=arrays["tracking"],
        clearance=arrays["clearance"], psi_ratio=arrays["psi"],
        status=[STATUS[int(s)] for s in outcomes.status],
        reason=[REASONS[int(r)] for r in outcomes.reason],
        length=outcomes.length, path_vertices=outcomes.vertices, path_count=outcomes.count,
        psi_e=outcomes.psi_e, travelled=outcomes.travelled, ended=outcomes.ended,
        hint_used=ik.hints is not None, wall_s=time.perf_counter() - t_start,
        robot_step_s=np.asarray(rec.robot_step_s),
    )


def _spaces(space: Any, batch: int) -> tuple[Any, ...]:
    """One space per episode (a shared one repeated)."""
    spaces = tuple(space) if isinstance(space, (list, tuple)) else (space,) * batch
    if len(spaces) != batch:
        raise SpaceError(f"got {len(spaces)} spaces for a batch of {batch}")
    return spaces


def _seeds(seeds: Any, batch: int, default: int) -> Any:
    """Per-episode seeds as a list of ints, or the run's one seed (an int)."""
    if seeds is None:
        return default
    out = [int(x) for x in np.asarray(seeds).reshape(-1)]
    if len(out) != batch:
        raise ConfigError(f"got {len(out)} seeds for a batch of {batch}")
    return out
