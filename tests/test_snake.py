"""The bundled snake arm and the spatial arms' suggested start poses in the bundled pipes.

The snake's kinematics are compared with pinocchio's (its own URDF parser): every frame's
pose and every frame's positional Jacobian (against :func:`hintik.robot.hints.frame_jacobians`
too). The start poses are checked with the pipe's clearance kernel and the bulkhead plane
computed here from the centerline.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from hintik import Arm, Space
from hintik.cli import main
from hintik.errors import PoseError
from hintik.robot.arm import bundled_robots, resolve_robot
from hintik.robot.hints import frame_jacobians
from hintik.sim.spaces.pipe import pipe
from hintik.sim.spaces.pipe_geometry import pipe_clearance
from hintik.sim.spaces.start_pose import check_start_pose, pipe_start_pose
from hintik.sim.spaces.tube import bundled_spaces

T = torch.float64


def test_snake_is_bundled_and_listed(capsys: pytest.CaptureFixture[str]) -> None:
    assert "snake" in bundled_robots()
    assert main(["list", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert "snake" in info["robots"]
    assert all("snake" in info["start_poses"][n] for n in bundled_spaces() if n.startswith("pipe_"))


def test_snake_shape() -> None:
    """16 links of 0.1 m, each after a yaw (z) and a pitch (y) joint at one point, +-75 deg,
    mounted at (0.2, 0, 0.6) heading +x; straight, it ends 1.6 m further along x."""
    arm = Arm("snake")
    assert (arm.dof, arm.n_frames) == (32, 35) and not arm.is_planar
    assert all(t == "revolute" for t in arm.joint_types)
    assert np.allclose(arm.joint_axes[0::2], [0, 0, 1]) and np.allclose(arm.joint_axes[1::2],
                                                                         [0, 1, 0])
    assert np.allclose(arm.link_lengths[0::2], 0.0) and np.allclose(arm.link_lengths[1::2], 0.1)
    lo, hi = arm.limits()
    assert torch.allclose(hi, torch.full((32,), math.radians(75.0), dtype=T)) and torch.equal(lo,
                                                                                            -hi)
    kin = arm.kinematics(torch.zeros(1, 32, dtype=T))
    assert torch.allclose(kin.points[0, 1], torch.tensor([0.2, 0.0, 0.6], dtype=T))
    assert torch.allclose(kin.ee[0], torch.tensor([1.8, 0.0, 0.6], dtype=T))
    assert torch.allclose(kin.rotation[0], torch.eye(3, dtype=T))
    # eq. (3) in the 0.15 m pipe: asin(0.15 / 0.2)
    assert math.isclose(math.degrees(math.asin(0.15 / (2 * 0.1))), 48.59, abs_tol=0.01)


def test_snake_kinematics_match_pinocchio() -> None:
    pin = pytest.importorskip("pinocchio")
    arm = Arm("snake")
    model = pin.buildModelFromUrdf(str(resolve_robot("snake")))
    data = model.createData()
    fids = [model.getFrameId(name, pin.FrameType.BODY) for name in arm.frame_names]
    assert max(fids) < model.nframes
    cols = [model.joints[model.getJointId(n)].idx_v for n in arm.joint_names]
    idx_q = [model.joints[model.getJointId(n)].idx_q for n in arm.joint_names]
    rng = np.random.default_rng(16)
    lo, hi = (t.numpy() for t in arm.limits())
    theta = rng.uniform(lo, hi, size=(8, arm.dof))
    Tf = arm.transforms(torch.from_numpy(theta))
    ours = Tf.numpy()
    J = frame_jacobians(Tf, torch.tensor(arm.joint_axes), torch.tensor(arm.joint_frames)).numpy()
    for b, th in enumerate(theta):
        q = pin.neutral(model)
        q[idx_q] = th
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        for f, fid in enumerate(fids):
            ref = data.oMf[fid].homogeneous
            assert np.abs(ours[b, f] - ref).max() < 1e-12, (b, f)
            Jp = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:3, cols]
            assert np.abs(J[b, f] - Jp).max() < 1e-12, (b, f)


# ------------------------------------------------------------------ start poses
def _pipes() -> list[str]:
    return [n for n in bundled_spaces() if Space.load(n).kind == "pipe"]


@pytest.mark.parametrize("name", _pipes())
def test_suggested_start_poses_are_outside_clear_and_aimed_into_the_pipe(name: str) -> None:
    """Every frame but the end link's at least 2.5 cm on the arm's side of the bulkhead
    plane, every link at least 2.5 cm from the walls (the certified clearance: bulkhead and
    rim), the end-effector 3 cm before the mouth on the axis with its x axis along it, the
    links apart from one another, the joints within their limits."""
    sp = Space.load(name)
    assert {"snake", "spatial7"} <= set(sp.start_poses), name
    mouth = sp.centerline[0]
    u = (sp.centerline[1] - mouth) / np.linalg.norm(sp.centerline[1] - mouth)
    for robot in ("snake", "spatial7"):
        arm = Arm(robot)
        th = torch.tensor(np.radians(sp.start_poses[robot]), dtype=T)
        lo, hi = arm.limits()
        assert bool(((th >= lo) & (th <= hi)).all()), (name, robot)
        Tf = arm.transforms(th[None])[0].numpy()
        pts = Tf[:, :3, 3]
        assert ((pts[:-1] - mouth) @ u).max() <= -0.025, (name, robot)
        c = pipe_clearance(torch.from_numpy(pts)[None], torch.from_numpy(sp.centerline)[None],
                           None, sp.radius)
        assert float(c[0]) >= 0.025, (name, robot, float(c[0]))
        assert np.linalg.norm(pts[-1] - (mouth - 0.03 * u)) < 1e-3, (name, robot)
        assert math.degrees(math.acos(min(1.0, float(Tf[-1, :3, 0] @ u)))) < 1.0, (name, robot)
        check = check_start_pose(arm, sp, th)
        assert check.self_distance >= 0.025 and check.within_limits, (name, robot)


def test_pipe_start_pose_finds_a_pose_and_says_when_none_exists() -> None:
    arm = Arm("spatial7")
    sp = pipe([[0.6, 0.2, 0.5], [1.0, 0.3, 0.4], [1.6, 0.3, 0.4]], 0.2, name="tilted")
    deg = pipe_start_pose(arm, sp, guesses=2, max_iter=100)
    check = check_start_pose(arm, sp, torch.tensor(np.radians(deg)))
    assert check.ee_error < 1e-3 and check.heading_error < math.radians(1.0)
    assert check.behind >= 0.025 and check.clearance >= 0.025 and check.within_limits
    far = pipe([[5.0, 0.0, 0.6], [6.0, 0.0, 0.6]], 0.25, name="far")
    with pytest.raises(PoseError, match="no clear start pose of spatial7.*'far'"):
        pipe_start_pose(arm, far, guesses=1, max_iter=20)
    with pytest.raises(PoseError, match="sensor_axis"):
        pipe_start_pose(arm, far, sensor_axis="w")
