"""Spatial arms in the closed loop, in the bundled round pipes (issue 14's targets).

The evaluation is the simulator's certified check against the analytic pipe, and every
figure of it is recomputed by tests/independent.py (its own kinematics and pipe
geometry); the reference is what the same plan gives without the hint (``pinv``, which
collides).
"""

from __future__ import annotations

import math

import independent
import numpy as np
import pytest

import hintik
from hintik.errors import ConfigError
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.spaces.tube import Space, bundled_spaces

PIPES = [n for n in bundled_spaces() if n.startswith("pipe_")]


def _batch(robot: str) -> tuple[list, np.ndarray]:
    spaces = [Space.load(n) for n in PIPES]
    return spaces, np.radians([s.start_poses[robot] for s in spaces])


def _check(r, tol_m: float = 1e-3) -> None:
    # contacts, clearances and depths recomputed apart from hintik's evaluation (own
    # kinematics, the pipe's definition, own centre-line projection): every recorded
    # clearance within the sampling bounds, every motion certified clear
    independent.assert_rollout(r, per_link=40, max_move=5e-3)
    for b in range(len(r.status)):
        ep = r.episode(b)
        assert not ep.metrics.collided, (ep.space, ep.status)
        assert ep.status in ("blocked", "reached", "max_steps") and ep.metrics.depth > 0.1
        # the guard's bounds held, recomputed from the recorded joints (not the metrics)
        err = independent.tracking_error(ep.joints, ep.target)[r.tracking[b, : len(ep.theta)]]
        assert err.max(initial=0.0) <= tol_m
        assert independent.joint_steps(ep.theta).max() <= math.radians(2.0) + 1e-12


@pytest.mark.slow  # two 32-joint rollouts in 11 pipes, judged: about 2 minutes
def test_the_snake_with_the_hint_touches_no_bundled_pipe_where_pinv_does() -> None:
    arm = hintik.Arm("snake")
    spaces, th = _batch("snake")
    ours = simulate(arm, spaces, th, RunConfig(controller="hint-pinv", max_steps=450))
    _check(ours)
    base = simulate(arm, spaces, th, RunConfig(controller="pinv", max_steps=450))
    assert base.status.count("collided") >= len(spaces) // 2
    independent.assert_rollout(base, per_link=40, max_move=5e-3)  # the judge sees them too


@pytest.mark.slow  # the snake in 11 pipes, judged: about 2 minutes
@pytest.mark.parametrize("robot", ["snake", "spatial7"])
def test_the_default_controller_in_every_bundled_pipe(robot: str) -> None:
    arm = hintik.Arm(robot)
    spaces, th = _batch(robot)
    _check(simulate(arm, spaces, th, RunConfig(max_steps=1500)))


def test_a_planar_hint_for_a_spatial_arm_is_one_clear_error() -> None:
    with pytest.raises(ConfigError,
                       match="'fuzzy-paper' is for planar arms .* use the 'path' hint"):
        hintik.OnlineIK(hintik.Arm("spatial7"), RunConfig(hint="fuzzy-paper"))


@pytest.mark.slow  # seven 32-joint rollouts, about 40 s (planar, pipe batches: default run)
def test_a_spatial_batch_runs_each_episode_as_alone() -> None:
    """An episode in a batch runs as it does alone, to rounding.

    Bitwise equality holds where the BLAS computes a matrix the same in any batch (it
    did on the Xeon machines this was written on); on others (an AMD EPYC's MKL) the
    batch changes the last bit of some products, and an episode whose rollout amplifies
    rounding (pipe 6: the snake's 32-joint entrance) drifts as it would from a start
    moved by 1e-15 rad. So each episode's gap to its run alone is bounded by 1e-10, or by
    ten times the gap a 1e-15 rad change of its start makes, where that is larger."""
    arm = hintik.Arm("snake")
    spaces, th = _batch("snake")
    pick = [0, 3, 6]
    cfg = RunConfig(controller="hint-pinv", max_steps=120)
    both = simulate(arm, [spaces[i] for i in pick], th[pick], cfg)
    for k, i in enumerate(pick):
        one = simulate(arm, spaces[i], th[i], cfg).episode(0)
        nudged = th[i].copy()
        nudged[5] += 1e-15
        ulp = simulate(arm, spaces[i], nudged, cfg).episode(0)
        ep = both.episode(k)
        assert ep.status == one.status
        T = min(len(ulp.theta), len(one.theta))
        bound = max(1e-10, 10 * float(np.abs(ulp.theta[:T] - one.theta[:T]).max()))
        np.testing.assert_allclose(ep.theta, one.theta, rtol=0, atol=bound)
