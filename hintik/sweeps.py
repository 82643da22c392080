"""Parameter sweeps: a TOML grid -> grouped batched rollouts -> ``results.parquet``.

A sweep file (``docs/sweeps.md`` is the reference) names parameters of an episode
(the robot, its start pose, the space or the tube builder's parameters, the
controller, hint, network, run, sensor and planner settings, the seed) in four
tables::

    [sweep]   how to run it: name, batch_size, threads, samples, sample_seed
    [fixed]   values every episode shares
    [grid]    a list of values per parameter: every combination is an episode
    [random]  a distribution per parameter, drawn ``samples`` times per grid point

Every episode gets an ``episode_id``: a hash of its full, normalised parameter
set (defaults filled in, settings that do not apply blanked), so the same file
gives the same ids and a resumed sweep knows what is done. Episodes that share
everything but their space, start pose, seed, eta and alpha form a *group* and run
as one batched :func:`hintik.loop.simulate` call (split into batches of at most
``batch_size``); a finished episode stays in its batch, masked, while the rest go
on. Each finished batch is written at once as ``DIR/chunks/part-XXXX.parquet``
(temp file, fsync, ``os.replace``), and ``DIR/results.parquet`` is consolidated
from the chunks at the end, atomically too: a sweep killed at any moment and rerun
with ``resume=True`` runs only the episodes that no chunk holds.

The pieces are importable for tests: :func:`load_sweep` (file -> :class:`SweepSpec`),
:func:`expand` (-> :class:`EpisodeSpec` list), :func:`plan` (-> :class:`BatchSpec`
list), :func:`run_batch` (one batched rollout -> rows), :func:`report`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import difflib
import hashlib
import inspect
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hintik.errors import ConfigError, HintikError, OutputError

__all__ = [
    "PARAMS",
    "Param",
    "SweepSpec",
    "EpisodeSpec",
    "BatchSpec",
    "BatchResult",
    "SweepResult",
    "ReportResult",
    "load_sweep",
    "parse_sweep",
    "expand",
    "plan",
    "run_batch",
    "sweep",
    "read_results",
    "report",
]

RESULTS = "results.parquet"
CHUNKS = "chunks"
MANIFEST = "sweep.json"
REPORT_DIR = "report"
#: status of an episode whose start pose already touches its space (not simulated)
INVALID_START = "invalid_start"


# ================================================================ parameters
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
    from hintik.loop import RunConfig
    from hintik.planner import PlannerConfig
    from hintik.sensor import SensorConfig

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
_SWEEP_KEYS = {
    "name": str,
    "batch_size": int,
    "threads": int,
    "samples": int,
    "sample_seed": int,
}
_SECTIONS = ("sweep", "fixed", "grid", "random")
_DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")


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
        ok = isinstance(v, list) and v and all(
            isinstance(m, list) and len(m) == 2 and all(_number(x) for x in m) for m in v
        )
        if not ok:
            raise ConfigError(
                f"{bad}: expected a list of [turn_deg, length_m] pairs, got {_type_name(v)}"
            )
        v = [[float(a), float(b)] for a, b in v]
        if not all(math.isfinite(a) and math.isfinite(b) and b > 0 for a, b in v):
            raise ConfigError(f"{bad}: every move needs a finite turn and a positive length")
    else:  # pragma: no cover - the table above is closed
        raise AssertionError(k)
    if p.check and _number(v):
        if p.check == "pos" and not v > 0:
            raise ConfigError(f"{bad}: must be > 0, got {v!r}")
        if p.check == "nonneg" and not v >= 0:
            raise ConfigError(f"{bad}: must be >= 0, got {v!r}")
        if p.check == "unit" and not 0 < v <= 1:
            raise ConfigError(f"{bad}: must be in (0, 1], got {v!r}")
    return v


def _param(key: str, where: str) -> Param:
    if key not in PARAMS:
        near = difflib.get_close_matches(key, list(PARAMS), n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ConfigError(
            f"{where}: unknown parameter {key!r}{hint}; parameters: {', '.join(PARAMS)}"
        )
    return PARAMS[key]


# ================================================================ the sweep file
@dataclass(frozen=True)
class SweepSpec:
    """A parsed, validated sweep description.

    Attributes:
        name: a label.
        source: the file it came from (for messages), or ``"<sweep>"``.
        base_dir: folder that relative robot and space paths are read from.
        batch_size: episodes per batched rollout at most.
        threads: torch intra-op threads while running (1 is fastest for these small
            per-episode tensors: measured 5x faster than 2 at B = 1024).
        samples: random draws per grid point (0: no [random] table).
        sample_seed: seed of the draws.
        fixed: parameter -> value.
        grid: parameter -> tuple of values, in file order.
        random: parameter -> ``(distribution, args)``.
    """

    name: str = "sweep"
    source: str = "<sweep>"
    base_dir: Path = field(default_factory=Path.cwd)
    batch_size: int = 1024
    threads: int = 1
    samples: int = 0
    sample_seed: int = 0
    fixed: Mapping[str, Any] = field(default_factory=dict)
    grid: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)
    random: Mapping[str, tuple[str, tuple[Any, ...]]] = field(default_factory=dict)

    @property
    def swept(self) -> list[str]:
        """Parameters that vary: the grid's with more than one value, then the random ones."""
        return [k for k, v in self.grid.items() if len(v) > 1] + list(self.random)


def _flatten(table: Mapping[str, Any], prefix: str, leaf: Callable[[Any], bool]) -> dict:
    out: dict[str, Any] = {}
    for k, v in table.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not leaf(v):
            out.update(_flatten(v, key + ".", leaf))
        else:
            out[key] = v
    return out


def _is_distribution(v: Any) -> bool:
    return isinstance(v, dict) and len(v) == 1 and next(iter(v)) in _DISTRIBUTIONS


def parse_sweep(
    data: Mapping[str, Any], *, source: str = "<sweep>", base_dir: Path | None = None
) -> SweepSpec:
    """Validate a decoded sweep description (a TOML document as a dict).

    Raises:
        ConfigError: an unknown table or key, a wrong type, an empty grid; the message
            names the file and the key.
    """
    src = source
    if not isinstance(data, Mapping):
        raise ConfigError(f"{src}: a sweep description must be a table")
    for sec in data:
        if sec not in _SECTIONS:
            near = difflib.get_close_matches(sec, _SECTIONS, n=1)
            hint = f" (did you mean [{near[0]}]?)" if near else ""
            raise ConfigError(
                f"{src}: unknown table [{sec}]{hint}; tables: {', '.join(_SECTIONS)}"
            )
        if not isinstance(data[sec], Mapping):
            raise ConfigError(f"{src}: [{sec}] must be a table, got {_type_name(data[sec])}")
    run = dict(data.get("sweep", {}))
    settings: dict[str, Any] = {}
    for k, v in run.items():
        if k not in _SWEEP_KEYS:
            near = difflib.get_close_matches(k, list(_SWEEP_KEYS), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ConfigError(
                f"{src}: [sweep] unknown key {k!r}{hint}; keys: {', '.join(_SWEEP_KEYS)}"
            )
        typ = _SWEEP_KEYS[k]
        if isinstance(v, bool) or not isinstance(v, typ):
            raise ConfigError(
                f"{src}: [sweep] {k}: expected {'a string' if typ is str else 'an integer'}, "
                f"got {_type_name(v)}"
            )
        settings[k] = v
    for k, lo in (("batch_size", 1), ("threads", 1), ("samples", 0)):
        if k in settings and settings[k] < lo:
            raise ConfigError(f"{src}: [sweep] {k}: must be >= {lo}, got {settings[k]}")

    fixed: dict[str, Any] = {}
    for k, v in _flatten(data.get("fixed", {}), "", lambda _: False).items():
        fixed[k] = _coerce(_param(k, f"{src}: [fixed]"), v, f"{src}: [fixed]")

    grid: dict[str, tuple[Any, ...]] = {}
    for k, vals in _flatten(data.get("grid", {}), "", lambda _: False).items():
        where = f"{src}: [grid]"
        p = _param(k, where)
        if not isinstance(vals, list):
            raise ConfigError(
                f"{where} {k}: expected a list of values to sweep, got {_type_name(vals)}"
            )
        if not vals:
            raise ConfigError(f"{where} {k}: the list of values is empty (an empty grid)")
        if k in fixed:
            raise ConfigError(f"{src}: {k} is both in [fixed] and in [grid]")
        grid[k] = tuple(_coerce(p, v, f"{where} {k}[{i}]:") for i, v in enumerate(vals))

    rand: dict[str, tuple[str, tuple[Any, ...]]] = {}
    for k, spec in _flatten(data.get("random", {}), "", _is_distribution).items():
        where = f"{src}: [random]"
        p = _param(k, where)
        if k in fixed or k in grid:
            other = "fixed" if k in fixed else "grid"
            raise ConfigError(f"{src}: {k} is in [random] and in [{other}]")
        if not _is_distribution(spec):
            raise ConfigError(
                f"{where} {k}: expected one of {{uniform = [lo, hi]}}, {{loguniform = [lo, hi]}}, "
                f"{{randint = [lo, hi]}}, {{choice = [...]}}, got {_type_name(spec)}"
            )
        dist, args = next(iter(spec.items()))
        if not isinstance(args, list) or not args:
            raise ConfigError(f"{where} {k}.{dist}: expected a non-empty list")
        if dist == "choice":
            args = [_coerce(p, a, f"{where} {k}.choice[{i}]:") for i, a in enumerate(args)]
        else:
            need = "float" if dist != "randint" else "int"
            if p.kind != need:
                raise ConfigError(
                    f"{where} {k}: {dist} draws {'numbers' if need == 'float' else 'integers'}"
                    f" but {k} is {'an integer' if p.kind == 'int' else 'a ' + p.kind}; use "
                    f"{'randint' if p.kind == 'int' else 'choice'}"
                )
            if len(args) != 2 or not all(_number(a) for a in args) or not args[0] <= args[1]:
                raise ConfigError(f"{where} {k}.{dist}: expected [lo, hi] with lo <= hi")
            if dist == "loguniform" and not args[0] > 0:
                raise ConfigError(f"{where} {k}.loguniform: lo must be > 0")
            if dist == "randint" and not all(isinstance(a, int) for a in args):
                raise ConfigError(f"{where} {k}.randint: expected integers [lo, hi]")
            for a in args:
                _coerce(p, float(a) if need == "float" else a, f"{where} {k}.{dist}:")
        rand[k] = (dist, tuple(args))

    samples = settings.get("samples", 0)
    if rand and samples == 0:
        raise ConfigError(f"{src}: [random] is given but [sweep] samples is 0; set samples >= 1")
    if samples and not rand:
        raise ConfigError(f"{src}: [sweep] samples = {samples} but there is no [random] table")
    if not grid and not rand:
        raise ConfigError(
            f"{src}: the grid is empty: give at least one parameter a list of values in "
            "[grid], or distributions in [random]"
        )
    return SweepSpec(
        name=settings.get("name", Path(src).stem if src != "<sweep>" else "sweep"),
        source=src,
        base_dir=base_dir if base_dir is not None else Path.cwd(),
        batch_size=settings.get("batch_size", 1024),
        threads=settings.get("threads", 1),
        samples=samples,
        sample_seed=settings.get("sample_seed", 0),
        fixed=fixed,
        grid=grid,
        random=rand,
    )


def _toml_loads(text: str) -> dict[str, Any]:
    try:
        import tomllib  # type: ignore[import-not-found,unused-ignore]
    except ModuleNotFoundError:  # Python 3.10
        try:
            import tomli as tomllib  # type: ignore[no-redef,import-not-found,unused-ignore]
        except ModuleNotFoundError:
            raise ConfigError(
                "reading a sweep file on Python 3.10 needs tomli: pip install 'hintik[sweep]'"
            ) from None
    return tomllib.loads(text)


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file (TOML); relative paths in it are read from its folder."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such sweep file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read ({exc})") from None
    try:
        data = _toml_loads(text)
    except ConfigError:
        raise
    except Exception as exc:  # tomllib.TOMLDecodeError, tomli's
        raise ConfigError(f"{p}: not valid TOML ({exc})") from None
    return parse_sweep(data, source=str(p), base_dir=p.resolve().parent)


# ================================================================ episodes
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


class _Cache:
    """Arms, FK of start poses, loaded spaces: built once per process."""

    def __init__(self, base_dir: Path) -> None:
        self.base_dir = base_dir
        self.arms: dict[str, Any] = {}
        self.mouths: dict[tuple, np.ndarray] = {}
        self.files: dict[str, Any] = {}

    def robot_source(self, robot: str) -> str | bytes:
        """A bundled name stays a name; a file (relative to the sweep file) is read as bytes."""
        from hintik.arm import bundled_robots

        if robot in bundled_robots():
            return robot
        p = Path(robot)
        p = p if p.is_absolute() else self.base_dir / p
        if not p.is_file():
            raise ConfigError(
                f"robot {robot!r}: not a bundled robot ({', '.join(bundled_robots())}) "
                f"and no file {p}"
            )
        return p.read_bytes()

    def arm(self, robot: str) -> Any:
        if robot not in self.arms:
            from hintik.arm import Arm

            self.arms[robot] = Arm(self.robot_source(robot))
        return self.arms[robot]

    def mouth(self, robot: str, theta0_deg: Sequence[float]) -> np.ndarray:
        key = (robot, tuple(theta0_deg))
        if key not in self.mouths:
            import torch

            th = torch.tensor(np.radians(theta0_deg), dtype=torch.float64)[None]
            self.mouths[key] = self.arm(robot).fk(th)[0, -1].numpy()
        return self.mouths[key]

    def space_file(self, name: str) -> Any:
        if name not in self.files:
            from hintik.space import Space

            p = Path(name)
            local = p if p.is_absolute() else self.base_dir / p
            self.files[name] = Space.load(local if local.is_file() else name)
        return self.files[name]


def _controller_info(name: str, where: str) -> tuple[bool, bool, str | None, bool]:
    """(uses_hint, is_network, network variant, takes gain) of a registered controller."""
    from hintik.controllers import CONTROLLERS
    from hintik.controllers.network import HintNN
    from hintik.errors import UnknownNameError

    if name not in CONTROLLERS:
        raise ConfigError(f"{where}: {UnknownNameError('controller', name, list(CONTROLLERS))}")
    cls = CONTROLLERS[name]
    net = issubclass(cls, HintNN)
    gain = net and "gain" in inspect.signature(cls).parameters
    return bool(cls.uses_hint), net, getattr(cls, "variant", None) if net else None, gain


def _normalise(raw: Mapping[str, Any], cache: _Cache, where: str) -> dict[str, Any]:
    """Fill defaults, resolve variant defaults, blank what does not apply, check the pose."""
    from hintik.hints import HINTS, make_hint
    from hintik.network import NetworkConfig
    from hintik.scenarios import START_POSES

    p = {k: raw.get(k, PARAMS[k].default) for k in PARAMS}
    uses_hint, net, variant, gain = _controller_info(p["controller"], where)
    if uses_hint:
        make_hint("path")  # registers the fuzzy generators
        if p["hint"] not in HINTS:
            raise ConfigError(
                f"{where}: unknown hint generator {p['hint']!r}; choose one of: "
                f"{', '.join(sorted(HINTS))}"
            )
    else:
        p["hint"] = None
    if net:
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
    else:
        for k in _NETWORK_KEYS:
            p[k] = None
    if p["space"] is not None:
        for k in _TUBE_KEYS:
            p[k] = None
    elif p["tube.moves"] is not None:
        for k in ("tube.straight", "tube.bend_deg", "tube.length"):
            p[k] = None
    arm = cache.arm(p["robot"])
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
    import torch

    lo, hi = (np.degrees(t.numpy()) for t in arm.limits(torch.float64, torch.device("cpu")))
    for j, v in enumerate(th):
        if not lo[j] <= v <= hi[j]:
            raise ConfigError(
                f"{where}: theta0_deg: joint {arm.joint_names[j]!r} = {v} deg is outside "
                f"its limits [{lo[j]:.3f}, {hi[j]:.3f}] deg"
            )
    return p


def _controller_class(name: str) -> type:
    from hintik.controllers import CONTROLLERS

    return CONTROLLERS[name]


def _draw(rng: np.random.Generator, dist: str, args: tuple[Any, ...]) -> Any:
    if dist == "uniform":
        return float(rng.uniform(args[0], args[1]))
    if dist == "loguniform":
        return float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
    if dist == "randint":
        return int(rng.integers(args[0], args[1], endpoint=True))
    return args[int(rng.integers(len(args)))]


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
            eid = _hash(params)
            if eid in seen:
                continue
            seen.add(eid)
            gkey = {k: v for k, v in params.items() if k not in PER_EPISODE}
            gk = json.dumps(gkey, sort_keys=True)
            if gk not in groups:
                groups[gk] = _hash(gkey)
            out.append(EpisodeSpec(eid, len(out), params, groups[gk]))
    return out


# ================================================================ batches
@dataclass(frozen=True)
class BatchSpec:
    """One batched rollout: episodes of one group, with everything a worker needs.

    Attributes:
        group_id: the group's hash.
        robot: the robot's label (its ``robot`` parameter).
        robot_source: bundled name or URDF bytes (a worker elsewhere needs no files).
        episodes: the batch's episodes.
        spaces: one :class:`hintik.space.Space` per episode.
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
    from hintik.space import tube, turtle_centerline

    if params["space"] is not None:
        try:
            return cache.space_file(params["space"])
        except HintikError as exc:
            raise ConfigError(f"{where}: space: {exc}") from None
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
        _run_config(params, [e.params for e in members[:1]], spec.source)  # validates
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
    from hintik.loop import RunConfig
    from hintik.planner import PlannerConfig
    from hintik.sensor import SensorConfig

    s = shared
    opts: dict[str, Any] = {}
    if s["hidden"] is not None:  # a network controller
        opts = {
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
    try:
        cfg = RunConfig(
            controller=s["controller"],
            controller_options=opts,
            hint=s["hint"] or "path",
            sensor=SensorConfig(
                max_range=s["sensor.max_range"],
                sweep=math.radians(s["sensor.sweep_deg"]),
                step=math.radians(s["sensor.step_deg"]),
                noise_std=s["sensor.noise_std"],
                min_opening=s["sensor.min_opening"],
            ),
            planner=PlannerConfig(
                kind=s["planner.kind"],
                segment_length=s["planner.segment_length"],
                step_length=s["planner.step_length"],
                standoff=s["planner.standoff"],
                lookahead=s["planner.lookahead"],
                max_segments=s["planner.max_segments"],
                depth=s["planner.depth"],
            ),
            max_steps=s["run.max_steps"],
            entrance=s["run.entrance"],
            entrance_tol=s["run.entrance_tol"],
            entrance_steps=s["run.entrance_steps"],
            max_joint_step=math.radians(s["run.max_joint_step_deg"]),
            tracking_tol=s["run.tracking_tol"],
            cone_margin=s["run.cone_margin"],
            hysteresis=s["run.hysteresis"],
            guard=s["run.guard"],
        )
        from hintik.controllers import make_controller
        from hintik.hints import make_hint

        make_controller(cfg.controller, **cfg.controller_options)
        if s["hint"] is not None:
            make_hint(cfg.hint)
    except HintikError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return cfg


# ================================================================ running one batch
_METRICS: tuple[tuple[str, str], ...] = (
    ("status", "string"),
    ("reason", "string"),
    ("collided", "bool"),
    ("min_clearance_m", "float"),
    ("tracking_max_m", "float"),
    ("tracking_rms_m", "float"),
    ("depth_m", "float"),
    ("max_joint_step_deg", "float"),
    ("psi_ratio_max", "floats"),
    ("steps", "int"),
    ("nn_iters_median", "float"),
    ("psi_e_deg", "float"),
    ("space_name", "string"),
    ("batch_size", "int"),
    ("batch_wall_s", "float"),
    ("ms_per_step", "float"),
)


@dataclass
class BatchResult:
    """One batch's rows (one per episode, in the batch's order) and, if kept, its rollout."""

    rows: list[dict[str, Any]]
    rollout: Any = None
    wall_s: float = 0.0


@contextlib.contextmanager
def _threads(n: int | None) -> Iterator[None]:
    import torch

    if n is None:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _row(e: EpisodeSpec, metrics: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"episode_id": e.episode_id, "index": e.index, "group_id": e.group_id}
    row.update(e.params)
    row.update(metrics)
    return row


def run_batch(
    batch: BatchSpec,
    *,
    device: str = "cpu",
    threads: int | None = None,
    keep_rollout: bool = False,
    on_step: Callable[[int], None] | None = None,
    cache: _Cache | None = None,
) -> BatchResult:
    """Run one batch as one :func:`hintik.loop.simulate` call.

    Episodes whose start pose already touches their space are not simulated: their
    row has status ``invalid_start``.

    Args:
        batch: the batch.
        device: torch device of the rollout.
        threads: torch threads while it runs (``None``: leave as is).
        keep_rollout: return the :class:`hintik.loop.Rollout` (tests).
        on_step: called after every control step with the step index.
    """
    import torch

    from hintik.arm import Arm
    from hintik.loop import simulate
    from hintik.metrics import clearance
    from hintik.space import SpaceBatch

    t0 = time.perf_counter()
    with _threads(threads):
        arm = cache.arm(batch.robot) if cache is not None else Arm(batch.robot_source)
        B = batch.size
        theta0 = np.radians(np.array([e.params["theta0_deg"] for e in batch.episodes]))
        sb = SpaceBatch.build(list(batch.spaces), B, torch.float64, "cpu")
        kin = arm.kinematics(torch.as_tensor(theta0, dtype=torch.float64))
        ok = (clearance(kin.points, sb.walls, sb.mask) > 0).numpy()
        keep = [b for b in range(B) if ok[b]]
        rows: list[dict[str, Any] | None] = [None] * B
        rollout = None
        if keep:
            eps = [batch.episodes[b] for b in keep]
            cfg = _run_config(eps[0].params, [e.params for e in eps], "batch")
            rollout = simulate(
                arm,
                [batch.spaces[b] for b in keep],
                theta0[keep],
                cfg,
                batch=len(keep),
                seeds=[int(e.params["seed"]) for e in eps],
                device=device,
                on_step=on_step,
            )
            for i, b in enumerate(keep):
                s = rollout.episode(i).summary()
                m = {k: s[k] for k, _ in _METRICS if k in s}
                m.update(
                    space_name=s["space"],
                    batch_size=len(keep),
                    batch_wall_s=rollout.wall_s,
                    ms_per_step=1e3 * rollout.wall_s / max(1, rollout.theta.shape[1] - 1),
                )
                rows[b] = _row(batch.episodes[b], m)
        for b in range(B):
            if rows[b] is None:
                m = {k: None for k, _ in _METRICS}
                m.update(status=INVALID_START, reason="", steps=0, batch_size=0,
                         space_name=batch.spaces[b].name)
                rows[b] = _row(batch.episodes[b], m)
    return BatchResult(
        rows=[r for r in rows if r is not None],
        rollout=rollout if keep_rollout else None,
        wall_s=time.perf_counter() - t0,
    )


def _ray_task(batch: BatchSpec, device: str, threads: int) -> list[dict[str, Any]]:
    """A Ray task: one batch -> its rows (the driver writes them)."""
    return run_batch(batch, device=device, threads=threads).rows


# ================================================================ chunk files
def _pa() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        raise ConfigError("sweep results need pyarrow: pip install 'hintik[sweep]'") from None
    return pa, pq


def _schema() -> Any:
    pa, _ = _pa()
    types_ = {
        "float": pa.float64(),
        "int": pa.int64(),
        "bool": pa.bool_(),
        "str": pa.string(),
        "string": pa.string(),
        "floats": pa.list_(pa.float64()),
        "hidden": pa.list_(pa.int64()),
        "moves": pa.list_(pa.list_(pa.float64())),
    }
    fields = [("episode_id", pa.string()), ("index", pa.int64()), ("group_id", pa.string())]
    fields += [(k, types_[p.kind]) for k, p in PARAMS.items()]
    fields += [(k, types_[t]) for k, t in _METRICS]
    return pa.schema(fields)


def _fsync_dir(d: Path) -> None:
    if os.name != "posix":
        return
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(table: Any, dest: Path) -> None:
    """Write a parquet file so that ``dest`` is either absent/old or complete."""
    _, pq = _pa()
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            pq.write_table(table, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dest)
        _fsync_dir(dest.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"{dest}: cannot write ({exc.strerror or exc})") from None


class _Store:
    """The output folder: manifest, chunks, consolidated results, a lock."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.chunks = out / CHUNKS
        self._lock: Any = None
        self._next = 0

    def open(self, resume: bool) -> None:
        out = self.out
        if out.exists() and not out.is_dir():
            raise OutputError(f"--out {out}: exists and is not a folder")
        try:
            self.chunks.mkdir(parents=True, exist_ok=True)
            probe = self.chunks / f".probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise OutputError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
        self._take_lock()
        if not resume and (self.chunk_files() or (out / RESULTS).exists()):
            raise OutputError(
                f"--out {out}: already holds a sweep's results; pass --resume to finish "
                "it, or choose another folder"
            )
        for stale in self.chunks.glob(".part-*.tmp-*"):  # a write cut off by a kill
            with contextlib.suppress(OSError):
                stale.unlink()
        nums = [int(p.stem.split("-")[1]) for p in self.chunk_files()]
        self._next = max(nums, default=-1) + 1

    def _take_lock(self) -> None:
        try:
            import fcntl
        except ModuleNotFoundError:  # pragma: no cover - not POSIX
            return
        f = open(self.out / ".lock", "a")  # noqa: SIM115 - held for the sweep's life
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            raise OutputError(f"--out {self.out}: another sweep is running in it") from None
        self._lock = f  # released when the process ends, however it ends

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def chunk_files(self) -> list[Path]:
        return sorted(
            p
            for p in self.chunks.glob("part-*.parquet")
            if p.stem.split("-")[1].isdigit()
        )

    def write_chunk(self, rows: list[dict[str, Any]]) -> Path:
        pa, _ = _pa()
        table = pa.Table.from_pylist(rows, schema=_schema())
        dest = self.chunks / f"part-{self._next:04d}.parquet"
        self._next += 1
        _write_atomic(table, dest)
        return dest

    def write_manifest(self, info: dict[str, Any]) -> None:
        dest = self.out / MANIFEST
        tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
        try:
            with open(tmp, "w") as f:
                json.dump(info, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, dest)
        except OSError as exc:
            raise OutputError(f"{dest}: cannot write ({exc.strerror or exc})") from None


def _read_chunks(chunks: Sequence[Path]) -> Any:
    pa, pq = _pa()
    tables = []
    for p in chunks:
        try:
            tables.append(pq.read_table(p))
        except Exception as exc:  # a damaged file: say so, its episodes run again
            print(f"hintik: warning: skipping unreadable chunk {p} ({exc})", file=sys.stderr)
    if not tables:
        return _schema().empty_table()
    return pa.concat_tables(tables, promote_options="default")


def _done_ids(store: _Store) -> set[str]:
    t = _read_chunks(store.chunk_files())
    return set(t.column("episode_id").to_pylist()) if t.num_rows else set()


def _consolidate(store: _Store, episodes: Sequence[EpisodeSpec]) -> Path:
    """results.parquet: one row per episode of this sweep, first chunk's row, sweep order."""
    t = _read_chunks(store.chunk_files())
    order = {e.episode_id: e.index for e in episodes}
    seen: set[str] = set()
    take = []
    for i, eid in enumerate(t.column("episode_id").to_pylist()):
        if eid in order and eid not in seen:
            seen.add(eid)
            take.append(i)
    take.sort(key=lambda i: order[t.column("episode_id")[i].as_py()])
    out = t.take(take)
    dest = store.out / RESULTS
    _write_atomic(out, dest)
    return dest


def read_results(out: str | Path) -> Any:
    """The results of a sweep folder as a pyarrow Table (chunks, deduped, if not finished)."""
    d = Path(out)
    _, pq = _pa()
    if (d / RESULTS).is_file():
        return pq.read_table(d / RESULTS)
    store = _Store(d)
    if not store.chunks.is_dir() or not store.chunk_files():
        raise OutputError(f"{d}: no sweep results ({RESULTS} or {CHUNKS}/) in it")
    t = _read_chunks(store.chunk_files())
    seen: set[str] = set()
    take = []
    for i, eid in enumerate(t.column("episode_id").to_pylist()):
        if eid not in seen:
            seen.add(eid)
            take.append(i)
    return t.take(take)


# ================================================================ progress
class _Progress:
    """A tqdm bar with an ETA on a terminal, nothing otherwise.

    It counts control steps (episodes x max_steps, so it moves within a batch) and
    shows the episodes written.
    """

    def __init__(self, batches: Sequence[BatchSpec], enabled: bool | None) -> None:
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.bar: Any = None
        self.total = sum(b.size for b in batches)
        self.done = 0
        units = sum(b.size * b.max_steps for b in batches)
        if not (enabled and units):
            return
        try:
            from tqdm import tqdm
        except ModuleNotFoundError:
            return
        import shutil

        size = shutil.get_terminal_size((100, 20))  # a pty may report 0 x 0: tqdm is mute
        self.bar = tqdm(
            total=units,
            file=sys.stderr,
            ncols=min(size.columns, 120),
            nrows=max(size.lines, 2),
            smoothing=0.1,
            bar_format="{l_bar}{bar}| [{elapsed}<{remaining}]",
            desc=f"0/{self.total} episodes",
        )

    def stepper(self, batch: BatchSpec) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
        """(on_step for the batch's rollout, call when the batch is written)."""
        if self.bar is None:
            return None, self.finish_batch(batch, 0)
        moved = [0]

        def on_step(_: int) -> None:
            moved[0] += batch.size
            self.bar.update(batch.size)

        return on_step, lambda: self.finish_batch(batch, moved[0])()

    def finish_batch(self, batch: BatchSpec, moved: int) -> Callable[[], None]:
        def finish() -> None:
            self.done += batch.size
            if self.bar is not None:
                self.bar.set_description_str(f"{self.done}/{self.total} episodes", refresh=False)
                self.bar.update(batch.size * batch.max_steps - moved)

        return finish

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# ================================================================ the sweep
@dataclass(frozen=True)
class SweepResult:
    """What a sweep did.

    Attributes:
        out: the output folder (None for a dry run without one).
        results: ``out/results.parquet`` (None for a dry run).
        total: episodes in the sweep (duplicates once).
        ran: episodes run (or, for a dry run, that would run).
        skipped: episodes already in the folder's chunks (resume).
        groups, batches: of the episodes run.
        duplicates: grid points whose normalised parameters repeat an earlier one.
        wall_s: [s].
        dry_run: nothing was run.
    """

    out: Path | None
    results: Path | None
    total: int
    ran: int
    skipped: int
    groups: int
    batches: int
    duplicates: int
    wall_s: float
    dry_run: bool = False

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["out"] = str(self.out) if self.out else None
        d["results"] = str(self.results) if self.results else None
        d["episodes"] = self.ran
        return d


def _grid_points(spec: SweepSpec) -> int:
    return math.prod(len(v) for v in spec.grid.values()) * max(spec.samples, 1)


def sweep(
    config: str | Path | SweepSpec | Mapping[str, Any],
    out: str | Path | None = None,
    *,
    resume: bool = False,
    dry_run: bool = False,
    backend: str = "local",
    address: str | None = None,
    device: str = "cpu",
    batch_size: int | None = None,
    progress: bool | None = None,
) -> SweepResult:
    """Run a parameter sweep.

    Args:
        config: a sweep file (TOML), its decoded dict, or a :class:`SweepSpec`.
        out: the output folder: ``results.parquet``, ``chunks/``, ``sweep.json``.
        resume: continue a sweep in ``out``: run only the episodes no chunk holds.
        dry_run: count, group and validate only; ``ran`` is what would run.
        backend: ``local`` (this process) or ``ray`` (Ray tasks, one per batch).
        address: the Ray cluster to join (``ray start --head`` prints it; ``auto``);
            default: an already initialised Ray, else a local one on this machine's CPUs.
        device: torch device of the rollouts.
        batch_size: overrides the file's ``batch_size``.
        progress: a progress bar on stderr; default: when stderr is a terminal.

    Raises:
        ConfigError: a bad sweep description; OutputError: ``out`` cannot be written.
    """
    t0 = time.perf_counter()
    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend {backend!r}; choose one of: local, ray")
    if isinstance(config, SweepSpec):
        spec = config
    elif isinstance(config, Mapping):
        spec = parse_sweep(config)
    else:
        spec = load_sweep(config)
    if batch_size is not None and batch_size < 1:
        raise ConfigError(f"batch_size must be >= 1, got {batch_size}")
    cache = _Cache(spec.base_dir)
    episodes = expand(spec, cache=cache)
    dup = _grid_points(spec) - len(episodes)
    if out is None and not dry_run:
        raise ConfigError("an output folder (--out) is needed to run a sweep")
    store = _Store(Path(out)) if out is not None else None
    done: set[str] = set()
    if store is not None and resume and store.chunks.is_dir():
        done = _done_ids(store)
    todo = [e for e in episodes if e.episode_id not in done]
    skipped = len(episodes) - len(todo)
    batches = plan(spec, todo, cache=cache, batch_size=batch_size)
    groups = len({b.group_id for b in batches})
    if dry_run:
        return SweepResult(store.out if store else None, None, len(episodes), len(todo),
                           skipped, groups, len(batches), dup, time.perf_counter() - t0, True)
    assert store is not None
    if backend == "ray":
        _ray(address)  # before anything is written
    store.open(resume)
    try:
        store.write_manifest(
            {
                "name": spec.name,
                "source": spec.source,
                "episodes": len(episodes),
                "swept": spec.swept,
                "grid": {k: list(v) for k, v in spec.grid.items()},
                "random": {k: [d, list(a)] for k, (d, a) in spec.random.items()},
                "fixed": dict(spec.fixed),
                "batch_size": batch_size or spec.batch_size,
                "hintik_version": _version(),
            }
        )
        bar = _Progress(batches, progress)
        try:
            if backend == "local":
                for b in batches:
                    on_step, finish = bar.stepper(b)
                    res = run_batch(b, device=device, threads=spec.threads, on_step=on_step,
                                    cache=cache)
                    store.write_chunk(res.rows)
                    finish()
            else:
                _run_ray(batches, store, bar, address=address, device=device,
                         threads=spec.threads)
        finally:
            bar.close()
        results = _consolidate(store, episodes)
    finally:
        store.close()
    return SweepResult(store.out, results, len(episodes), len(todo), skipped, groups,
                       len(batches), dup, time.perf_counter() - t0)


def _version() -> str:
    from hintik import __version__

    return __version__


def _ray(address: str | None) -> Any:
    """The ray module, and a check of ``address`` unless a Ray session is already up."""
    try:
        import ray
    except ModuleNotFoundError:
        raise ConfigError("--backend ray needs Ray: pip install 'hintik[ray]'") from None
    if not ray.is_initialized():
        _check_address(address)
    return ray


def _check_address(address: str | None) -> None:
    """Fail fast on a host:port nobody listens on (Ray itself retries for minutes)."""
    if address is None or address in ("auto", "local"):
        return
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(
            f"--address {address!r}: expected HOST:PORT (as `ray start --head` prints), "
            "ray://HOST:PORT or auto"
        )
    try:
        socket.create_connection((host, int(port)), timeout=10).close()
    except OSError as exc:
        raise ConfigError(
            f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); "
            "start one with `ray start --head`"
        ) from None


def _run_ray(
    batches: Sequence[BatchSpec],
    store: _Store,
    bar: _Progress,
    *,
    address: str | None,
    device: str,
    threads: int,
) -> None:
    """Each batch a Ray task; the driver writes each chunk as its task returns."""
    ray = _ray(address)
    started = False
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except Exception as exc:  # ConnectionError, ValueError: a bad or unreachable address
            raise ConfigError(f"--address {address}: cannot join a Ray cluster ({exc})") from None
        started = True
    try:
        task = ray.remote(num_cpus=1)(_ray_task)
        pending = {task.remote(b, device, threads): b for b in batches}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            b = pending.pop(ready[0])
            store.write_chunk(ray.get(ready[0]))
            bar.finish_batch(b, 0)()
    finally:
        if started:
            ray.shutdown()


# ================================================================ report
@dataclass(frozen=True)
class ReportResult:
    """Files written by :func:`report`: the Markdown table and the figures."""

    markdown: Path
    figures: tuple[Path, ...]


def _label(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ", ".join(_label(x) for x in v) + "]"
    return str(v)


def _bins(values: list[Any], max_levels: int = 12) -> tuple[list[Any], list[Any]]:
    """Per-row level and the ordered levels; many distinct numbers are put in 8 bins."""
    uniq = {json.dumps(v) for v in values}
    numeric = all(_number(v) for v in values)
    if numeric and len(uniq) > max_levels:
        edges = np.quantile(np.asarray(values, dtype=float), np.linspace(0, 1, 9))
        edges = np.unique(edges)
        idx = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, len(edges) - 2)
        centers = [float(0.5 * (edges[i] + edges[i + 1])) for i in range(len(edges) - 1)]
        return [centers[i] for i in idx], centers
    if numeric:
        levels = sorted({float(v) for v in values})
        return [float(v) for v in values], levels
    order: dict[str, Any] = {}
    for v in values:
        order.setdefault(_label(v), v)
    return [_label(v) for v in values], list(order)


def _stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
    valid = [r for r in rows if r["status"] != INVALID_START]
    n = len(valid)
    coll = sum(bool(r["collided"]) for r in valid)
    depth = [r["depth_m"] for r in valid if r["depth_m"] is not None]
    clr = [r["min_clearance_m"] for r in valid if r["min_clearance_m"] is not None]
    status: dict[str, int] = {}
    for r in rows:
        status[r["status"]] = status.get(r["status"], 0) + 1
    return {
        "episodes": len(rows),
        "collision_rate": coll / n if n else math.nan,
        "depth_mean_m": float(np.mean(depth)) if depth else math.nan,
        "depth_max_m": float(np.max(depth)) if depth else math.nan,
        "min_clearance_m": float(np.min(clr)) if clr else math.nan,
        "status": status,
    }


def report(
    out: str | Path,
    *,
    params: Sequence[str] | None = None,
    heatmaps: Sequence[tuple[str, str]] | None = None,
    dest: str | Path | None = None,
) -> ReportResult:
    """Plots and a Markdown table of a sweep folder's results.

    For every swept parameter (the manifest's, seed excluded; or ``params``): collision
    rate and mean depth against it; a heatmap of both for each pair in ``heatmaps``
    (default: the first two swept parameters). Writes ``DIR/report/report.md`` and
    ``DIR/report/*.png``.
    """
    d = Path(out)
    table = read_results(d)
    rows = table.to_pylist()
    if not rows:
        raise OutputError(f"{d}: the sweep has no results yet")
    man: dict[str, Any] = {}
    if (d / MANIFEST).is_file():
        with contextlib.suppress(OSError, ValueError):
            man = json.loads((d / MANIFEST).read_text())
    columns = set(table.column_names)
    if params is None:
        swept = [k for k in man.get("swept", []) if k != "seed" and k in columns]
        if not swept:  # no manifest: every parameter with more than one value
            swept = [
                k for k in PARAMS
                if k != "seed" and k in columns
                and len({json.dumps(r[k]) for r in rows}) > 1
            ]
    else:
        swept = list(params)
        for k in swept:
            if k not in columns:
                raise ConfigError(
                    f"report: no parameter {k!r} in {d}; parameters: {', '.join(PARAMS)}"
                )
    if heatmaps is None:
        heatmaps = [(swept[0], swept[1])] if len(swept) >= 2 else []
    for a, b in heatmaps:
        for k in (a, b):
            if k not in columns:
                raise ConfigError(f"report: no parameter {k!r} in {d}")
    rdir = Path(dest) if dest is not None else d / REPORT_DIR
    try:
        rdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{rdir}: cannot create ({exc.strerror})") from None

    partial = not (d / RESULTS).is_file()
    total = _stats(rows)
    md = [f"# Sweep {man.get('name', d.name)}", ""]
    if partial:
        md += ["*Partial: the sweep has not finished (read from its chunks).*", ""]
    md += [
        f"{total['episodes']} episodes"
        + (f" of {man['episodes']}" if "episodes" in man else "")
        + f"; collision rate {total['collision_rate']:.3f}, mean depth "
        f"{total['depth_mean_m']:.3f} m, deepest {total['depth_max_m']:.3f} m, smallest "
        f"clearance {total['min_clearance_m'] * 1e3:.1f} mm.",
        "",
        "Status: " + ", ".join(f"{k} {v}" for k, v in sorted(total["status"].items())) + ".",
        "",
    ]
    figures: list[Path] = []
    plt = _pyplot()
    for k in swept:
        level, levels = _bins([r[k] for r in rows])
        by: dict[Any, list[dict[str, Any]]] = {lv: [] for lv in levels}
        for r, lv in zip(rows, level, strict=True):
            by[lv].append(r)
        st = [_stats(by[lv]) for lv in levels]
        md += [
            f"## {k}",
            "",
            f"| {k} | episodes | collision rate | mean depth [m] | max depth [m] "
            "| min clearance [mm] | status |",
            "|---|---|---|---|---|---|---|",
        ]
        for lv, s in zip(levels, st, strict=True):
            md.append(
                f"| {_label(lv)} | {s['episodes']} | {s['collision_rate']:.3f} | "
                f"{s['depth_mean_m']:.3f} | {s['depth_max_m']:.3f} | "
                f"{s['min_clearance_m'] * 1e3:.1f} | "
                + ", ".join(f"{a} {b}" for a, b in sorted(s["status"].items()))
                + " |"
            )
        md.append("")
        if plt is not None:
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
            numeric = all(_number(lv) for lv in levels)
            x = levels if numeric else list(range(len(levels)))
            for ax, key, ylabel in (
                (axes[0], "collision_rate", "collision rate"),
                (axes[1], "depth_mean_m", "mean depth [m]"),
            ):
                y = [s[key] for s in st]
                if numeric:
                    ax.plot(x, y, "o-")
                else:
                    ax.bar(x, y)
                    ax.set_xticks(x, [str(lv) for lv in levels], rotation=20)
                ax.set_xlabel(k)
                ax.set_ylabel(ylabel)
                ax.grid(alpha=0.3)
            axes[0].set_ylim(-0.03, 1.03)
            fig.tight_layout()
            f = rdir / f"{_safe(k)}.png"
            fig.savefig(f, dpi=110)
            plt.close(fig)
            figures.append(f)
    for a, b in heatmaps:
        la, levels_a = _bins([r[a] for r in rows])
        lb, levels_b = _bins([r[b] for r in rows])
        cells: dict[tuple[Any, Any], list[dict[str, Any]]] = {}
        for r, va, vb in zip(rows, la, lb, strict=True):
            cells.setdefault((va, vb), []).append(r)
        grids = {
            key: np.array(
                [[_stats(cells.get((va, vb), []))[key] if (va, vb) in cells else math.nan
                  for va in levels_a] for vb in levels_b]
            )
            for key in ("collision_rate", "depth_mean_m")
        }
        md += [f"## {a} x {b}: collision rate / mean depth [m]", ""]
        md.append(f"| {b} \\ {a} | " + " | ".join(_label(v) for v in levels_a) + " |")
        md.append("|---" * (len(levels_a) + 1) + "|")
        for j, vb in enumerate(levels_b):
            cells_md = [
                f"{grids['collision_rate'][j, i]:.2f} / {grids['depth_mean_m'][j, i]:.2f}"
                for i in range(len(levels_a))
            ]
            md.append(f"| {_label(vb)} | " + " | ".join(cells_md) + " |")
        md.append("")
        if plt is not None:
            fig, axes = plt.subplots(1, 2, figsize=(10, 4))
            for ax, key, title, cmap in (
                (axes[0], "collision_rate", "collision rate", "Reds"),
                (axes[1], "depth_mean_m", "mean depth [m]", "viridis"),
            ):
                g = grids[key]
                kw = {"vmin": 0.0, "vmax": 1.0} if key == "collision_rate" else {}
                im = ax.imshow(g, origin="lower", aspect="auto", cmap=cmap, **kw)
                ax.set_xticks(range(len(levels_a)), [_label(v) for v in levels_a], rotation=30)
                ax.set_yticks(range(len(levels_b)), [_label(v) for v in levels_b])
                ax.set_xlabel(a)
                ax.set_ylabel(b)
                ax.set_title(title)
                lo, hi = im.get_clim()
                for j in range(g.shape[0]):
                    for i in range(g.shape[1]):
                        if math.isfinite(g[j, i]):
                            dark = (g[j, i] - lo) / ((hi - lo) or 1.0)
                            dark = dark > 0.6 if key == "collision_rate" else dark < 0.4
                            ax.text(i, j, f"{g[j, i]:.2f}", ha="center", va="center",
                                    fontsize=7, color="white" if dark else "black")
                fig.colorbar(im, ax=ax)
            fig.tight_layout()
            f = rdir / f"heatmap_{_safe(a)}_{_safe(b)}.png"
            fig.savefig(f, dpi=110)
            plt.close(fig)
            figures.append(f)
    if plt is None:
        md += ["*No figures: matplotlib is not installed (pip install 'hintik[plot]').*", ""]
    mdp = rdir / "report.md"
    try:
        mdp.write_text("\n".join(md))
    except OSError as exc:
        raise OutputError(f"{mdp}: cannot write ({exc.strerror})") from None
    return ReportResult(mdp, tuple(figures))


def _safe(key: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in key)


def _pyplot() -> Any:
    try:
        import matplotlib

        if "matplotlib.pyplot" not in sys.modules:
            matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        return None
    return plt
