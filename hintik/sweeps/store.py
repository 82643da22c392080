"""The output folder of a sweep: the parquet chunk per batch (written atomically), the
manifest, the lock, what a resumed sweep finds done, and the consolidated
``results.parquet`` (:func:`read_results`)."""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hintik.errors import ConfigError, OutputError
from hintik.sweeps.expansion import EpisodeSpec
from hintik.sweeps.params import PARAMS
from hintik.sweeps.runner import _METRICS

__all__ = ["read_results", "RESULTS", "CHUNKS", "MANIFEST"]

RESULTS = "results.parquet"
CHUNKS = "chunks"
MANIFEST = "sweep.json"


def _pa() -> tuple[Any, Any]:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        raise ConfigError("sweep results need pyarrow: pip install 'hintik[sweep]'") from None
    return pa, pq


def _schema() -> Any:
    pa, _ = _pa()
    types_ = {
        "float": pa.float64(),
        "int": pa.int64(),
        "bool": pa.bool_(),
        "str": pa.string(),
        "string": pa.string(),
        "floats": pa.list_(pa.float64()),
        "hidden": pa.list_(pa.int64()),
        "moves": pa.list_(pa.list_(pa.float64())),
    }
    fields = [("episode_id", pa.string()), ("index", pa.int64()), ("group_id", pa.string())]
    fields += [(k, types_[p.kind]) for k, p in PARAMS.items()]
    fields += [(k, types_[t]) for k, t in _METRICS]
    return pa.schema(fields)


def _fsync_dir(d: Path) -> None:
    if os.name != "posix":
        return
    fd = os.open(d, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(table: Any, dest: Path) -> None:
    """Write a parquet file so that ``dest`` is either absent/old or complete."""
    _, pq = _pa()
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            pq.write_table(table, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, dest)
        _fsync_dir(dest.parent)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise OutputError(f"{dest}: cannot write ({exc.strerror or exc})") from None


class _Store:
    """The output folder: manifest, chunks, consolidated results, a lock."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self.chunks = out / CHUNKS
        self._lock: Any = None
        self._next = 0

    def open(self, resume: bool) -> None:
        out = self.out
        if out.exists() and not out.is_dir():
            raise OutputError(f"--out {out}: exists and is not a folder")
        try:
            self.chunks.mkdir(parents=True, exist_ok=True)
            probe = self.chunks / f".probe-{os.getpid()}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise OutputError(f"--out {out}: cannot write ({exc.strerror or exc})") from None
        self._take_lock()
        if not resume and (self.chunk_files() or (out / RESULTS).exists()):
            raise OutputError(
                f"--out {out}: already holds a sweep's results; pass --resume to finish "
                "it, or choose another folder"
            )
        for stale in self.chunks.glob(".part-*.tmp-*"):  # a write cut off by a kill
            with contextlib.suppress(OSError):
                stale.unlink()
        nums = [int(p.stem.split("-")[1]) for p in self.chunk_files()]
        self._next = max(nums, default=-1) + 1

    def _take_lock(self) -> None:
        try:
            import fcntl
        except ModuleNotFoundError:  # pragma: no cover - not POSIX
            return
        f = open(self.out / ".lock", "a")  # noqa: SIM115 - held for the sweep's life
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            raise OutputError(f"--out {self.out}: another sweep is running in it") from None
        self._lock = f  # released when the process ends, however it ends

    def close(self) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def chunk_files(self) -> list[Path]:
        return sorted(
            p
            for p in self.chunks.glob("part-*.parquet")
            if p.stem.split("-")[1].isdigit()
        )

    def write_chunk(self, rows: list[dict[str, Any]]) -> Path:
        pa, _ = _pa()
        table = pa.Table.from_pylist(rows, schema=_schema())
        dest = self.chunks / f"part-{self._next:04d}.parquet"
        self._next += 1
        _write_atomic(table, dest)
        return dest

    def write_manifest(self, info: dict[str, Any]) -> None:
        dest = self.out / MANIFEST
        tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
        try:
            with open(tmp, "w") as f:
                json.dump(info, f, indent=1)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, dest)
        except OSError as exc:
            raise OutputError(f"{dest}: cannot write ({exc.strerror or exc})") from None


def _read_chunks(chunks: Sequence[Path]) -> Any:
    pa, pq = _pa()
    tables = []
    for p in chunks:
        try:
            tables.append(pq.read_table(p))
        except Exception as exc:  # a damaged file: say so, its episodes run again
            print(f"hintik: warning: skipping unreadable chunk {p} ({exc})", file=sys.stderr)
    if not tables:
        return _schema().empty_table()
    return pa.concat_tables(tables, promote_options="default")


def _done_ids(store: _Store) -> set[str]:
    t = _read_chunks(store.chunk_files())
    return set(t.column("episode_id").to_pylist()) if t.num_rows else set()


def _consolidate(store: _Store, episodes: Sequence[EpisodeSpec]) -> Path:
    """results.parquet: one row per episode of this sweep, first chunk's row, sweep order."""
    t = _read_chunks(store.chunk_files())
    order = {e.episode_id: e.index for e in episodes}
    seen: set[str] = set()
    take = []
    for i, eid in enumerate(t.column("episode_id").to_pylist()):
        if eid in order and eid not in seen:
            seen.add(eid)
            take.append(i)
    take.sort(key=lambda i: order[t.column("episode_id")[i].as_py()])
    out = t.take(take)
    dest = store.out / RESULTS
    _write_atomic(out, dest)
    return dest


def read_results(out: str | Path) -> Any:
    """The results of a sweep folder as a pyarrow Table (chunks, deduped, if not finished)."""
    d = Path(out)
    _, pq = _pa()
    if (d / RESULTS).is_file():
        return pq.read_table(d / RESULTS)
    store = _Store(d)
    if not store.chunks.is_dir() or not store.chunk_files():
        raise OutputError(f"{d}: no sweep results ({RESULTS} or {CHUNKS}/) in it")
    t = _read_chunks(store.chunk_files())
    seen: set[str] = set()
    take = []
    for i, eid in enumerate(t.column("episode_id").to_pylist()):
        if eid not in seen:
            seen.add(eid)
            take.append(i)
    return t.take(take)
