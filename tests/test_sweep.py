"""Tests of hintik.sweeps: the sweep file, grid expansion and ids, a batch against its
episodes run one by one, chunked results killed with SIGKILL and resumed, the CLI's
bad-input contract, the report, and the Ray backend on a local two-CPU instance.

References: each episode run alone as a batch of one (float64, to 1e-9); the set of
episode ids the expansion gives, counted by hand for the grid.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

import hintik  # noqa: E402
from hintik.errors import ConfigError, OutputError  # noqa: E402
from hintik.sim.spaces.random_tube import random_episode  # noqa: E402
from hintik.sweeps import (  # noqa: E402
    BatchSpec,
    expand,
    load_sweep,
    parse_sweep,
    plan,
    read_results,
    report,
    run_batch,
    sweep,
)
from hintik.sweeps.expansion import _hash  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
EXAMPLE = ROOT / "examples" / "sweep.toml"

# a small sweep: 3 tubes x 2 learning rates, each point one random draw of the seed,
# the diameter and the start pose; one tube is a dead end that stops an episode early
SMALL = {
    "sweep": {"name": "small", "samples": 1, "sample_seed": 3},
    "fixed": {"run": {"max_steps": 120}, "planner": {"max_segments": 8}},
    "grid": {
        "tube": {"moves": [[[0, 0.6], [40, 3.0]], [[0, 0.5], [-60, 3.0]], [[0, 0.45]]]},
        "eta": [0.4, 1.0],
    },
    "random": {
        "seed": {"randint": [0, 9]},
        "tube": {"diameter": {"uniform": [0.8, 1.1]}, "capped": {"choice": [True]}},
        "theta0_deg": {"choice": [[165, -153, -11], [163, -150, -13]]},
    },
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    env["MPLBACKEND"] = "Agg"
    return env


def _main(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """The CLI in this process: (exit status, stdout, stderr)."""
    from hintik.cli import main

    capsys.readouterr()
    rc = main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


def _last_json(text: str) -> dict:
    return json.loads(text.strip().splitlines()[-1])


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# ---------------------------------------------------------------- batched == one by one
def test_batch_equals_episodes_run_one_by_one() -> None:
    spec = parse_sweep(SMALL)
    [batch] = plan(spec)
    assert batch.size == 6
    # the episodes differ in space, start pose, seed and eta
    ps = [e.params for e in batch.episodes]
    assert len({p["seed"] for p in ps}) > 1 and len({p["eta"] for p in ps}) == 2
    assert len({p["tube.diameter"] for p in ps}) == 6
    assert len({tuple(p["theta0_deg"]) for p in ps}) == 2
    assert len({len(s.walls) for s in batch.spaces}) > 1  # walls padded to a common count
    full = run_batch(batch, keep_rollout=True, threads=1)
    lengths = full.rollout.length
    assert lengths.min() < lengths.max()  # one finished early and was masked out
    for i, (e, sp) in enumerate(zip(batch.episodes, batch.spaces, strict=True)):
        alone = run_batch(
            BatchSpec(batch.group_id, batch.robot, batch.robot_source, (e,), (sp,)),
            keep_rollout=True,
            threads=1,
        )
        a, b = full.rollout.episode(i), alone.rollout.episode(0)
        assert a.status == b.status and a.reason == b.reason
        assert a.theta.shape == b.theta.shape
        for key in ("theta", "joints", "target", "clearance"):
            np.testing.assert_allclose(getattr(a, key), getattr(b, key), rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.hint, b.hint, rtol=0, atol=1e-9, equal_nan=True)
        for k in ("status", "steps", "collided"):
            assert full.rows[i][k] == alone.rows[0][k]
        assert abs(full.rows[i]["depth_m"] - alone.rows[0]["depth_m"]) < 1e-9


# ---------------------------------------------------------------- expansion and ids
def test_ids_stable_unique_and_normalised() -> None:
    a = expand(parse_sweep(SMALL))
    b = expand(parse_sweep(SMALL))
    assert [e.episode_id for e in a] == [e.episode_id for e in b]
    assert len({e.episode_id for e in a}) == len(a) == 6
    # eta does not apply to pinv: those grid points collapse; 1 and 1.0 are one value
    spec = parse_sweep({"grid": {"controller": ["hint-nn", "pinv"], "eta": [1, 1.0, 0.5]}})
    eps = expand(spec)
    assert len(eps) == 3
    assert {e.params["eta"] for e in eps} == {1.0, 0.5, None}
    assert len({e.group_id for e in eps}) == 2
    # defaults are filled in: giving the default explicitly is the same episode
    one = expand(parse_sweep({"grid": {"seed": [0]}}))[0]
    same = expand(parse_sweep({"grid": {"seed": [0]}, "fixed": {"tube": {"diameter": 1.0}}}))[0]
    assert one.episode_id == same.episode_id


def test_groups_split_into_batches() -> None:
    spec = parse_sweep({"grid": {"hint": ["path", "fuzzy-tuned"], "seed": [0, 1, 2, 3, 4]}})
    bs = plan(spec, batch_size=2)
    assert [b.size for b in bs] == [2, 2, 1, 2, 2, 1]
    assert len({b.group_id for b in bs}) == 2


def test_invalid_start_is_recorded_not_run() -> None:
    # a tube laid back over the arm: the start pose touches its walls
    spec = parse_sweep({"fixed": {"run": {"max_steps": 5}},
                        "grid": {"tube": {"heading_deg": [0.0, 180.0]}}})
    [b] = plan(spec)
    rows = run_batch(b).rows
    assert [r["status"] for r in rows][1] == "invalid_start"
    assert rows[0]["status"] != "invalid_start" and rows[0]["steps"] == 5


def test_example_sweep_runs_at_tiny_size(tmp_path: Path) -> None:
    spec = load_sweep(EXAMPLE)
    assert len(expand(spec)) >= 64
    tiny = dataclasses.replace(spec, fixed={**spec.fixed, "run.max_steps": 8})
    r = sweep(tiny, tmp_path / "ex", progress=False)
    t = pq.read_table(r.results)
    assert t.num_rows == r.total == len(set(t.column("episode_id").to_pylist())) >= 64


# ---------------------------------------------------------------- resume after SIGKILL
RESUME_TOML = """
[sweep]
batch_size = 1
[fixed]
run.max_steps = 40
planner.max_segments = 8
[grid]
tube.bend_deg = [20.0, 40.0, 60.0, 80.0]
eta = [0.3, 0.6, 1.0]
"""


@pytest.mark.slow  # two CLI processes, about 25 s (a resume test is in the default run too)
def test_sigkill_mid_sweep_then_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _write(tmp_path / "s.toml", RESUME_TOML)
    out = tmp_path / "out"
    ids = {e.episode_id for e in expand(load_sweep(cfg))}
    assert len(ids) == 12
    proc = subprocess.Popen(
        [sys.executable, "-m", "hintik.cli", "sweep", str(cfg), "--out", str(out)],
        env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT,
    )
    deadline = time.monotonic() + 90
    chunks = out / "chunks"
    while time.monotonic() < deadline and proc.poll() is None:
        if chunks.is_dir() and len(list(chunks.glob("part-*.parquet"))) >= 2:
            break
        time.sleep(0.01)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    proc.send_signal(signal.SIGKILL)
    assert proc.wait(30) == -signal.SIGKILL
    done = read_results(out)  # the chunks so far: whole batches only
    n_done = done.num_rows
    assert 2 <= n_done < 12 and not (out / "results.parquet").exists()
    # a rerun without --resume refuses the folder
    rc, _, err = _main(capsys, "sweep", str(cfg), "--out", str(out))
    assert rc == 2 and "--resume" in err and len(err.strip().splitlines()) == 1
    rc, so, err = _main(capsys, "sweep", str(cfg), "--out", str(out), "--resume", "--dry-run",
                        "--json")
    assert rc == 0, err
    assert _last_json(so)["episodes"] == 12 - n_done
    rc, so, err = _main(capsys, "sweep", str(cfg), "--out", str(out), "--resume", "--json")
    assert rc == 0, err
    info = _last_json(so)
    assert info["ran"] == 12 - n_done and info["skipped"] == n_done
    t = pq.read_table(out / "results.parquet")
    got = t.column("episode_id").to_pylist()
    assert sorted(got) == sorted(ids)  # every episode exactly once
    # and nothing ran twice: the chunks hold each episode once
    rows = sum(pq.read_table(p).num_rows for p in chunks.glob("part-*.parquet"))
    assert rows == 12
    # resuming a finished sweep runs nothing and keeps the results
    rc, so, _ = _main(capsys, "sweep", str(cfg), "--out", str(out), "--resume", "--json")
    assert rc == 0 and _last_json(so)["ran"] == 0
    assert pq.read_table(out / "results.parquet").num_rows == 12


def test_resume_ignores_a_cut_off_chunk_write(tmp_path: Path) -> None:
    out = tmp_path / "out"
    spec = parse_sweep({"sweep": {"batch_size": 1},
                        "fixed": {"run": {"max_steps": 3}}, "grid": {"seed": [0, 1, 2]}})
    sweep(spec, out, progress=False)
    parts = sorted((out / "chunks").glob("part-*.parquet"))
    parts[-1].unlink()  # as if killed before its batch was written
    (out / "results.parquet").unlink()
    (out / "chunks" / ".part-0002.parquet.tmp-123").write_bytes(b"PAR1 cut off")
    r = sweep(spec, out, resume=True, progress=False)
    assert (r.ran, r.skipped) == (1, 2)
    assert not list((out / "chunks").glob(".part-*"))
    assert pq.read_table(out / "results.parquet").num_rows == 3


# ---------------------------------------------------------------- CLI and bad input
def test_dry_run_json_counts_the_example(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _main(capsys, "sweep", str(EXAMPLE), "--dry-run", "--json")
    assert rc == 0, err
    info = _last_json(out)
    assert info["episodes"] == 72 and info["groups"] == 2


BAD = {
    "unknown_key": ("[grid]\ntube.diamter = [0.8, 1.0]\n", "tube.diamter"),
    "unknown_table": ("[gird]\nseed = [0, 1]\n", "[gird]"),
    "unknown_sweep_key": ("[sweep]\nbatchsize = 4\n[grid]\nseed = [0]\n", "batchsize"),
    "wrong_type": ("[grid]\neta = [0.5, \"fast\"]\n", "eta"),
    "wrong_int": ("[fixed]\nrun.max_steps = 1.5\n[grid]\nseed = [0]\n", "run.max_steps"),
    "empty_list": ("[grid]\neta = []\n", "empty"),
    "empty_grid": ("[sweep]\nname = \"x\"\n", "empty"),
    "not_a_list": ("[grid]\neta = 0.5\n", "eta"),
    "syntax": ("[grid\nseed = [0]\n", "TOML"),
    "pose": ("[fixed]\ntheta0_deg = [10, 20]\n[grid]\nseed = [0]\n", "theta0_deg"),
    "controller": ("[grid]\ncontroller = [\"hint-nn\", \"magic\"]\n", "magic"),
    "random": ("[sweep]\nsamples = 2\n[random]\nseed = {uniform = [0, 1]}\n", "seed"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_file(case: str, tmp_path: Path) -> None:
    text, needle = BAD[case]
    cfg = _write(tmp_path / f"{case}.toml", text)
    with pytest.raises(ConfigError) as exc:
        sweep(cfg, dry_run=True)
    assert needle in str(exc.value) and str(cfg) in str(exc.value)


def test_bad_input_cli_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _write(tmp_path / "bad.toml", BAD["unknown_key"][0])
    rc, out, err = _main(capsys, "sweep", str(cfg), "--dry-run", "--json")
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "tube.diamter" in err and "bad.toml" in err
    rc, _, err = _main(capsys, "sweep", str(tmp_path / "missing.toml"), "--dry-run")
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "missing.toml" in err
    # an output folder that cannot be made: its parent is a file
    good = _write(tmp_path / "ok.toml", "[grid]\nseed = [0]\n")
    blocker = _write(tmp_path / "file", "")
    rc, _, err = _main(capsys, "sweep", str(good), "--out", str(blocker / "out"))
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "cannot write" in err


def test_output_error_api(tmp_path: Path) -> None:
    blocker = _write(tmp_path / "file", "")
    spec = parse_sweep({"fixed": {"run": {"max_steps": 2}}, "grid": {"seed": [0]}})
    with pytest.raises(OutputError):
        sweep(spec, blocker, progress=False)
    with pytest.raises(OutputError):
        sweep(spec, blocker / "sub", progress=False)


# ---------------------------------------------------------------- report
def test_sweep_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = parse_sweep(
        {
            "fixed": {"run": {"max_steps": 30}, "planner": {"max_segments": 8}},
            "grid": {"tube": {"bend_deg": [20.0, 60.0], "diameter": [0.8, 1.0]},
                     "controller": ["hint-nn", "pinv"]},
        }
    )
    out = tmp_path / "out"
    sweep(spec, out, progress=False)
    rc, so, err = _main(capsys, "sweep-report", str(out), "--json")
    assert rc == 0, err
    info = _last_json(so)
    md = Path(info["markdown"]).read_text()
    for k in ("## tube.bend_deg", "## tube.diameter", "## controller", "collision rate",
              "tube.bend_deg x tube.diameter"):
        assert k in md
    names = {Path(f).name for f in info["figures"]}
    assert {"tube_bend_deg.png", "heatmap_tube_bend_deg_tube_diameter.png"} <= names
    for f in info["figures"]:
        assert Path(f).read_bytes()[:4] == b"\x89PNG"
    # an explicit pair; a parameter that is not a column is a one-line error
    rep = report(out, heatmaps=[("controller", "tube.diameter")], dest=tmp_path / "rep")
    assert any("heatmap_controller" in f.name for f in rep.figures)
    rc, _, err = _main(capsys, "sweep-report", str(out), "--heatmap", "eta,nope")
    assert rc == 2 and "nope" in err and len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------- Ray
@pytest.mark.slow  # starting Ray takes 20-60 s on two cores: `python -m pytest -m slow`
def test_ray_backend_local_two_cpus(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    spec = parse_sweep(
        {
            "sweep": {"batch_size": 2},
            "fixed": {"run": {"max_steps": 15}, "planner": {"max_segments": 8}},
            "grid": {"tube": {"bend_deg": [30.0, 60.0]}, "eta": [0.5, 1.0]},
        }
    )
    local = sweep(spec, tmp_path / "local", progress=False)
    # a fresh local instance, never a cluster that another test or user left running
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}})
    try:
        r = sweep(spec, tmp_path / "ray", backend="ray", progress=False)
    finally:
        ray.shutdown()
    assert r.batches == 2 and r.ran == 4
    a = pq.read_table(local.results).to_pylist()
    b = pq.read_table(r.results).to_pylist()
    assert [x["episode_id"] for x in a] == [x["episode_id"] for x in b]
    for x, y in zip(a, b, strict=True):
        assert x["status"] == y["status"] and x["steps"] == y["steps"]
        assert abs(x["depth_m"] - y["depth_m"]) < 1e-9


# ---------------------------------------------------------------- spaces, API, docs
def test_space_files_and_bundled_spaces(tmp_path: Path) -> None:
    from hintik.sim.spaces.tube import Space

    Space.load("planar3-bend30L").save(tmp_path / "mine.json")
    cfg = _write(
        tmp_path / "s.toml",
        '[fixed]\nrun.max_steps = 3\n[grid]\nspace = ["planar3-bend45L", "mine.json"]\n'
        "hidden = [[30, 30], [8, 8]]\n",
    )
    spec = load_sweep(cfg)
    eps = expand(spec)
    assert len(eps) == 4 and all(e.params["tube.diameter"] is None for e in eps)
    bs = plan(spec)
    assert len(bs) == 2  # one group per hidden size
    assert {s.name for s in bs[0].spaces} == {"planar3-bend45L", "planar3-bend30L"}
    bad = _write(tmp_path / "b.toml", '[grid]\nspace = ["nope.json"]\n')
    with pytest.raises(ConfigError, match="nope.json"):
        plan(load_sweep(bad))


def test_package_attribute_calls_the_sweep(tmp_path: Path) -> None:
    import hintik
    import hintik.sweeps as module  # importing the module must not hide the function

    spec = parse_sweep({"fixed": {"run": {"max_steps": 2}}, "grid": {"seed": [0, 1]}})
    assert hintik.sweep(spec, dry_run=True).ran == 2
    assert module.sweep(spec, dry_run=True).ran == 2


def test_docs_list_every_parameter() -> None:
    from hintik.sweeps import PARAMS

    doc = (ROOT / "docs" / "sweeps.md").read_text()
    missing = [k for k in PARAMS if f"| `{k}` |" not in doc]
    assert not missing


# ---------------------------------------------------------------- the random tube sampler
def test_random_tube_sampler_draws_random_episodes_and_runs_them_as_simulate_does() -> None:
    """``tube.random_seed`` in ``[random]``: each episode's tube and start pose are
    ``random_episode(arm, seed)``'s, and its result is what ``simulate`` gives on them."""
    spec = parse_sweep({
        "sweep": {"samples": 3, "sample_seed": 5},
        "fixed": {"robot": "planar3", "controller": "hint-pinv", "run": {"max_steps": 80}},
        "random": {"tube": {"random_seed": {"randint": [0, 10**6]}}},
    })
    eps = expand(spec)
    assert len(eps) == 3 and len({e.params["tube.random_seed"] for e in eps}) == 3
    assert all(e.params["tube.diameter"] is None for e in eps)  # replaced by the random tube
    [batch] = plan(spec)
    arm = hintik.Arm("planar3")
    res = run_batch(batch, keep_rollout=True, threads=1)
    for i, e in enumerate(batch.episodes):
        tube, th = random_episode(arm, seed=e.params["tube.random_seed"])
        np.testing.assert_array_equal(batch.spaces[i].walls, tube.walls)
        np.testing.assert_allclose(np.radians(e.params["theta0_deg"]), th, rtol=0, atol=1e-12)
        ref = hintik.simulate(arm, tube, th, hintik.RunConfig(controller="hint-pinv",
                                                                max_steps=80)).episode(0)
        got = res.rollout.episode(i)
        assert got.status == ref.status and got.reason == ref.reason
        np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=1e-9)


@pytest.mark.slow  # a start pose by L-BFGS per pipe
def test_random_tube_sampler_draws_random_pipes_for_a_spatial_robot() -> None:
    """For a spatial robot ``tube.random_seed`` draws a random 3-D pipe and its start
    pose (``random_pipe_episode(arm, seed)``'s)."""
    from hintik.sim.spaces.random_pipe import random_pipe_episode
    spec = parse_sweep({
        "sweep": {"samples": 1, "sample_seed": 2},
        "fixed": {"robot": "spatial7", "controller": "hint-pinv", "run": {"max_steps": 5}},
        "random": {"tube": {"random_seed": {"randint": [0, 10**6]}}},
    })
    [batch] = plan(spec)
    [e] = batch.episodes
    p, th = random_pipe_episode(hintik.Arm("spatial7"), seed=e.params["tube.random_seed"])
    assert batch.spaces[0].kind == "pipe"
    np.testing.assert_array_equal(batch.spaces[0].centerline, p.centerline)
    np.testing.assert_allclose(np.radians(e.params["theta0_deg"]), th, rtol=0, atol=1e-9)


def test_ids_of_sweeps_without_the_later_settings_are_unchanged() -> None:
    """An episode id hashes every setting; ``tube.random_seed``, added later, only where
    it is set, so the ids (and the resume) of earlier sweep files stay as they were."""
    e = expand(parse_sweep(SMALL))[0]
    old = {k: v for k, v in e.params.items() if k != "tube.random_seed"}
    assert e.params["tube.random_seed"] is None and e.episode_id == _hash(old)


def test_pipes_sweep_in_batches_of_their_own(tmp_path: Path) -> None:
    """A grid over a planar tube and a round pipe: one batch per kind of space, and the
    pipe's episode as ``simulate`` runs it."""
    mouth = [1.012069469601, 0.484183142358, 0.0]
    bend = hintik.pipe([mouth, [1.8, 0.484, 0.0], [3.3, 1.5, 0.0]], 1.0, name="flat")
    bend.save(tmp_path / "flat.json")
    cfg = _write(tmp_path / "s.toml",
                 '[fixed]\nrun.max_steps = 60\ncontroller = "pinv"\n'
                 '[grid]\nspace = ["planar3-bend45L", "flat.json"]\n')
    bs = plan(load_sweep(cfg))
    assert sorted(s.kind for b in bs for s in b.spaces) == ["pipe", "planar"]
    assert len(bs) == 2 and len({b.group_id for b in bs}) == 2
    [pb] = [b for b in bs if b.spaces[0].kind == "pipe"]
    got = run_batch(pb, keep_rollout=True, threads=1).rollout.episode(0)
    ref = hintik.simulate(hintik.Arm("planar3"), bend, np.radians([165, -153, -11]),
                          hintik.RunConfig(controller="pinv", max_steps=60)).episode(0)
    assert got.status == ref.status
    np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=1e-12)


def test_a_sweep_over_spatial_arms_in_pipes_starts_from_the_pipes_poses(tmp_path: Path) -> None:
    """robot x pipe, no theta0_deg: each episode starts from the pose its pipe suggests
    for its robot, and runs as ``simulate`` runs it."""
    cfg = _write(tmp_path / "s.toml",
                 '[fixed]\nrun.max_steps = 15\ncontroller = "pinv"\n'
                 '[grid]\nrobot = ["snake", "spatial7"]\nspace = ["pipe_bend30", "pipe_up45"]\n')
    bs = plan(load_sweep(cfg))
    eps = [e for b in bs for e in b.episodes]
    assert len(eps) == 4
    for e in eps:
        pose = hintik.Space.load(e.params["space"]).start_poses[e.params["robot"]]
        assert e.params["theta0_deg"] == [float(v) for v in pose]
    b = next(b for b in bs if b.robot == "spatial7")
    got = run_batch(b, keep_rollout=True, threads=1).rollout.episode(0)
    ref = hintik.simulate(hintik.Arm("spatial7"), b.spaces[0],
                          np.radians(b.episodes[0].params["theta0_deg"]),
                          hintik.RunConfig(controller="pinv", max_steps=15)).episode(0)
    np.testing.assert_allclose(got.theta, ref.theta, rtol=0, atol=1e-12)
