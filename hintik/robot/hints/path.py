"""The geometric hint ``path`` (the default) and its helpers (section 3.1).

Follow-the-leader: the joints of the links inside the space are placed on the
planned path, from the desired end-effector position backward, each at its link's
length from the next; a link straddling the mouth lies on the backward extension of
the first segment. Links still outside keep their current absolute angle, as the
paper does for the joints the fuzzy system gives no value for ("we substitute ...
their previous values").

The conversion of link angles to a joint-space hint is common to every generator
(:mod:`hintik.robot.hints.base`).
"""

from __future__ import annotations

import math

import torch

from hintik.errors import ConfigError
from hintik.robot.hints.base import (
    HintContext,
    HintGenerator,
    link_angles,
    link_metric,
    register_hint,
    to_joint_hint,
    wrap,
)
from hintik.robot.planner import Path, Segments

__all__ = ["inside_from_arc", "place_behind", "PathHint"]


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


def place_behind(
    path: Path | Segments, point: torch.Tensor, arc: torch.Tensor, length: torch.Tensor | float
) -> tuple[torch.Tensor, torch.Tensor]:
    """The point of the path behind ``point`` at Euclidean distance ``length``.

    Searches every planned segment (the first extended backward past the mouth) for
    the intersections of the path with the circle of radius ``length`` around ``point``
    and keeps the one with the largest arc length below ``arc``.

    Args:
        path: the path, or its :class:`~hintik.robot.planner.Segments` (shared within a step).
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


@register_hint
class PathHint(HintGenerator):
    """Follow-the-leader: joints of the links inside placed on the planned path (a planar
    arm; a spatial arm's ``path`` is :class:`~hintik.robot.hints.spatial.SpatialPathHint`).

    A link that is about to enter is turned toward the entry direction gradually,
    so the hint has no jump when the link's tip crosses the mouth: its weight rises
    smoothly from 0, when the tip is ``approach * a_j`` before the mouth, to 1 at
    the mouth (the links are placed on the first segment's backward extension
    there). Further out, links keep their current angle.

    Args:
        approach: fraction of its length a_j before the mouth at which a link starts
            turning toward the entry direction.
        metric: the hint error the controller is given (:meth:`error`): ``"link"`` (the
            default), the descent direction of the links' angle errors
            (:func:`~hintik.robot.hints.base.link_metric`), or ``"joint"``, ``theta_h - theta``.
            The hint sets link angles, and the links it does not set follow the arm, so
            ``theta_h`` is no fixed target in joint space: from a folded start outside
            the mouth, the joint error's self-motion turned the last link away from the
            way in and the arm stopped there (``docs/safety.md``).
    """

    name = "path"
    arms = "planar"
    other_arms = "path3d"

    def __init__(self, approach: float = 0.5, metric: str = "link") -> None:
        if not (math.isfinite(approach) and approach > 0):
            raise ConfigError(f"path hint: approach must be positive, got {approach!r}")
        if metric not in ("link", "joint"):
            raise ConfigError(f"path hint: metric must be 'link' or 'joint', got {metric!r}")
        self.approach = float(approach)
        self.metric = metric

    def error(self, ctx: HintContext, dtheta_h: torch.Tensor) -> torch.Tensor:
        return link_metric(dtheta_h, ctx.axis_sign) if self.metric == "link" else dtheta_h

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
