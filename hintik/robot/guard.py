"""The guard: limits a candidate joint step must respect, composed per episode.

The paper has no guard; hintik adds one so that an episode stops ``blocked`` (with a
reason) rather than follow a step that would break the method's own assumptions. It
decides from the arm's own model, the plan and d_r only, never from the walls (the
robot side of Fig. 3). Each limit answers, per episode, whether a candidate step
violates it; :class:`Guard` composes them in priority order: the reason of a blocked
episode is that of the first limit in the list it violates.

* :class:`Reach` (``reach``): p_d is farther from the first joint than the arm reaches,
  or the step is too big or misses p_d because the task alone (the damped
  pseudoinverse step toward p_d) needs more than one joint step allows: the end of the
  reach, near a singular configuration, told apart from a controller's own large step;
* :class:`JointStep` (``joint_step``): a joint would move more than ``max_step``;
* :class:`JointLimits` (``joint_limit``): a joint would leave its limits;
* :class:`Tracking` (``tracking``): the step would leave the end-effector more than
  ``tol`` from p_d;
* :class:`Cone` (``cone``): eq. (3) generalised. A link of length a_j pivoting on the
  path at psi_j,max reaches ``d_r / 2`` from it, so every point of a link past the mouth
  (arc > 0, or past the mouth the scans located: ``RunConfig.locate_mouth``) must stay
  within ``margin * d_r / 2`` of the planned path;
* :class:`Opening` (``cone`` too: the mouth is the base of the first cone): a link that
  crosses the mouth (the path's start) must cross it within ``margin * d_r / 2`` of the
  start, through the opening, not beside the tube where only the walls' backs are.

* :class:`Seen` (``clearance``): no link within one ray spacing of a wall point the
  robot's recent scans hit (its own measurements, kept for as many segments as its
  links can still be beside).

The planner's own stops (``no_opening`` at the mouth, ``dead_end`` inside: no way on in
the scan, or only into a wall within the arm's corridor; ``sharp_turn``: a way on that
turns more sharply than the arm can follow) are not limits of a step; the loop's
planning stage sets them.

**Limits of your own.** Subclass :class:`Limit`: give it a ``reason`` and a
:meth:`~Limit.violated` over the :class:`Candidate` step, and pass instances as
``limits=[...]`` to :class:`~hintik.robot.online.OnlineIK` or :func:`hintik.simulate`.
They are checked after hintik's own limits, on every candidate step (the backoff's tries
too); an episode whose step breaks one, and no built-in limit, ends ``blocked`` with its
``reason``. Write ``violated`` as batched tensor operations with no host sync (no
``.item()``, no branch on a tensor's value), so that it runs on any device and batch::

    class KeepOut(hintik.Limit):  # no link may enter the box lo..hi [m]
        reason = "keep_out"

        def __init__(self, lo, hi):
            self.lo, self.hi = torch.tensor(lo), torch.tensor(hi)

        def violated(self, c):  # points along every link (segments between joints)
            a, b = c.joints[:, :-1, None], c.joints[:, 1:, None]
            s = torch.linspace(0, 1, 33, dtype=a.dtype, device=a.device)[:, None]
            p = a + s * (b - a)  # (B, n, 33, 3)
            lo, hi = self.lo.to(p), self.hi.to(p)
            return ((p >= lo) & (p <= hi)).all(-1).flatten(1).any(-1)

**The backoff.** Where the guard refuses a step it can try it again with the step's
self-motion halved (:meth:`Guard.decide`, ``RunConfig.backoff`` tries): the end-effector
still follows p_d and the hint's reconfiguration gives way.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar, Protocol, TypeVar

import torch

from hintik.errors import ConfigError
from hintik.robot.linalg import damped_pinv
from hintik.robot.planner import Projection
from hintik.robot.seen import SeenMemory
from hintik.robot.status import STATUS, add_reason

__all__ = ["Candidate", "Limit", "Reach", "JointStep", "JointLimits", "Tracking", "Cone",
           "Opening", "Seen", "Guard", "user_limits"]


@dataclass
class Candidate:
    """A candidate joint step, and what the robot side knows of where it leads.

    Attributes:
        dtheta: ``(B, n)`` [rad] the step (zero on rows that do not move).
        theta: ``(B, n)`` [rad] theta + dtheta.
        ee: ``(B, 3)`` [m] the end-effector after the step (the arm's own model).
        target: ``(B, 3)`` [m] p_d.
        jacobian: ``(B, m, n)`` task rows of the Jacobian before the step.
        dp: ``(B, m)`` [m] p_d - p before the step.
        out_of_reach: ``(B,)`` bool, p_d is beyond the arm's reach.
        links: projection on the planned path of ``K`` points along every link after the
            step, ``(B, n * K)`` fields, link by link, each link's tip last; or ``None``
            where no limit needs it.
        diameter: ``(B,)`` [m] d_r, the space's diameter as the robot knows it.
        joints: ``(B, n + 1, 3)`` [m] the joints and the end-effector after the step.
        seen: the wall points the robot's scans hit (:class:`Seen`), or ``None``.
        mouth: ``(B,)`` [m] the arc along the path where the scans put the mouth
            (``RunConfig.locate_mouth``; :class:`Cone` and :class:`Opening` start there),
            or ``None``: at the path's start.
    """

    dtheta: torch.Tensor
    theta: torch.Tensor
    ee: torch.Tensor
    target: torch.Tensor
    jacobian: torch.Tensor
    dp: torch.Tensor
    out_of_reach: torch.Tensor
    links: Projection | None = None
    diameter: torch.Tensor | None = None
    joints: torch.Tensor | None = None
    seen: SeenMemory | None = None
    mouth: torch.Tensor | None = None

    @cached_property
    def largest_step(self) -> torch.Tensor:
        """``(B,)`` [rad] max_j |dtheta_j|."""
        return self.dtheta.abs().amax(-1)

    @cached_property
    def tracking_error(self) -> torch.Tensor:
        """``(B,)`` [m] |p_d - p| after the step."""
        return torch.linalg.vector_norm(self.target - self.ee, dim=-1)

    def past_mouth(self, arc: torch.Tensor) -> torch.Tensor:
        """``arc`` (``(B, ...)``) less the mouth's arc: > 0 past the mouth."""
        if self.mouth is None:
            return arc
        return arc - self.mouth.reshape(-1, *([1] * (arc.dim() - 1)))

    def link_fields(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``arc``, ``side`` and ``dist`` of the link points, each ``(B, n, K)``."""
        if self.links is None:
            raise ValueError("this candidate carries no projection of its links")
        B, n = self.theta.shape
        pr = self.links
        return pr.arc.reshape(B, n, -1), pr.side.reshape(B, n, -1), pr.dist.reshape(B, n, -1)


class Limit(ABC):
    """A condition on a candidate step; ``reason`` names it when it stops an episode.

    Subclasses set ``reason`` (a short name, reported as the episode's ``reason`` when it
    ends ``blocked``: letters, digits and ``_``) and implement :meth:`violated`. The
    candidate carries at least the joint angles after the step (``theta``), the joints'
    and end-effector's positions (``joints``, ``ee``), the step itself (``dtheta``) and
    p_d (``target``); see :class:`Candidate`. See the module's docstring for an example.
    """

    reason: ClassVar[str]

    @abstractmethod
    def violated(self, c: Candidate) -> torch.Tensor:
        """``(B,)`` bool: True where the candidate step breaks this limit."""

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in vars(self).items())
        return f"{type(self).__name__}({args})"


class JointStep(Limit):
    """No joint moves more than ``max_step`` [rad] in one step."""

    reason = "joint_step"

    def __init__(self, max_step: float) -> None:
        self.max_step = max_step

    def violated(self, c: Candidate) -> torch.Tensor:
        return c.largest_step > self.max_step


class Tracking(Limit):
    """The end-effector ends the step within ``tol`` [m] of p_d."""

    reason = "tracking"

    def __init__(self, tol: float) -> None:
        self.tol = tol

    def violated(self, c: Candidate) -> torch.Tensor:
        return c.tracking_error > self.tol


class JointLimits(Limit):
    """Every joint stays within its limits ``lower``, ``upper`` (``(n,)`` [rad])."""

    reason = "joint_limit"

    def __init__(self, lower: torch.Tensor, upper: torch.Tensor) -> None:
        self.lower, self.upper = lower, upper

    def violated(self, c: Candidate) -> torch.Tensor:
        return ((c.theta < self.lower) | (c.theta > self.upper)).any(-1)


class Reach(Limit):
    """p_d within reach, and not past what one step of the task alone can follow.

    Args:
        max_step: [rad] the joint step limit; with ``tol`` [m], the tracking limit. Where
            the candidate breaks either and the damped pseudoinverse step toward p_d alone
            is larger than ``max_step``, the arm is at the end of its reach. ``None`` for
            both: only ``out_of_reach`` counts (an unguarded run).
    """

    reason = "reach"

    def __init__(self, max_step: float | None = None, tol: float | None = None) -> None:
        self.max_step, self.tol = max_step, tol

    def violated(self, c: Candidate) -> torch.Tensor:
        if self.max_step is None or self.tol is None:
            return c.out_of_reach
        hard = (c.largest_step > self.max_step) | (c.tracking_error > self.tol)
        if not bool(hard.any()):
            return c.out_of_reach
        task_only = (damped_pinv(c.jacobian) @ c.dp[..., None])[..., 0]
        return c.out_of_reach | (hard & (task_only.abs().amax(-1) > self.max_step))


class Cone(Limit):
    """Every point of a link past the mouth within ``margin * d_r / 2`` of the path."""

    reason = "cone"

    def __init__(self, margin: float) -> None:
        self.margin = margin

    def violated(self, c: Candidate) -> torch.Tensor:
        arc, _, dist = c.link_fields()
        assert c.diameter is not None
        lim = self.margin * c.diameter[:, None] / 2
        return (dist.masked_fill(c.past_mouth(arc) <= 0, 0.0).amax(-1) > lim).any(-1)


class Opening(Limit):
    """A link crossing the mouth crosses it within ``margin * d_r / 2`` of the path's start.

    Reported as ``cone``: the opening is the base of the first link's cone.

    Args:
        margin: the cone margin.
        planar: the arm moves in the plane of the path: the crossing's offset is
            interpolated from the signed side of the path, exactly. Otherwise from the
            distance to the path's line, which is convex along a link: the interpolated
            value is an upper bound of the crossing's true offset (conservative).
    """

    reason = "cone"

    def __init__(self, margin: float, planar: bool = True) -> None:
        self.margin = margin
        self.planar = planar

    def violated(self, c: Candidate) -> torch.Tensor:
        arc, side, dist = c.link_fields()
        assert c.diameter is not None
        lim = self.margin * c.diameter[:, None] / 2
        arc = c.past_mouth(arc)
        a0, a1 = arc[..., :-1], arc[..., 1:]
        crosses = (a0 <= 0) != (a1 <= 0)
        f = (-a0 / torch.where(crosses, a1 - a0, torch.ones_like(a0))).clamp(0, 1)
        off = side if self.planar else dist
        lateral = off[..., :-1] + f * (off[..., 1:] - off[..., :-1])
        return (crosses & (lateral.abs() > lim[..., None])).flatten(1).any(-1)


class Seen(Limit):
    """No link comes within ``clearance`` [m] of a wall point the recent scans hit.

    The robot's own measurements, not a map: the hit points of its last scans (one per
    segment, as many as the arm's links can still be beside). Neighbouring rays' hits
    are at most ``max_range * step`` apart, so a wall between them lies at most half that
    nearer a link than both: the default clearance, one ray spacing at the maximum range,
    keeps the link off the wall. Reported as ``clearance``.
    """

    reason = "clearance"

    def __init__(self, clearance: float) -> None:
        self.clearance = clearance

    def violated(self, c: Candidate) -> torch.Tensor:
        if c.joints is None or c.seen is None:
            return torch.zeros(c.dtheta.shape[0], dtype=torch.bool, device=c.dtheta.device)
        return c.seen.within(c.joints, self.clearance)


def user_limits(limits: Any) -> tuple[Limit, ...]:
    """``limits`` (a sequence of :class:`Limit` instances, or None) checked: one clear
    :class:`~hintik.errors.ConfigError` naming the first that is not usable."""
    if limits is None:
        return ()
    if isinstance(limits, Limit) or not isinstance(limits, Sequence):
        raise ConfigError(f"limits must be a list of hintik.Limit instances, got "
                          f"{type(limits).__name__}")
    for i, lim in enumerate(limits):
        if not isinstance(lim, Limit):
            raise ConfigError(f"limits[{i}] must be an instance of a hintik.Limit "
                              f"subclass, got {type(lim).__name__}")
        reason = getattr(lim, "reason", None)
        if not (isinstance(reason, str) and reason.isidentifier() and reason not in STATUS):
            raise ConfigError(f"limits[{i}] ({type(lim).__name__}): reason must be a name "
                              f"(letters, digits, _) other than a status, got {reason!r}")
    return tuple(limits)


class _Proposed(Protocol):
    """A proposal the guard decides on: it holds the candidate ``step``."""

    @property
    def step(self) -> Candidate: ...


P = TypeVar("P", bound=_Proposed)


class Guard:
    """Limits in priority order; :meth:`check` gives each episode the first one it breaks.

    Args:
        limits: the limits, the one whose reason wins first.
        backoff: where a step is refused, try it this many times again with its
            self-motion halved each time (:meth:`decide`); 0: refuse at once.
    """

    def __init__(self, limits: Sequence[Limit], backoff: int = 0) -> None:
        self.limits = tuple(limits)
        self.backoff = backoff
        self._tables: tuple[torch.Tensor, torch.Tensor] | None = None

    def __repr__(self) -> str:
        return f"Guard({list(self.limits)!r}, backoff={self.backoff})"

    def _rank_tables(self, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """``(L, 1)`` ranks, the first limit highest (L), and the reason code of each rank
        (rank 0: none broken)."""
        if self._tables is None or self._tables[0].device != device:
            L = len(self.limits)
            rank = torch.arange(L, 0, -1, device=device)[:, None]
            codes = [0] + [add_reason(lim.reason) for lim in reversed(self.limits)]
            self._tables = rank, torch.tensor(codes, device=device)
        return self._tables

    def check(self, c: Candidate) -> torch.Tensor:
        """``(B,)`` long: the code (:data:`hintik.robot.status.REASONS`) of the first limit each
        episode's candidate breaks, 0 where it breaks none."""
        if not self.limits:
            return torch.zeros(c.dtheta.shape[0], dtype=torch.long, device=c.dtheta.device)
        rank, codes = self._rank_tables(c.dtheta.device)
        bad = torch.stack([_answer(lim, lim.violated(c), c) for lim in self.limits])  # (L, B)
        return codes[(bad * rank).amax(0)]

    def decide(self, prop: P, eligible: torch.Tensor,
               propose: Callable[[torch.Tensor], P]) -> tuple[P, torch.Tensor]:
        """The guard's answer to a proposal, with the backoff where it refuses one.

        Where the guard refuses an ``eligible`` row's step (``(B,)`` bool: running, with a
        usable step), the same step is tried again with its self-motion halved, up to
        :attr:`backoff` times, and the first try the guard accepts is taken. The step is
        split into its task part ``J^+ J dtheta`` (what moves the end-effector, to first
        order) and its self-motion ``(I - J^+ J) dtheta`` (the hint's reconfiguration);
        only the self-motion is scaled, by 1/2, 1/4, ... So the end-effector still follows
        p_d, and what the self-motion costs at second order (the end-effector's drift from
        a large self-motion near a singular pose, the common cause of ``tracking`` in an
        entrance from a folded start) falls about fourfold each time (its cross term with
        the task part twofold). ``J^+`` is ``torch.linalg.pinv`` (SVD, its default
        tolerance): at an exactly singular pose (a singular value below ``max(m, n)`` ulps
        of the largest) the direction the task has lost counts as self-motion. Every try
        is checked by the whole guard, as the step itself was. The rows whose step was
        accepted keep it bit for bit (their rows of every try are that step); those
        refused at every try keep the first refusal's reason.

        Args:
            prop: the proposal (its ``step``: the :class:`Candidate`).
            eligible: ``(B,)`` bool, the rows the guard may refuse and back off.
            propose: the proposal of another joint step ``(B, n)``.

        Returns:
            The proposal taken and ``(B,)`` long, the reason codes (0: accepted).
        """
        why = self.check(prop.step)
        refused = eligible & (why > 0)
        if not self.backoff or not bool(refused.any()):
            return prop, why
        dth, J = prop.step.dtheta, prop.step.jacobian
        # only the refused rows' Jacobians (an unused row may hold anything, even NaN)
        Jr = torch.where(refused[:, None, None], J, 0.0)
        task = (torch.linalg.pinv(Jr) @ (Jr @ dth[..., None]))[..., 0]
        null = dth - task
        for k in range(1, self.backoff + 1):
            # the rows accepted so far keep the step they were accepted with
            dth = torch.where(refused[:, None], task + 0.5**k * null, dth)
            prop = propose(dth)
            take = refused & (self.check(prop.step) == 0)
            why = torch.where(take, 0, why)
            refused = refused & ~take
            if not bool(refused.any()):
                break
        return prop, why

    @classmethod
    def standard(cls, *, max_step: float, tol: float, lower: torch.Tensor,
                 upper: torch.Tensor, cone_margin: float | None,
                 seen_clearance: float | None = None, planar: bool = True,
                 extra: Sequence[Limit] = (), backoff: int = 0) -> Guard:
        """hintik's guard: reach, joint step, joint limits, tracking, then (for hint
        controllers, ``cone_margin`` given) the cone and the opening, then (with
        ``seen_clearance``) the clearance from what the scans saw, then the ``extra``
        limits (a user's). ``planar``: the arm is planar (the opening's exact 2-D test);
        ``backoff``: the tries of :meth:`decide`."""
        limits: list[Limit] = [Reach(max_step, tol), JointStep(max_step),
                               JointLimits(lower, upper), Tracking(tol)]
        if cone_margin is not None:
            limits += [Cone(cone_margin), Opening(cone_margin, planar)]
            if seen_clearance is not None:
                limits.append(Seen(seen_clearance))
        return cls([*limits, *extra], backoff=backoff)

    @classmethod
    def unguarded(cls, extra: Sequence[Limit] = ()) -> Guard:
        """Only the arm's reach (and the ``extra`` limits a user gave): how the paper's
        variants run (``RunConfig(guard=False)``)."""
        return cls([Reach(), *extra])


def _answer(lim: Limit, v: Any, c: Candidate) -> torch.Tensor:
    """``v``, the answer of ``lim.violated(c)``, checked: ``(B,)`` bool (its shape and
    type only: no host sync)."""
    B = c.dtheta.shape[0]
    if not (isinstance(v, torch.Tensor) and v.dtype == torch.bool and tuple(v.shape) == (B,)):
        what = (f"a {v.dtype} tensor of shape {tuple(v.shape)}" if isinstance(v, torch.Tensor)
                else type(v).__name__)
        raise ConfigError(f"limit {type(lim).__name__} ({lim.reason!r}): violated() must "
                          f"return a ({B},) bool tensor, got {what}")
    return v
