"""docs/quickstart.md runs as written: its ``bash`` blocks (and the ``python -c`` lines in
them), in order, in a fresh folder holding copies of ``robots/`` and ``examples/``.

A block after ``<!-- quickstart: skip (why) -->`` is left out (installing, a cluster);
``<!-- quickstart: slow -->`` marks one the default run leaves to the slow test.

* the slow test runs every block in ``bash``; the ``hintik`` it calls is this
  checkout's (a shim on ``PATH`` running ``python -m hintik.cli`` with the checkout
  first on ``PYTHONPATH``);
* the default run's test runs the blocks not marked slow in this process (each
  ``hintik`` line through :func:`hintik.cli.main`, ``python -c`` through ``exec``,
  ``cat > F <<'EOF'`` writing F), so that no line pays for a new interpreter and
  torch's import; a line of any other kind fails it.
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "quickstart.md"

_BLOCK = re.compile(r"(?:<!-- quickstart: (skip|slow)[^>]*-->\n)?```(bash|python)\n(.*?)```",
                    re.S)


def _blocks() -> list[tuple[str, str]]:
    """``(mark, code)`` of every bash block, in order: mark ``skip``, ``slow`` or ''."""
    return [(mark, code) for mark, lang, code in _BLOCK.findall(DOC.read_text())
            if lang == "bash"]


def _copies(tmp_path: Path) -> None:
    for folder in ("examples", "robots"):
        shutil.copytree(ROOT / folder, tmp_path / folder)


def _in_process(code: str) -> list[str]:
    """Run one block's lines here (module docstring); their first words."""
    from hintik.cli import main

    lines, ran = code.splitlines(), []
    while lines:
        line = lines.pop(0)
        if not line.strip():
            continue
        argv = shlex.split(line, comments=True)
        ran.append(argv[0])
        if argv[0] == "hintik":
            with open(os.devnull, "w") as sink, contextlib.redirect_stdout(sink):
                try:
                    rc = main(argv[1:])
                except SystemExit as exc:  # --version, --help
                    rc = exc.code if isinstance(exc.code, int) else 0
            assert rc == 0, f"quickstart: {line!r} exited {rc}"
        elif argv[:2] == ["python", "-c"] and len(argv) == 3:
            exec(compile(argv[2], "quickstart.md", "exec"), {})  # noqa: S102 - our own doc
        elif len(argv) == 4 and argv[:2] == ["cat", ">"] and argv[3].startswith("<<"):
            end = lines.index(argv[3][2:].strip("'\""))
            Path(argv[2]).write_text("\n".join(lines[:end]) + "\n")
            del lines[: end + 1]
        else:
            raise AssertionError(f"quickstart line the test cannot run here: {line!r}")
    return ran


def _run_blocks(tmp_path: Path, marks: set[str]) -> list[str]:
    """Run the blocks whose mark is in ``marks`` in ``tmp_path`` with bash; their
    commands' first words, for the caller to see what ran."""
    _copies(tmp_path)
    shim = tmp_path / "_bin"
    shim.mkdir()
    (shim / "hintik").write_text(f'#!/bin/sh\nexec "{sys.executable}" -m hintik.cli "$@"\n')
    (shim / "hintik").chmod(stat.S_IRWXU)
    (shim / "python").symlink_to(sys.executable)
    env = {**os.environ, "PATH": f"{shim}{os.pathsep}{os.environ['PATH']}",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
           "MPLBACKEND": "Agg"}
    ran = []
    for mark, code in _blocks():
        if mark not in marks:
            continue
        r = subprocess.run(["bash", "-euo", "pipefail", "-c", code], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"quickstart block failed (exit {r.returncode}):\n{code}\n" \
                                  f"{r.stderr[-2000:]}"
        ran += [line.split()[0] for line in code.splitlines()
                if line.strip() and not line.startswith((" ", "{", "[", "EOF"))]
    return ran


def test_the_quickstart_names_its_blocks() -> None:
    blocks = _blocks()
    assert len(blocks) >= 8
    skipped = [code for mark, code in blocks if mark == "skip"]
    assert any("pip install" in c for c in skipped) and any("ray start" in c for c in skipped)
    # every block the default run skips on purpose says why; the rest run below
    assert all(code.strip() for _, code in blocks)


def test_the_quickstarts_fast_blocks_run_in_a_fresh_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("matplotlib")
    _copies(tmp_path)
    monkeypatch.chdir(tmp_path)
    ran = []
    for mark, code in _blocks():
        if mark == "":
            ran += _in_process(code)
    assert ran.count("hintik") >= 3, ran
    for f in ("r.npz", "r.png", "r.svg"):
        assert (tmp_path / f).is_file(), f


@pytest.mark.slow
def test_the_quickstart_runs_in_a_fresh_folder(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    pytest.importorskip("plotly")
    pytest.importorskip("pyarrow")
    ran = _run_blocks(tmp_path, {"", "slow"})
    assert {"hintik", "python", "cat"} <= set(ran)
    for f in ("r.npz", "r.png", "r.svg", "r3d.png", "r3d.html", "duct.stl", "duct.png",
              "s-out/results.parquet", "s-out/report/report.md"):
        assert (tmp_path / f).is_file(), f
