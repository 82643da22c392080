"""Real vendor URDFs, unedited, against an independent reference.

The files are example-robot-data's (Franka Panda, Universal Robots UR3/UR5/UR10,
Kinova Jaco, UFactory xArm 7) and, where pybullet is installed, pybullet_data's
(KUKA iiwa, Panda, xArm 6); the reference is pinocchio's own URDF parser and
kinematics (and pybullet's). example-robot-data and pin come with the ``test`` extra;
the tests skip where they are missing.
Every frame on the chain is compared, position and rotation, at random
configurations within the limits; so is the end link's positional Jacobian.
"""

from __future__ import annotations

import importlib.metadata
import math
from pathlib import Path

import independent
import numpy as np
import pytest
import torch

import hintik
from hintik import Arm
from hintik.cli import main
from hintik.errors import RobotError
from hintik.sim.sensor import SensorConfig

pin = pytest.importorskip("pinocchio")


def _robots() -> Path:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed")
    folder = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not folder.is_dir():
        pytest.skip(f"example-robot-data has no robots folder at {folder}")
    return folder


#: file, end link, degrees of freedom, frames on the chain (root and end link included)
VENDOR = [
    ("panda_description/urdf/panda.urdf", "panda_hand", 7, 10),
    ("panda_description/urdf/panda.urdf", "panda_hand_tcp", 7, 11),
    ("panda_description/urdf/panda.urdf", "panda_leftfinger", 8, 11),
    ("ur_description/urdf/ur3_robot.urdf", "tool0", 6, 9),
    ("ur_description/urdf/ur5_robot.urdf", "tool0", 6, 9),
    ("ur_description/urdf/ur5_robot.urdf", "ee_link", 6, 9),
    ("ur_description/urdf/ur10_robot.urdf", "tool0", 6, 9),
    ("ur_description/urdf/ur5_gripper.urdf", "tool0", 6, 9),
    ("kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", 6, 9),
    ("xarm_description/urdf/xarm7.urdf", None, 7, 10),  # a single leaf: no end link needed
]
N_POSES = 20
TOL = 1e-12  # measured: 2e-15 at most


def _poses(arm: Arm, rng: np.random.Generator) -> np.ndarray:
    """``(N_POSES, n)`` configurations within the limits (+-pi for continuous joints)."""
    lo, hi = (t.numpy() for t in arm.limits())
    lo = np.where(np.isfinite(lo), lo, -math.pi)
    hi = np.where(np.isfinite(hi), hi, math.pi)
    return rng.uniform(lo, hi, size=(N_POSES, arm.dof))


def _pin_q(model, arm: Arm, theta: np.ndarray) -> np.ndarray:
    """hintik's joint vector as pinocchio's ``q`` (continuous joints are cos, sin there)."""
    q = pin.neutral(model)
    for name, value in zip(arm.joint_names, theta, strict=True):
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = (math.cos(value), math.sin(value))
        else:
            q[joint.idx_q] = value
    return q


def _pin_frame(model, name: str) -> int:
    fid = model.getFrameId(name, pin.FrameType.BODY)
    assert fid < model.nframes, f"pinocchio has no link frame {name!r}"
    return fid


def _pinocchio_errors(path: Path, arm: Arm, seed: int) -> tuple[float, float, float]:
    """Largest differences from pinocchio: frame positions [m], rotations, Jacobian [m/rad]."""
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    fids = [_pin_frame(model, name) for name in arm.frame_names]
    theta = _poses(arm, np.random.default_rng(seed))
    ours = arm.transforms(torch.from_numpy(theta)).numpy()  # (B, F, 4, 4)
    jac = arm.jacobian(torch.from_numpy(theta)).numpy()  # (B, 3, n)
    cols = [model.joints[model.getJointId(n)].idx_v for n in arm.joint_names]
    pos_err = rot_err = jac_err = 0.0
    for b, th in enumerate(theta):
        q = _pin_q(model, arm, th)
        pin.framesForwardKinematics(model, data, q)
        root_inv = data.oMf[fids[0]].inverse()  # hintik works in the root link's frame
        for f, fid in enumerate(fids):
            ref = (root_inv * data.oMf[fid]).homogeneous
            pos_err = max(pos_err, float(np.abs(ours[b, f, :3, 3] - ref[:3, 3]).max()))
            rot_err = max(rot_err, float(np.abs(ours[b, f, :3, :3] - ref[:3, :3]).max()))
        J = pin.computeFrameJacobian(model, data, q, fids[-1], pin.LOCAL_WORLD_ALIGNED)
        jac_err = max(jac_err, float(np.abs(jac[b] - root_inv.rotation @ J[:3, cols]).max()))
    return pos_err, rot_err, jac_err


@pytest.mark.parametrize(("file", "end", "dof", "frames"), VENDOR,
                         ids=[f"{Path(f).stem}-{e}" for f, e, *_ in VENDOR])
def test_vendor_chain_matches_pinocchio(file: str, end: str | None, dof: int, frames: int) -> None:
    path = _robots() / file
    arm = Arm(path, end_link=end)
    assert (arm.dof, arm.n_frames) == (dof, frames)
    if end is not None:
        assert arm.end_link == end
    errors = _pinocchio_errors(path, arm, seed=sum(map(ord, file + str(end))))
    assert max(errors) < TOL, errors


#: pybullet_data's files: file, end link, degrees of freedom
PYBULLET = [
    ("kuka_iiwa/model.urdf", None, 7),
    ("franka_panda/panda.urdf", "panda_grasptarget", 7),
    ("xarm/xarm6_robot.urdf", None, 6),
]


@pytest.mark.parametrize(("file", "end", "dof"), PYBULLET,
                         ids=[Path(f).parent.name for f, *_ in PYBULLET])
def test_pybullet_data_chain_matches_pinocchio_and_pybullet(file: str, end: str | None,
                                                           dof: int) -> None:
    """pybullet's own files, and its own kinematics as a second reference: its link
    poses come back in single precision (measured: 5e-7 at most), hence its tolerance."""
    pybullet = pytest.importorskip("pybullet")
    pybullet_data = pytest.importorskip("pybullet_data")
    path = Path(pybullet_data.getDataPath()) / file
    arm = Arm(path, end_link=end)
    assert arm.dof == dof
    assert max(_pinocchio_errors(path, arm, seed=3)) < TOL
    client = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
        info = [pybullet.getJointInfo(body, k, physicsClientId=client)
                for k in range(pybullet.getNumJoints(body, physicsClientId=client))]
        joint_ix = {i[1].decode(): k for k, i in enumerate(info)}
        link_ix = {i[12].decode(): k for k, i in enumerate(info)}
        theta = _poses(arm, np.random.default_rng(5))
        ours = arm.transforms(torch.from_numpy(theta)).numpy()
        for b, th in enumerate(theta):
            for name, value in zip(arm.joint_names, th, strict=True):
                pybullet.resetJointState(body, joint_ix[name], value, physicsClientId=client)
            for f, name in enumerate(arm.frame_names[1:], start=1):
                state = pybullet.getLinkState(body, link_ix[name], computeForwardKinematics=True,
                                              physicsClientId=client)
                rot = np.reshape(pybullet.getMatrixFromQuaternion(state[5]), (3, 3))
                np.testing.assert_allclose(ours[b, f, :3, 3], state[4], atol=2e-6)
                np.testing.assert_allclose(ours[b, f, :3, :3], rot, atol=2e-6)
    finally:
        pybullet.disconnect(client)


def test_vendor_jacobian_matches_finite_differences() -> None:
    arm = Arm(_robots() / "panda_description/urdf/panda.urdf", end_link="panda_hand_tcp")
    theta = torch.from_numpy(_poses(arm, np.random.default_rng(7))[:4])
    J = arm.jacobian(theta)
    h = 1e-6
    for k in range(arm.dof):
        step = torch.zeros(arm.dof, dtype=torch.float64)
        step[k] = h
        fd = (arm.fk(theta + step)[:, -1] - arm.fk(theta - step)[:, -1]) / (2 * h)
        assert float((J[:, :, k] - fd).abs().max()) < 1e-8


@pytest.mark.parametrize(("file", "needles"), [
    ("panda_description/urdf/panda.urdf",
     ("branches", "panda_leftfinger, panda_hand_tcp", "end_link")),
    ("ur_description/urdf/ur5_robot.urdf", ("branches", "ee_link, tool0", "end_link")),
])  # fmt: skip
def test_vendor_tree_without_end_link_names_the_candidates(file: str, needles) -> None:
    with pytest.raises(RobotError) as info:
        Arm(_robots() / file)
    msg = str(info.value)
    assert len(msg.splitlines()) == 1 and file.split("/")[-1] in msg
    for needle in needles:
        assert needle in msg, msg


def test_vendor_mimic_on_the_chain_is_refused() -> None:
    # the right finger mimics the left one: fine beside the chain, refused on it
    with pytest.raises(RobotError, match=r"panda.urdf: joint 'panda_finger_joint2' mimics"):
        Arm(_robots() / "panda_description/urdf/panda.urdf", end_link="panda_rightfinger")


def test_vendor_urdf_runs_from_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    urdf = str(_robots() / "ur_description/urdf/ur5_robot.urdf")
    rc = main(["run", urdf, "space1", "--end-link", "tool0", "--theta0=0,-60,60,0,90,0",
               "--controller", "pinv", "--max-steps", "3", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert '"robot": "ur5"' in out.strip().splitlines()[-1]


def test_the_panda_reaches_into_a_pipe_at_its_tool_without_touching_it() -> None:
    """Issue 14's vendor target: the unedited Panda to its TCP, its tool's z axis along a
    12 cm pipe with a 30 deg bend placed just in front of it, the sensor looking along z.
    The default controller goes in, touches nothing and stops with a reason; ``pinv``
    (the same plan, no hint) collides, so the pipe is not trivially wide."""
    arm = Arm(_robots() / "panda_description/urdf/panda.urdf", end_link="panda_hand_tcp")
    q = np.radians([109.4, 55.4, -113.1, -143.5, 161.6, 141.3, -45.9])
    T = arm.transforms(torch.tensor(q)[None])[0, -1].numpy()
    u = T[:3, 2]  # the tool's axis
    mouth = T[:3, 3] + 0.03 * u
    down = np.cross(np.cross(u, [0.0, 0.0, 1.0]), u)
    bend = mouth + 0.25 * u
    tube = hintik.pipe([mouth, bend, bend + 0.4 * (math.cos(0.52) * u + math.sin(0.52) * down)],
                       0.12, name="at_the_tool")
    sensor = SensorConfig(axis="z")
    ours = hintik.simulate(arm, tube, q, hintik.RunConfig(max_steps=600, sensor=sensor))
    ep = ours.episode(0)
    assert ep.status == "blocked" and ep.reason and not ep.metrics.collided
    # judged by tests/independent.py (its own kinematics of the Panda's URDF and the
    # pipe's definition), not by hintik's metrics: clear by a centimetre, 10 cm deep
    (j,) = independent.assert_rollout(ours, per_link=50, max_move=2e-3)
    assert j.lower.min() > 0.01 and independent.assert_depth(ep, tube.centerline) > 0.1
    err = independent.tracking_error(ep.joints, ep.target)[ours.tracking[0, : len(ep.theta)]]
    assert err.max() <= 1e-3 and independent.joint_steps(ep.theta).max() <= math.radians(2) + 1e-12
    base = hintik.simulate(arm, tube, q, hintik.RunConfig(controller="pinv", max_steps=600,
                                                          sensor=sensor))
    assert base.status == ["collided"]
    independent.assert_rollout(base, per_link=50, max_move=2e-3)  # the judge sees it
