"""The robot's memory of the wall points its scans hit, and the exact test of the
guard's :class:`~hintik.guard.Seen` limit against it.

The memory holds, per episode, the hits of the start's survey (kept all episode long)
and of the last K scans (a ring, one scan per planned segment). The test "does a link
come within ``clearance`` of one of them" is exact, but it does not look at every point
every step: it keeps the Q points nearest to the arm and a *slack*, the distance from
the arm of the (Q+1)-th nearest less the clearance. Between two poses every point of a
link moves at most as far as one of its two ends (a point of a rigid segment is a convex
combination of its ends), so while no joint has moved farther than the slack from where
the arm was when the near set was taken, no point outside the set can have come within
the clearance, and testing the Q near points alone gives the same answer as testing all.
A row whose arm moved farther, or which took a new scan, takes a new near set from all
its points. A pose moves little between steps, so most steps test Q points, not
thousands (``benchmarks/safety.py`` rows: docs/safety.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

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
        survey, scans: S and K.
        near, near_mask: ``(B, Q, 3)``, ``(B, Q)`` the points nearest to the arm when the
            near set was taken; ref: ``(B, J, 3)`` [m] the joints then; slack: ``(B,)``
            [m] how far a joint may move from ``ref`` before the set is taken again
            (-inf: take it at the next test).
    """

    points: torch.Tensor
    mask: torch.Tensor
    count: torch.Tensor
    survey: int
    scans: int
    near: torch.Tensor
    near_mask: torch.Tensor
    ref: torch.Tensor
    slack: torch.Tensor

    @classmethod
    def empty(cls, batch: int, scans: int, rays: int, joints: int, *,
              survey: torch.Tensor | None = None, survey_hit: torch.Tensor | None = None,
              quota: int = 48, dtype: torch.dtype = torch.float64,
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
        Q = min(quota, ring.shape[1])
        return cls(points=ring, mask=ring_mask,
                   count=torch.zeros(batch, dtype=torch.long, device=device),
                   survey=S, scans=scans,
                   near=torch.zeros(batch, Q, 3, dtype=dtype, device=device),
                   near_mask=torch.zeros(batch, Q, dtype=torch.bool, device=device),
                   ref=torch.zeros(batch, joints, 3, dtype=dtype, device=device),
                   slack=torch.full((batch,), -math.inf, dtype=dtype, device=device))

    def remember(self, points: torch.Tensor, hit: torch.Tensor, index: torch.Tensor) -> None:
        """Keep the hits of a scan (``(B', H, 3)`` points, ``(B', H)`` hit) of the episodes
        ``index`` in place of their oldest; their near set is taken again."""
        H = points.shape[1]
        slot = self.survey + (self.count[index] % self.scans)[:, None] * H + torch.arange(
            H, device=index.device)
        rows = index[:, None].expand(-1, H)
        self.points = self.points.index_put((rows, slot), points.to(self.points.dtype))
        self.mask = self.mask.index_put((rows, slot), hit)
        self.count = self.count.index_add(0, index, torch.ones_like(index))
        self.slack = self.slack.index_fill(0, index, -math.inf)

    def within(self, joints: torch.Tensor, clearance: float) -> torch.Tensor:
        """``(B,)`` bool: a link of the arm at ``joints`` ``(B, J, 3)`` comes within
        ``clearance`` [m] of a remembered point; exact (the near sets are renewed where
        the arm moved farther than their slack)."""
        move = torch.linalg.vector_norm(joints - self.ref, dim=-1).amax(-1)
        stale = ~(move <= self.slack)
        if bool(stale.any()):
            self._renew(torch.nonzero(stale).squeeze(1), joints, clearance)
        d2 = point_link_d2(self.near, joints).masked_fill(~self.near_mask, math.inf)
        return d2.amin(-1) < clearance ** 2

    def _renew(self, idx: torch.Tensor, joints: torch.Tensor, clearance: float) -> None:
        """Take the near sets of the rows ``idx`` from all their points at ``joints``."""
        jt, pts = joints[idx], self.points[idx]
        d2 = point_link_d2(pts, jt).masked_fill(~self.mask[idx], math.inf)
        Q = self.near.shape[1]
        k = min(Q + 1, d2.shape[1])
        vals, order = torch.topk(d2, k, dim=1, largest=False, sorted=True)
        pick = order[:, :Q]
        self.near = self.near.index_put((idx,), torch.gather(
            pts, 1, pick[..., None].expand(-1, -1, 3)))
        self.near_mask = self.near_mask.index_put((idx,), torch.isfinite(vals[:, :Q]))
        self.ref = self.ref.index_put((idx,), jt)
        # the (Q+1)-th nearest may come this much nearer before it is within the clearance
        beyond = vals[:, Q].sqrt() if k > Q else torch.full_like(vals[:, 0], math.inf)
        self.slack = self.slack.index_put((idx,), beyond - clearance)
