"""Old import paths of modules that moved to :mod:`hintik.robot` and :mod:`hintik.sim`.

hintik 0.1 kept every module at the top level (``hintik.online``, ``hintik.space``,
``hintik.spaces.pipe``, ...). The robot side and the simulator now live apart; the old
names keep working for one release: importing one gives the module at its new place
(the same module object, so classes and registries are shared) and warns with a
:class:`DeprecationWarning` naming the new path. Installed by ``import hintik``.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType
from typing import Any

#: old dotted name (a module or a package and everything under it) -> new
MOVED: dict[str, str] = {
    "hintik.arm": "hintik.robot.arm",
    "hintik.config": "hintik.robot.config",
    "hintik.controllers.distance": "hintik.sim.distance",
    "hintik.controllers": "hintik.robot.controllers",
    "hintik.fuzzy": "hintik.robot.fuzzy",
    "hintik.hints": "hintik.robot.hints",
    "hintik.guard": "hintik.robot.guard",
    "hintik.seen": "hintik.robot.seen",
    "hintik.linalg": "hintik.robot.linalg",
    "hintik.planner": "hintik.robot.planner",
    "hintik.online": "hintik.robot.online",
    "hintik.status": "hintik.robot.status",
    "hintik.network": "hintik.robot.network",
    "hintik.sensor": "hintik.sim.sensor",
    "hintik.world": "hintik.sim.world",
    "hintik.geometry": "hintik.sim.geometry",
    "hintik.metrics": "hintik.sim.metrics",
    "hintik.nearest": "hintik.sim.nearest",
    "hintik.spaces": "hintik.sim.spaces",
    "hintik.space": "hintik.sim.spaces.tube",
    "hintik.random_tubes": "hintik.sim.spaces.random_tube",
    "hintik.scenarios": "hintik.sim.scenarios",
    "hintik.example32": "hintik.sim.example32",
    "hintik.loop": "hintik.sim.loop",
    "hintik.rollout": "hintik.sim.rollout",
    "hintik.result": "hintik.sim.result",
}


def new_name(old: str) -> str | None:
    """The new dotted name of module ``old``, or None where it did not move."""
    parts = old.split(".")
    for n in range(len(parts), 1, -1):
        head = ".".join(parts[:n])
        if head in MOVED:
            return ".".join([MOVED[head], *parts[n:]])
    return None


class _Alias(importlib.abc.Loader):
    """Loads an old name as the module at its new place (imported there once)."""

    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.new)
        self._spec = module.__spec__  # the import system sets __spec__; put it back
        return module

    def exec_module(self, module: ModuleType) -> None:
        module.__spec__ = self._spec


class MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old names of moved modules (first on :data:`sys.meta_path`)."""

    def find_spec(self, fullname: str, path: Any = None,
                  target: Any = None) -> importlib.machinery.ModuleSpec | None:
        new = new_name(fullname) if fullname.startswith("hintik.") else None
        if new is None:
            return None
        warnings.warn(f"{fullname} moved to {new}; the old name goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.machinery.ModuleSpec(fullname, _Alias(new),
                                              is_package=_is_package(new))


def _is_package(name: str) -> bool:
    spec = importlib.util.find_spec(name)
    return spec is not None and spec.submodule_search_locations is not None


def install() -> None:
    """Put :class:`MovedFinder` first on :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, MovedFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedFinder())
