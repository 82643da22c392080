"""The machine hintik runs on: the ``--device`` check, the CPU's name, machine info."""

from __future__ import annotations

import os
import platform
from typing import Any

import torch

from hintik.errors import ConfigError, one_line

__all__ = ["check_device", "cpu_name", "machine_info"]


def check_device(text: str, types: tuple[str, ...] | None = None) -> torch.device:
    """``--device`` text -> a torch device usable here, else :class:`ConfigError`.

    Args:
        text: a torch device (cpu, cuda, cuda:1, mps, ...).
        types: the device types the caller supports (default: any torch supports).
    """
    try:
        dev = torch.device(text)
    except (RuntimeError, ValueError, TypeError):
        msg = f"--device {text!r}: not a device (cpu, cuda, cuda:1, mps, ...)"
        raise ConfigError(msg) from None
    if types is not None and dev.type not in types:
        raise ConfigError(f"--device {text!r}: this command runs on {' or '.join(types)}")
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"--device {text!r}: no CUDA device is available here")
    try:
        torch.zeros(1, device=dev)
    except (RuntimeError, AssertionError, ValueError, TypeError) as exc:
        raise ConfigError(f"--device {text!r}: not usable here ({one_line(exc, 80)})") from None
    return dev


def cpu_name() -> str:
    """The CPU's model name (from ``/proc/cpuinfo`` on Linux), else what ``platform`` says."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info(device: str | torch.device = "cpu") -> dict[str, Any]:
    """CPU model, cores, torch version and threads, the load (and the GPU's name on CUDA)."""
    info: dict[str, Any] = {
        "cpu": cpu_name(),
        "cores": os.cpu_count(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "python": platform.python_version(),
    }
    if hasattr(os, "getloadavg"):  # other work on the machine skews every timing
        info["load_avg_1m"] = round(os.getloadavg()[0], 2)
    dev = torch.device(device)
    if dev.type == "cuda" and torch.cuda.is_available():
        info["gpu"] = torch.cuda.get_device_name(dev)
    return info
