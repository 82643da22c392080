"""The README's cluster block, run as written on the Ray the ``[ray]`` extra installs.

One machine plays the cluster: the head node in one home folder (where ``ray
get-auth-token --generate`` writes the token), the "other node" in a second home folder
that holds no token until the block's ``export RAY_AUTH_TOKEN``. The test adds only
what keeps the cluster its own (a free port, a temp folder, one CPU a node, no
dashboard) and stops exactly the processes it started (never ``ray stop``, which would
stop every Ray on the machine).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: a sweep of four short episodes (the block's `s.toml`)
SWEEP = """
[sweep]
batch_size = 2
[fixed]
robot = "planar3"
run.max_steps = 15
planner.max_segments = 8
tube.straight = 0.6
tube.length = 3.0
[grid]
tube.bend_deg = [30.0, 60.0]
eta = [0.5, 1.0]
"""


def _block() -> list[tuple[str, str]]:
    """The README's cluster block: (command, comment) per line."""
    text = (ROOT / "README.md").read_text()
    block = next(b for b in re.findall(r"```bash\n(.*?)```", text, flags=re.S)
                 if "ray get-auth-token" in b)
    lines = []
    for line in block.splitlines():
        cmd, _, comment = line.partition("#")
        if cmd.strip():
            lines.append((cmd.strip(), comment.strip()))
    return lines


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _ours(mark: str) -> list[int]:
    """The processes whose command line names ``mark``, and their descendants."""
    parent: dict[int, int] = {}
    hits: set[int] = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        parent[int(d.name)] = ppid
        if mark in cmd:
            hits.add(int(d.name))
    grew = True
    while grew:
        more = {p for p, pp in parent.items() if pp in hits and p not in hits}
        hits |= more
        grew = bool(more)
    return sorted(hits - {os.getpid()})


def _stop(mark: str) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        pids = _ours(mark)
        for pid in pids:
            try:
                os.kill(pid, sig)
            except OSError:
                pass
        deadline = time.monotonic() + 10
        while pids and time.monotonic() < deadline and _ours(mark):
            time.sleep(0.5)


def _sh(argv: list[str], env: dict[str, str], cwd: Path, timeout: float = 180) -> tuple[int, str]:
    r = subprocess.run(argv, env=env, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout + r.stderr


@pytest.mark.slow  # two Ray nodes and a sweep on them: about a minute on two cores
def test_the_readme_cluster_block_runs_with_token_authentication() -> None:
    pytest.importorskip("ray")
    pytest.importorskip("pyarrow")
    top = Path(tempfile.mkdtemp(prefix="hk", dir="/tmp"))  # short: Ray's socket paths
    head_home, node_home, work = top / "head", top / "node", top / "work"
    for d in (head_home, node_home, work):
        d.mkdir()
    (work / "s.toml").write_text(SWEEP)
    port = _free_port()
    base = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    base.update(PYTHONPATH=str(ROOT), RAY_USAGE_STATS_ENABLED="0", OMP_NUM_THREADS="1")
    head = {**base, "HOME": str(head_home)}
    node = {**base, "HOME": str(node_home)}
    own = {"--head": ["--num-cpus=1", "--include-dashboard=false", f"--temp-dir={top}/ray"],
           "--address": ["--num-cpus=1"]}
    # `ray start --head` writes its address to /tmp/ray/ray_current_cluster (whatever
    # --temp-dir says), where a later ray.init() would look for a cluster: put it back
    current = Path("/tmp/ray/ray_current_cluster")
    before = current.read_text() if current.is_file() else None
    try:
        # without a token, the head refuses to start and names the fix
        rc, out = _sh(["ray", "start", "--head", f"--port={port}", *own["--head"]], head, work)
        assert rc != 0 and "ray get-auth-token --generate" in out, out
        ran = []
        for cmd, comment in _block():
            cmd = cmd.replace("HEAD:6379", f"127.0.0.1:{port}").replace("=6379", f"={port}")
            argv = shlex.split(cmd)
            env = node if "other node" in comment else head
            if argv[0] == "export":
                name, _, value = argv[1].partition("=")
                assert (name, value) == ("RAY_AUTH_TOKEN", "TOKEN"), argv
                rc, token = _sh(["ray", "get-auth-token"], head, work)  # the head's token
                assert rc == 0 and len(token.strip()) >= 32, token
                # the other node before it has the token: refused in Ray's words
                rc, out = _sh(["ray", "start", f"--address=127.0.0.1:{port}",
                               *own["--address"]], node, work)
                assert rc != 0 and "AuthenticationError" in out, out
                node[name] = token.strip()
                continue
            if argv[0] == "hintik":
                argv = [sys.executable, "-m", "hintik.cli", *argv[1:], "--quiet", "--json"]
            elif argv[:2] == ["ray", "start"]:
                argv += own["--head" if "--head" in argv else "--address"]
            rc, out = _sh(argv, env, work, timeout=400)
            assert rc == 0, (cmd, out[-2000:])
            ran.append(argv[:2])
        assert [a[1] if a[0] == "ray" else "sweep" for a in ran] == [
            "get-auth-token", "start", "start", "sweep"]
        assert (head_home / ".ray" / "auth_token").is_file()
        assert (work / "d" / "results.parquet").is_file()
        # the cluster's results are those of the same sweep run here, episode by episode
        rc, out = _sh([sys.executable, "-m", "hintik.cli", "sweep", "s.toml", "--out", "local",
                       "--quiet"], base, work)
        assert rc == 0, out
        import pyarrow.parquet as pq

        a = pq.read_table(work / "local" / "results.parquet").to_pylist()
        b = pq.read_table(work / "d" / "results.parquet").to_pylist()
        key = [(x["episode_id"], x["status"], x["steps"]) for x in a]
        assert sorted(key) == sorted((x["episode_id"], x["status"], x["steps"]) for x in b)
        assert len(key) == 4
    finally:
        _stop(str(top))
        shutil.rmtree(top, ignore_errors=True)
        if current.is_file() and f":{port}" in current.read_text():
            if before is None:
                current.unlink()
            else:
                current.write_text(before)
