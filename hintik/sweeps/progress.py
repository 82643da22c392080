"""The progress of a sweep: episodes done and written (:class:`hintik.progress.Meter`).

The count is of episodes, advanced within a batch by its share of each control step
(a batch of 8 episodes of at most 500 steps moves 8/500 an episode a step), so the
bar moves while a batch runs and its count and percentage agree; when the batch is
written the count jumps to the episodes written.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from hintik.progress import Meter
from hintik.sweeps.batches import BatchSpec

__all__: list[str] = []


class _Progress:
    """A sweep's meter: a tqdm bar on a terminal, log lines otherwise when asked for.

    Args:
        batches: the batches to run.
        enabled: ``True``: a bar on a terminal, a log line every 10 s otherwise;
            ``None``: a bar on a terminal only; ``False``: nothing.
    """

    def __init__(self, batches: Sequence[BatchSpec], enabled: bool | None) -> None:
        self.total = sum(b.size for b in batches)
        self.done = 0
        self.meter = Meter(self.total, "hintik sweep", "episodes", enabled)

    def stepper(self, batch: BatchSpec) -> tuple[Callable[[int], None] | None, Callable[[], None]]:
        """(on_step for the batch's rollout, call when the batch is written)."""
        if self.meter.mode == "off":
            return None, self.finish_batch(batch, 0)
        moved = [0.0]
        share = batch.size / max(batch.max_steps, 1)

        def on_step(_: int) -> None:
            moved[0] += share
            self.meter.advance(share)

        return on_step, lambda: self.finish_batch(batch, moved[0])()

    def finish_batch(self, batch: BatchSpec, moved: float) -> Callable[[], None]:
        """What to call when ``batch`` is written (``moved``: how far its steps moved)."""

        def finish() -> None:
            self.done += batch.size
            self.meter.advance(batch.size - moved, f"{self.done} written")

        return finish

    def close(self) -> None:
        self.meter.close(f"{self.done} written")
