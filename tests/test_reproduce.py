"""Tests of ``hintik reproduce``'s progress lines and closing table (hintik.reproduce).

The table is checked on a hand-built summary; the run itself on 3 control steps a
scenario, with the figures and example 3.2's training stubbed (a few seconds)."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import pytest

from hintik import reproduce as rep
from hintik.sim.example32 import Example32Result


def _run(status: str, reason: str, collided: bool, depth: float, clr: float) -> dict[str, Any]:
    return {"status": status, "reason": reason, "collided": collided, "depth_m": depth,
            "min_clearance_m": clr, "controller": "hint-nn", "hint": "path"}


def _summary() -> dict[str, Any]:
    s: dict[str, Any] = {}
    for k, d in (("fig8", 1.97), ("fig9", 2.22), ("fig10", 2.5)):
        s[k] = _run("blocked", "reach", False, d, 0.0466)
        s[k]["as_written"] = _run("collided", "", True, 0.42, 0.0)
    s["example32"] = {
        "case1": {"output": [5.15, 2.138], "x2_plus_y2": 31.09, "paper_output": [5.2031, 2.0727]},
        "case2": {"output": [-5.239, -2.0], "x2_plus_y2": 31.44,
                  "paper_output": [-5.1696, -2.1231]},
        "hints": "noisy",
    }
    return s


def test_table_has_one_line_per_run_with_the_paper_beside() -> None:
    lines = rep.format_table(_summary()).splitlines()
    assert lines[0].split()[:3] == ["scenario", "run", "status"]
    rows = lines[2:10]
    assert [r.split("  ")[0] for r in rows] == [
        "fig8", "fig8", "fig9", "fig9", "fig10", "fig10",
        "example32 case 1", "example32 case 2",
    ]
    fig8, fig8_aw = rows[0], rows[1]
    assert "default" in fig8 and "blocked (reach)" in fig8 and "1.97" in fig8
    assert " 47 " in fig8 and "collision-free (depth, clearance n/a)" in fig8
    assert "as written" in fig8_aw and "collided" in fig8_aw and "0.42" in fig8_aw
    assert "(5.150, 2.138)" in rows[6] and "(5.2031, 2.0727)" in rows[6]
    assert "n/a" in rows[6] and "31.09" in rows[6]
    assert "(-5.1696, -2.1231)" in rows[7]
    assert rep.AS_WRITTEN in lines[10]


def test_table_says_na_for_missing_numbers() -> None:
    s = _summary()
    s["fig9"]["depth_m"] = None  # a NaN in summary.json reads back as null
    row = rep.format_table(s).splitlines()[4]
    assert row.startswith("fig9") and "n/a" in row


@pytest.fixture
def stubbed(monkeypatch: pytest.MonkeyPatch) -> None:
    def touch(path: Path) -> Path:
        path.write_bytes(b"png")
        return path

    ex = Example32Result(
        case1=(5.15, 2.14), case2=(-5.24, -2.0), case1_z=31.1, case2_z=31.4,
        train_loss=0.01, hints="noisy", hint_noise=0.5, n_samples=10, epochs=1, seed=0,
    )
    monkeypatch.setattr(rep, "plot_episode", lambda ep, space, path, title=None: touch(path))
    monkeypatch.setattr(rep, "plot_example32", lambda ex, path: touch(path))
    monkeypatch.setattr(rep, "run_example32", lambda **kw: ex)


def test_reproduce_reports_progress_and_prints_the_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], stubbed: None
) -> None:
    log = io.StringIO()
    summary = rep.reproduce(tmp_path, quick=True, stream=log, max_steps=3)
    lines = log.getvalue().splitlines()
    keys = ("fig8", "fig9", "fig10", "example32", "snake_up45", "snake_sbend3d", "snake_helix")
    assert len(lines) == 2 * len(keys)  # a line as each scenario starts and ends
    for n, key in enumerate(keys):
        assert lines[2 * n].startswith(f"[{n + 1}/7] {key}: ") and lines[2 * n].endswith("...")
        assert lines[2 * n + 1].startswith(f"[{n + 1}/7] {key}: done in ")
    assert "default max_steps, as written max_steps" in lines[1]
    assert "default max_steps, pinv max_steps" in lines[9]
    # the start lines name what runs: the as-written variant beside the planar scenarios,
    # pinv beside the snake's
    assert lines[0].endswith(", default and as written ...")
    for n in (4, 5, 6):
        assert lines[2 * n].endswith(", default and pinv ..."), lines[2 * n]
    out = capsys.readouterr().out
    assert out.strip() == rep.format_table(summary)
    assert json.loads((tmp_path / "summary.json").read_text()) == summary
    assert summary["fig8"]["steps"] == 3 and summary["fig10"]["as_written"]["steps"] == 3
    for name in ("fig8", "fig8_as_written", "fig10_as_written", "example32", "snake_up45",
                 "snake_helix_pinv"):
        assert (tmp_path / f"{name}.png").exists()


@pytest.mark.slow  # the seven scenarios and their figures again: about 25 s
def test_reproduce_without_the_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], stubbed: None
) -> None:
    rep.reproduce(tmp_path, quick=True, table=False, max_steps=1)
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 14
