"""Progress of a long run on stderr: a tqdm bar on a terminal, a log line now and then otherwise.

:class:`Meter` counts units (episodes of a sweep, control steps of a rollout) toward a
total. Where it writes to a terminal it draws a bar with an ETA; where it does not (a
file, a pipe, a notebook's captured stream) and was asked for (``enabled=True``), it
writes one line every :data:`LOG_EVERY_S` seconds and one at the end, so that a log
shows how far a run got. The count and the percentage are of the same number.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["Meter", "LOG_EVERY_S", "step_hook"]

#: [s] between two log lines when the stream is not a terminal
LOG_EVERY_S = 10.0


def _clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour)."""
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


class Meter:
    """Units done out of ``total``: a bar on a terminal, log lines otherwise.

    Args:
        total: units in all (> 0; fractions of a unit may be advanced).
        label: what runs (``"hintik sweep"``), the start of each log line.
        unit: the units' name (``"episodes"``, ``"steps"``).
        enabled: ``True``: a bar on a terminal, log lines otherwise; ``None``: a bar on
            a terminal, nothing otherwise; ``False``: nothing.
        stream: where to write (default: ``sys.stderr`` at construction).
        every_s: [s] between log lines (default :data:`LOG_EVERY_S`).
        short_note: shown at the end when the run stopped short of ``total``.
    """

    def __init__(self, total: float, label: str, unit: str, enabled: bool | None, *,
                 stream: TextIO | None = None, every_s: float | None = None,
                 short_note: str = "") -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.total, self.label, self.unit = total, label, unit
        self.n = 0.0
        self.note = ""
        self.short_note = short_note
        self.every_s = LOG_EVERY_S if every_s is None else every_s
        self.t0 = self.last = time.monotonic()
        self.bar: Any = None
        tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.mode = "off" if enabled is False or total <= 0 else "bar" if tty else (
            "log" if enabled else "off")
        if self.mode == "bar":
            self.bar = self._tqdm()
            if self.bar is None:
                self.mode = "log"

    def _tqdm(self) -> Any:
        try:
            from tqdm import tqdm
        except ModuleNotFoundError:
            return None
        size = shutil.get_terminal_size((100, 20))  # a pty may report 0 x 0: tqdm is mute
        return tqdm(
            total=self.total, file=self.stream, ncols=min(size.columns, 120),
            nrows=max(size.lines, 2), smoothing=0.1,
            bar_format=f"{self.label}: {{n:.0f}}/{{total:.0f}} {self.unit} "
                       "{percentage:3.0f}%|{bar}| [{elapsed}<{remaining}{postfix}]",
        )

    def advance(self, k: float, note: str | None = None) -> None:
        """``k`` more units done; ``note`` (e.g. "24 written") is shown beside the count."""
        n = min(self.n + k, self.total)
        self.n = float(round(n)) if abs(n - round(n)) < 1e-9 else n  # sums of shares
        if note is not None:
            self.note = note
        if self.mode == "bar":
            if note is not None:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(self.n - self.bar.n)
        elif self.mode == "log":
            now = time.monotonic()
            if now - self.last >= self.every_s:
                self.last = now
                self._line(now)

    def _line(self, now: float, final: bool = False) -> None:
        elapsed = now - self.t0
        pct = 100.0 * self.n / self.total
        if final:
            when = f"in {_clock(elapsed)}"
        else:
            left = elapsed * (self.total - self.n) / self.n if self.n > 0 else None
            when = f"{_clock(elapsed)} elapsed" + (
                f", about {_clock(left)} left" if left is not None else "")
        note = f", {self.note}" if self.note else ""
        print(f"{self.label}: {self.n:.0f}/{self.total:.0f} {self.unit} ({pct:.0f}%){note}, "
              f"{when}", file=self.stream, flush=True)

    def close(self, note: str | None = None) -> None:
        """End the bar, or write the last log line."""
        if note is None and self.short_note and self.n < self.total:
            note = self.short_note
        if note is not None:
            self.note = note
        if self.mode == "bar":
            if note is not None:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.close()
        elif self.mode == "log":
            self._line(time.monotonic(), final=True)
        self.mode = "off"


def step_hook(meter: Meter, on_step: Callable[[int], None] | None) -> Callable[[int], None]:
    """An ``on_step`` hook that advances ``meter`` by one step, then calls ``on_step``."""

    def hook(t: int) -> None:
        meter.advance(1)
        if on_step is not None:
            on_step(t)

    return hook
