"""benchmarks/safety.py's bookkeeping: a long run or redo that is interrupted loses nothing
it finished, a rerun computes only what is missing, and the rows it leaves are those of
the episodes it ran (the rollouts are replaced by a stand-in that records its calls)."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture()
def safety(monkeypatch):
    spec = importlib.util.spec_from_file_location("safety_bench", ROOT / "benchmarks" / "safety.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    calls: list[tuple[str, tuple[int, ...], tuple[str, ...]]] = []
    mod.calls = calls
    mod.fail_after = None  # raise on this call (an interruption)
    mod.reason_of = lambda arm, ep, name, run: "reach" if ep % 2 else "dead_end"

    def fake_group(arm: Any, k: int, seeds: list[int], names: list[str], args: Any
                   ) -> list[dict[str, Any]]:
        if mod.fail_after is not None and len(calls) >= mod.fail_after:
            raise KeyboardInterrupt
        calls.append((arm.name, tuple(seeds), tuple(names)))
        run = len(calls)
        return [{"arm": arm.name, "episode": s, "controller": n, "features": "straight",
                 "start": "inside", "diameter": 1.0, "status": "blocked",
                 "reason": mod.reason_of(arm.name, s, n, run), "collided": False,
                 "contact_independent": False, "min_clearance_mm": 10.0, "depth_m": 1.0,
                 "steps": run, "group_s": 0.0} for n in names for s in seeds]

    class FakeArm:
        def __init__(self, name: str) -> None:
            self.name = name

    monkeypatch.setattr(mod, "run_group", fake_group)
    monkeypatch.setattr(mod, "Arm", FakeArm)
    return mod


def _args(safety: Any, out: Path, **kw: Any) -> Any:
    base = dict(episodes=12, out=str(out), controllers="hint-nn,pinv", batch=2,
                arms="planar3", max_steps=10, substeps=1, redo=None, before=False)
    return type("Args", (), {**base, **kw})()


def _rows(out: Path) -> list[dict[str, str]]:
    with (out / "safety.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_run_resumes_and_adds_controllers(safety, tmp_path) -> None:
    safety.fail_after = 1  # interrupted in the second group
    with pytest.raises(KeyboardInterrupt):
        safety.run(_args(safety, tmp_path))
    assert [c[1] for c in safety.calls] == [(0, 1)]
    safety.fail_after = None
    safety.run(_args(safety, tmp_path))  # the rest: groups 2-3 (4 episodes per arm)
    assert [c[1] for c in safety.calls] == [(0, 1), (2, 3)]
    safety.run(_args(safety, tmp_path, controllers="hint-nn,pinv,distance"))
    assert safety.calls[2:] == [("planar3", (0, 1), ("distance",)),
                                ("planar3", (2, 3), ("distance",))]
    keys = [(r["episode"], r["controller"]) for r in _rows(tmp_path)]
    assert len(keys) == len(set(keys)) == 12


def test_run_cuts_a_torn_last_line(safety, tmp_path) -> None:
    safety.run(_args(safety, tmp_path, episodes=6))  # group (0, 1)
    path = tmp_path / "safety.csv"
    text = path.read_text()
    path.write_text(text[: len(text) - 20])  # the last row half-written
    safety.run(_args(safety, tmp_path, episodes=6))
    rows = _rows(tmp_path)
    assert all(None not in r.values() and r["group_s"] == "0.0" for r in rows)
    # the torn row's group counts as not done for its controller: run again
    assert safety.calls[1] == ("planar3", (0, 1), ("pinv",))
    assert sorted((r["episode"], r["controller"]) for r in rows) == [
        ("0", "hint-nn"), ("0", "pinv"), ("1", "hint-nn"), ("1", "pinv")]


def test_redo_interrupted_takes_up_its_journal(safety, tmp_path) -> None:
    safety.run(_args(safety, tmp_path))  # 4 episodes x 2 controllers; odd ones 'reach'
    before = {(r["episode"], r["controller"]): r for r in _rows(tmp_path)}
    n_run = len(safety.calls)
    safety.reason_of = lambda arm, ep, name, run: "cone"
    safety.fail_after = n_run + 1  # the redo stops after its first batch
    args = _args(safety, tmp_path, redo="reach", batch=1)
    with pytest.raises(KeyboardInterrupt):
        safety.redo(args)
    assert _rows(tmp_path) == list(before.values())  # safety.csv untouched so far
    journal = tmp_path / "safety.redo.csv"
    assert len(journal.read_text().splitlines()) == 2  # header + the finished batch
    with journal.open("a") as fh:
        fh.write("planar3,3,pinv,straight,ins")  # a row the kill tore
    safety.fail_after = None
    safety.redo(args)
    redone = safety.calls[n_run:]
    # every 'reach' row exactly once over both tries, none other
    assert sorted((c[1][0], c[2][0]) for c in redone) == [
        (1, "hint-nn"), (1, "pinv"), (3, "hint-nn"), (3, "pinv")]
    assert not journal.exists()
    after = {(r["episode"], r["controller"]): r for r in _rows(tmp_path)}
    assert list(after) == list(before)  # the same rows, in the same order
    for key, r in after.items():
        assert r["reason"] == ("cone" if before[key]["reason"] == "reach"
                               else before[key]["reason"])
