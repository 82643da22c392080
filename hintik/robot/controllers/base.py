"""The controller interface and its registry (eqs. 7-8, 22-40, 43).

A controller turns the desired Cartesian step and, when it uses one, the hint
into a joint step. It sees the arm's own kinematics and the hint, never the
walls; the one exception, the map-aware reference ``distance``, declares
``needs_walls`` and is documented as cheating.
"""

from __future__ import annotations

import importlib
import math
import warnings
from abc import ABC, abstractmethod
from collections.abc import Iterator, MutableMapping
from dataclasses import dataclass
from typing import Any, ClassVar

import torch

from hintik.errors import ConfigError, UnknownNameError

__all__ = [
    "Controller",
    "StepInput",
    "StepOutput",
    "CONTROLLERS",
    "Registry",
    "register",
    "make_controller",
    "limit_redundancy",
]


@dataclass(frozen=True)
class StepInput:
    """What a controller sees at one control step.

    Attributes:
        theta: ``(B, n)`` [rad] current joint angles.
        jacobian: ``(B, m, n)`` [m/rad] positional Jacobian, task rows only (m = 2 planar).
        dp: ``(B, m)`` [m] desired end-effector displacement p_d - p.
        dtheta_h: ``(B, n)`` [rad] the hint error (theta_h - theta, or the hint's own
            :meth:`~hintik.robot.hints.HintGenerator.error`: for the ``path`` hint the descent
            direction of its links' angle errors), or ``None`` for controllers without hint.
        points: ``(B, F, 3)`` [m] frame origins along the chain (the arm's own kinematics).
        active: ``(B,)`` bool, episodes still running; others may be ignored.
        max_step: [rad] the loop's limit on one joint step; redundancy motion (null-space
            or hint following) should be scaled to respect it, the task motion may not.
    """

    theta: torch.Tensor
    jacobian: torch.Tensor
    dp: torch.Tensor
    dtheta_h: torch.Tensor | None
    points: torch.Tensor
    active: torch.Tensor
    max_step: float = float("inf")


@dataclass(frozen=True)
class StepOutput:
    """A controller's answer.

    Attributes:
        dtheta: ``(B, n)`` [rad] the joint step.
        iters: ``(B,)`` online iterations spent (0 for closed-form controllers).
        diverged: ``(B,)`` bool, True where the controller's state became unusable.
    """

    dtheta: torch.Tensor
    iters: torch.Tensor
    diverged: torch.Tensor


class Registry(MutableMapping[str, type]):
    """Registered classes by name; some are found in a module imported on first use.

    A mapping like a dict: ``name in registry``, ``registry[name]``, ``list(registry)``.
    A name given to :meth:`add_lazy` lists at once, and its module is imported (and
    registers the class) only when the class is asked for: the map-aware ``distance``
    controller is the simulator's (:mod:`hintik.sim.distance`), and the robot side lists it
    without loading the simulator.
    """

    def __init__(self) -> None:
        self._classes: dict[str, type] = {}
        self._lazy: dict[str, str] = {}
        self._names: dict[str, None] = {}  # every name, in the order first listed

    def add_lazy(self, name: str, module: str) -> None:
        """List ``name`` now; import ``module`` (which registers it) when it is asked for."""
        self._lazy[name] = module
        self._names.setdefault(name)

    def __getitem__(self, name: str) -> type:
        if name not in self._classes and name in self._lazy:
            importlib.import_module(self._lazy[name])
        return self._classes[name]

    def __setitem__(self, name: str, cls: type) -> None:
        self._classes[name] = cls
        self._names.setdefault(name)

    def __delitem__(self, name: str) -> None:
        if name not in self._names:
            raise KeyError(name)
        self._classes.pop(name, None)
        self._lazy.pop(name, None)
        del self._names[name]

    def __iter__(self) -> Iterator[str]:
        return iter(list(self._names))

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name: object) -> bool:
        return name in self._names

    def __repr__(self) -> str:
        return f"Registry({list(self)})"


#: the controllers by registry name (a :class:`Registry`)
CONTROLLERS: Registry = Registry()


def register(cls: type[Controller]) -> type[Controller]:
    """Class decorator adding a controller to :data:`CONTROLLERS` under ``cls.name``."""
    CONTROLLERS[cls.name] = cls
    return cls


class Controller(ABC):
    """Base of every controller.

    Subclasses set ``name`` and implement :meth:`step`; :meth:`reset` is called once
    per rollout before the first step.

    Class attributes:
        name: registry name.
        uses_hint: the loop computes theta_h for it.
        guarded: the loop's cone guard (psi_j <= psi_j,max, from the plan) applies: the
            hint-following controllers stop ``blocked`` rather than leave their cone.
        needs_walls: it receives the walls (map-aware reference only).
        arms: the arms it serves, ``"planar"``, ``"spatial"`` or ``"any"`` (chain);
            :meth:`check_arm` (``OnlineIK``, a sweep's plan) refuses it on others, saying
            ``arms_note`` (why) and ``instead`` (the controller to use there).
    """

    name: ClassVar[str] = ""
    uses_hint: ClassVar[bool] = False
    guarded: ClassVar[bool] = False
    needs_walls: ClassVar[bool] = False
    arms: ClassVar[str] = "any"
    arms_note: ClassVar[str] = ""
    instead: ClassVar[str] = ""
    #: attributes holding one row per episode, cut by :meth:`keep`
    per_episode: ClassVar[tuple[str, ...]] = ("theta0",)

    @classmethod
    def check_arm(cls, arm: Any) -> None:
        """Raise :class:`ConfigError` (one line) if this controller does not serve ``arm``
        (an :class:`~hintik.robot.arm.Arm`: :meth:`~hintik.robot.arm.Arm.served_by`)."""
        if arm.served_by(cls.arms):
            return
        note = f" ({cls.arms_note})" if cls.arms_note else ""
        instead = f": use {cls.instead!r}" if cls.instead else ""
        raise ConfigError(f"controller {cls.name!r} is for {cls.arms} arms{note} and "
                          f"{arm.name} is {arm.kind}{instead}")

    def use_arm(self, arm: Any) -> None:  # noqa: B027 (an optional hook)
        """Told the arm before :meth:`reset` (for a controller that needs its layout; the
        default needs nothing)."""

    def reset(
        self, *, batch: int, n: int, m: int, theta0: torch.Tensor, seed: int, walls: Any = None
    ) -> None:
        """Prepare for a rollout of ``batch`` episodes (``theta0``: ``(B, n)`` [rad])."""
        self.theta0 = theta0.clone()

    def keep(self, index: torch.Tensor) -> None:
        """Keep only the episodes ``index`` (``(B',)`` long, rows of the current batch).

        The loop calls it when episodes have finished, so that they are no longer
        computed. The default cuts the tensors named in ``per_episode``; a controller
        with other per-episode state extends that tuple or overrides this method.
        """
        theta0 = getattr(self, "theta0", None)
        batch = theta0.shape[0] if isinstance(theta0, torch.Tensor) else None
        for name in self.per_episode:
            value = getattr(self, name, None)
            if isinstance(value, torch.Tensor):
                setattr(self, name, value[index])
        for name, value in vars(self).items():  # a per-episode table the class forgot?
            if (isinstance(value, torch.Tensor) and value.ndim >= 2 and batch is not None
                    and value.shape[0] == batch and name not in self.per_episode
                    and batch != int(index.numel())):
                warnings.warn(
                    f"controller {self.name or type(self).__name__!r}: attribute {name!r} has "
                    f"one row per episode but is not in per_episode; it was not cut with the "
                    f"finished episodes (name it in per_episode or override keep)",
                    stacklevel=2,
                )

    @abstractmethod
    def step(self, inp: StepInput) -> StepOutput:
        """One joint step for every episode."""

    def _out(
        self,
        dtheta: torch.Tensor,
        iters: torch.Tensor | None = None,
        diverged: torch.Tensor | None = None,
    ) -> StepOutput:
        B = dtheta.shape[0]
        dev = dtheta.device
        return StepOutput(
            dtheta=dtheta,
            iters=iters if iters is not None else torch.zeros(B, dtype=torch.long, device=dev),
            diverged=diverged
            if diverged is not None
            else torch.zeros(B, dtype=torch.bool, device=dev),
        )


def limit_redundancy(task: torch.Tensor, extra: torch.Tensor, max_step: float) -> torch.Tensor:
    """``task + a * extra`` with the largest ``a`` in [0, 1] keeping ``|.|_inf <= max_step``.

    The task part is never scaled: where it alone exceeds ``max_step`` the loop's guard
    stops the episode. ``a`` is found per episode in closed form on each joint.
    """
    if not math.isfinite(max_step):
        return task + extra
    # per joint: |t + a e| <= M  <=>  a <= (M - t sign(e)) / |e|
    e_abs = extra.abs()
    limit = max_step * (1 - 1e-6)  # stay strictly inside the guard's limit despite rounding
    room = torch.rsub(task * torch.sign(extra), limit).clamp_min(0.0)
    a = torch.where(e_abs > 1e-15, room / e_abs.clamp_min(1e-15), math.inf)
    a = a.amin(-1, keepdim=True).clamp(0.0, 1.0)
    return task + a * extra


def make_controller(name: str, **options: Any) -> Controller:
    """A registered controller by name, with its keyword options.

    The built-in controllers are registered when :mod:`hintik.robot.controllers` is imported,
    which importing this module (``hintik.robot.controllers.base``) always does first.
    """
    if name not in CONTROLLERS:
        raise UnknownNameError("controller", name, list(CONTROLLERS))
    cls = CONTROLLERS[name]
    try:
        return cls(**options)
    except TypeError as exc:
        raise ConfigError(f"controller {name!r}: {exc}") from None
