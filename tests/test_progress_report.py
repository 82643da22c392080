"""Progress of long runs (sweeps, simulate) and the sweep report's statistics.

References: Wilson intervals and t quantiles computed by hand (and checked against
scipy.stats when it was written: t.ppf(0.975, df)); progress lines read back from
stderr as a file or pipe would hold them.
"""

from __future__ import annotations

import io
import math
import re

import numpy as np
import pytest

import hintik
import hintik.progress
from hintik.progress import Meter
from hintik.sweeps.intervals import mean_ci, t95, wilson
from hintik.sweeps.report_data import NA, by_level, groups, label
from hintik.sweeps.reporting import _notes

LINE = re.compile(r"^hintik (sweep|simulate): (\d+)/(\d+) (episodes|steps) \((\d+)%\)")


def _lines(err: str) -> list[tuple[int, int, int]]:
    """(count, total, percent) of every progress line."""
    out = []
    for line in err.splitlines():
        m = LINE.match(line)
        if m:
            out.append((int(m[2]), int(m[3]), int(m[5])))
    return out


# ---------------------------------------------------------------- progress
def test_meter_log_lines_when_not_a_terminal() -> None:
    stream = io.StringIO()  # not a terminal: log lines, one per advance with every_s = 0
    m = Meter(72, "hintik sweep", "episodes", True, stream=stream, every_s=0.0)
    for k in (12, 10.5, 49.5):
        m.advance(k, "note")
    m.close()
    lines = _lines(stream.getvalue())
    assert [c for c, _, _ in lines] == [12, 22, 72, 72]  # 22.5 rounds to even
    for count, total, pct in lines:  # the count and the percentage are of one number
        assert total == 72 and abs(pct - 100 * count / total) <= 1.0
    assert stream.getvalue().splitlines()[-1].endswith("in 0:00")
    quiet = io.StringIO()
    Meter(5, "x", "steps", None, stream=quiet, every_s=0.0).advance(1)  # None: a terminal only
    assert quiet.getvalue() == ""


def test_meter_bar_on_a_terminal_counts_what_it_shows() -> None:
    pytest.importorskip("tqdm")

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    m = Meter(10, "hintik sweep", "episodes", None, stream=stream)
    assert m.mode == "bar"
    m.advance(3, "3 written")
    m.bar.refresh()
    assert "3/10 episodes  30%" in stream.getvalue()
    m.close()


def test_sweep_progress_lines_on_stderr(tmp_path, capsys, monkeypatch) -> None:
    pytest.importorskip("pyarrow")
    monkeypatch.setattr(hintik.progress, "LOG_EVERY_S", 0.0)
    spec = {"sweep": {"batch_size": 2}, "fixed": {"run": {"max_steps": 4}},
            "grid": {"controller": ["pinv"], "seed": [0, 1, 2]}}
    hintik.sweep(spec, tmp_path / "a", progress=True)
    lines = _lines(capsys.readouterr().err)
    assert lines and lines[-1][:2] == (3, 3)
    assert all(abs(p - 100 * c / t) <= 100 / (2 * t) + 1 for c, t, p in lines)
    assert [c for c, _, _ in lines] == sorted(c for c, _, _ in lines)
    hintik.sweep(spec, tmp_path / "b")  # default: nothing unless stderr is a terminal
    assert capsys.readouterr().err == ""


def test_simulate_progress(capsys, monkeypatch) -> None:
    monkeypatch.setattr(hintik.progress, "LOG_EVERY_S", 0.0)
    arm, space = hintik.Arm("planar3"), hintik.Space.load("planar3-bend45L")
    cfg = hintik.RunConfig(controller="pinv", max_steps=4)
    hintik.simulate(arm, space, np.radians([165, -153, -11]), cfg, progress=True)
    lines = _lines(capsys.readouterr().err)
    assert [c for c, _, _ in lines] == [1, 2, 3, 4, 4] and lines[-1][1:] == (4, 100)
    hintik.simulate(arm, space, np.radians([165, -153, -11]), cfg)
    assert capsys.readouterr().err == ""


# ---------------------------------------------------------------- intervals
def test_wilson_interval() -> None:
    lo, hi = wilson(10, 24)  # by hand: centre 0.42822, half-width 0.18351
    assert lo == pytest.approx(0.244676, abs=1e-6) and hi == pytest.approx(0.611653, abs=1e-6)
    assert wilson(0, 24) == (0.0, pytest.approx(0.137976, abs=1e-6))
    assert wilson(24, 24) == (pytest.approx(1 - 0.137976, abs=1e-6), 1.0)
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_t_quantiles_and_mean_interval() -> None:
    for df, t in [(1, 12.706205), (5, 2.570582), (30, 2.042272), (31, 2.039513),
                  (40, 2.021075), (120, 1.979930), (1000, 1.962339)]:
        assert t95(df) == pytest.approx(t, abs=2e-4), df
    mean, lo, hi = mean_ci([1.0, 2.0, 3.0])  # s = 1: half-width t95(2) / sqrt(3)
    assert mean == 2.0 and hi - mean == pytest.approx(4.3027 / math.sqrt(3), abs=1e-9)
    assert mean - lo == pytest.approx(hi - mean)
    one = mean_ci([5.0])
    assert one[0] == 5.0 and math.isnan(one[1]) and math.isnan(one[2])


# ---------------------------------------------------------------- report data
def _row(controller: str, eta: float | None, collided: bool, depth: float,
         iters: float) -> dict:
    return {"controller": controller, "eta": eta, "status": "collided" if collided else
            "blocked", "collided": collided, "depth_m": depth, "min_clearance_m": 0.01,
            "nn_iters_median": iters}


def test_report_splits_by_controller_and_says_n_a() -> None:
    rows = [_row("hint-nn", e, False, 1.0 + 0.1 * s, 8.0 if e == 0.3 else 1.0)
            for e in (0.3, 1.0) for s in range(3)]
    rows += [_row("pinv", None, s == 0, 0.5, 0.0) for s in range(3)]
    assert label(None) == NA and set(groups(rows, "controller")) == {""}
    levels, per = by_level(rows, "eta")
    assert levels == [0.3, 1.0, NA] and list(per) == ["hint-nn", "pinv"]
    nn, pinv = per["hint-nn"], per["pinv"]
    assert nn[2] is None and pinv[0] is None and pinv[1] is None  # no pooling
    assert nn[0]["episodes"] == 3 and nn[0]["depth_mean_m"] == pytest.approx(1.1)
    assert pinv[2]["collision_rate"] == pytest.approx(1 / 3)
    assert pinv[2]["collision_rate_ci"] == pytest.approx(wilson(1, 3))
    assert math.isnan(pinv[2]["nn_iters"])  # a closed-form controller: n/a, not 0
    assert nn[0]["nn_iters"] == 8.0 and nn[1]["nn_iters"] == 1.0
    notes = "\n".join(_notes(rows, ["eta"]))
    assert "`n/a`" in notes and "eq. (7)" in notes and "docs/network.md" in notes
