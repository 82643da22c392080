"""The Ray backend of a sweep: each batch a Ray task, each chunk written by the driver
as its task returns."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from hintik.errors import ConfigError
from hintik.sweeps.batches import BatchSpec
from hintik.sweeps.progress import _Progress
from hintik.sweeps.runner import run_batch
from hintik.sweeps.store import _Store

__all__: list[str] = []


def _ray_task(batch: BatchSpec, device: str, threads: int) -> list[dict[str, Any]]:
    """A Ray task: one batch -> its rows (the driver writes them)."""
    return run_batch(batch, device=device, threads=threads).rows


def _ray(address: str | None) -> Any:
    """The ray module, and a check of ``address`` unless a Ray session is already up."""
    try:
        import ray
    except ModuleNotFoundError:
        raise ConfigError("--backend ray needs Ray: pip install 'hintik[ray]'") from None
    if not ray.is_initialized():
        _check_address(address)
    return ray


def _check_address(address: str | None) -> None:
    """Fail fast on a host:port nobody listens on (Ray itself retries for minutes)."""
    if address is None or address in ("auto", "local"):
        return
    import socket

    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise ConfigError(
            f"--address {address!r}: expected HOST:PORT (as `ray start --head` prints), "
            "ray://HOST:PORT or auto"
        )
    try:
        socket.create_connection((host, int(port)), timeout=10).close()
    except OSError as exc:
        raise ConfigError(
            f"--address {address}: no Ray cluster answers there ({exc.strerror or exc}); "
            "start one with `ray start --head`"
        ) from None


def _run_ray(
    batches: Sequence[BatchSpec],
    store: _Store,
    bar: _Progress,
    *,
    address: str | None,
    device: str,
    threads: int,
) -> None:
    """Each batch a Ray task; the driver writes each chunk as its task returns."""
    ray = _ray(address)
    started = False
    if not ray.is_initialized():
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        except Exception as exc:  # ConnectionError, ValueError: a bad or unreachable address
            raise ConfigError(f"--address {address}: cannot join a Ray cluster ({exc})") from None
        started = True
    try:
        task = ray.remote(num_cpus=1)(_ray_task)
        pending = {task.remote(b, device, threads): b for b in batches}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            b = pending.pop(ready[0])
            store.write_chunk(ray.get(ready[0]))
            bar.finish_batch(b, 0)()
    finally:
        if started:
            ray.shutdown()
