"""The optional extras (``pip install 'hintik[plot]'``, ``[sweep]``, ``[ray]``): which
modules each brings, and a check made before a command starts its work, so that a
missing one is one line naming the ``pip install`` that fixes it, not a failure late.

The check only looks for the modules (:func:`importlib.util.find_spec`); it imports
none of them.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence

from hintik.errors import ConfigError

__all__ = ["EXTRAS", "missing", "require"]

_TOML = ("tomli",) if sys.version_info < (3, 11) else ()  # tomllib is in 3.11's library

#: the modules each extra installs that hintik imports (pyproject.toml's extras)
EXTRAS: dict[str, tuple[str, ...]] = {
    "plot": ("matplotlib", "plotly"),
    "sweep": ("pyarrow", *_TOML),
    "ray": ("ray", "pyarrow", *_TOML),
}


def missing(modules: Sequence[str]) -> list[str]:
    """The modules of ``modules`` that cannot be imported here (none is imported)."""
    out = []
    for name in modules:
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):  # a broken parent package, a module set to None
            found = False
        if not found:
            out.append(name)
    return out


def require(extra: str, what: str, modules: Sequence[str] | None = None) -> None:
    """Raise :class:`ConfigError` if a module of ``extra`` (or of ``modules``, a part of
    it) is missing: ``"{what} needs pyarrow: pip install 'hintik[sweep]'"``."""
    gone = missing(EXTRAS[extra] if modules is None else modules)
    if gone:
        raise ConfigError(f"{what} needs {', '.join(gone)}: pip install 'hintik[{extra}]'")
