"""The sweep file: its schema (:class:`SweepSpec`), validation (:func:`parse_sweep`) and
reading (:func:`load_sweep`)."""

from __future__ import annotations

import difflib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hintik.errors import ConfigError
from hintik.sweeps.params import Param, _coerce, _number, _param, _type_name

__all__ = ["SweepSpec", "parse_sweep", "load_sweep"]

_SWEEP_KEYS = {
    "name": str,
    "batch_size": int,
    "threads": int,
    "samples": int,
    "sample_seed": int,
}
_SECTIONS = ("sweep", "fixed", "grid", "random")
_DISTRIBUTIONS = ("uniform", "loguniform", "randint", "choice")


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
    _check_tables(data, src)
    settings = _settings(data.get("sweep", {}), src)
    fixed = _fixed(data.get("fixed", {}), src)
    grid = _grid(data.get("grid", {}), src, fixed)
    rand = _random(data.get("random", {}), src, fixed, grid)
    samples = settings.get("samples", 0)
    _check_counts(src, samples, grid, rand)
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


def _check_tables(data: Any, src: str) -> None:
    """The document is a table of known tables."""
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


def _settings(table: Mapping[str, Any], src: str) -> dict[str, Any]:
    """The [sweep] table: how to run it."""
    settings: dict[str, Any] = {}
    for k, v in dict(table).items():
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
    return settings


def _fixed(table: Mapping[str, Any], src: str) -> dict[str, Any]:
    """The [fixed] table: parameter -> value."""
    fixed: dict[str, Any] = {}
    for k, v in _flatten(table, "", lambda _: False).items():
        fixed[k] = _coerce(_param(k, f"{src}: [fixed]"), v, f"{src}: [fixed]")
    return fixed


def _grid(
    table: Mapping[str, Any], src: str, fixed: Mapping[str, Any]
) -> dict[str, tuple[Any, ...]]:
    """The [grid] table: parameter -> values, in file order."""
    grid: dict[str, tuple[Any, ...]] = {}
    for k, vals in _flatten(table, "", lambda _: False).items():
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
    return grid


def _random(
    table: Mapping[str, Any], src: str, fixed: Mapping[str, Any], grid: Mapping[str, Any]
) -> dict[str, tuple[str, tuple[Any, ...]]]:
    """The [random] table: parameter -> (distribution, args)."""
    rand: dict[str, tuple[str, tuple[Any, ...]]] = {}
    for k, spec in _flatten(table, "", _is_distribution).items():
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
        rand[k] = (dist, tuple(_distribution_args(p, k, dist, args, where)))
    return rand


def _distribution_args(p: Param, k: str, dist: str, args: Any, where: str) -> list[Any]:
    """The checked arguments of one [random] distribution of parameter ``p``."""
    if not isinstance(args, list) or not args:
        raise ConfigError(f"{where} {k}.{dist}: expected a non-empty list")
    if dist == "choice":
        return [_coerce(p, a, f"{where} {k}.choice[{i}]:") for i, a in enumerate(args)]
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
    return args


def _check_counts(src: str, samples: int, grid: Mapping[str, Any], rand: Mapping[str, Any]) -> None:
    """[random] and samples go together, and there is something to sweep."""
    if rand and samples == 0:
        raise ConfigError(f"{src}: [random] is given but [sweep] samples is 0; set samples >= 1")
    if samples and not rand:
        raise ConfigError(f"{src}: [sweep] samples = {samples} but there is no [random] table")
    if not grid and not rand:
        raise ConfigError(
            f"{src}: the grid is empty: give at least one parameter a list of values in "
            "[grid], or distributions in [random]"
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
