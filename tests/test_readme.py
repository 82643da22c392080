"""The README runs as written, in order: its shell commands and its Python blocks, from
a fresh folder holding copies of what they read (``examples/``, ``robots/``).

Only what :data:`SKIP` names is left out (set-up, the long ``hintik reproduce``, a
cluster); :data:`SHORTER` lists how the test cuts long commands down. A command of a
new kind fails the test until it is run here or skipped on purpose.
"""

from __future__ import annotations

import re
import shlex
import shutil
from pathlib import Path

import pytest

from hintik.cli import main

ROOT = Path(__file__).resolve().parent.parent

#: commands (by their start) the test does not run, and why
SKIP = {
    "pip install": "set-up (and `hintik reproduce` after it takes minutes; "
                   "the tests after it are this suite)",
    "ray start": "starts a cluster node (tests/test_cluster.py runs the cluster block)",
    "ray get-auth-token": "a cluster's token (tests/test_cluster.py)",
    "export RAY_AUTH_TOKEN": "a cluster's token (tests/test_cluster.py)",
    "hintik sweep s.toml": "needs a Ray cluster (tests/test_cluster.py starts one)",
}

#: what the test adds or replaces to keep a command short (the README shows full runs)
SHORTER = {
    "run": (["--max-steps", "40"], {}),
    "bench": ([], {"--steps": "5", "--batch": "4"}),
}


def _blocks(text: str) -> list[tuple[str, str]]:
    """The README's ``bash`` and ``python`` blocks, in order: (language, code)."""
    return re.findall(r"```(bash|python)\n(.*?)```", text, flags=re.S)


def _commands(code: str) -> list[list[str]]:
    """A bash block's commands as argument lists (comments and skipped ones removed)."""
    out = []
    for line in code.splitlines():
        argv = shlex.split(line, comments=True)
        if not argv or any(" ".join(argv).startswith(s) for s in SKIP):
            continue
        assert argv[0] == "hintik", f"README command not run by the test: {line!r} (SKIP?)"
        extra, replace = SHORTER.get(argv[1], ([], {}))
        argv = [replace.get(argv[i - 1], a) if i else a for i, a in enumerate(argv)]
        out.append(argv[1:] + extra)
    return out


def _cut_down_sweep(tmp_path: Path) -> None:
    """The example sweep's 72 episodes at 10 steps each: its full size is the example's
    own business (test_sweep.py runs it at a tiny size too), not the README's."""
    toml = tmp_path / "examples" / "sweep.toml"
    text = toml.read_text()
    assert "run.max_steps = 500" in text
    toml.write_text(text.replace("run.max_steps = 500", "run.max_steps = 10"))


def test_readme_runs_in_order(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                              capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("matplotlib")
    pytest.importorskip("pyarrow")
    blocks = _blocks((ROOT / "README.md").read_text())
    assert [lang for lang, _ in blocks].count("python") >= 2, "the API and the tube blocks"
    for folder in ("examples", "robots"):
        shutil.copytree(ROOT / folder, tmp_path / folder)
    _cut_down_sweep(tmp_path)
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    ran = []
    for lang, code in blocks:
        if lang == "python":
            exec(compile(code, "README.md", "exec"), scope)  # noqa: S102 - our own README
            continue
        for argv in _commands(code):
            rc = main(argv)
            err = capsys.readouterr().err
            assert rc == 0, f"hintik {' '.join(argv)}: exit {rc}: {err}"
            ran.append(argv[0])
    assert {"list", "run", "bench", "sweep", "sweep-report"} <= set(ran), ran
    assert (tmp_path / "r.npz").is_file() and (tmp_path / "r.png").is_file()
    assert (tmp_path / "sweep-out" / "report" / "report.md").is_file()
    assert scope["batch"].batch == 3
    assert (tmp_path / "sweep-py" / "results.parquet").is_file()
    assert scope["result"].total == 72
    # the README's tube call is how the shipped example was made
    assert (tmp_path / "my_duct.json").read_bytes() == (ROOT / "examples/my_duct.json").read_bytes()


def test_importing_the_loop_module_keeps_the_function() -> None:
    import hintik
    import hintik.sim.loop
    import hintik.sweeps

    assert callable(hintik.simulate) and hintik.simulate is hintik.sim.loop.simulate
    assert hintik.sweep is hintik.sweeps.sweep
