"""An evaluation of recorded runs written apart from the one under test.

It reads only what a rollout recorded (joint angles, frame origins, targets) and a
space's wall segments, and computes everything by brute force in numpy: no
``hintik.sim.metrics``, no ``hintik.sim.geometry``, no forward kinematics of the package.
Tests that judge a controller (does it track, does it stay clear of the walls) use
it, so that a figure is not checked by the code that produced it.

Links are the segments between consecutive frame origins (as the arm is drawn).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def tracking_error(joints: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(..., T+1)`` [m]: distance from the end-effector (the last frame) to p_d."""
    return np.linalg.norm(joints[..., -1, :] - target, axis=-1)


def joint_steps(theta: np.ndarray) -> np.ndarray:
    """``(..., T, n)`` [rad]: |theta(t+1) - theta(t)| per joint."""
    return np.abs(np.diff(theta, axis=-2))


def point_wall_distance(points: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """``(P,)`` [m]: distance from each point ``(P, 3)`` to the nearest wall ``(W, 2, 3)``."""
    a = walls[:, 0]
    d = walls[:, 1] - a
    rel = points[:, None, :] - a[None]  # (P, W, 3)
    t = np.clip((rel * d).sum(-1) / (d * d).sum(-1), 0.0, 1.0)
    gap = rel - t[..., None] * d
    return np.sqrt((gap * gap).sum(-1).min(-1))


def link_samples(joints: np.ndarray, per_link: int) -> np.ndarray:
    """``(..., (F-1) (per_link+1), 3)``: points spread evenly along every link."""
    s = np.linspace(0.0, 1.0, per_link + 1)[:, None]
    a = joints[..., :-1, None, :]
    b = joints[..., 1:, None, :]
    pts = a + s * (b - a)
    return pts.reshape(*joints.shape[:-2], -1, 3)


def pose_clearance(joints: np.ndarray, walls: np.ndarray, per_link: int = 50) -> np.ndarray:
    """``(K,)`` [m]: smallest sampled link-wall distance of each pose ``(K, F, 3)``.

    The true distance lies in ``[value - h / 2, value]``, h the sample spacing
    (see :func:`sample_slack`); a link that crosses a wall gives at most h / 2.
    """
    pts = link_samples(joints, per_link)
    return np.array([point_wall_distance(p, walls).min() for p in pts])


def sample_slack(joints: np.ndarray, per_link: int = 50) -> float:
    """[m] half the largest spacing of :func:`link_samples`."""
    lengths = np.linalg.norm(np.diff(joints, axis=-2), axis=-1)
    return float(lengths.max()) / per_link / 2


def planar_motion(joints_a: np.ndarray, joints_b: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``(len(s), F, 3)``: the poses on the way from ``joints_a`` to ``joints_b`` (F, 3).

    For a planar chain of revolute joints about z, every link vector turns by an
    angle that is linear in theta; interpolating theta linearly turns each link by
    ``s`` times its angle between the two recorded poses. The result at s = 1 is
    checked against ``joints_b`` (a non-planar or non-rigid record raises).
    """
    va = np.diff(joints_a, axis=0)[:, :2]
    vb = np.diff(joints_b, axis=0)[:, :2]
    phi = np.arctan2(va[:, 0] * vb[:, 1] - va[:, 1] * vb[:, 0], (va * vb).sum(-1))
    c = np.cos(s[:, None] * phi)
    si = np.sin(s[:, None] * phi)
    v = np.stack([c * va[:, 0] - si * va[:, 1], si * va[:, 0] + c * va[:, 1]], -1)
    out = np.zeros((len(s), len(joints_a), 3))
    out[:, 0] = joints_a[0]
    out[:, 1:, :2] = joints_a[0, :2] + np.cumsum(v, axis=1)
    out[:, :, 2] = joints_a[None, :, 2]
    if s[-1] == 1.0 and np.abs(out[-1] - joints_b).max() > 1e-6:
        raise ValueError("not a planar motion of rigid links about z")
    return out


@dataclass
class Clearance:
    """The smallest link-wall distance of a recorded episode, motion between steps included.

    Attributes:
        value: [m] smallest sampled distance (an upper bound of the true one).
        slack: [m] how far below ``value`` the true smallest distance may lie.
        step: the step (index into the record) where ``value`` occurs.

    A contact anywhere in the motion leaves a sample within ``slack`` of the wall, so
    ``clear`` (``value > slack``) means no link touched a wall.
    """

    value: float
    slack: float
    step: int

    @property
    def clear(self) -> bool:
        return self.value > self.slack


def episode_clearance(joints: np.ndarray, walls: np.ndarray, substeps: int = 4,
                      per_link: int = 50, planar: bool = True) -> Clearance:
    """Brute-force clearance of an episode's recorded poses ``(T+1, F, 3)`` and, for a
    planar arm, of ``substeps`` poses between consecutive records.

    The slack is half the link sample spacing plus half the largest move of a sample
    point between two consecutive poses evaluated (the chord; the arc is longer by a
    factor 1 + O(angle^2), negligible at these angles).
    """
    if planar and len(joints) > 1:
        s = np.arange(1, substeps + 1) / substeps
        poses = [joints[:1]] + [planar_motion(a, b, s) for a, b in zip(joints[:-1], joints[1:],
                                                                        strict=True)]
        all_poses = np.concatenate(poses)
        owner = np.concatenate([[0], np.repeat(np.arange(1, len(joints)), substeps)])
    else:
        all_poses, owner = joints, np.arange(len(joints))
    c = pose_clearance(all_poses, walls, per_link)
    pts = link_samples(all_poses, per_link)
    move = np.linalg.norm(np.diff(pts, axis=0), axis=-1).max() if len(pts) > 1 else 0.0
    slack = sample_slack(joints, per_link) + move / 2
    k = int(np.argmin(c))
    return Clearance(value=float(c[k]), slack=float(slack), step=int(owner[k]))


def segment_distance2(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray
                      ) -> np.ndarray:
    """Squared 2-D distances between the segments p0-p1 and q0-q1 (``(..., 2)`` each,
    broadcast): 0 where they cross, else the least of the four point-to-segment ones."""
    def pt(x, a, b):
        d = b - a
        t = np.clip(((x - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-300), 0, 1)
        e = x - (a + t[..., None] * d)
        return (e * e).sum(-1)

    u, v, w = p1 - p0, q1 - q0, q0 - p0
    den = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    safe = np.where(np.abs(den) > 1e-300, den, 1.0)
    t = (w[..., 0] * v[..., 1] - w[..., 1] * v[..., 0]) / safe
    s = (w[..., 0] * u[..., 1] - w[..., 1] * u[..., 0]) / safe
    cross = (np.abs(den) > 1e-300) & (t >= 0) & (t <= 1) & (s >= 0) & (s <= 1)
    d2 = np.minimum(np.minimum(pt(p0, q0, q1), pt(p1, q0, q1)),
                    np.minimum(pt(q0, p0, p1), pt(q1, p0, p1)))
    return np.where(cross, 0.0, d2)
