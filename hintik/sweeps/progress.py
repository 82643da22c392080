"""The progress bar of a sweep: control steps done, episodes written (tqdm on a terminal)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from hintik.sweeps.batches import BatchSpec

__all__: list[str] = []


class _Progress:
    """A tqdm bar with an ETA on a terminal, nothing otherwise.

    It counts control steps (episodes x max_steps, so it moves within a batch) and
    shows the episodes written.
    """

    def __init__(self, batches: Sequence[BatchSpec], enabled: bool | None) -> None:
        if enabled is None:
            enabled = sys.stderr.isatty()
        self.bar: Any = None
        self.total = sum(b.size for b in batches)
        self.done = 0
        units = sum(b.size * b.max_steps for b in batches)
        if not (enabled and units):
            return
        try:
            from tqdm import tqdm
        except ModuleNotFoundError:
            return
        import shutil

        size = shutil.get_terminal_size((100, 20))  # a pty may report 0 x 0: tqdm is mute
        self.bar = tqdm(
            total=units,
            file=sys.stderr,
            ncols=min(size.columns, 120),
            nrows=max(size.lines, 2),
            smoothing=0.1,
            bar_format="{l_bar}{bar}| [{elapsed}<{remaining}]",
            desc=f"0/{self.total} episodes",
        )

    def stepper(self, batch: BatchSpec) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
        """(on_step for the batch's rollout, call when the batch is written)."""
        if self.bar is None:
            return None, self.finish_batch(batch, 0)
        moved = [0]

        def on_step(_: int) -> None:
            moved[0] += batch.size
            self.bar.update(batch.size)

        return on_step, lambda: self.finish_batch(batch, moved[0])()

    def finish_batch(self, batch: BatchSpec, moved: int) -> Callable[[], None]:
        def finish() -> None:
            self.done += batch.size
            if self.bar is not None:
                self.bar.set_description_str(f"{self.done}/{self.total} episodes", refresh=False)
                self.bar.update(batch.size * batch.max_steps - moved)

        return finish

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()

