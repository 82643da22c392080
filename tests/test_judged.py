"""Real rollouts judged apart from hintik's evaluation (issue 26, item 9).

Each test runs :func:`hintik.simulate` on spaces from hintik's random generators and
recomputes what a controller is judged by (contact, clearance, depth) with
:mod:`independent`: its own kinematics from the URDF text (checked against the
recorded joints to 1e-9 m), closed-form distances to the planar walls, the round
pipe's definition (centre-line distance less the radius; the bulkhead's face),
trimesh's proximity query for meshes, and its own projection on the centre line.
Nothing here calls ``hintik.sim.metrics``, ``hintik.sim.geometry``, ``hintik.sim.nearest`` or the
pipe and mesh kernels. What each recorded figure must satisfy is
:func:`independent.assert_judged`'s docstring.

Tolerances (the judge's sampling bounds, all derived, none tuned):

* planar: the pose clearance is exact (closed form), so hintik's must agree with it to
  float64 round-off at every recorded pose; between poses the judge evaluates 7
  interpolated configurations and every point moves at most ``sum |dtheta_j| r_j / 8``
  between two of them, half of which is the slack of its lower bound (1.6 to 12 mm
  measured on these runs, against clearances of 4 to 40 cm);
* pipes: the judge samples 201 points per link (half-spacing 1 mm on a 0.4 m link) and
  hintik's kernel 33 (it subtracts its own half-spacing, 6 mm, to certify); the
  reported clearance may lie that far below the judge's lower bound, never above its
  sampled value;
* meshes: trimesh's exact point distance on 41 points per link, 2 sub-steps (trimesh is
  slow: the default-run episode is short).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import independent as J
import numpy as np
import pytest

import hintik
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.spaces.mesh import mesh_from_pipe
from hintik.sim.spaces.random_pipe import random_pipe
from hintik.sim.spaces.random_tube import random_episode
from hintik.sim.spaces.tube import Space


def _urdf(r) -> str:
    return Path(r.arm.source).read_text()


# ----------------------------------------------------------------- planar tubes
def _planar(seeds, steps: int, controller: str = "hint-nn"):
    arm = hintik.Arm("planar3")
    eps = [random_episode(arm, seed=s) for s in seeds]
    return simulate(arm, [e[0] for e in eps], np.stack([e[1] for e in eps]),
                    RunConfig(controller=controller, max_steps=steps))


def _planar_judge(walls: np.ndarray):
    # exact per pose: closed-form segment distances, no sampling along the links
    return lambda poses: J.planar_pose_clearance(poses, walls)


def _judge_planar(r) -> list[J.Judged]:
    return J.assert_rollout(r)


def test_random_tubes_hint_nn_judged() -> None:
    _judge_planar(_planar([0, 1], 20))


def test_random_tubes_pinv_judged() -> None:
    _judge_planar(_planar([3, 4], 30, controller="pinv"))


def test_the_judge_rejects_planted_faults() -> None:
    """The judge is not a rubber stamp: a clearance raised 1 mm above the true one, one
    lowered below the motion's bound, a contact not reported, a depth off by 1 mm, all
    fail."""
    r = _planar([0], 25)
    ep, walls, urdf = r.episode(0), r.spaces[0].walls, _urdf(r)
    J.assert_judged(ep, urdf, _planar_judge(walls))
    t = len(ep.clearance) // 2
    for fault in (1e-3, -0.05):
        c = ep.clearance.copy()
        c[t] += fault
        with pytest.raises(AssertionError):
            J.assert_judged(replace(ep, clearance=c), urdf, _planar_judge(walls))
    with pytest.raises(AssertionError):  # a wall through the arm's last pose, unreported
        a, b = ep.joints[-1, 1], ep.joints[-1, 2]
        mid, n = (a + b) / 2, np.array([-(b - a)[1], (b - a)[0], 0.0])
        cut = np.concatenate([walls, np.stack([mid - n, mid + n])[None]])
        J.assert_judged(ep, urdf, _planar_judge(cut))
    with pytest.raises(AssertionError):
        J.assert_depth(replace(ep, metrics=replace(ep.metrics, depth=ep.metrics.depth + 1e-3)),
                       r.spaces[0].centerline)


@pytest.mark.slow  # 12 episodes of 300 steps: 6 s (2 minutes on a loaded machine)
def test_random_tubes_judged_long() -> None:
    _judge_planar(_planar(range(6), 300))
    r = _planar(range(6, 12), 300, controller="pinv")
    _judge_planar(r)
    assert "collided" in r.status  # the judge saw a contact, not only clear runs


# ----------------------------------------------------------------- round pipes
def _pipes(seeds, steps: int, controller: str = "hint-nn"):
    arm = hintik.Arm("spatial7")
    # random pipes at the bundled pipes' mouth and heading: their start pose fits them
    th = np.radians(Space.load("pipe_bend30").start_poses["spatial7"])
    pipes = [random_pipe(seed=s) for s in seeds]
    return simulate(arm, pipes, np.stack([th] * len(pipes)),
                    RunConfig(controller=controller, max_steps=steps))


def _judge_pipes(r, per_link: int = 200, substeps: int = 8) -> list[J.Judged]:
    return J.assert_rollout(r, per_link=per_link, substeps=substeps)


def test_random_pipes_judged() -> None:
    _judge_pipes(_pipes([0, 1], 20))


@pytest.mark.slow  # 8 episodes of up to 300 steps: 6 s
def test_random_pipes_judged_long() -> None:
    _judge_pipes(_pipes(range(4), 300))
    _judge_pipes(_pipes(range(4, 8), 300, controller="pinv"))


# ----------------------------------------------------------------- meshes
def _judge_meshes(r, per_link: int, substeps: int) -> list[J.Judged]:
    return J.assert_rollout(r, per_link=per_link, substeps=substeps)


def test_mesh_duct_from_a_random_pipe_judged_by_trimesh() -> None:
    arm = hintik.Arm("spatial7")
    th = np.radians(Space.load("pipe_bend30").start_poses["spatial7"])
    m = mesh_from_pipe(random_pipe(seed=0))
    _judge_meshes(simulate(arm, m, th, RunConfig(max_steps=12)), per_link=40, substeps=2)


@pytest.mark.slow  # trimesh's query on every sample: about 2 minutes
def test_mesh_ducts_judged_long() -> None:
    arm = hintik.Arm("spatial7")
    th = np.radians(Space.load("pipe_bend30").start_poses["spatial7"])
    ms = [mesh_from_pipe(random_pipe(seed=s)) for s in range(3)]
    _judge_meshes(simulate(arm, ms, np.stack([th] * 3), RunConfig(max_steps=300)),
                  per_link=100, substeps=4)


# ----------------------------------------------------------------- the judge itself
def test_the_judges_point_clearances_on_hand_built_cases() -> None:
    """The judge's own geometry against values worked out by hand."""
    c = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0]])  # a 90 deg bend, r = 0.1
    x = np.array([[0.5, 0.03, 0.0],    # inside the first leg: 0.1 - 0.03
                  [0.5, 0.0, 0.15],    # in the wall: 0.1 - 0.15
                  [-0.2, 0.0, 0.0],    # before the bulkhead, on the axis: to the rim
                  [-0.2, 0.5, 0.0],    # before it, beside the face: |s|
                  [1.0, 0.5, 0.04]])   # inside the second leg
    want = [0.07, -0.05, np.hypot(0.2, 0.1), 0.2, 0.06]
    np.testing.assert_allclose(J.pipe_point_clearance(x, c, 0.1), want, atol=1e-15)
    np.testing.assert_allclose(J.depth_along_centerline(c, x[[0, 2, 4]]), [0.5, -0.2, 1.5],
                               atol=1e-15)
    # a unit square's edges as walls, a link across the middle: 0.5 from two walls
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    walls = np.zeros((4, 2, 3))
    walls[:, 0, :2], walls[:, 1, :2] = sq[:-1], sq[1:]
    link = np.array([[[0.5, 0.5, 0], [0.5, 0.7, 0]], [[0.5, 0.5, 0], [0.5, 1.5, 0]]])
    np.testing.assert_allclose(J.planar_pose_clearance(link, walls), [0.3, 0.0], atol=1e-15)
    # a triangle in z = 0: trimesh's distance of points above and beside it
    v, f = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]])
    np.testing.assert_allclose(J.mesh_point_distance(np.array([[0.2, 0.2, 0.3], [-0.3, -0.4, 0]]),
                                                     v, f), [0.3, 0.5], atol=1e-12)


def test_the_exact_planar_judge_agrees_with_brute_force_sampling() -> None:
    """The closed-form link-wall distance of random poses against 501 samples per link
    (point-segment distances): within half the sample spacing below the sampled value."""
    rng = np.random.default_rng(5)
    sp, _ = random_episode(hintik.Arm("planar3"), seed=2)
    joints = np.zeros((200, 5, 3))
    ang = np.cumsum(rng.uniform(-np.pi, np.pi, (200, 3)), 1)
    joints[:, 2:, :2] = np.cumsum(np.stack([np.cos(ang), np.sin(ang)], -1), 1)
    joints[:, :, :2] += rng.uniform(-0.5, 2.5, (200, 1, 2))
    exact = J.planar_pose_clearance(joints, sp.walls)
    sampled = J.pose_clearance(joints, sp.walls, per_link=500)
    h2 = J.sample_slack(joints, per_link=500)
    assert (exact <= sampled + 1e-12).all() and (exact >= sampled - h2 - 1e-12).all()
    assert (exact == 0).any() and (exact > 0.05).any()  # crossings and clear poses both
