"""The hint generators' common part: what they see, their base class and registry.

Every generator sees only the controller's side of the world (:class:`HintContext`):
the planned path (from the sensor), the arm's own kinematics, the diameter d_r and
psi_j,max.

A generator returns cone-relative or absolute *link* angles; the conversion to
joint angles is common: for a planar revolute chain, turning joint j by delta
turns every later link by ``s_j delta`` (``s_j`` the sign of the axis along z),
so ``dtheta_j = s_j (da_j - da_{j-1})`` for the change ``da`` of absolute link angles.
Hints are for planar arms (section 5); a spatial arm is rejected with a clear error.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import torch

from hintik.errors import ConfigError, UnknownNameError
from hintik.robot.planner import Path, Projection, Segments, project

__all__ = [
    "HintContext",
    "HintGenerator",
    "HINTS",
    "register_hint",
    "hint_for",
    "make_hint",
    "link_angles",
    "to_joint_hint",
    "link_metric",
    "wrap",
]


def wrap(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to (-pi, pi]."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


@dataclass(frozen=True)
class HintContext:
    """What a hint generator may use.

    Attributes:
        theta: ``(B, n)`` [rad] current joint angles.
        joints: ``(B, n + 1, 3)`` [m] joint positions (base of every link) and, last,
            the end-effector: link j runs from ``joints[:, j]`` to ``joints[:, j + 1]``.
        target: ``(B, 3)`` [m] p_d for the next step.
        path: the planned path.
        inside: ``(B, n)`` bool, links inside the space (r links outside: the first r False).
        link_lengths: ``(n,)`` [m] a_j.
        axis_sign: ``(n,)`` +1 / -1, the sign of each joint axis along z.
        psi_max: ``(B, n)`` [rad] eq. (3).
        tips: the links' tips (``joints[:, 1:]``) projected on ``path``, if already known.
        segs: ``path``'s :class:`~hintik.robot.planner.Segments`, if already built.
    """

    theta: torch.Tensor
    joints: torch.Tensor
    target: torch.Tensor
    path: Path
    inside: torch.Tensor
    link_lengths: torch.Tensor
    axis_sign: torch.Tensor
    psi_max: torch.Tensor
    tips: Projection | None = None

    segs: Segments | None = None

    def segments(self) -> Segments:
        """The path's per-segment table (built once per step by the loop)."""
        return self.segs if self.segs is not None else Segments.of(self.path)

    def tip_projection(self) -> Projection:
        """The tips' projection on the path (computed once per step by the loop)."""
        return self.tips if self.tips is not None else project(self.segments(), self.joints[:, 1:])


def link_angles(joints: torch.Tensor) -> torch.Tensor:
    """``(B, n + 1, 3)`` joint positions -> ``(B, n)`` [rad] absolute link angles in x-y."""
    d = joints[:, 1:] - joints[:, :-1]
    return torch.atan2(d[..., 1], d[..., 0])


def to_joint_hint(ctx: HintContext, target_angles: torch.Tensor, use: torch.Tensor) -> torch.Tensor:
    """Absolute link angles for the links in ``use`` -> a joint-space hint theta_h ``(B, n)``.

    Links not in ``use`` keep their current absolute angle.
    """
    current = link_angles(ctx.joints)
    da = torch.where(use, wrap(target_angles - current), torch.zeros_like(current))
    prev = torch.cat([torch.zeros_like(da[:, :1]), da[:, :-1]], dim=1)
    return ctx.theta + ctx.axis_sign * (da - prev)


def link_metric(dtheta: torch.Tensor, axis_sign: torch.Tensor) -> torch.Tensor:
    """``L^T L dtheta`` for a planar chain, ``L`` the map of joint changes to absolute link
    angle changes (``da_k = sum_{j <= k} s_j dtheta_j``): the gradient, in joint space, of
    half the sum of squares of the links' angle errors ``da = L dtheta``.

    A joint-space hint error ``theta_h - theta`` projected on the self-motion is a descent
    direction of ``|theta_h - theta|^2`` with ``theta_h`` held; a hint that sets only some
    links (the others keep their current absolute angle, so its ``theta_h`` moves with
    ``theta``) then has no fixed target in joint space, and the projected step can turn the
    links it sets away from their angles (a folded start: the last link turned the other
    way round, ``docs/safety.md``). This is the descent direction of the links' own angle
    errors, which are fixed where the hint sets them and 0 elsewhere. Where the hint sets
    every link to a reachable pose, both have the same fixed point, ``theta = theta_h``."""
    da = torch.cumsum(axis_sign * dtheta, dim=-1)
    return axis_sign * torch.flip(torch.cumsum(torch.flip(da, [-1]), dim=-1), [-1])


HINTS: dict[str, type[HintGenerator]] = {}


def register_hint(cls: type[HintGenerator]) -> type[HintGenerator]:
    """Class decorator adding a generator to :data:`HINTS` under ``cls.name``."""
    HINTS[cls.name] = cls
    return cls


class HintGenerator(ABC):
    """Base of the hint generators: implement :meth:`link_targets`.

    Class attributes:
        name: registry name.
        arms: the arms it serves, ``"planar"``, ``"spatial"`` or ``"any"`` (chain).
        arms_note: why it serves no others (said when it is refused).
        takes_arm: it is built with the arm (``make_hint(name, arm=arm)``).
        other_arms: the generator used instead for the arms this one does not serve
            (``path`` -> ``path3d``), or ``""``: it is refused there.
    """

    name: ClassVar[str] = ""
    arms: ClassVar[str] = "any"
    arms_note: ClassVar[str] = ""
    takes_arm: ClassVar[bool] = False
    other_arms: ClassVar[str] = ""

    def keep(self, index: torch.Tensor) -> None:  # noqa: B027 (an optional hook)
        """Keep only the episodes ``index`` (the loop cuts finished episodes out of the
        batch). The built-in generators hold no per-episode state; one that does cuts it
        here."""

    @abstractmethod
    def link_targets(self, ctx: HintContext) -> torch.Tensor:
        """``(B, n)`` [rad] absolute angles wanted for the links inside (others ignored)."""

    def __call__(self, ctx: HintContext) -> torch.Tensor:
        """theta_h ``(B, n)`` [rad]."""
        return to_joint_hint(ctx, self.link_targets(ctx), ctx.inside)

    def error(self, ctx: HintContext, dtheta_h: torch.Tensor) -> torch.Tensor:
        """``(B, n)`` [rad] the hint error the controller removes in the null space (eq.
        (7)'s ``y``, up to its gain), from ``dtheta_h = theta_h - theta``: that itself, as
        the paper writes it."""
        return dtheta_h


def hint_for(arm: Any, name: str, **options: Any) -> HintGenerator:
    """The hint generator ``name`` for ``arm``, chosen by what the generators declare
    (:class:`HintGenerator`'s ``arms``): one that does not serve the arm gives way to its
    ``other_arms`` (``path`` is ``path3d`` for a spatial arm) or is refused in one line."""
    if name not in HINTS:
        raise UnknownNameError("hint generator", name, list(HINTS))
    cls = HINTS[name]
    if not arm.served_by(cls.arms):
        if cls.other_arms:
            return hint_for(arm, cls.other_arms, **options)
        note = f" ({cls.arms_note})" if cls.arms_note else ""
        raise ConfigError(f"hint generator {name!r} is for {cls.arms} arms{note} and "
                          f"{arm.name} is {arm.kind}")
    return make_hint(name, arm=arm, **options) if cls.takes_arm else make_hint(name, **options)


def make_hint(name: str, **options: Any) -> HintGenerator:
    """A registered hint generator by name.

    The built-in generators are registered when :mod:`hintik.robot.hints` is imported, which
    importing this module (``hintik.robot.hints.base``) always does first.
    """
    if name not in HINTS:
        raise UnknownNameError("hint generator", name, list(HINTS))
    try:
        return HINTS[name](**options)
    except TypeError as exc:
        raise ConfigError(f"hint generator {name!r}: {exc}") from None
