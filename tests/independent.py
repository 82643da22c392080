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


# ------------------------------------------------------------------ a judge of its own
# Everything below recomputes what a controller is judged by (contact, clearance, depth)
# from the URDF text, the recorded joint angles and the space's own data (wall segments,
# a centre line and a radius, triangles), with no hintik module: forward kinematics in
# numpy from the XML, closed-form point-segment distances, trimesh's proximity query.


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """The URDF rotation ``Rz(y) Ry(p) Rx(r)``."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass
class Chain:
    """A serial chain read from URDF text: per frame after the root, its joint's origin
    ``(4, 4)``, unit axis ``(3,)`` and type (``fixed``, ``revolute``, ``continuous``,
    ``prismatic``)."""

    origins: list[np.ndarray]
    axes: list[np.ndarray]
    types: list[str]

    @property
    def movable(self) -> list[int]:
        """Index (into the frames after the root) of every movable joint, chain order."""
        return [k for k, t in enumerate(self.types) if t != "fixed"]


def urdf_chain(urdf: str | bytes, frame_names: list[str]) -> Chain:
    """The joints linking consecutive ``frame_names`` (root first) in the URDF text."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(urdf)
    by_pair = {(j.find("parent").get("link"), j.find("child").get("link")): j
               for j in root.iter("joint")}
    origins, axes, types = [], [], []
    for a, b in zip(frame_names[:-1], frame_names[1:], strict=True):
        j = by_pair[(a, b)]
        o = j.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
        T = np.eye(4)
        T[:3, :3] = _rpy(*rpy)
        T[:3, 3] = xyz
        ax = j.find("axis")
        u = np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()])
        origins.append(T)
        axes.append(u / np.linalg.norm(u))
        types.append(j.get("type"))
    return Chain(origins, axes, types)


def chain_points(chain: Chain, theta: np.ndarray) -> np.ndarray:
    """``(K, F, 3)`` frame origins of configurations ``theta`` ``(K, n)`` (root at 0)."""
    K = len(theta)
    T = np.broadcast_to(np.eye(4), (K, 4, 4)).copy()
    out = [T[:, :3, 3].copy()]
    j = 0
    for origin, u, kind in zip(chain.origins, chain.axes, chain.types, strict=True):
        T = T @ origin
        if kind != "fixed":
            q = theta[:, j]
            j += 1
            M = np.broadcast_to(np.eye(4), (K, 4, 4)).copy()
            if kind == "prismatic":
                M[:, :3, 3] = q[:, None] * u
            else:  # Rodrigues about u
                k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
                M[:, :3, :3] = (np.eye(3) + np.sin(q)[:, None, None] * k
                                + (1 - np.cos(q))[:, None, None] * (k @ k))
            T = T @ M
        out.append(T[:, :3, 3].copy())
    return np.stack(out, 1)


def sweep_radii(chain: Chain, joints: np.ndarray) -> np.ndarray:
    """``(n,)`` [m] how far a point of the arm moves at most per radian of each joint:
    the length of the links after it (their sum bounds the distance from the joint's
    axis, which passes through its frame origin, to any later point); 1 per metre for a
    prismatic joint. ``joints`` ``(F, 3)`` is any pose (a revolute chain's links keep
    their lengths)."""
    seg = np.linalg.norm(np.diff(joints, axis=0), axis=-1)
    return np.array([1.0 if chain.types[k] == "prismatic" else seg[k + 1:].sum()
                     for k in chain.movable])


def planar_pose_clearance(joints: np.ndarray, walls: np.ndarray) -> np.ndarray:
    """``(K,)`` [m] exact distance between the links of poses ``(K, F, 3)`` and the wall
    segments ``(W, 2, 3)`` (all in z = 0): closed-form 2-D segment-segment distances."""
    p0 = joints[:, :-1, None, :2]
    p1 = joints[:, 1:, None, :2]
    d2 = segment_distance2(p0, p1, walls[None, None, :, 0, :2], walls[None, None, :, 1, :2])
    return np.sqrt(d2.reshape(len(joints), -1).min(-1))


def pipe_point_clearance(x: np.ndarray, centerline: np.ndarray, radius: float) -> np.ndarray:
    """``(N,)`` [m] clearance of points ``(N, 3)`` in a round pipe (a lower bound of their
    distance to the solid, <= 0 in it), from the pipe's definition: past the bulkhead
    (the plane through the mouth normal to the first leg) the free space is within
    ``radius`` of the centre line, so ``radius - dist(x, centre line)``; the bulkhead's
    face is the annulus beyond ``radius`` around the mouth, the distance to it is
    taken too (before the plane it is all there is near the mouth)."""
    a, b = centerline[:-1], centerline[1:]
    ab = b - a
    t = np.clip(((x[:, None] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    rho = np.linalg.norm(x[:, None] - (a + t[..., None] * ab), axis=-1).min(-1)
    u = ab[0] / np.linalg.norm(ab[0])
    v = x - centerline[0]
    s = v @ u
    radial = np.linalg.norm(v - s[:, None] * u, axis=-1)
    face = np.where(radial >= radius, np.abs(s), np.hypot(s, radius - radial))
    return np.where(s >= 0, np.minimum(radius - rho, face), face)


def mesh_point_distance(x: np.ndarray, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """``(N,)`` [m] unsigned distance of points ``(N, 3)`` to the triangles (trimesh's
    closest-point query, not hintik's kernel)."""
    import trimesh

    m = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    _, dist, _ = trimesh.proximity.closest_point(m, x)
    return np.asarray(dist)


@dataclass
class Judged:
    """An episode's contacts and clearances by the judge (:func:`judge_episode`).

    Attributes:
        pose: ``(T+1,)`` [m] the sampled clearance of each recorded pose: an upper bound
            of the true one, which lies within ``pose_slack`` below it.
        pose_slack: [m] half the link sample spacing (0 for the exact planar distance).
        lower: ``(T,)`` [m] a certified lower bound of the clearance over the motion
            into each step (joint angles interpolated linearly, as the loop moves).
        upper: ``(T,)`` [m] the smallest sampled clearance on that motion (an upper bound
            of its minimum).
        slack: [m] ``upper - lower`` at most (the samples' spacing in time and along the
            links).
    """

    pose: np.ndarray
    pose_slack: float
    lower: np.ndarray
    upper: np.ndarray
    slack: float


def _chunked(fn, poses: np.ndarray, rows: int = 128) -> np.ndarray:
    parts = [fn(poses[k:k + rows]) for k in range(0, len(poses), rows)]
    return np.concatenate(parts) if parts else np.zeros(0)


def judge_episode(urdf: str | bytes, frame_names: list[str], theta: np.ndarray,
                  joints: np.ndarray, clearance_of, *, substeps: int = 8,
                  point_slack=None, max_move: float | None = None) -> Judged:
    """Judge a recorded episode: its poses ``joints`` ``(T+1, F, 3)`` and the motions
    between them, ``theta`` ``(T+1, n)`` interpolated linearly in ``substeps`` steps
    (``max_move`` [m]: as many, up to 64, as keep ``delta`` below it).

    ``clearance_of(poses (K, F, 3)) -> (K,)`` is the kind's pose clearance (sampled or
    exact); ``point_slack(poses) -> float`` how far below it the true value may lie (0
    when omitted). The judge's own kinematics must reproduce the recorded joints (to
    1e-9 m), or it raises. Between two poses evaluated every point moves at most
    ``delta = sum_j |dtheta_j| r_j / substeps`` (:func:`sweep_radii`), so the clearance
    in between is at least the smaller one's lower bound less ``delta / 2``.
    """
    chain = urdf_chain(urdf, frame_names)
    mine = chain_points(chain, theta)
    gap = np.abs(mine - joints).max()
    if gap > 1e-9:
        raise ValueError(f"the judge's kinematics miss the recorded joints by {gap:.3g} m")
    pose = _chunked(clearance_of, joints)
    ps = 0.0 if point_slack is None else float(point_slack(joints))
    T = len(theta) - 1
    if T == 0:
        return Judged(pose, ps, np.zeros(0), np.zeros(0), ps)
    delta = (np.abs(np.diff(theta, axis=0)) * sweep_radii(chain, joints[0])).sum(-1)
    if max_move is not None:
        substeps = int(np.clip(np.ceil(delta.max() / max_move), 1, 64))
    s = np.arange(1, substeps) / substeps
    mids = theta[:-1, None] + s[None, :, None] * (theta[1:] - theta[:-1])[:, None]
    c_mid = _chunked(clearance_of, chain_points(chain, mids.reshape(-1, theta.shape[1])))
    c = np.concatenate([pose[:-1, None], c_mid.reshape(T, -1), pose[1:, None]], 1)
    lower = c.min(1) - ps - delta / substeps / 2
    return Judged(pose, ps, lower, c.min(1), float(ps + delta.max() / substeps / 2))


def link_point_clearance(point_clearance, per_link: int):
    """A pose clearance ``(K, F, 3) -> (K,)`` from a point clearance ``(N, 3) -> (N,)``:
    the smallest over ``per_link + 1`` points spread along every link; and its slack
    ``(K, F, 3) -> float``, half the largest sample spacing (the point clearance is
    1-Lipschitz)."""
    def pose(joints: np.ndarray) -> np.ndarray:
        pts = link_samples(joints, per_link)
        return point_clearance(pts.reshape(-1, 3)).reshape(pts.shape[:-1]).min(-1)

    return pose, lambda joints: sample_slack(joints, per_link)


def depth_along_centerline(centerline: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(N,)`` [m] arc length of each point's projection on the centre line (its nearest
    point; the first leg extended back past the mouth, the last one past the end)."""
    best = np.full(len(points), np.inf)
    depth = np.zeros(len(points))
    start = 0.0
    last = len(centerline) - 2
    for k, (a, b) in enumerate(zip(centerline[:-1], centerline[1:], strict=True)):
        L = float(np.linalg.norm(b - a))
        t = (points - a) @ (b - a) / L**2
        t = np.clip(t, -np.inf if k == 0 else 0.0, np.inf if k == last else 1.0)
        d = np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=-1)
        nearer = d < best
        best = np.where(nearer, d, best)
        depth = np.where(nearer, start + t * L, depth)
        start += L
    return depth


def episode_depth(centerline: np.ndarray, ee: np.ndarray) -> float:
    """[m] how deep the end-effector went along the centre line from where it started."""
    d = depth_along_centerline(centerline, ee)
    return float(d.max() - d[0])


#: [m] float64 round-off allowed between two exact computations of one distance
EXACT = 1e-9


def assert_judged(ep, urdf: str | bytes, clearance_of, *, point_slack=None,
                  kernel_slack=None, substeps: int = 8, max_move: float | None = None
                  ) -> Judged:
    """Check a recorded episode (a :class:`hintik.Episode`, read for its arrays only)
    against the judge (:func:`judge_episode`); raises AssertionError where they differ.

    * ``clearance[t]`` (t >= 1) is the least clearance hintik evaluated on the motion
      into step t (its ends and any bisection points): at most the judge's clearance
      of either end (0 if that is negative: a contact is recorded as 0), at least the
      judge's certified lower bound on the motion less
      ``kernel_slack(joints (F, 3))``, how far hintik's own clearance of a pose may lie
      below the true one (0 for an exact kernel); ``clearance[0]`` that of the start;
    * an episode not ``collided`` is certified clear by the judge on every motion; a
      ``collided`` one comes within the judge's slack of a wall on its last motion;
    * ``metrics.min_clearance`` is the least ``clearance[t]``.
    """
    j = judge_episode(urdf, ep.frame_names, ep.theta, ep.joints, clearance_of,
                      substeps=substeps, point_slack=point_slack, max_move=max_move)
    c = ep.clearance
    ks = 0.0 if kernel_slack is None else float(kernel_slack(ep.joints))
    assert j.pose[0] - j.pose_slack - ks - EXACT <= c[0] <= j.pose[0] + EXACT, (c[0], j.pose[0])
    if len(c) > 1:
        # (a contact is recorded as 0 where the judge may find the pose in the wall)
        over = c[1:] - np.maximum(np.minimum(j.pose[:-1], j.pose[1:]), 0.0)
        assert over.max() <= EXACT, ("above the judge", int(over.argmax()) + 1, over.max())
        under = (j.lower - ks) - c[1:]
        assert under.max() <= EXACT, ("below the judge", int(under.argmax()) + 1, under.max())
    assert ep.metrics.min_clearance == c.min()
    if ep.status == "collided":
        assert ep.metrics.collided
        assert j.upper[-1] <= j.slack + EXACT, ("no contact", j.upper[-1], j.slack)
    else:
        assert not ep.metrics.collided
        low = min(j.pose[0] - j.pose_slack, j.lower.min(initial=np.inf))
        assert low > 0, ("not certified clear", low, j.slack)
    return j


def assert_depth(ep, centerline: np.ndarray) -> float:
    """Check ``ep.metrics.depth`` against :func:`episode_depth` of its end-effector."""
    want = episode_depth(centerline, ep.joints[:, -1])
    assert abs(ep.metrics.depth - want) <= EXACT, (ep.metrics.depth, want)
    return want


#: hintik's pipe clearance samples 33 points per link and subtracts half their spacing,
#: so its value of a pose may lie that far below the true one
PIPE_KERNEL_SAMPLES = 33


def judges_for(space, per_link: int = 200) -> dict:
    """The keyword arguments of :func:`assert_judged` for a space, read from its data:
    wall segments (exact planar distances), a centre line and a diameter (the round
    pipe), or vertices and faces (trimesh's distances)."""
    kind = getattr(space, "kind", "planar")
    if kind == "planar":
        return {"clearance_of": lambda poses: planar_pose_clearance(poses, space.walls)}
    if kind == "pipe":
        pose, slack = link_point_clearance(
            lambda x: pipe_point_clearance(x, space.centerline, space.diameter / 2), per_link)
        return {"clearance_of": pose, "point_slack": slack,
                "kernel_slack": lambda q: sample_slack(q, PIPE_KERNEL_SAMPLES - 1)}
    pose, slack = link_point_clearance(
        lambda x: mesh_point_distance(x, space.vertices, space.faces), per_link)
    return {"clearance_of": pose, "point_slack": slack}


def assert_rollout(r, *, per_link: int = 200, **kw) -> list[Judged]:
    """:func:`assert_judged` and :func:`assert_depth` (where the space has a centre line)
    on every episode of a rollout (a :class:`hintik.sim.rollout.Rollout`)."""
    from pathlib import Path

    urdf = Path(r.arm.source).read_text()
    out = []
    for b, sp in enumerate(r.spaces):
        ep = r.episode(b)
        out.append(assert_judged(ep, urdf, **judges_for(sp, per_link), **kw))
        if getattr(sp, "centerline", None) is not None:
            assert_depth(ep, sp.centerline)
    return out


def mesh_links_cross(joints: np.ndarray, vertices: np.ndarray, faces: np.ndarray
                     ) -> np.ndarray:
    """``(K,)`` bool: a link of the poses ``(K, F, 3)`` passes through a triangle
    (trimesh's ray-triangle test along each link, kept within the link's length)."""
    import trimesh
    from trimesh.ray.ray_triangle import RayMeshIntersector

    a = joints[:, :-1].reshape(-1, 3)
    d = joints[:, 1:].reshape(-1, 3) - a
    L = np.linalg.norm(d, axis=-1)
    keep = L > 0
    hit = np.zeros(len(a), dtype=bool)
    m = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    loc, ray, _ = RayMeshIntersector(m).intersects_location(
        a[keep], d[keep] / L[keep, None], multiple_hits=True)
    idx = np.flatnonzero(keep)[ray]
    along = ((loc - a[idx]) * d[idx]).sum(-1) / L[idx]
    hit[idx[along <= L[idx]]] = True
    return hit.reshape(len(joints), -1).any(-1)
