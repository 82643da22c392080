"""Expansion of a sweep into episodes: the grid's product and the random draws, each
normalised (defaults in, what does not apply blanked, the start pose checked) and
named by a hash of its parameters."""

from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hintik.errors import ConfigError, HintikError, UnknownNameError
from hintik.robot.controllers import CONTROLLERS
from hintik.robot.controllers.hint_nn import HintNN
from hintik.robot.hints import HINTS, make_hint
from hintik.robot.network import NetworkConfig
from hintik.sim.scenarios import START_POSES
from hintik.sweeps.cache import _Cache
from hintik.sweeps.params import _NETWORK_KEYS, _TUBE_KEYS, PARAMS, PER_EPISODE
from hintik.sweeps.spec import SweepSpec

__all__ = ["EpisodeSpec", "expand"]


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode of a sweep.

    Attributes:
        episode_id: stable hash of ``params`` (16 hex digits).
        index: its position in the sweep's expansion order.
        params: every parameter, normalised (defaults in, settings that do not apply None).
        group_id: hash of the parameters its batch shares.
    """

    episode_id: str
    index: int
    params: Mapping[str, Any]
    group_id: str


def _hash(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _controller_info(name: str, where: str) -> tuple[bool, bool, str | None, bool]:
    """(uses_hint, is_network, network variant, takes gain) of a registered controller."""
    if name not in CONTROLLERS:
        raise ConfigError(f"{where}: {UnknownNameError('controller', name, list(CONTROLLERS))}")
    cls = CONTROLLERS[name]
    net = issubclass(cls, HintNN)
    gain = net and "gain" in inspect.signature(cls).parameters
    return bool(cls.uses_hint), net, getattr(cls, "variant", None) if net else None, gain


def _normalise(raw: Mapping[str, Any], cache: _Cache, where: str) -> dict[str, Any]:
    """Fill defaults, resolve variant defaults, blank what does not apply, check the pose."""
    p = {k: raw.get(k, PARAMS[k].default) for k in PARAMS}
    uses_hint, net, variant, gain = _controller_info(p["controller"], where)
    _hint_settings(p, uses_hint, where)
    if net:
        _network_settings(p, variant, gain)
    else:
        for k in _NETWORK_KEYS:
            p[k] = None
    _tube_settings(p)
    _start_pose(p, cache.arm(p["robot"]), where, cache)
    return p


def _hint_settings(p: dict[str, Any], uses_hint: bool, where: str) -> None:
    """Check the hint generator of a hint controller; blank it for the others."""
    if uses_hint:
        make_hint("path")  # registers the fuzzy generators
        if p["hint"] not in HINTS:
            raise ConfigError(
                f"{where}: unknown hint generator {p['hint']!r}; choose one of: "
                f"{', '.join(sorted(HINTS))}"
            )
    else:
        p["hint"] = None


def _network_settings(p: dict[str, Any], variant: str | None, gain: bool) -> None:
    """Fill the network variant's defaults; blank the gain where it takes none."""
    cfg = NetworkConfig(variant=variant)  # type: ignore[arg-type]
    for k in ("eta", "alpha"):
        if p[k] is None:
            p[k] = float(cfg.resolved(k))  # type: ignore[arg-type]
    if p["network.max_iters"] is None:
        p["network.max_iters"] = int(cfg.resolved("max_iters"))  # type: ignore[call-overload]
    if gain and p["network.gain"] is None:
        sig = inspect.signature(_controller_class(p["controller"]))
        p["network.gain"] = float(sig.parameters["gain"].default)
    if not gain:
        p["network.gain"] = None


def _tube_settings(p: dict[str, Any]) -> None:
    """Blank the tube builder's settings that a space file, a random tube or turtle moves
    replace."""
    if p["space"] is not None:
        for k in _TUBE_KEYS:
            p[k] = None
    elif p["tube.random_seed"] is not None:
        for k in _TUBE_KEYS:
            if k != "tube.random_seed":
                p[k] = None
    elif p["tube.moves"] is not None:
        for k in ("tube.straight", "tube.bend_deg", "tube.length"):
            p[k] = None


def _start_pose(p: dict[str, Any], arm: Any, where: str, cache: _Cache) -> None:
    """Fill the start pose (the space file's suggestion for the robot, else the robot's
    bundled one); check its length and joint limits."""
    suggested = {}
    if p["theta0_deg"] is None and p["space"] is not None:
        suggested = _space_file(p, cache, where).start_poses
    if p["theta0_deg"] is None and p["tube.random_seed"] is not None:
        try:
            th = cache.random_episode(p["robot"], p["tube.random_seed"])[1]
        except HintikError as exc:
            raise ConfigError(f"{where}: tube.random_seed: {exc}") from None
        suggested = {p["robot"]: [float(x) for x in th]}
    if p["theta0_deg"] is None and p["robot"] in suggested:
        p["theta0_deg"] = [float(x) for x in suggested[p["robot"]]]
    if p["theta0_deg"] is None:
        if p["robot"] not in START_POSES:
            raise ConfigError(
                f"{where}: theta0_deg is needed for robot {p['robot']!r} (bundled start "
                f"poses exist for {', '.join(START_POSES)})"
            )
        p["theta0_deg"] = [float(x) for x in START_POSES[p["robot"]]]
    th = p["theta0_deg"]
    if len(th) != arm.dof:
        raise ConfigError(
            f"{where}: theta0_deg has {len(th)} values, robot {p['robot']!r} has {arm.dof} "
            f"joints ({', '.join(arm.joint_names)})"
        )
    lo, hi = (np.degrees(t.numpy()) for t in arm.limits(torch.float64, torch.device("cpu")))
    for j, v in enumerate(th):
        if not lo[j] <= v <= hi[j]:
            raise ConfigError(
                f"{where}: theta0_deg: joint {arm.joint_names[j]!r} = {v} deg is outside "
                f"its limits [{lo[j]:.3f}, {hi[j]:.3f}] deg"
            )


def _controller_class(name: str) -> type:
    return CONTROLLERS[name]


def _draw(rng: np.random.Generator, dist: str, args: tuple[Any, ...]) -> Any:
    if dist == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if dist == "loguniform":
        return float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if dist == "randint":
        return int(rng.integers(args[0], args[1], endpoint=True))
    return args[int(rng.integers(len(args)))]


#: settings added after sweeps were first written: left out of an episode's id where
#: unset, so that the ids of earlier sweeps (and their resume) stay what they were
_LATER_KEYS = ("tube.random_seed",)


def _identity(params: dict[str, Any]) -> dict[str, Any]:
    """The parameters an episode's id hashes: all but the later settings left unset."""
    return {k: v for k, v in params.items() if not (k in _LATER_KEYS and v is None)}


def _space_file(params: dict[str, Any], cache: _Cache, where: str) -> Any:
    """The episode's space file (loaded once), or None for a built tube."""
    if params.get("space") is None:
        return None
    try:
        return cache.space_file(params["space"])
    except HintikError as exc:
        raise ConfigError(f"{where}: space: {exc}") from None


def _space_kind(params: dict[str, Any], cache: _Cache, where: str) -> str:
    """The kind of the episode's space (the space protocol's ``kind``): ``planar`` for a
    built tube, else the loaded space's (``planar``, ``pipe``, ``mesh``, or another kind's).
    Episodes are grouped by it because one batch (one ``World``) holds one kind."""
    space = _space_file(params, cache, where)
    return "planar" if space is None else str(space.kind)


def expand(spec: SweepSpec, *, cache: _Cache | None = None) -> list[EpisodeSpec]:
    """Every episode of the sweep, duplicates (same normalised parameters) once.

    Order: the grid's cartesian product in file order (the last key fastest), each
    point repeated for ``samples`` random draws.
    """
    cache = cache or _Cache(spec.base_dir)
    keys = list(spec.grid)
    rng = np.random.default_rng(spec.sample_seed)
    out: list[EpisodeSpec] = []
    seen: set[str] = set()
    groups: dict[str, str] = {}
    for point in itertools.product(*(spec.grid[k] for k in keys)):
        for s in range(max(spec.samples, 1)):
            raw = dict(spec.fixed)
            raw.update(zip(keys, point, strict=True))
            for k, (dist, args) in spec.random.items():
                raw[k] = _draw(rng, dist, args)
            where = spec.source + (f" (sample {s})" if spec.samples else "")
            desc = ", ".join(f"{k}={raw[k]!r}" for k in keys)
            params = _normalise(raw, cache, f"{where}: episode {desc}" if desc else where)
            eid = _hash(_identity(params))
            if eid in seen:
                continue
            seen.add(eid)
            gkey = {k: v for k, v in params.items() if k not in PER_EPISODE}
            kind = _space_kind(params, cache, where)
            if kind != "planar":  # one batch holds spaces of one kind (planar: as before)
                gkey["space kind"] = kind
            gk = json.dumps(gkey, sort_keys=True)
            if gk not in groups:
                groups[gk] = _hash(gkey)
            out.append(EpisodeSpec(eid, len(out), params, groups[gk]))
    return out
