"""The sweepable parameters of an episode: the :class:`Param` table, its defaults, and
the coercion of a sweep file's value to a parameter's normalised value."""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any

from hintik.errors import ConfigError
from hintik.robot.planner import PlannerConfig
from hintik.sim.loop import RunConfig
from hintik.sim.sensor import SensorConfig

__all__ = ["Param", "PARAMS", "PER_EPISODE"]


@dataclass(frozen=True)
class Param:
    """One sweepable parameter of an episode.

    Attributes:
        key: the dotted name used in the sweep file and as the results column.
        kind: ``float``, ``int``, ``bool``, ``str``, ``floats`` (a list of numbers),
            ``hidden`` (two positive ints) or ``moves`` (a list of ``[turn_deg, length_m]``).
        default: the value where the file gives none (``None``: see ``doc``).
        doc: what it is, with its unit.
        check: ``pos`` (> 0), ``nonneg`` (>= 0), ``unit`` ((0, 1]) or ``""``.
        allow_inf: a float that may be ``inf``.
        per_episode: may differ between the episodes of one batch.
    """

    key: str
    kind: str
    default: Any
    doc: str
    check: str = ""
    allow_inf: bool = False
    per_episode: bool = False


def _defaults() -> tuple[Param, ...]:
    run, sen, pl = RunConfig(), SensorConfig(), PlannerConfig()
    P = Param
    return (
        P("robot", "str", "planar3", "a bundled robot's name or a URDF file"),
        P("theta0_deg", "floats", None,
          "[deg] start pose; default: the robot's bundled start pose", per_episode=True),
        P("space", "str", None,
          "a bundled space's name or a space JSON file; default: a tube built from tube.*",
          per_episode=True),
        P("tube.diameter", "float", 1.0, "[m] d_r of the built tube", "pos", per_episode=True),
        P("tube.straight", "float", 0.6, "[m] first, straight leg from the mouth", "pos",
          per_episode=True),
        P("tube.bend_deg", "float", 45.0, "[deg] bend after the straight leg, + to the left",
          per_episode=True),
        P("tube.length", "float", 3.0, "[m] leg after the bend", "pos", per_episode=True),
        P("tube.heading_deg", "float", 0.0, "[deg] direction of the first leg (0: +x)",
          per_episode=True),
        P("tube.capped", "bool", False, "close the far end (a dead end)", per_episode=True),
        P("tube.random_seed", "int", None,
          "a random tube (hintik.random_episode) drawn for the robot from this seed,"
          " and its start pose unless theta0_deg is given; replaces the other tube.*",
          "nonneg", per_episode=True),
        P("tube.moves", "moves", None,
          "turtle moves [[turn_deg, length_m], ...] replacing straight/bend_deg/length",
          per_episode=True),
        P("seed", "int", 0, "seed of the network's initial weights and the sensor noise",
          "nonneg", per_episode=True),
        P("controller", "str", "hint-nn", "controller (hintik list)"),
        P("hint", "str", "path", "hint generator (hint controllers only)"),
        P("hidden", "hidden", [30, 30], "tanh units of the two hidden layers (network only)"),
        P("eta", "float", None, "learning rate, eq. (33); default: the variant's", "nonneg",
          per_episode=True),
        P("alpha", "float", None, "momentum, eq. (33); default: the variant's", "nonneg",
          per_episode=True),
        P("network.gain", "float", None, "k of hint-nn (fraction of the hint error per step)",
          "unit"),
        P("network.tol", "float", 1e-4, "[m] Cartesian stopping tolerance", "pos"),
        P("network.null_tol", "float", 1e-4, "[rad] null-space stopping tolerance", "pos"),
        P("network.max_iters", "int", None, "online iterations per step at most", "nonneg"),
        P("network.damping", "float", 0.05, "[m/rad] largest damping of J#", "nonneg"),
        P("network.mu", "float", 1.0, "regulariser of the normalised step", "pos"),
        P("network.init_scale", "float", 1.0, "initial weights U[-s, s]", "pos"),
        P("run.max_steps", "int", run.max_steps, "control steps at most", "pos"),
        P("run.entrance", "bool", run.entrance, "reconfigure toward the hint before going in"),
        P("run.entrance_tol", "float", run.entrance_tol, "[rad] the entrance's end", "pos"),
        P("run.entrance_steps", "int", run.entrance_steps, "entrance steps at most", "nonneg"),
        P("run.max_joint_step_deg", "float", round(math.degrees(run.max_joint_step), 9),
          "[deg] the guard's limit on one joint step", "pos"),
        P("run.tracking_tol", "float", run.tracking_tol, "[m] the guard's tracking limit", "pos"),
        P("run.cone_margin", "float", run.cone_margin, "fraction of d_r/2 (guard)", "pos"),
        P("run.hysteresis", "float", run.hysteresis, "[m] of the inside decision", "nonneg"),
        P("run.guard", "bool", run.guard, "apply the guard"),
        P("sensor.max_range", "float", sen.max_range, "[m] laser range", "pos"),
        P("sensor.sweep_deg", "float", round(math.degrees(sen.sweep), 9), "[deg] total sweep",
          "pos"),
        P("sensor.step_deg", "float", round(math.degrees(sen.step), 9), "[deg] angular step",
          "pos"),
        P("sensor.noise_std", "float", sen.noise_std, "[m] range noise", "nonneg"),
        P("sensor.min_opening", "float", sen.min_opening, "[m] shortest opening", "pos"),
        P("planner.kind", "str", pl.kind, "centered or bisector"),
        P("planner.segment_length", "float", pl.segment_length, "[m] t_s", "pos"),
        P("planner.step_length", "float", pl.step_length, "[m] advance per step", "pos"),
        P("planner.standoff", "float", pl.standoff, "[m] short of a measured range", "nonneg"),
        P("planner.lookahead", "float", pl.lookahead, "[m] centring band", "pos"),
        P("planner.max_segments", "int", pl.max_segments, "capacity of the path", "pos"),
        P("planner.depth", "float", pl.depth, "[m] path length to 'reached' (inf: none)",
          "pos", allow_inf=True),
    )


PARAMS: dict[str, Param] = {p.key: p for p in _defaults()}
PER_EPISODE = tuple(k for k, p in PARAMS.items() if p.per_episode)
_NETWORK_KEYS = ("hidden", "eta", "alpha") + tuple(k for k in PARAMS if k.startswith("network."))
_TUBE_KEYS = tuple(k for k in PARAMS if k.startswith("tube."))


def _type_name(v: Any) -> str:
    return "a table" if isinstance(v, dict) else f"{type(v).__name__} {v!r}"


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _coerce(p: Param, v: Any, where: str) -> Any:
    """A file value -> the parameter's normalised value; raises ConfigError naming it."""
    bad = f"{where}: {p.key}"
    k = p.kind
    if k == "float":
        if not _number(v):
            raise ConfigError(f"{bad}: expected a number ({p.doc}), got {_type_name(v)}")
        v = float(v)
        if math.isnan(v) or (math.isinf(v) and not p.allow_inf):
            raise ConfigError(f"{bad}: expected a finite number, got {v!r}")
    elif k == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{bad}: expected an integer ({p.doc}), got {_type_name(v)}")
    elif k == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{bad}: expected true or false, got {_type_name(v)}")
    elif k == "str":
        if not isinstance(v, str) or not v:
            raise ConfigError(f"{bad}: expected a non-empty string ({p.doc}), got {_type_name(v)}")
    elif k == "floats":
        if not isinstance(v, list) or not v or not all(_number(x) for x in v):
            raise ConfigError(f"{bad}: expected a list of numbers ({p.doc}), got {_type_name(v)}")
        v = [float(x) for x in v]
        if not all(math.isfinite(x) for x in v):
            raise ConfigError(f"{bad}: a value is not finite")
    elif k == "hidden":
        if (
            not isinstance(v, list)
            or len(v) != 2
            or not all(isinstance(x, int) and not isinstance(x, bool) and x >= 1 for x in v)
        ):
            raise ConfigError(
                f"{bad}: expected two positive integers [l1, l2], got {_type_name(v)}"
            )
        v = [int(x) for x in v]
    elif k == "moves":
        v = _coerce_moves(v, bad)
    else:  # pragma: no cover - the table above is closed
        raise AssertionError(k)
    if p.check and _number(v):
        _check_range(p.check, v, bad)
    return v


def _coerce_moves(v: Any, bad: str) -> list[list[float]]:
    ok = isinstance(v, list) and v and all(
        isinstance(m, list) and len(m) == 2 and all(_number(x) for x in m) for m in v
    )
    if not ok:
        raise ConfigError(
            f"{bad}: expected a list of [turn_deg, length_m] pairs, got {_type_name(v)}"
        )
    moves = [[float(a), float(b)] for a, b in v]
    if not all(math.isfinite(a) and math.isfinite(b) and b > 0 for a, b in moves):
        raise ConfigError(f"{bad}: every move needs a finite turn and a positive length")
    return moves


def _check_range(check: str, v: Any, bad: str) -> None:
    if check == "pos" and not v > 0:
        raise ConfigError(f"{bad}: must be > 0, got {v!r}")
    if check == "nonneg" and not v >= 0:
        raise ConfigError(f"{bad}: must be >= 0, got {v!r}")
    if check == "unit" and not 0 < v <= 1:
        raise ConfigError(f"{bad}: must be in (0, 1], got {v!r}")


def _param(key: str, where: str) -> Param:
    if key not in PARAMS:
        near = difflib.get_close_matches(key, list(PARAMS), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ConfigError(
            f"{where}: unknown parameter {key!r}{hint}; parameters: {', '.join(PARAMS)}"
        )
    return PARAMS[key]
