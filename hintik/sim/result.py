"""One episode's result: arrays, status, metrics, and the ``.npz`` file format.

An :class:`Episode` is made by :meth:`hintik.sim.rollout.Rollout.episode`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hintik.errors import OutputError
from hintik.sim.metrics import EpisodeMetrics

__all__ = ["Episode"]


@dataclass
class Episode:
    """One episode, cut to its own length T.

    Attributes:
        theta: ``(T+1, n)`` [rad] joint angles at every step, the start included.
        joints: ``(T+1, F, 3)`` [m] origin of every frame from the root to the end link.
        target: ``(T+1, 3)`` [m] desired end-effector position p_d at each step.
        hint: ``(T+1, n)`` [rad] theta_h (NaN where none).
        iters: ``(T+1,)`` online iterations per step.
        clearance: ``(T+1,)`` [m] smallest clearance sampled in the motion into each step
            (0 where the certified check between steps found contact).
        path: ``(S+1, 3)`` [m] the planned path's vertices.
        status: how the episode ended (reached, blocked, collided, diverged, max_steps).
        reason: why it was blocked ('' otherwise).
        metrics: the evaluation.
        robot, space, controller, hint_name: labels.
        psi_e: [rad] eq. (4) at the start.
    """

    theta: np.ndarray
    joints: np.ndarray
    target: np.ndarray
    hint: np.ndarray
    iters: np.ndarray
    clearance: np.ndarray
    path: np.ndarray
    status: str
    reason: str
    metrics: EpisodeMetrics
    robot: str
    space: str
    controller: str
    hint_name: str
    psi_e: float
    frame_names: list[str]
    ms_per_step: float = float("nan")

    def summary(self) -> dict[str, Any]:
        """The run's metrics as a JSON-able dict (lengths in m, angles in deg)."""
        m = asdict(self.metrics)
        out: dict[str, Any] = {
            "robot": self.robot,
            "space": self.space,
            "controller": self.controller,
            "hint": self.hint_name,
            "status": self.status,
            "reason": self.reason,
            "collided": m["collided"],
            "min_clearance_m": m["min_clearance"],
            "tracking_max_m": m["tracking_max"],
            "tracking_rms_m": m["tracking_rms"],
            "depth_m": m["depth"],
            "max_joint_step_deg": float(np.degrees(m["max_joint_step"])),
            "psi_ratio_max": [float(x) for x in m["psi_ratio_max"]],
            "steps": m["steps"],
            "nn_iters_median": float(np.median(self.iters[2:])) if len(self.iters) > 2 else 0.0,
            "psi_e_deg": float(np.degrees(self.psi_e)),
            "ms_per_step": self.ms_per_step,
        }
        return json.loads(json.dumps(out, default=float))

    def to_npz(self, path: str | Path) -> Path:
        """Write the ``.npz`` result (see the README for its keys)."""
        p = Path(path)
        try:
            np.savez_compressed(
                p,
                theta=self.theta,
                joints=self.joints,
                target=self.target,
                hint=self.hint,
                iters=self.iters,
                clearance=self.clearance,
                path=self.path,
                status=np.array(self.status),
                reason=np.array(self.reason),
                frame_names=np.array(self.frame_names),
                metrics=np.array(json.dumps(self.summary())),
            )
        except OSError as exc:
            raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
        return p
