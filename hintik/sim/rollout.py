"""What a batched rollout records: the per-step recorder, the per-episode outcomes, and
the :class:`Rollout` they become (the simulator's side of Fig. 3)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig
from hintik.robot.planner import Path
from hintik.sim.metrics import episode_metrics
from hintik.sim.result import Episode
from hintik.sim.spaces.protocol import SpaceLike

__all__ = ["Rollout", "Recorder", "Outcomes"]

RECORDED = ("theta", "joints", "target", "hint", "iters", "tracking", "clearance", "psi")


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
        robot_step_s: ``(T,)`` [s] the wall time of the robot side's cycle
            (:meth:`hintik.robot.online.OnlineIK.step`, the scan excluded) at each step, for the
            whole batch; ``wall_s``: [s] the whole rollout.
    """

    arm: Arm
    spaces: tuple[SpaceLike, ...]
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
    robot_step_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def batch(self) -> int:
        return self.theta.shape[0]

    def episode(self, b: int = 0) -> Episode:
        """Episode ``b`` alone, cut to its own length, with its metrics."""
        T = int(self.length[b])
        sl = slice(0, T + 1)
        joints = self.joints[b, sl]
        ee = joints[:, -1]
        space = self.spaces[b]
        if space.guide_line() is not None:
            depth = float(np.max(space.depth_along(ee)) - space.depth_along(ee[:1])[0])
        else:
            depth = float(self.travelled[b])
        met = episode_metrics(
            theta=self.theta[b, sl],
            ee=ee,
            target=self.target[b, sl],
            clearance_min=float(self.clearance[b, sl].min()),
            tracking_mask=self.tracking[b, sl],
            depth=depth,
            psi_ratio=self.psi_ratio[b, sl],
            touched=self.status[b] == "collided",
        )
        steps_total = max(1, self.theta.shape[1] - 1)
        return Episode(
            theta=self.theta[b, sl],
            joints=joints,
            target=self.target[b, sl],
            hint=self.hint[b, sl],
            iters=self.iters[b, sl],
            clearance=self.clearance[b, sl],
            path=self.path_vertices[b, : int(self.path_count[b]) + 1],
            status=self.status[b],
            reason=self.reason[b],
            metrics=met,
            robot=self.arm.name,
            space=space.name,
            controller=self.config.controller,
            hint_name=self._hint_label(),
            psi_e=float(self.psi_e[b]),
            frame_names=list(self.arm.frame_names),
            ms_per_step=1e3 * self.wall_s / steps_total,
        )

    def _hint_label(self) -> str:
        """The hint generator that ran, by its name: ``none`` where none did; for a spatial
        arm, ``path`` runs as its 3-D form and is named so (``path3d``)."""
        if not self.hint_used:
            return "none"
        if self.config.hint == "path" and not self.arm.is_planar:
            return "path3d"
        return self.config.hint

    def episodes(self) -> list[Episode]:
        return [self.episode(b) for b in range(self.batch)]


class Outcomes:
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

    def store(self, rows: torch.Tensor, *, status: torch.Tensor, reason: torch.Tensor,
              length: torch.Tensor, path: Path, psi_e: torch.Tensor,
              ended: torch.Tensor) -> None:
        """The results of the episodes ``rows`` (global indices, ``(B',)``)."""
        if rows.numel() == 0:
            return
        r = rows.cpu().numpy()
        self.status[r] = status.cpu().numpy()
        self.reason[r] = reason.cpu().numpy()
        self.length[r] = length.cpu().numpy()
        self.vertices[r] = path_points(path)
        self.count[r] = path.count.cpu().numpy()
        self.psi_e[r] = psi_e.cpu().numpy()
        self.travelled[r] = path.travelled.cpu().numpy()
        self.ended[r] = ended.cpu().numpy()


def path_points(path: Path) -> np.ndarray:
    """``(B, S+1, 3)`` the path's vertices, its last segment's end included."""
    ar = torch.arange(path.batch)
    S = path.lengths.shape[1]
    v = path.vertices.clone()
    k = path.count.clamp(max=S)
    last = (k - 1).clamp_min(0)
    end = path.vertices[ar, last] + path.lengths[ar, last, None] * path.dirs[ar, last]
    v[ar, k] = end
    return v.cpu().numpy()


class Recorder:
    """The per-step record of a rollout whose rows are cut as episodes finish.

    Each :meth:`record` keeps the step's tensors and the global episode index of each of
    their rows; :meth:`stack` reassembles ``(B, T+1, ...)`` arrays in global order.
    """

    def __init__(self) -> None:
        self._rows: list[torch.Tensor] = []
        self._values: dict[str, list[torch.Tensor]] = {k: [] for k in RECORDED}
        self.robot_step_s: list[float] = []  # [s] the robot side's cycle, step by step

    @property
    def steps(self) -> int:
        """Steps recorded (the start included)."""
        return len(self._rows)

    def record(self, rows: torch.Tensor, **values: torch.Tensor) -> None:
        """One step: ``rows`` ``(B',)`` the global episodes of the values' rows."""
        self._rows.append(rows)
        for k in RECORDED:
            self._values[k].append(values[k])

    def amend(self, index: int, **values: torch.Tensor) -> None:
        """Replace recorded values of step ``index`` (the same rows)."""
        for k, v in values.items():
            self._values[k][index] = v

    def stack(self, batch: int, ended: np.ndarray) -> dict[str, np.ndarray]:
        """Every recorded key as ``(batch, T+1, ...)``; after the step an episode ended at
        (``ended``, ``(batch,)``), its slots repeat that step's row, whether or not its row
        was cut out."""
        T1 = len(self._rows)
        # steps run after every episode ended (a collision found by a deferred check)
        # are not part of any episode
        T1 = min(T1, int(ended.max()) + 1) if len(ended) else T1
        where_b = torch.cat(self._rows[:T1]).cpu().numpy()
        where_t = np.repeat(np.arange(T1), [len(r) for r in self._rows[:T1]])
        src = np.minimum(np.arange(T1)[None, :], ended[:, None])
        ar = np.arange(batch)[:, None]
        out: dict[str, np.ndarray] = {}
        for key, parts in self._values.items():
            vals = torch.cat(parts[:T1]).detach().cpu().numpy()
            full = np.empty((batch, T1) + vals.shape[1:], dtype=vals.dtype)
            full[where_b, where_t] = vals
            out[key] = full[ar, src]
        return out
