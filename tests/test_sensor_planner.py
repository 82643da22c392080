"""Tests of the exploring sensor, the planner, the closed loop and the metrics.

References written here: hand-derived headings in a straight tube (the at-max
interval is where ``(d/2) / |sin g| >= R``), eq. (1) as an explicit matrix
product, eq. (3) by hand, cumulative-angle planar kinematics, brute-force
sampled clearances, and per-episode runs for the batched loop.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from hintik.errors import PoseError
from hintik.robot.arm import Arm
from hintik.robot.planner import (
    PlannerConfig,
    append_segment,
    max_turn,
    new_path,
    plan_segment,
    psi_max,
    signed_angle,
)
from hintik.sim.loop import RunConfig, simulate
from hintik.sim.metrics import clearance, swept_clearance
from hintik.sim.scenarios import START_POSES
from hintik.sim.sensor import ExploringSensor, Heading, SensorConfig, scan_directions
from hintik.sim.spaces.tube import Space, SpaceBatch, tube, turtle_centerline

T = torch.float64


# ---------------------------------------------------------------- references
def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def planar_points(theta: np.ndarray, a: float) -> np.ndarray:
    """``(..., n + 2, 3)`` frame origins of a planar arm with equal links: base, joint 1, ...,
    tool."""
    phi = np.cumsum(theta, axis=-1)
    zeros = np.zeros(theta.shape[:-1] + (2,))
    x = np.concatenate([zeros, np.cumsum(a * np.cos(phi), axis=-1)], axis=-1)
    y = np.concatenate([zeros, np.cumsum(a * np.sin(phi), axis=-1)], axis=-1)
    return np.stack([x, y, np.zeros_like(x)], axis=-1)


def brute_clearance(points: np.ndarray, walls: np.ndarray, n: int = 301) -> tuple[float, float]:
    """Min distance between dense samples of every link and every wall, and its slack:
    the true clearance lies in ``[value - slack, value]``."""
    s = np.linspace(0, 1, n)[:, None]
    best, slack = math.inf, 0.0
    for k in range(len(points) - 1):
        P = points[k] + s * (points[k + 1] - points[k])
        lp = np.linalg.norm(points[k + 1] - points[k])
        for w in walls:
            Q = w[0] + s * (w[1] - w[0])
            d = np.linalg.norm(P[:, None] - Q[None], axis=-1).min()
            if d < best:
                best = d
                slack = 0.5 * (lp + np.linalg.norm(w[1] - w[0])) / (n - 1)
    return float(best), float(slack)


def straight_tube(d: float, start=(0.0, 0.0), heading_deg: float = 0.0, length: float = 6.0
                  ) -> Space:
    return tube(turtle_centerline(start, heading_deg, [(0, length)]), d)


def scan_heading(sensor: ExploringSensor, space: Space, origin, yaw: float, preferred=None):
    sb = SpaceBatch.build(space, 1)
    o = torch.tensor([origin], dtype=T)
    R = torch.tensor(rot_z(yaw))[None]
    scan = sensor.scan(o, R, sb.walls, sb.mask)
    pref = None if preferred is None else torch.tensor([preferred], dtype=T)
    return scan, sensor.heading(scan, R, preferred=pref), sb


# ---------------------------------------------------------------- eq. (1)
def test_scan_directions_eq1_matrix_product() -> None:
    gy = torch.tensor([-0.7, 0.0, 0.25, 1.2], dtype=T)
    gz = torch.tensor([-2.0, -0.3, 0.0, 0.9, math.pi], dtype=T)
    got = scan_directions(gy, gz)
    assert got.shape == (4, 5, 3)
    for i, a in enumerate(gy.tolist()):
        for j, b in enumerate(gz.tolist()):
            ref = rot_z(b) @ rot_y(a) @ np.array([1.0, 0.0, 0.0])
            np.testing.assert_allclose(got[i, j].numpy(), ref, rtol=0, atol=1e-15)


def test_scan_rays_in_base_are_rotated_eq2() -> None:
    cfg = SensorConfig(max_range=1.0, sweep=math.radians(90), step=math.radians(15),
                       elevation=(-0.2, 0.0, 0.3))
    sensor = ExploringSensor(cfg)
    Rn = rot_z(0.4) @ rot_y(-0.3)
    scan = sensor.scan(torch.zeros(1, 3, dtype=T), torch.tensor(Rn)[None],
                       torch.tensor([[[[5.0, -1, 0], [5.0, 1, 0]]]], dtype=T))
    gz = np.radians(np.arange(-45, 46, 15))
    np.testing.assert_allclose(scan.gamma_z.numpy(), gz, atol=1e-15)
    for i, a in enumerate(cfg.elevation):
        for j, b in enumerate(gz):
            ref = Rn @ rot_z(b) @ rot_y(a) @ np.array([1.0, 0.0, 0.0])
            np.testing.assert_allclose(scan.directions[0, i, j].numpy(), ref, atol=1e-15)
    assert bool((scan.ranges == 1.0).all())  # the wall at x = 5 is beyond the range


# ---------------------------------------------------------------- heading
@pytest.mark.parametrize("d,R", [(1.0, 1.5), (0.8, 2.0), (0.6, 1.0)])
def test_heading_on_axis_by_hand(d: float, R: float) -> None:
    step = math.radians(1.0)
    sensor = ExploringSensor(SensorConfig(max_range=R, step=step))
    _, h, _ = scan_heading(sensor, straight_tube(d), (1.0, 0.0, 0.0), 0.0)
    half = math.asin((d / 2) / R)  # |g| <= half reaches the maximum range
    assert bool(h.ok[0]) and bool(h.at_max[0])
    assert abs(h.gamma_z.item()) < 1e-12
    assert h.gamma_y.item() == 0.0
    assert 2 * half - 2 * step - 1e-12 <= h.width.item() <= 2 * half + 1e-12
    np.testing.assert_allclose(h.direction[0].numpy(), [1.0, 0.0, 0.0], atol=1e-12)
    assert h.opening.item() == R


@pytest.mark.parametrize("heading_deg", [30.0, -47.0, 180.0])
def test_heading_along_axis_of_a_rotated_tube(heading_deg: float) -> None:
    a = math.radians(heading_deg)
    sensor = ExploringSensor(SensorConfig())
    sp = straight_tube(1.0, start=(0.3, -0.2), heading_deg=heading_deg)
    origin = (0.3 + math.cos(a), -0.2 + math.sin(a), 0.0)
    _, h, _ = scan_heading(sensor, sp, origin, a)
    np.testing.assert_allclose(h.direction[0].numpy(), [math.cos(a), math.sin(a), 0.0],
                               atol=1e-12)


@pytest.mark.parametrize("yaw_deg", [7.0, -10.42, 3.3])
def test_heading_with_a_yawed_sensor_within_half_a_step(yaw_deg: float) -> None:
    """The rays are fixed in the end-effector frame; the bisector of the first and last ray
    at maximum range is within half a step of the true bisector (the axis)."""
    step = math.radians(1.0)
    sensor = ExploringSensor(SensorConfig(step=step))
    _, h, _ = scan_heading(sensor, straight_tube(1.0), (1.0, 0.0, 0.0), math.radians(yaw_deg))
    base = math.atan2(h.direction[0, 1].item(), h.direction[0, 0].item())
    assert abs(base) <= step / 2 + 1e-12
    assert abs(h.gamma_z.item() + math.radians(yaw_deg)) <= step / 2 + 1e-12


@pytest.mark.parametrize("offset", [0.2, -0.15, 0.35])
def test_heading_off_axis_points_to_the_roomier_side(offset: float) -> None:
    d, R = 1.0, 1.5
    step = math.radians(1.0)
    sensor = ExploringSensor(SensorConfig(max_range=R, step=step))
    _, h, _ = scan_heading(sensor, straight_tube(d), (1.0, offset, 0.0), 0.0)
    # left wall (d/2 - offset) away, right wall (d/2 + offset): interval
    # [-asin((d/2 + offset)/R), asin((d/2 - offset)/R)]
    hi = math.asin((d / 2 - offset) / R)
    lo = -math.asin((d / 2 + offset) / R)
    expect = 0.5 * (lo + hi)
    assert abs(h.gamma_z.item() - expect) <= step / 2 + 1e-12
    assert np.sign(h.gamma_z.item()) == -np.sign(offset)  # back toward the axis
    assert np.sign(h.direction[0, 1].item()) == -np.sign(offset)
    assert (hi - lo) - 2 * step - 1e-12 <= h.width.item() <= (hi - lo) + 1e-12


def test_heading_blocked_by_a_close_dead_end() -> None:
    sensor = ExploringSensor(SensorConfig(max_range=1.5))
    # the cap 3 cm ahead: every ray of the +-60 deg sweep ends within 0.03 / cos 60 = 0.06
    sp = tube(turtle_centerline((0, 0), 0.0, [(0, 1.03)]), 1.0, cap_end=True)
    scan, h, _ = scan_heading(sensor, sp, (1.0, 0.0, 0.0), 0.0)
    assert scan.ranges.max().item() <= 0.06 + 1e-12
    assert not bool(h.at_max[0])
    assert not bool(h.ok[0])  # no ray reaches min_opening = 0.1


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_aim_from_outside_the_mouth_by_hand(side: float) -> None:
    """From 0.2 m before the mouth of a capped tube (d 0.6, cap 1.2 m in), on its axis and
    facing in, a ray at g misses the walls' ends, passing before the mouth, where
    ``0.3 / tan|g| < 0.2``: only the rays past atan(1.5) = 56.3 deg reach the maximum
    range, so the bisector heads 58.5 deg off the axis, beside the tube. With ``aim`` the
    ray along X_s (range 1.4, to the cap) is open: the heading is X_s. Turned by
    ``side``: the same by symmetry (the walls' ends are at +-d / 2)."""
    sensor = ExploringSensor(SensorConfig(max_range=1.5, step=math.radians(1.0)))
    sp = tube(turtle_centerline((0, 0), 0.0, [(0, 1.2)]), 0.6, cap_end=True)
    yaw = math.radians(5.0) * side  # off the axis by less than the tube's half-angle
    scan, h, _ = scan_heading(sensor, sp, (-0.2, 0.0, 0.0), yaw)
    R = torch.tensor(rot_z(yaw))[None]
    first = math.ceil(math.degrees(math.atan(1.5)) - 5.0 * side * np.sign(h.gamma_z.item()))
    assert abs(abs(math.degrees(h.gamma_z.item())) - (first + 60) / 2) < 1e-9
    a = sensor.heading(scan, R, aim=True)
    assert abs(a.gamma_z.item()) < 1e-15 and a.gamma_y.item() == 0.0  # the grid's 0
    np.testing.assert_allclose(a.direction[0].numpy(), [math.cos(yaw), math.sin(yaw), 0.0],
                               atol=1e-15)
    along = 1.4 / math.cos(yaw)  # the ray along X_s ends on the cap
    assert abs(a.opening.item() - along) < 1e-9


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_aim_applies_only_on_the_sides_given_open(side: float) -> None:
    """The outside start of the by-hand test above, the bisector on the ``side`` of X_s
    (the sensor turned the other way): ``aim`` ``(B, 2)`` (left, right) takes X_s only
    where the bisector's side is open."""
    sensor = ExploringSensor(SensorConfig(max_range=1.5, step=math.radians(1.0)))
    sp = tube(turtle_centerline((0, 0), 0.0, [(0, 1.2)]), 0.6, cap_end=True)
    yaw = math.radians(5.0) * side  # only that side's edge rays pass the wall's end
    scan, h, _ = scan_heading(sensor, sp, (-0.2, 0.0, 0.0), yaw)
    R = torch.tensor(rot_z(yaw))[None]
    assert np.sign(h.gamma_z.item()) == side  # gamma_z > 0: left of X_s
    own = torch.tensor([[side > 0, side < 0]])  # only the bisector's side open
    other = ~own
    assert abs(sensor.heading(scan, R, aim=own).gamma_z.item()) < 1e-15
    kept = sensor.heading(scan, R, aim=other)
    assert torch.equal(kept.direction, h.direction) and torch.equal(kept.gamma_z, h.gamma_z)


def test_aim_keeps_a_bend_ahead_whose_interval_stops_short_of_the_edge() -> None:
    """Inside, before a 45 deg bend to the left 0.8 m ahead (d 0.6): the maximum-range
    rays are those down the bend, off X_s and short of the sweep's edge (the edge rays hit
    the walls beside the sensor), X_s's ray is open (it meets the bend's outer wall): with
    both sides given open, ``aim`` still keeps the bisector, bit for bit."""
    sensor = ExploringSensor(SensorConfig(max_range=1.5))
    sp = tube(turtle_centerline((0, 0), 0.0, [(0, 1.3), (45, 3.0)]), 0.6)
    scan, h, _ = scan_heading(sensor, sp, (0.5, 0.0, 0.0), 0.0)
    R = torch.tensor(rot_z(0.0))[None]
    assert bool(h.at_max[0]) and abs(h.gamma_z.item()) > h.width.item() / 2  # off X_s
    assert scan.ranges[0, 0, 60].item() > 0.35  # X_s's ray open
    assert scan.ranges[0, 0, 0].item() < 1.5 and scan.ranges[0, 0, -1].item() < 1.5
    a = sensor.heading(scan, R, aim=torch.tensor([[True, True]]))
    assert torch.equal(a.direction, h.direction) and torch.equal(a.gamma_z, h.gamma_z)


def test_aim_keeps_the_bisector_whose_interval_holds_x_s() -> None:
    """Inside a straight tube the maximum-range interval holds the ray along X_s: ``aim``
    changes nothing, bit for bit; nor where the ray along X_s is not open (a cap 0.08 m
    ahead, nearer than ``min_opening``)."""
    sensor = ExploringSensor(SensorConfig())
    for sp, origin, yaw in ((straight_tube(1.0), (1.0, 0.2, 0.0), 0.1),
                            (tube(turtle_centerline((0, 0), 0.0, [(0, 0.03)]), 0.6,
                                  cap_end=True), (-0.05, 0.0, 0.0), 0.0)):
        scan, h, _ = scan_heading(sensor, sp, origin, yaw)
        R = torch.tensor(rot_z(yaw))[None]
        h = sensor.heading(scan, R, needed=0.35)
        a = sensor.heading(scan, R, needed=0.35, aim=True)
        if origin[0] < 0:  # outside: the bisector is beside the tube, X_s's ray too short
            assert abs(h.gamma_z.item()) > h.width.item() / 2
            assert scan.ranges[0, 0, 60].item() < sensor.config.min_opening
        for name in ("gamma_y", "gamma_z", "direction", "opening", "width", "ok"):
            assert torch.equal(getattr(h, name), getattr(a, name)), name


# ---------------------------------------------------------------- planner
def test_psi_max_eq3_by_hand() -> None:
    d = torch.tensor([0.5, 1.0, 1.5, 2.0, 2.5], dtype=T)
    a = torch.tensor([1.0, 0.75, 1.25], dtype=T)
    got = psi_max(d, a)
    assert got.shape == (5, 3)
    for i, di in enumerate(d.tolist()):
        for j, aj in enumerate(a.tolist()):
            ref = math.pi / 2 if di >= 2 * aj else math.asin(di / (2 * aj))
            assert abs(got[i, j].item() - ref) < 1e-15, (di, aj)
    assert got[3, 0].item() == math.pi / 2  # d = 2a exactly
    assert got[4, 0].item() == math.pi / 2 and got[4, 1].item() == math.pi / 2


def test_signed_angle_counter_clockwise_positive() -> None:
    x = torch.tensor([1.0, 0.0, 0.0], dtype=T)
    y = torch.tensor([0.0, 1.0, 0.0], dtype=T)
    assert abs(signed_angle(x, y).item() - math.pi / 2) < 1e-15
    assert abs(signed_angle(y, x).item() + math.pi / 2) < 1e-15
    assert abs(signed_angle(x, -y).item() + math.pi / 2) < 1e-15
    assert signed_angle(x, x).item() == 0.0
    rng = np.random.default_rng(0)
    base = rng.uniform(-math.pi, math.pi, 50)
    turn = rng.uniform(-math.pi + 1e-3, math.pi - 1e-3, 50)
    u = torch.tensor(np.stack([np.cos(base), np.sin(base), 0 * base], -1))
    v = torch.tensor(np.stack([np.cos(base + turn), np.sin(base + turn), 0 * base], -1))
    np.testing.assert_allclose(signed_angle(u, v).numpy(), turn, rtol=0, atol=1e-12)
    # eq. (2): the magnitude is acos(u . v), also for unnormalised vectors
    np.testing.assert_allclose(signed_angle(2 * u, 0.5 * v).abs().numpy(), np.abs(turn),
                               atol=1e-12)


def test_centered_segment_ends_on_the_axis_of_a_straight_tube() -> None:
    """The centred planner moves the segment's end to the middle of the walls; in a straight
    tube that is the axis, whatever small error the heading has."""
    sensor = ExploringSensor(SensorConfig())
    pcfg = PlannerConfig(kind="centered")
    sp = straight_tube(1.0)
    for yaw_deg in (0.0, 1.0, -9.92, -10.42):
        start = (1.0, 0.0, 0.0)
        scan, h, sb = scan_heading(sensor, sp, start, math.radians(yaw_deg), (1.0, 0, 0))
        path = new_path(1, 4, torch.tensor([start], dtype=T))
        path, fail = append_segment(path, pcfg, h, scan, sb.diameter, torch.tensor([True]))
        assert not bool(fail[0])
        end = path.vertices[0, 0] + path.lengths[0, 0] * path.dirs[0, 0]
        assert abs(end[1].item()) < 1e-9, (yaw_deg, end[1].item())


def _chord_bow(phi: float, a: float, n: int = 2001) -> float:
    """The farthest a chord of length ``a`` with its ends on the two legs of a turn by
    ``phi`` (the path along +x into the vertex at the origin, then at angle ``phi``)
    strays from the path: brute force over where its back end is and along it."""
    out = np.array([math.cos(phi), math.sin(phi)])
    best = 0.0
    for s1 in np.linspace(0.0, a, n):  # back end at (-s1, 0); front end t along the out leg
        # |t out + (s1, 0)| = a: t^2 + 2 t s1 cos(phi) + s1^2 - a^2 = 0, the positive root
        c = s1 * math.cos(phi)
        t = -c + math.sqrt(max(c * c - s1 * s1 + a * a, 0.0))
        p0, p1 = np.array([-s1, 0.0]), t * out
        pts = np.linspace(0, 1, 201)[:, None] * (p1 - p0) + p0
        d_in = np.hypot(np.maximum(pts[:, 0], 0.0), pts[:, 1])  # to the leg x <= 0, y = 0
        along = np.maximum(pts @ out, 0.0)
        d_out = np.linalg.norm(pts - along[:, None] * out, axis=-1)  # to the out leg
        best = max(best, float(np.minimum(d_in, d_out).max()))
    return best


@pytest.mark.parametrize(("d", "a", "corridor"), [(0.6, 1.0, 0.9), (1.0, 1.5, 0.8),
                                                  (0.5, 1.25, 1.0), (1.0, 0.75, 0.8)])
def test_max_turn_is_where_the_longest_link_reaches_the_corridors_inner_corner(
        d: float, a: float, corridor: float) -> None:
    """``max_turn``: the sharpest turn at which the longest link, its ends on the two
    segments, stays inside the corridor (half-width ``corridor d / 2``) around the path;
    how far the link strays is found by brute force."""
    got = float(max_turn(torch.tensor([d], dtype=T), torch.tensor([0.3, a], dtype=T),
                         corridor)[0])
    w = corridor * d / 2

    def inside(phi: float) -> bool:
        return _chord_bow(phi, a) <= w

    if corridor * d < a:
        assert inside(got - 1e-3) and not inside(got + 1e-3)
    else:  # the corridor is as wide as the link is long: any turn
        assert got == math.pi and inside(math.pi - 1e-3)


def _sharp_heading(turn_deg: float) -> Heading:
    """A scan's proposal pointing ``turn_deg`` off +x (as a side opening at a cap gives)."""
    g = torch.tensor([math.radians(turn_deg)], dtype=T)
    one = torch.ones(1, dtype=torch.bool)
    return Heading(gamma_y=torch.zeros(1, dtype=T), gamma_z=g,
                   direction=torch.stack([g.cos(), g.sin(), 0 * g], -1),
                   opening=torch.tensor([1.0], dtype=T), width=torch.tensor([0.1], dtype=T),
                   at_max=one, ok=one)


@pytest.mark.parametrize(("cap", "expect"), [(None, 0.25), (0.2, 0.1), (0.05, None)])
def test_a_turn_too_sharp_goes_on_straight_while_the_scan_shows_room(
        cap: float | None, expect: float | None) -> None:
    """With the corridor check, a proposal that turns more sharply than ``max_turn`` is not
    followed: the segment goes on straight ahead, ending ``standoff`` short of what the
    scan hit (a cap ``cap`` ahead: ``cap - standoff``), and where that leaves less than a
    step the episode stops ``sharp_turn``. Without the check the proposal is followed."""
    d, x = 0.6, 1.0
    length = 6.0 if cap is None else x + cap
    sp = tube(turtle_centerline((0, 0), 0.0, [(0, length)]), d, cap_end=cap is not None)
    sensor = ExploringSensor(SensorConfig())
    sb = SpaceBatch.build(sp, 1)
    R = torch.eye(3, dtype=T)[None]
    scan = sensor.scan(torch.tensor([[x, 0.0, 0.0]], dtype=T), R, sb.walls, sb.mask)
    links = torch.ones(3, dtype=T)
    assert math.degrees(float(max_turn(sb.diameter, links, 0.9)[0])) < 80.0
    path = new_path(1, 4, torch.tensor([[x - 0.25, 0.0, 0.0]], dtype=T))
    path, _ = append_segment(path, PlannerConfig(kind="bisector"), _sharp_heading(0.0), scan,
                             sb.diameter, torch.tensor([True]))
    cfg = PlannerConfig(kind="bisector", corridor=0.9)
    new, fail, sharp = plan_segment(path, cfg, _sharp_heading(80.0), scan, sb.diameter,
                                    torch.tensor([True]), links)
    if expect is None:
        assert bool(fail[0]) and bool(sharp[0]) and int(new.count[0]) == 1
    else:
        assert not bool(fail[0]) and int(new.count[0]) == 2
        np.testing.assert_allclose(new.dirs[0, 1].numpy(), [1.0, 0.0, 0.0], atol=1e-12)
        assert abs(float(new.lengths[0, 1]) - expect) < 1e-9
        assert float(new.phi[0, 1]) == 0.0
    free = replace(cfg, corridor=None)
    new, fail, _ = plan_segment(path, free, _sharp_heading(80.0), scan, sb.diameter,
                                torch.tensor([True]), links)
    assert not bool(fail[0])
    assert abs(math.degrees(float(new.phi[0, 1])) - 80.0) < 1e-9


# ---------------------------------------------------------------- the closed loop
def _planar3_start() -> tuple[Arm, np.ndarray, np.ndarray]:
    arm = Arm("planar3")
    th0 = np.radians(START_POSES["planar3"])
    ee = planar_points(th0[None], 1.0)[0, -1]
    return arm, th0, ee


def test_simulate_straight_tube_targets_on_axis_and_fk() -> None:
    arm, th0, ee = _planar3_start()
    sp = tube(turtle_centerline(ee, 0.0, [(0, 3.0)]), 1.0)
    r = simulate(arm, sp, th0, RunConfig(controller="pinv", max_steps=250))
    L = int(r.length[0])
    assert L > 150  # it went in, several segments deep
    assert r.status[0] in ("max_steps", "reached"), (r.status, r.reason)
    # the closed-form kinematics of the recorded angles are the recorded joints
    np.testing.assert_allclose(r.joints[0, : L + 1], planar_points(r.theta[0, : L + 1], 1.0),
                               rtol=0, atol=1e-9)
    # every target on the axis y = ee_y, moving forward
    tgt = r.target[0, : L + 1]
    dev = np.abs(tgt[:, 1] - ee[1])
    assert dev.max() < 1e-9, f"target off the axis by {dev.max():.3g} m at step {dev.argmax()}"
    assert np.all(np.diff(tgt[:, 0]) >= -1e-12)


@pytest.mark.parametrize("controller", ["pinv", "hint-pinv"])
def test_batched_simulate_equals_each_episode_alone(controller: str) -> None:
    arm, th0, _ = _planar3_start()
    spaces = [Space.load(n) for n in ("planar3-bend45L", "planar3-bend30R", "planar3-sbendLR")]
    cfg = RunConfig(controller=controller, max_steps=120)
    batch = simulate(arm, spaces, th0, cfg)
    assert batch.batch == 3
    # the three spaces lead to different motions (so a mixed-up batch would show)
    for i, j in ((0, 1), (0, 2), (1, 2)):
        assert np.abs(batch.theta[i] - batch.theta[j]).max() > 1e-3
    for b, sp in enumerate(spaces):
        alone = simulate(arm, sp, th0, cfg)
        L = int(alone.length[0])
        assert int(batch.length[b]) == L
        assert batch.status[b] == alone.status[0] and batch.reason[b] == alone.reason[0]
        for key in ("theta", "joints", "target", "clearance", "hint"):
            got = getattr(batch, key)[b, : L + 1]
            ref = getattr(alone, key)[0, : L + 1]
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9, equal_nan=True,
                                       err_msg=f"{key}, episode {b}")
        np.testing.assert_array_equal(batch.tracking[b, : L + 1], alone.tracking[0, : L + 1])
        assert int(batch.path_count[b]) == int(alone.path_count[0])
        k = int(alone.path_count[0]) + 1
        np.testing.assert_allclose(batch.path_vertices[b, :k], alone.path_vertices[0, :k],
                                   rtol=0, atol=1e-9)
        assert abs(batch.travelled[b] - alone.travelled[0]) < 1e-9
        assert abs(batch.psi_e[b] - alone.psi_e[0]) < 1e-9
        # after its end an episode's rows repeat its last state
        if L + 1 < batch.theta.shape[1]:
            np.testing.assert_array_equal(batch.theta[b, L + 1:],
                                          np.broadcast_to(batch.theta[b, L],
                                                          batch.theta[b, L + 1:].shape))


# ---------------------------------------------------------------- metrics
def test_clearance_vs_brute_force() -> None:
    arm = Arm("planar3")
    rng = np.random.default_rng(3)
    sp = Space.load("planar3-bend45L")
    th0 = np.radians(START_POSES["planar3"])
    B = 7
    th = th0 + rng.normal(0, 0.25, size=(B, 3))
    th[0] = th0
    # straight arms through the first upper wall (y = 0.984 for 1.01 <= x <= 1.40)
    th[1] = [math.atan2(0.984, 1.2), 0.0, 0.0]
    th[2] = [math.atan2(0.984, 1.06), 0.0, 0.0]
    pts = arm.fk(torch.tensor(th))
    sb = SpaceBatch.build(sp, B)
    got = clearance(pts, sb.walls, sb.mask).numpy()
    assert got.shape == (B,)
    ref_pts = planar_points(th, 1.0)
    crossing = 0
    for b in range(B):
        ref, slack = brute_clearance(ref_pts[b], sp.walls)
        assert ref - slack - 1e-12 <= got[b] <= ref + 1e-12, (b, got[b], ref)
        crossing += crosses(ref_pts[b], sp.walls)
    assert 2 <= crossing < B  # both kinds of configuration are in the sample


def crosses(points: np.ndarray, walls: np.ndarray) -> bool:
    """True if a link properly crosses a wall (orientation test, x-y plane)."""
    def orient(a, b, c):
        return np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    for k in range(len(points) - 1):
        p, q = points[k], points[k + 1]
        for w in walls:
            if (orient(p, q, w[0]) * orient(p, q, w[1]) < 0
                    and orient(w[0], w[1], p) * orient(w[0], w[1], q) < 0):
                return True
    return False


def test_clearance_is_zero_where_a_link_crosses_a_wall() -> None:
    """``clearance`` documents 0 where a link crosses a wall; the loop's collision and
    start checks test ``<= 0``."""
    arm = Arm("planar3")
    sp = Space.load("planar3-bend45L")
    alphas = np.linspace(math.atan2(0.984, 1.40), math.atan2(0.984, 1.02), 9)
    th = np.stack([alphas, 0 * alphas, 0 * alphas], 1)
    pts = planar_points(th, 1.0)
    assert all(crosses(p, sp.walls) for p in pts)
    sb = SpaceBatch.build(sp, len(th))
    got = clearance(arm.fk(torch.tensor(th)), sb.walls, sb.mask).numpy()
    assert np.all(got == 0.0), got


def test_start_pose_through_a_wall_is_rejected() -> None:
    arm = Arm("planar3")
    sp = Space.load("planar3-bend45L")
    th0 = [math.atan2(0.984, 1.2), 0.0, 0.0]  # the straight arm crosses the first upper wall
    assert crosses(planar_points(np.asarray(th0)[None], 1.0)[0], sp.walls)
    with pytest.raises(PoseError):
        simulate(arm, sp, th0, RunConfig(controller="pinv", max_steps=2))


def test_clearance_respects_the_mask() -> None:
    arm = Arm("planar3")
    th = torch.zeros(1, 3, dtype=T)  # along +x, 0..3 m
    walls = torch.tensor([[[[1.5, -1, 0], [1.5, 1, 0]], [[0, 0.7, 0], [3, 0.7, 0]]]], dtype=T)
    pts = arm.fk(th)
    assert clearance(pts, walls, None).item() == 0.0
    got = clearance(pts, walls, torch.tensor([[False, True]])).item()
    assert abs(got - 0.7) < 1e-15


def test_swept_clearance_catches_a_thin_wall_between_samples() -> None:
    arm = Arm("planar3")
    # the straight arm swings about its base from -0.3 to +0.3 rad; a 2 cm wall across its
    # path at 0.1 rad, 2.5 m out, is crossed in between (not at the midpoint, 0 rad)
    a, b = torch.tensor([[-0.3, 0, 0]], dtype=T), torch.tensor([[0.3, 0, 0]], dtype=T)
    c = 2.5 * np.array([math.cos(0.1), math.sin(0.1), 0.0])
    tang = np.array([-math.sin(0.1), math.cos(0.1), 0.0])
    walls = torch.tensor(np.stack([c - 0.01 * tang, c + 0.01 * tang])[None, None])
    c_a = clearance(arm.fk(a), walls, None)
    c_b = clearance(arm.fk(b), walls, None)
    for q, cq in ((-0.3, c_a), (0.3, c_b)):
        ref, slack = brute_clearance(planar_points(np.array([q, 0, 0]), 1.0), walls[0].numpy())
        assert ref - slack > 0.1 and abs(cq.item() - ref) <= slack + 1e-12
    # ground truth: a dense sweep passes through the wall
    qs = np.linspace(-0.3, 0.3, 2001)
    dense = clearance(arm.fk(torch.tensor(np.stack([qs, 0 * qs, 0 * qs], 1))),
                      walls.expand(len(qs), -1, -1, -1), None)
    assert dense.min().item() == 0.0
    radius = torch.tensor(arm.sweep_radius)
    got = swept_clearance(arm.fk, a, b, c_a, c_b, radius, walls, None)
    assert got.lower.shape == (1,)
    assert got.lower.item() == 0.0


def test_swept_clearance_is_a_lower_bound() -> None:
    arm = Arm("planar3")
    sp = Space.load("planar3-bend45L")
    rng = np.random.default_rng(8)
    th0 = np.radians(START_POSES["planar3"])
    B = 6
    ta = th0 + rng.normal(0, 0.05, size=(B, 3))
    tb = ta + rng.normal(0, 0.08, size=(B, 3))
    sb = SpaceBatch.build(sp, B)
    A, Bt = torch.tensor(ta), torch.tensor(tb)
    c_a = clearance(arm.fk(A), sb.walls, sb.mask)
    c_b = clearance(arm.fk(Bt), sb.walls, sb.mask)
    got = swept_clearance(arm.fk, A, Bt, c_a, c_b, torch.tensor(arm.sweep_radius), sb.walls,
                          sb.mask)
    s = torch.linspace(0, 1, 401, dtype=T)
    for b in range(B):
        mid = A[b][None] + s[:, None] * (Bt[b] - A[b])[None]
        dense = clearance(arm.fk(mid), sb.walls[b:b + 1].expand(len(s), -1, -1, -1),
                          sb.mask[b:b + 1].expand(len(s), -1))
        # the certified bound is below the true minimum; the samples are above it
        assert 0.0 <= got.lower[b].item() <= dense.min().item() + 1e-12, b
        assert got.sampled[b].item() >= dense.min().item() - 1e-12, b
    assert (got.lower > 0).any()  # not trivially zero
