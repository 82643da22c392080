"""``hintik bench`` and :func:`hintik.timing.bench` at tiny sizes (no timing is asserted)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from hintik.cli import main
from hintik.robot.arm import Arm
from hintik.sim.distance import Distance
from hintik.sim.loop import RunConfig
from hintik.sim.spaces.tube import Space
from hintik.timing import bench, controller_for

ARGS = ["bench", "planar3", "planar3-bend45L", "--theta0=165,-153,-11"]
KEYS = ("step_ms_median", "episode_steps_per_s", "nn_iters_median", "batch", "controller", "device")


@pytest.mark.parametrize("controller", ["pinv", "hint-nn", "distance"])
def test_bench_json_is_the_last_stdout_line(controller: str, capsys) -> None:
    rc = main(ARGS + ["--controller", controller, "--batch", "3", "--steps", "4", "--json"])
    assert rc == 0
    out = capsys.readouterr().out.strip().splitlines()
    res = json.loads(out[-1])
    for k in KEYS:
        assert k in res
    assert res["batch"] == 3
    assert res["controller"] == controller
    assert res["device"] == "cpu"
    assert res["steps"] == 4 and res["steps_requested"] == 4
    assert res["timing"] == "per_step"
    for k in ("step_ms_median", "robot_step_ms_median", "episode_steps_per_s",
              "jacobian_ms_median", "peak_mem_mb"):
        assert math.isfinite(res[k]) and res[k] > 0
    assert (res["nn_iters_median"] >= 1) == (controller == "hint-nn")
    for k in ("cpu", "cores", "torch", "threads"):
        assert k in res["machine"]


def test_bench_human_line(capsys) -> None:
    assert main(ARGS + ["--controller", "dls", "--batch", "2", "--steps", "2"]) == 0
    line = capsys.readouterr().out.strip().splitlines()[-1]
    assert "ms per step" in line and "torch" in line and "threads" in line


@pytest.mark.parametrize(
    "extra",
    [
        ["--batch", "0"],
        ["--steps", "0"],
        ["--controller", "no-such"],
        ["--dtype", "float16"],
        ["--device", "tpu"],
        ["--threads", "0"],
        ["--planner", "zigzag"],
    ],
)
def test_bench_bad_input_exits_2_with_one_line(extra: list[str], capsys) -> None:
    assert main(ARGS + ["--steps", "2"] + extra) == 2
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hintik: error:")
    assert cap.out == ""


def test_bench_bad_pose_exits_2(capsys) -> None:
    assert main(["bench", "planar3", "planar3-bend45L", "--theta0=165,-153", "--json"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_bench_cuda_without_a_gpu_exits_2(capsys) -> None:
    assert main(ARGS + ["--device", "cuda", "--steps", "2"]) == 2
    assert "CUDA" in capsys.readouterr().err


def test_bench_api_runs_the_requested_batch() -> None:
    arm = Arm("planar4")
    space = Space.load("planar4-bend45R")
    th = np.radians([120.0, -172.0, 105.0, -81.0])
    r = bench(arm, space, th, RunConfig(controller="nullspace"), batch=6, steps=3)
    assert (r.batch, r.steps, r.controller, r.hint) == (6, 3, "nullspace", "none")
    assert r.episode_steps_per_s > 0 and r.nn_iters_median == 0.0


def test_controller_for_gives_distance_the_arm() -> None:
    ctrl = controller_for(Arm("planar5"), "distance", d0=0.2)
    assert isinstance(ctrl, Distance)
    assert ctrl.joint_frames_opt == [1, 2, 3, 4, 5] and ctrl.d0 == 0.2
