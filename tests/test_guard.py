"""The guard's limits, one by one on hand-built candidates, and their composition."""

from __future__ import annotations

import math

import pytest
import torch

from hintik.guard import (
    Candidate,
    Cone,
    Guard,
    JointLimits,
    JointStep,
    Opening,
    Reach,
    Tracking,
)
from hintik.planner import Projection
from hintik.status import REASONS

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
