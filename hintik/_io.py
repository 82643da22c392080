"""Writing the package's JSON files (spaces, pipes) with one clear error."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hintik.errors import OutputError

__all__ = ["write_json"]


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON; raises :class:`OutputError` if it cannot."""
    p = Path(path)
    try:
        p.write_text(json.dumps(data, indent=1) + "\n")
    except OSError as exc:
        raise OutputError(f"{p}: cannot write ({exc.strerror})") from None
    return p
