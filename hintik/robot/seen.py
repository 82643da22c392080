"""The robot's memory of the wall points its scans hit, and the exact test of the
guard's :class:`~hintik.robot.guard.Seen` limit against it.

The memory holds, per episode, the hits of the start's survey (kept all episode long)
and of the last K scans (a ring, one scan per planned segment). The test "does a link
come within ``clearance`` of one of them" is exact, but it does not look at every point
every step: it keeps the Q points nearest to the arm and a *slack*, the distance from
the arm of the (Q+1)-th nearest less the clearance. Between two poses every point of a
link moves at most as far as one of its two ends (a point of a rigid segment is a convex
combination of its ends), so while no joint has moved farther than the slack from where
the arm was when the near set was taken, no point outside the set can have come within
the clearance, and testing the Q near points alone gives the same answer as testing all.
A row whose arm moved farther takes a new near set from all its points. A row that took
a new scan merges it into its set: the Q nearest of its near set and the scan's points,
with the slack bounded by what the points outside the old set may have come nearer since
(the old slack less the farthest joint move), so the full set is not read again. The
slack keeps a margin for the rounding of the squared distances (a few eps ``|p|^2``), so
the answer is that of testing every point with the same arithmetic. A pose
moves little between steps, so most steps test Q points, not thousands
(``benchmarks/safety.py`` rows: docs/safety.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from hintik._chunks import row_blocks
from hintik._rows import Rows

__all__ = ["SeenMemory", "point_link_d2"]


def point_link_d2(points: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """``(B, P)`` squared distance from each point ``(B, P, 3)`` to the nearest link of the
    polyline ``joints`` ``(B, J, 3)`` (``J - 1`` segments)."""
    # |p - a - t d|^2 on (B, P, n) arrays from two batched products (no (B, P, n, 3))
    a = joints[:, :-1]  # (B, n, 3)
    d = joints[:, 1:] - a
    rel_d = torch.bmm(points, d.mT) - (a * d).sum(-1)[:, None, :]  # (p - a) . d
    dd = (d * d).sum(-1)[:, None, :]
    rel2 = ((points * points).sum(-1)[..., None] - 2 * torch.bmm(points, a.mT)
            + (a * a).sum(-1)[:, None, :])
    t = (rel_d / dd.clamp_min(1e-24)).clamp(0, 1)
    return (rel2 + t * (t * dd - 2 * rel_d)).amin(-1)


@dataclass
class SeenMemory(Rows):
    """Wall points the robot's scans hit, one row per episode.

    Attributes:
        points: ``(B, S + K * H, 3)`` [m] the survey's S hits, then a ring of the last K
            scans (H rays each); mask: ``(B, S + K * H)`` bool, the rays that hit.
        count: ``(B,)`` long, scans kept so far (the ring's next slot).
        survey, scans, rays: S, K and H.
        near, near_mask: ``(B, Q, 3)``, ``(B, Q)`` the points nearest to the arm when the
            near set was taken; near_slot: ``(B, Q)`` long, their slots in ``points``;
            ref: ``(B, J, 3)`` [m] the joints then; slack: ``(B,)`` [m] how far a joint
            may move from ``ref`` before the set is taken again (-inf: take it at the
            next test).
        fresh: ``(B,)`` long, the slot where a scan remembered since the last test begins
            (-1: none), to be merged into the near set at the next test.
        scale: ``(B,)`` [m^2] the largest ``|p|^2`` of the hits held (never lowered), for
            the rounding margin of the slack.
    """

    points: torch.Tensor
    mask: torch.Tensor
    count: torch.Tensor
    survey: int
    scans: int
    rays: int
    near: torch.Tensor
    near_mask: torch.Tensor
    near_slot: torch.Tensor
    ref: torch.Tensor
    slack: torch.Tensor
    fresh: torch.Tensor
    scale: torch.Tensor

    @classmethod
    def empty(cls, batch: int, scans: int, rays: int, joints: int, *,
              survey: torch.Tensor | None = None, survey_hit: torch.Tensor | None = None,
              quota: int = 16, dtype: torch.dtype = torch.float64,
              device: torch.device | str = "cpu") -> SeenMemory:
        """A memory of ``scans`` scans of ``rays`` rays for arms of ``joints`` frames,
        holding the ``survey`` points ``(B, S, 3)`` (``survey_hit`` ``(B, S)`` those that
        hit) from the start; ``quota``: Q, the near points tested every step."""
        ring = torch.zeros(batch, scans * rays, 3, dtype=dtype, device=device)
        ring_mask = torch.zeros(batch, scans * rays, dtype=torch.bool, device=device)
        S = 0
        if survey is not None:
            assert survey_hit is not None
            S = survey.shape[1]
            ring = torch.cat([survey.to(dtype), ring], 1)
            ring_mask = torch.cat([survey_hit, ring_mask], 1)
        if quota < 1:
            raise ValueError(f"SeenMemory.empty: quota must be >= 1, got {quota}")
        Q = min(quota, ring.shape[1])
        return cls(points=ring, mask=ring_mask,
                   count=torch.zeros(batch, dtype=torch.long, device=device),
                   survey=S, scans=scans, rays=rays,
                   near=torch.zeros(batch, Q, 3, dtype=dtype, device=device),
                   near_mask=torch.zeros(batch, Q, dtype=torch.bool, device=device),
                   near_slot=torch.zeros(batch, Q, dtype=torch.long, device=device),
                   ref=torch.zeros(batch, joints, 3, dtype=dtype, device=device),
                   slack=torch.full((batch,), -math.inf, dtype=dtype, device=device),
                   fresh=torch.full((batch,), -1, dtype=torch.long, device=device),
                   scale=_hit_scale(ring, ring_mask))

    def remember(self, points: torch.Tensor, hit: torch.Tensor, index: torch.Tensor) -> None:
        """Keep the hits of a scan (``(B', H, 3)`` points, ``(B', H)`` hit) of the episodes
        ``index`` in place of their oldest; the next test merges them into the near set
        (a second scan before that test: the set is taken again from all points)."""
        H = points.shape[1]
        if H != self.rays:
            raise ValueError(f"SeenMemory.remember: a scan of {H} rays, the memory's hold "
                             f"{self.rays}")
        start = self.survey + (self.count[index] % self.scans) * H  # (B',)
        slot = start[:, None] + torch.arange(H, device=index.device)
        rows = index[:, None].expand(-1, H)
        # in place: the memory owns its arrays (a cut copies them), and at large B they
        # are the largest of the loop's (B x 2,000 points): a copy per scan cost more than
        # the scan
        points = points.to(self.points.dtype)
        self.points.index_put_((rows, slot), points)
        self.mask.index_put_((rows, slot), hit)
        self.count.index_add_(0, index, torch.ones_like(index))
        self.scale.index_put_((index,), torch.maximum(self.scale[index], _hit_scale(points, hit)))
        # the overwritten scan's points leave the near set
        ns = self.near_slot[index]
        gone = (ns >= start[:, None]) & (ns < start[:, None] + H)
        self.near_mask.index_put_((index,), self.near_mask[index] & ~gone)
        twice = self.fresh[index] >= 0
        self.slack.index_put_((index,), torch.where(twice, -math.inf, self.slack[index]))
        self.fresh.index_put_((index,), torch.where(twice, -1, start))

    def within(self, joints: torch.Tensor, clearance: float) -> torch.Tensor:
        """``(B,)`` bool: a link of the arm at ``joints`` ``(B, J, 3)`` comes within
        ``clearance`` [m] of a remembered point; exact (the near sets are renewed where
        the arm moved farther than their slack, and merged with new scans)."""
        move = torch.linalg.vector_norm(joints - self.ref, dim=-1).amax(-1)
        stale = ~(move <= self.slack)
        fresh = self.fresh >= 0
        redo = stale | fresh
        if bool(redo.any()):
            if bool(stale.any()):
                self._renew(torch.nonzero(stale).squeeze(1), joints, clearance)
            merge = fresh & ~stale
            if bool(merge.any()):
                self._merge(torch.nonzero(merge).squeeze(1), joints, clearance, move)
            self.fresh = self.fresh.masked_fill(fresh, -1)
        blocks = self._blocks(joints.shape[0], self.near.shape[1], joints)
        if len(blocks) == 1:
            return _any_within(self.near, self.near_mask, joints, clearance)
        return torch.cat([_any_within(self.near[sl], self.near_mask[sl], joints[sl], clearance)
                          for sl in blocks])

    def _blocks(self, rows: int, points: int, joints: torch.Tensor) -> list[slice]:
        """Cache-sized blocks of ``rows`` rows of (points, links) tables (one on a GPU)."""
        row_bytes = points * (joints.shape[1] - 1) * self.points.element_size()
        cpu = self.points.device.type == "cpu"
        return row_blocks(rows, row_bytes, None if cpu else 0)

    def _take(self, idx: torch.Tensor, jt: torch.Tensor, pts: torch.Tensor,
              slots: torch.Tensor, d2: torch.Tensor, clearance: float,
              bound: torch.Tensor | None) -> None:
        """Make the Q nearest of the candidates ``pts`` ``(B', C, 3)`` (their slots, their
        squared distances ``d2``, inf where not a point) the near sets of the rows ``idx``
        at ``jt``; ``bound``: ``(B',)`` [m] a lower bound on the distance of every point
        not among the candidates (None: every point is one)."""
        Q = self.near.shape[1]
        k = min(Q + 1, d2.shape[1])
        vals, order = torch.topk(d2, k, dim=1, largest=False, sorted=True)
        pick = order[:, :Q]
        self.near.index_put_((idx,), torch.gather(pts, 1, pick[..., None].expand(-1, -1, 3)))
        self.near_mask.index_put_((idx,), torch.isfinite(vals[:, :Q]))
        self.near_slot.index_put_((idx,), torch.gather(slots, 1, pick))
        self.ref.index_put_((idx,), jt)
        # the (Q+1)-th nearest may come this much nearer before it is within the clearance,
        # less a rounding margin: the squared distances are sums of terms up to
        # r^2 = max(|p|^2, |joint|^2), so their error is a few eps r^2, which at the
        # clearance is eps r^2 / (2 clearance) in distance (a joint at inf or NaN: the
        # slack is -inf or NaN, and the row is renewed at the next test)
        beyond = vals[:, Q].sqrt() if k > Q else torch.full_like(vals[:, 0], math.inf)
        if bound is not None:
            beyond = torch.minimum(beyond, bound)
        r2 = torch.maximum(self.scale[idx], (jt * jt).sum(-1).amax(-1))
        margin = (32 * torch.finfo(jt.dtype).eps / clearance) * r2
        self.slack.index_put_((idx,), beyond - clearance - margin)

    def _renew(self, idx: torch.Tensor, joints: torch.Tensor, clearance: float) -> None:
        """Take the near sets of the rows ``idx`` from all their points at ``joints``, on
        cache-sized blocks of rows (the (rows, points, links) tables of a whole batch
        are hundreds of MB at B = 4096: 3x faster in blocks)."""
        P = self.points.shape[1]
        for sl in self._blocks(idx.shape[0], P, joints):
            rows = idx[sl]
            jt, pts = joints[rows], self.points[rows]
            d2 = point_link_d2(pts, jt).masked_fill(~self.mask[rows], math.inf)
            slots = torch.arange(P, device=idx.device).expand(rows.shape[0], -1)
            self._take(rows, jt, pts, slots, d2, clearance, None)

    def _merge(self, idx: torch.Tensor, joints: torch.Tensor, clearance: float,
               move: torch.Tensor) -> None:
        """Merge the fresh scans of the rows ``idx`` (not stale) into their near sets.

        A point outside the old set was at least ``slack + clearance`` from the arm at
        ``ref``; no point of a link has moved farther than ``move`` since, so it is at
        least ``slack + clearance - move`` from the arm now: the new slack is the lesser
        of that and the (Q+1)-th nearest candidate's distance, less the clearance.
        """
        H = self.rays
        jt = joints[idx]
        slots = torch.cat([self.near_slot[idx], self.fresh[idx, None]
                           + torch.arange(H, device=idx.device)], 1)
        rows = idx[:, None].expand_as(slots)
        pts = self.points[rows, slots]
        ok = torch.cat([self.near_mask[idx], self.mask[rows[:, -H:], slots[:, -H:]]], 1)
        d2 = point_link_d2(pts, jt).masked_fill(~ok, math.inf)
        bound = self.slack[idx] + clearance - move[idx]
        self._take(idx, jt, pts, slots, d2, clearance, bound)


def _hit_scale(points: torch.Tensor, hit: torch.Tensor) -> torch.Tensor:
    """``(B,)`` the largest ``|p|^2`` of the hits ``points`` ``(B, P, 3)`` (0 if none)."""
    if points.shape[1] == 0:
        return points.new_zeros(points.shape[0])
    return torch.where(hit, (points * points).sum(-1), 0.0).amax(-1)


def _any_within(near: torch.Tensor, mask: torch.Tensor, joints: torch.Tensor,
                clearance: float) -> torch.Tensor:
    """``(B,)`` bool: a valid point of ``near`` ``(B, Q, 3)`` (``mask``) lies within
    ``clearance`` of a link of ``joints``."""
    d2 = point_link_d2(near, joints).masked_fill(~mask, math.inf)
    return d2.amin(-1) < clearance ** 2
