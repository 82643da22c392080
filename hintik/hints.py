"""Hint generators: theta_h, an approximate collision-free configuration (section 3.1).

Every generator sees only the controller's side of the world: the planned path
(from the sensor), the arm's own kinematics, the diameter d_r and psi_j,max.

* ``path`` (the default): follow-the-leader. The joints of the links inside the
  space are placed on the planned path, from the desired end-effector position
  backward, each at its link's length from the next; a link straddling the mouth
  lies on the backward extension of the first segment. Links still outside keep
  their current absolute angle, as the paper does for the joints the fuzzy
  system gives no value for ("we substitute ... their previous values").
* ``fuzzy-paper`` / ``fuzzy-tuned``: the Sugeno models of section 4.1 (see
  :mod:`hintik.fuzzy`), with the paper's parameters or parameters fitted by gradient.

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
from hintik.planner import Path, Projection, Segments, project

__all__ = [
    "HintContext",
    "HintGenerator",
    "HINTS",
    "register_hint",
    "make_hint",
    "links_inside",
    "inside_from_arc",
    "link_angles",
    "to_joint_hint",
    "PathHint",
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
        segs: ``path``'s :class:`~hintik.planner.Segments`, if already built.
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


def inside_from_arc(arc: torch.Tensor, previous: torch.Tensor | None, hysteresis: float
                    ) -> torch.Tensor:
    """Which links are inside the space, from the arc length of their tips along the path.

    A link counts as inside once its tip (joint j+1; the end-effector for j = n) is
    ``hysteresis`` [m] past the mouth and stops counting only when it is ``hysteresis``
    back before it, so r does not flicker while a joint crosses the mouth. Links are
    ordered: a link is inside only if every later link is.

    Args:
        arc: ``(B, n)`` [m] tips' arc length (negative before the mouth).
        previous: ``(B, n)`` bool or None.

    Returns:
        ``(B, n)`` bool.
    """
    if previous is None:
        inside = arc > hysteresis
    else:
        inside = torch.where(previous, arc > -hysteresis, arc > hysteresis)
    # monotone: inside_j requires inside_{j+1}
    return torch.flip(torch.cummin(torch.flip(inside.int(), [1]), dim=1).values, [1]).bool()


def links_inside(path: Path, joints: torch.Tensor, previous: torch.Tensor | None,
                 hysteresis: float) -> torch.Tensor:
    """:func:`inside_from_arc` for joint positions ``(B, n + 1, 3)`` [m]."""
    return inside_from_arc(project(path, joints[:, 1:]).arc, previous, hysteresis)


def place_behind(
    path: Path | Segments, point: torch.Tensor, arc: torch.Tensor, length: torch.Tensor | float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The point of the path behind ``point`` at Euclidean distance ``length``.

    Searches every planned segment (the first extended backward past the mouth) for
    the intersections of the path with the circle of radius ``length`` around ``point``
    and keeps the one with the largest arc length below ``arc``.

    Args:
        path: the path, or its :class:`~hintik.planner.Segments` (shared within a step).
        point: ``(B, 3)`` [m] on the path at arc length ``arc`` ``(B,)``; length: ``(B,)``
            or one number [m].

    Returns:
        ``(q (B, 3), arc_q (B,))``; where none exists, q lies straight behind ``point``
        along the first segment's direction.
    """
    g = path if isinstance(path, Segments) else Segments.of(path)
    ell = length[:, None] if isinstance(length, torch.Tensor) else length
    w = g.v - point[:, None, :]
    bw = (g.d * w).sum(-1)
    # both circle-line roots; sqrt of a negative discriminant (no intersection) is NaN,
    # which fails every test below
    sq = torch.sqrt(bw * bw - (w * w).sum(-1) + ell * ell)
    t = torch.stack([-bw - sq, sq - bw], dim=-1)  # (B, S, 2)
    a = g.cum[..., None] + t
    ok = (t >= g.t_lo) & (t <= g.t_hi) & (a < (arc - 1e-9)[:, None, None])
    best_arc, kk = torch.where(ok, a, -math.inf).flatten(1).max(-1)
    best_t = t.flatten(1).gather(1, kk[:, None])
    vd = g.vd6.gather(1, (kk >> 1)[:, None, None].expand(-1, 1, 6))[:, 0]  # kk // 2
    q = torch.addcmul(vd[:, :3], best_t, vd[:, 3:])
    found = torch.isfinite(best_arc)
    fallback = point - ell * g.d[:, 0]
    return (torch.where(found[:, None], q, fallback),
            torch.where(found, best_arc, arc - length))


HINTS: dict[str, type[HintGenerator]] = {}


def register_hint(cls: type[HintGenerator]) -> type[HintGenerator]:
    """Class decorator adding a generator to :data:`HINTS` under ``cls.name``."""
    HINTS[cls.name] = cls
    return cls


class HintGenerator(ABC):
    """Base of the hint generators: implement :meth:`link_targets`."""

    name: ClassVar[str] = ""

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


@register_hint
class PathHint(HintGenerator):
    """Follow-the-leader: joints of the links inside placed on the planned path.

    A link that is about to enter is turned toward the entry direction gradually,
    so the hint has no jump when the link's tip crosses the mouth: its weight rises
    smoothly from 0, when the tip is ``approach * a_j`` before the mouth, to 1 at
    the mouth (the links are placed on the first segment's backward extension
    there). Further out, links keep their current angle.

    Args:
        approach: fraction of its length a_j before the mouth at which a link starts
            turning toward the entry direction.
    """

    name = "path"

    def __init__(self, approach: float = 0.5) -> None:
        if not (math.isfinite(approach) and approach > 0):
            raise ConfigError(f"path hint: approach must be positive, got {approach!r}")
        self.approach = float(approach)

    def __call__(self, ctx: HintContext) -> torch.Tensor:
        arc = ctx.tip_projection().arc  # tips of the links
        ramp = self.approach * ctx.link_lengths[None, :]
        x = ((arc + ramp) / ramp).clamp(0.0, 1.0)
        w = x * x * torch.rsub(2 * x, 3.0)  # smoothstep 3x^2 - 2x^3: C1 in the tip's position
        current = link_angles(ctx.joints)
        target = current + w * wrap(self.link_targets(ctx) - current)
        return to_joint_hint(ctx, target, torch.ones_like(ctx.inside))

    def link_targets(self, ctx: HintContext) -> torch.Tensor:
        n = ctx.theta.shape[1]
        tip = ctx.target
        tip_arc = ctx.path.travelled
        g = ctx.segments()
        lengths = ctx.link_lengths.tolist()  # one arm per batch: the same for every episode
        out = []
        for j in range(n - 1, -1, -1):
            base, base_arc = place_behind(g, tip, tip_arc, lengths[j])
            out.append(tip - base)
            tip, tip_arc = base, base_arc
        d = torch.stack(out[::-1], dim=1)
        return torch.atan2(d[..., 1], d[..., 0])


def make_hint(name: str, **options: Any) -> HintGenerator:
    """A registered hint generator by name."""
    import hintik.fuzzy_hints  # noqa: F401  (registers the fuzzy generators)

    if name not in HINTS:
        raise UnknownNameError("hint generator", name, list(HINTS))
    try:
        return HINTS[name](**options)
    except TypeError as exc:
        raise ConfigError(f"hint generator {name!r}: {exc}") from None
