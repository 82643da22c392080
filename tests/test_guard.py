"""The guard's limits, one by one on hand-built candidates, and their composition."""

from __future__ import annotations

import math

import pytest
import torch

from hintik.robot.guard import (
    Candidate,
    Cone,
    Guard,
    JointLimits,
    JointStep,
    Opening,
    Reach,
    Tracking,
)
from hintik.robot.planner import Projection
from hintik.robot.status import REASONS

T = torch.float64


def cand(dtheta, *, ee=None, target=None, J=None, dp=None, far=None, links=None, d=None):
    """A candidate from a rest pose of zeros; unspecified fields are harmless."""
    dth = torch.tensor(dtheta, dtype=T)
    B, n = dth.shape
    ee = torch.zeros(B, 3, dtype=T) if ee is None else torch.tensor(ee, dtype=T)
    target = ee.clone() if target is None else torch.tensor(target, dtype=T)
    J = torch.eye(2, n, dtype=T).expand(B, 2, n) if J is None else torch.tensor(J, dtype=T)
    dp = torch.zeros(B, 2, dtype=T) if dp is None else torch.tensor(dp, dtype=T)
    far = torch.zeros(B, dtype=torch.bool) if far is None else torch.tensor(far)
    diam = None if d is None else torch.tensor(d, dtype=T)
    return Candidate(dtheta=dth, theta=dth.clone(), ee=ee, target=target, jacobian=J, dp=dp,
                     out_of_reach=far, links=links, diameter=diam)


def proj(arc, side):
    """A projection of hand-chosen link points ``(B, n, K)``: dist = |side| (a straight
    path, points beside it)."""
    arc = torch.tensor(arc, dtype=T)
    side = torch.tensor(side, dtype=T)
    B = arc.shape[0]
    z = torch.zeros_like(arc).reshape(B, -1)
    return Projection(seg=z.long(), arc=arc.reshape(B, -1), t=z, side=side.reshape(B, -1),
                      dist=side.abs().reshape(B, -1))


def test_joint_step():
    lim = JointStep(math.radians(2))
    c = cand([[0.0, math.radians(1.99)], [math.radians(-2.01), 0.0], [0.0, 0.0]])
    assert lim.violated(c).tolist() == [False, True, False]


def test_tracking():
    lim = Tracking(1e-3)
    c = cand([[0.0, 0.0]] * 3, ee=[[1.0, 0, 0]] * 3,
             target=[[1.0009, 0, 0], [1.0, 0.0011, 0], [1.0, 0.0006, 0.0006]])
    assert lim.violated(c).tolist() == [False, True, False]


def test_joint_limits():
    lim = JointLimits(torch.tensor([-1.0, -0.5], dtype=T), torch.tensor([1.0, 0.5], dtype=T))
    c = cand([[0.99, 0.49], [1.01, 0.0], [0.0, -0.51]])
    assert lim.violated(c).tolist() == [False, True, True]


def test_reach_out_of_reach_and_task_alone():
    M = math.radians(2)
    lim = Reach(M, 1e-3)
    # row 0: p_d beyond reach; row 1: a big step the task alone needs (J = I, dp = 0.05 rad
    # worth); row 2: a big step the task does not need (the controller's own): not reach;
    # row 3: a small step, on target
    c = cand([[0.0, 0.0], [0.05, 0.0], [0.05, 0.0], [0.01, 0.0]],
             dp=[[0, 0], [0.05, 0.0], [0.001, 0.0], [0.01, 0.0]],
             far=[True, False, False, False])
    assert lim.violated(c).tolist() == [True, True, False, False]
    # an unguarded run: only p_d beyond reach counts
    assert Reach().violated(c).tolist() == [True, False, False, False]


def test_reach_uses_the_damped_pseudoinverse_of_the_task():
    # J scales joint 1 by 0.1 m/rad: a 1 mm task needs 0.01 rad (< 2 deg = 0.0349), a 5 mm
    # task 0.05 rad (> 2 deg); both candidates miss p_d by 2 mm
    M = math.radians(2)
    J = [[[0.1, 0.0], [0.0, 0.1]]] * 2
    c = cand([[0.0, 0.0]] * 2, ee=[[0, 0, 0]] * 2, target=[[0.002, 0, 0]] * 2, J=J,
             dp=[[0.001, 0.0], [0.005, 0.0]])
    assert Reach(M, 1e-3).violated(c).tolist() == [False, True]


def test_cone_counts_only_points_past_the_mouth():
    d, margin = 0.5, 0.9  # limit 0.225 m
    lim = Cone(margin)
    # one link, three points: far beside the path before the mouth (arc <= 0) is allowed
    links = proj(arc=[[[-0.3, -0.2, 0.0]], [[0.1, 0.2, 0.3]], [[0.1, 0.2, 0.3]]],
                 side=[[[0.5, 0.5, 0.5]], [[0.0, 0.1, 0.22]], [[0.0, 0.1, -0.23]]])
    c = cand([[0.0]] * 3, J=[[[1.0], [0.0]]] * 3, dp=[[0.0, 0.0]] * 3, links=links,
             d=[d] * 3)
    assert lim.violated(c).tolist() == [False, False, True]


def test_opening_a_link_crossing_the_mouth_beside_the_opening():
    d, margin = 0.5, 0.9  # limit 0.225 m
    lim = Opening(margin)
    # crossing arc 0 halfway between the points: lateral = mean of the sides
    links = proj(arc=[[[-0.1, 0.1]], [[-0.1, 0.1]], [[0.1, 0.3]], [[-0.3, -0.1]]],
                 side=[[[0.2, 0.4]], [[0.0, 0.2]], [[0.5, 0.5]], [[0.5, 0.5]]])
    c = cand([[0.0]] * 4, J=[[[1.0], [0.0]]] * 4, dp=[[0.0, 0.0]] * 4, links=links,
             d=[d] * 4)
    # 0.3 > 0.225; 0.1 inside; not crossing (inside, or still outside): no verdict
    assert lim.violated(c).tolist() == [True, False, False, False]
    # crossing at a quarter: lateral = 0.2 + 0.25 * (0.6 - 0.2) = 0.3
    links = proj(arc=[[[-0.05, 0.15]]], side=[[[-0.2, -0.6]]])
    c = cand([[0.0]], J=[[[1.0], [0.0]]], dp=[[0.0, 0.0]], links=links, d=[0.7])
    assert Opening(1.0).violated(c).tolist() == [False]  # limit 0.35 > 0.3
    assert Opening(0.8).violated(c).tolist() == [True]  # limit 0.28 < 0.3


def test_cone_needs_the_links():
    c = cand([[0.0]], J=[[[1.0], [0.0]]], dp=[[0.0, 0.0]], d=[0.5])
    with pytest.raises(ValueError, match="projection"):
        Cone(0.9).violated(c)


def test_guard_reports_the_first_limit_broken():
    M = math.radians(2)
    lo, hi = torch.tensor([-1.0, -1.0], dtype=T), torch.tensor([1.0, 1.0], dtype=T)
    g = Guard.standard(max_step=M, tol=1e-3, lower=lo, upper=hi, cone_margin=None)
    # 0: fine; 1: tracking only; 2: tracking and a joint step (not needed by the task);
    # 3: beyond reach and everything else; 4: a joint limit and tracking
    c = cand([[0.0, 0.0], [0.0, 0.0], [0.05, 0.0], [1.5, 0.0], [0.0, 0.03]],
             ee=[[0, 0, 0]] * 5,
             target=[[0, 0, 0], [0.002, 0, 0], [0.002, 0, 0], [0.002, 0, 0], [0.002, 0, 0]],
             far=[False, False, False, True, False])
    c.theta = c.theta + torch.tensor([[0, 0], [0, 0], [0, 0], [0, 0], [0, 0.98]], dtype=T)
    got = [REASONS[int(k)] for k in g.check(c)]
    assert got == ["", "tracking", "joint_step", "reach", "joint_limit"]


def test_unguarded_and_empty_guard():
    c = cand([[0.5, 0.0], [0.0, 0.0]], far=[False, True])
    assert [REASONS[int(k)] for k in Guard.unguarded().check(c)] == ["", "reach"]
    assert Guard([]).check(c).tolist() == [0, 0]


# ---------------------------------------------------------------- the backoff


def test_backoff_halves_only_the_self_motion_and_keeps_accepted_steps() -> None:
    """:meth:`Guard.decide`'s backoff on four episodes against stand-in limits: episode 0
    is refused until its self-motion is a quarter (accepted at the second try), episode 1
    is accepted as it is, episode 2 refused at every try, episode 3's controller failed
    (its zero step is never tried and it stays flagged). The task part and the null space
    come from numpy's least squares here, not from the code under test."""
    from dataclasses import replace

    import numpy as np

    from hintik.robot.online import Proposal

    g = torch.Generator().manual_seed(3)
    J = torch.randn(4, 2, 4, generator=g, dtype=torch.float64)
    dth = torch.randn(4, 4, generator=g, dtype=torch.float64)
    dth[3] = 0.0  # what propose_stage makes of a failed controller's step

    def split(Jb: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        task = np.linalg.lstsq(Jb, Jb @ d, rcond=None)[0]  # minimum-norm: in J's row space
        return task, d - task

    parts = [split(J[b].numpy(), dth[b].numpy()) for b in range(4)]
    null0 = float(np.linalg.norm(parts[0][1]))

    def proposal(d: torch.Tensor, finite: bool = True) -> Proposal:
        step = Candidate(dtheta=d, theta=d, ee=torch.zeros(4, 3), target=torch.zeros(4, 3),
                         jacobian=J, dp=torch.zeros(4, 2), out_of_reach=torch.zeros(4, dtype=bool))
        ok = torch.tensor([True, True, True, finite])  # a zero step is finite
        return Proposal(step=step, kin=None, links=None, projection=None,  # type: ignore[arg-type]
                        finite=ok)

    class StandIn(Guard):
        calls = 0

        def check(self, c: Candidate) -> torch.Tensor:
            null0_now = np.linalg.norm(split(J[0].numpy(), c.dtheta[0].numpy())[1])
            later = self.calls > 0  # episode 2 is refused for another reason at each try
            self.calls += 1
            return torch.tensor([REASONS.index("tracking") if null0_now > 0.3 * null0 else 0,
                                 0, REASONS.index("clearance" if later else "cone"),
                                 REASONS.index("cone")])

    guard = StandIn([], backoff=3)

    J[3, 0, 0] = math.nan  # an episode that is not tried: its Jacobian is never used

    tries: list[torch.Tensor] = []

    def propose(d: torch.Tensor) -> Proposal:
        tries.append(d)
        return proposal(d)

    start = proposal(dth, finite=False)
    finite = start.finite  # as the guard stage passes it: a failed row is not eligible
    prop, why = guard.decide(start, finite, lambda d: replace(propose(d), finite=finite))
    assert why.tolist()[:3] == [0, 0, REASONS.index("cone")]  # the first refusal's
    assert prop.finite.tolist() == [True, True, True, False]
    assert torch.equal(prop.step.dtheta[3], dth[3])
    assert len(tries) == 3  # episode 2 keeps it trying to the end
    got = prop.step.dtheta
    task0, null0v = parts[0]
    np.testing.assert_allclose(tries[1][0].numpy(), task0 + 0.25 * null0v, rtol=0, atol=1e-12)
    assert torch.equal(got[0], tries[1][0])  # the step it was accepted with
    assert torch.equal(got[1], dth[1])  # accepted at once: bit for bit
    # the task part (J times the step) is never scaled
    for d in tries:
        np.testing.assert_allclose((J @ d[..., None]).numpy(), (J @ dth[..., None]).numpy(),
                                   rtol=0, atol=1e-12)


def test_backoff_settings() -> None:
    from hintik.errors import ConfigError
    from hintik.robot.config import RunConfig

    assert RunConfig().backoff == 3 and RunConfig().without_safety().backoff == 0
    assert RunConfig(backoff=0).with_safety().backoff == 3
    for bad in (-1, 1.5, True, 31):
        with pytest.raises(ConfigError, match="backoff"):
            RunConfig(backoff=bad)
