"""The robot side alone: OnlineIK driven by a scan source of the test's own (a stand-in
for a real sensor: brute-force ray casting in numpy) runs the same episode as
``simulate``, whose simulator scans with hintik's own ray casting."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from hintik.errors import ConfigError
from hintik.robot.arm import Arm
from hintik.robot.config import RunConfig
from hintik.robot.online import OnlineIK, measured_scan
from hintik.sim.loop import simulate
from hintik.sim.spaces.tube import Space

START = np.radians([165.0, -153.0, -11.0])


def brute_ranges(sensor, origin, rotation, walls) -> torch.Tensor:
    """Ranges ``(B, Ny, Nz)`` of rays at the sensor's angles (eq. 1) against vertical
    wall segments, one ray and one wall at a time."""
    B = origin.shape[0]
    gys, gzs = sensor.gamma_y.tolist(), sensor.gamma_z.tolist()
    out = np.full((B, len(gys), len(gzs)), sensor.max_range)
    for b in range(B):
        o, R = origin[b].numpy(), rotation[b].numpy()
        for i, gy in enumerate(gys):
            for k, gz in enumerate(gzs):
                u = R @ np.array([math.cos(gz) * math.cos(gy), math.sin(gz) * math.cos(gy),
                                  -math.sin(gy)])
                for a, c in walls[:, :, :2]:
                    # o + t u = a + s (c - a) in the plane: solve the 2x2 system
                    M = np.array([[u[0], a[0] - c[0]], [u[1], a[1] - c[1]]])
                    if abs(np.linalg.det(M)) < 1e-14:
                        continue
                    t, s = np.linalg.solve(M, a - o[:2])
                    if t >= 0 and 0 <= s <= 1:
                        out[b, i, k] = min(out[b, i, k], t)
    return torch.as_tensor(out)


def test_online_ik_with_its_own_scans_runs_the_simulated_episode():
    arm = Arm("planar3")
    space = Space.load("planar3-bend45L")
    cfg = RunConfig(max_steps=600)
    ref = simulate(arm, space, START, cfg)
    walls = np.asarray(space.walls)
    ik = OnlineIK(arm, cfg)
    th0 = torch.as_tensor(START)[None]

    def scan_of(o, R):
        return measured_scan(cfg.sensor, brute_ranges(cfg.sensor, o, R, walls), o, R)

    ik.reset(th0, space.diameter, scan_of(*ik.sensor_pose(th0)))
    thetas, scans = [th0[0]], 0
    for _ in range(cfg.max_steps):
        if ik.done:
            break
        wanted = ik.scan_wanted()
        scan = None
        if bool(wanted.any()):
            scan = scan_of(*ik.sensor_pose(rows=torch.nonzero(wanted).squeeze(1)))
            scans += 1
        cmd = ik.step(scan)
        thetas.append(cmd.theta[0])  # what a robot is told to go to, accepted or not
    # the last step was refused (the episode ended): it is not commanded
    assert not bool(cmd.accepted[0])
    assert torch.equal(thetas[-1], thetas[-2]) and not bool(cmd.dtheta.any())
    T = int(ref.length[0])
    got = torch.stack(thetas).numpy()
    assert scans >= 5  # the path was replanned from the user's scans
    assert ref.status[0] != "collided"
    np.testing.assert_allclose(got[: T + 1], ref.theta[0, : T + 1], rtol=0, atol=1e-9)
    if ref.status[0] != "max_steps":
        assert cmd.status_names()[0] == ref.status[0]
        assert cmd.reason_names()[0] == ref.reason[0]


def test_a_wanted_scan_must_be_given_and_shaped_like_the_sensor():
    arm = Arm("planar3")
    space = Space.load("planar3-bend45L")
    cfg = RunConfig(entrance=False)  # tracking from the first step: a scan is wanted soon
    ik = OnlineIK(arm, cfg)
    th0 = torch.as_tensor(START)[None]
    o, R = ik.sensor_pose(th0)
    with pytest.raises(ConfigError, match="shape"):
        measured_scan(cfg.sensor, torch.ones(1, 1, 3), o, R)
    with pytest.raises(ConfigError, match="reset"):
        ik.step()
    walls = np.asarray(space.walls)
    ik.reset(th0, space.diameter,
             measured_scan(cfg.sensor, brute_ranges(cfg.sensor, o, R, walls), o, R))
    for _ in range(200):
        if bool(ik.scan_wanted().any()):
            break
        ik.step()
    assert bool(ik.scan_wanted().any())
    with pytest.raises(ConfigError, match="scan"):
        ik.step()


def test_the_rollout_times_the_robot_side_each_step():
    arm = Arm("planar3")
    r = simulate(arm, Space.load("planar3-bend45L"), START, RunConfig(max_steps=5))
    assert r.robot_step_s.shape == (r.theta.shape[1] - 1,)
    assert np.isfinite(r.robot_step_s).all() and (r.robot_step_s > 0).all()
