"""The README's Python API block runs as written (from a scratch folder)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_readme_python_block_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "the README has a Python block"
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    # the example sweep's 72 episodes, cut to a few steps each: its full size is the
    # example's own business (test_sweep.py runs it at a tiny size too), not the README's
    toml = tmp_path / "examples" / "sweep.toml"
    text = toml.read_text()
    assert "run.max_steps = 500" in text
    toml.write_text(text.replace("run.max_steps = 500", "run.max_steps = 10"))
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), scope)  # noqa: S102 - our own README
    assert (tmp_path / "r.npz").is_file() and (tmp_path / "r.png").is_file()
    assert scope["batch"].batch == 3
    assert (tmp_path / "sweep-out" / "results.parquet").is_file()
    assert scope["result"].total == 72


def test_importing_the_loop_module_keeps_the_function() -> None:
    import hintik
    import hintik.loop
    import hintik.sweeps

    assert callable(hintik.simulate) and hintik.simulate is hintik.loop.simulate
    assert hintik.sweep is hintik.sweeps.sweep
