"""One episode's result: arrays, status, metrics, and the ``.npz`` file format.

An :class:`Episode` is made by :meth:`hintik.sim.rollout.Rollout.episode`, written by
:meth:`Episode.to_npz` and read back, every field as it was, by :meth:`Episode.load`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hintik.errors import ConfigError, OutputError, shown_path
from hintik.sim.metrics import EpisodeMetrics

__all__ = ["Episode"]

#: the arrays of the file, one per field of the same name
_ARRAYS = ("theta", "joints", "target", "hint", "iters", "clearance", "path")
#: the scalar fields the ``episode`` key holds (with the whole metrics)
_SCALARS = ("robot", "space", "controller", "hint_name", "psi_e", "ms_per_step")


def _text(data: Any, key: str, where: str) -> str:
    if key not in data.files:
        raise ConfigError(f"{where}: not a hintik result (no {key!r}; the file holds "
                          f"{', '.join(sorted(data.files)) or 'nothing'})")
    return str(data[key][()])


def _metrics(saved: dict[str, Any], psi: Any) -> EpisodeMetrics:
    """The metrics of the ``episode`` key (psi_ratio_max back to an array)."""
    return EpisodeMetrics(**{**saved, "psi_ratio_max": np.asarray(psi, dtype=float)})


def _from_summary(summary: dict[str, Any]) -> tuple[dict[str, Any], EpisodeMetrics]:
    """The labels and metrics of a file written before the ``episode`` key: from the
    summary (the largest joint step back from degrees, so to rounding only)."""
    labels = {"robot": summary["robot"], "space": summary["space"],
              "controller": summary["controller"], "hint_name": summary["hint"],
              "psi_e": float(np.radians(summary["psi_e_deg"])),
              "ms_per_step": float(summary["ms_per_step"])}
    m = EpisodeMetrics(
        collided=bool(summary["collided"]), min_clearance=float(summary["min_clearance_m"]),
        tracking_max=float(summary["tracking_max_m"]),
        tracking_rms=float(summary["tracking_rms_m"]), depth=float(summary["depth_m"]),
        max_joint_step=float(np.radians(summary["max_joint_step_deg"])),
        psi_ratio_max=np.asarray(summary["psi_ratio_max"], dtype=float),
        steps=int(summary["steps"]))
    return labels, m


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

    def _fields(self) -> dict[str, Any]:
        """The scalar fields and the whole metrics, JSON-able and exact (floats as their
        shortest repr, which reads back to the same double)."""
        m = asdict(self.metrics)
        m["psi_ratio_max"] = [float(x) for x in m["psi_ratio_max"]]
        m["collided"], m["steps"] = bool(m["collided"]), int(m["steps"])
        for k in ("min_clearance", "tracking_max", "tracking_rms", "depth", "max_joint_step"):
            m[k] = float(m[k])
        out: dict[str, Any] = {k: getattr(self, k) for k in _SCALARS}
        out["psi_e"], out["ms_per_step"] = float(self.psi_e), float(self.ms_per_step)
        return {**out, "metrics": m}

    @classmethod
    def load(cls, path: str | Path) -> Episode:
        """Read a result written by :meth:`to_npz` (``hintik run --out r.npz``).

        Every field comes back as it was written, arrays bit for bit. A file written
        before the ``episode`` key existed comes back with its labels and metrics read
        from the summary (``metrics``), the largest joint step to rounding.

        A sweep's results are a table of metrics per episode, not episodes: read them with
        :func:`hintik.sweeps.read_results`.

        Raises:
            ConfigError: the file is missing, unreadable, or not a result.
        """
        p = Path(path)
        where = shown_path(p)
        if p.suffix.lower() == ".parquet" or p.is_dir():
            raise ConfigError(f"{where}: a sweep's results hold metrics, not the episodes' "
                              "steps: read them with hintik.sweeps.read_results")
        try:
            data = np.load(p, allow_pickle=False)
        except FileNotFoundError:
            raise ConfigError(f"{where}: no such file") from None
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{where}: not a .npz result ({str(exc).splitlines()[0]})"
                              ) from None
        with data:
            if not hasattr(data, "files"):
                raise ConfigError(f"{where}: not a .npz result (one array, not an archive)")
            status, reason = _text(data, "status", where), _text(data, "reason", where)
            for k in (*_ARRAYS, "frame_names"):
                if k not in data.files:
                    _text(data, k, where)  # raises, naming the key
            arrays = {k: data[k] for k in _ARRAYS}
            names = [str(n) for n in data["frame_names"]]
            if "episode" in data.files:
                labels = json.loads(_text(data, "episode", where))
                m = labels.pop("metrics")
                met = _metrics(m, m["psi_ratio_max"])
            else:
                labels, met = _from_summary(json.loads(_text(data, "metrics", where)))
        return cls(**arrays, status=status, reason=reason, metrics=met, frame_names=names,
                   **labels)

    def to_npz(self, path: str | Path) -> Path:
        """Write the ``.npz`` result (see the README for its keys; ``episode`` holds the
        fields :meth:`load` needs to give the episode back exactly)."""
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
                episode=np.array(json.dumps(self._fields())),
            )
        except OSError as exc:
            raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
        return p
