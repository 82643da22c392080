"""Grouping episodes into batches (:class:`BatchSpec`, :func:`plan`): a batch's space
per episode, and the :class:`hintik.sim.loop.RunConfig` its episodes share."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hintik.errors import ConfigError, HintikError
from hintik.robot.config import Safety
from hintik.robot.controllers import CONTROLLERS, make_controller
from hintik.robot.hints import make_hint
from hintik.robot.planner import PlannerConfig
from hintik.sim.loop import RunConfig
from hintik.sim.sensor import SensorConfig
from hintik.sim.spaces.tube import tube, turtle_centerline
from hintik.sweeps.cache import _Cache
from hintik.sweeps.expansion import EpisodeSpec, expand
from hintik.sweeps.spec import SweepSpec

__all__ = ["BatchSpec", "plan"]


@dataclass(frozen=True)
class BatchSpec:
    """One batched rollout: episodes of one group, with everything a worker needs.

    Attributes:
        group_id: the group's hash.
        robot: the robot's label (its ``robot`` parameter).
        robot_source: bundled name or URDF bytes (a worker elsewhere needs no files).
        episodes: the batch's episodes.
        spaces: one :class:`hintik.sim.spaces.tube.Space` per episode.
    """

    group_id: str
    robot: str
    robot_source: str | bytes
    episodes: tuple[EpisodeSpec, ...]
    spaces: tuple[Any, ...]

    @property
    def size(self) -> int:
        return len(self.episodes)

    @property
    def max_steps(self) -> int:
        return int(self.episodes[0].params["run.max_steps"])


def _space(params: Mapping[str, Any], cache: _Cache, where: str) -> Any:
    if params["space"] is not None:
        try:
            return cache.space_file(params["space"])
        except HintikError as exc:
            raise ConfigError(f"{where}: space: {exc}") from None
    if params["tube.random_seed"] is not None:
        return cache.random_episode(params["robot"], params["tube.random_seed"])[0]
    moves = params["tube.moves"] or [
        [0.0, params["tube.straight"]],
        [params["tube.bend_deg"], params["tube.length"]],
    ]
    mouth = cache.mouth(params["robot"], params["theta0_deg"])
    d = params["tube.diameter"]
    label = "-".join(f"{t:g}x{ln:g}" for t, ln in moves)
    try:
        return tube(
            turtle_centerline(
                [float(mouth[0]), float(mouth[1])],
                params["tube.heading_deg"],
                [(float(t), float(ln)) for t, ln in moves],
            ),
            d,
            cap_end=params["tube.capped"],
            name=f"tube-d{d:g}-{label}" + ("-capped" if params["tube.capped"] else ""),
        )
    except HintikError as exc:
        raise ConfigError(f"{where}: tube: {exc}") from None


def plan(
    spec: SweepSpec,
    episodes: Sequence[EpisodeSpec] | None = None,
    *,
    cache: _Cache | None = None,
    batch_size: int | None = None,
) -> list[BatchSpec]:
    """Group episodes (``expand(spec)`` by default) and cut the groups into batches.

    Raises ConfigError for a group whose settings the library refuses (names, ranges).
    """
    cache = cache or _Cache(spec.base_dir)
    eps = expand(spec, cache=cache) if episodes is None else list(episodes)
    size = batch_size or spec.batch_size
    groups: dict[str, list[EpisodeSpec]] = {}
    for e in eps:
        groups.setdefault(e.group_id, []).append(e)
    out = []
    for gid, members in groups.items():
        # a batch's network iterates each control step until its slowest episode has
        # converged: batches of like eta and alpha waste the least (results do not depend
        # on the batch an episode is in)
        members = sorted(members, key=lambda e: (e.params["eta"] or 0.0,
                                                 e.params["alpha"] or 0.0, e.index))
        params = members[0].params
        cfg = _run_config(params, [e.params for e in members[:1]], spec.source)  # validates
        try:  # a controller the arm cannot take is refused here, before any batch runs
            arm = cache.arm(params["robot"])
            CONTROLLERS[cfg.controller].check_arm(arm)
        except ConfigError as exc:
            raise ConfigError(f"{spec.source}: {exc}") from None
        src = cache.robot_source(params["robot"])
        for i in range(0, len(members), size):
            chunk = tuple(members[i : i + size])
            spaces = tuple(
                _space(e.params, cache, f"{spec.source}: episode {e.episode_id}") for e in chunk
            )
            out.append(BatchSpec(gid, params["robot"], src, chunk, spaces))
    return out


def _run_config(shared: Mapping[str, Any], each: Sequence[Mapping[str, Any]], where: str) -> Any:
    """The RunConfig of a batch: shared settings, per-episode eta and alpha as lists."""
    s = shared
    opts = _network_options(s, each)
    try:
        cfg = RunConfig(
            controller=s["controller"],
            controller_options=opts,
            hint=s["hint"] or "path",
            sensor=_sensor_config(s),
            planner=_planner_config(s),
            max_steps=s["run.max_steps"],
            entrance=s["run.entrance"],
            entrance_tol=s["run.entrance_tol"],
            entrance_steps=s["run.entrance_steps"],
            hysteresis=s["run.hysteresis"],
            safety=Safety(max_joint_step=math.radians(s["run.max_joint_step_deg"]),
                          tracking_tol=s["run.tracking_tol"], cone_margin=s["run.cone_margin"],
                          guard=s["run.guard"]),
        )
        make_controller(cfg.controller, **cfg.controller_options)
        if s["hint"] is not None:
            make_hint(cfg.hint)
    except HintikError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return cfg


def _network_options(s: Mapping[str, Any], each: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The network controller's options (none for the other controllers)."""
    if s["hidden"] is None:  # not a network controller
        return {}
    opts: dict[str, Any] = {
        "hidden": tuple(s["hidden"]),
        "eta": [float(e["eta"]) for e in each],
        "alpha": [float(e["alpha"]) for e in each],
        "tol": s["network.tol"],
        "null_tol": s["network.null_tol"],
        "max_iters": s["network.max_iters"],
        "damping": s["network.damping"],
        "mu": s["network.mu"],
        "init_scale": s["network.init_scale"],
    }
    if s["network.gain"] is not None:
        opts["gain"] = s["network.gain"]
    return opts


def _sensor_config(s: Mapping[str, Any]) -> SensorConfig:
    return SensorConfig(
        max_range=s["sensor.max_range"],
        sweep=math.radians(s["sensor.sweep_deg"]),
        step=math.radians(s["sensor.step_deg"]),
        noise_std=s["sensor.noise_std"],
        min_opening=s["sensor.min_opening"],
    )


def _planner_config(s: Mapping[str, Any]) -> PlannerConfig:
    return PlannerConfig(
        kind=s["planner.kind"],
        segment_length=s["planner.segment_length"],
        step_length=s["planner.step_length"],
        standoff=s["planner.standoff"],
        lookahead=s["planner.lookahead"],
        max_segments=s["planner.max_segments"],
        depth=s["planner.depth"],
    )
