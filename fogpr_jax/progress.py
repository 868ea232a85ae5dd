"""A dependency-free text progress bar with rate and ETA.

The ETA counts only work done in this run: items found already finished (a resumed sweep)
are shown but excluded from the rate, so a resume does not promise an absurdly short wait.

    ETA = (total - done) * elapsed / (done - initial)
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``3725.2 -> '1:02:05'``; ``None``/inf -> ``'?'``."""
    if seconds is None or seconds != seconds or seconds == float("inf"):
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """Progress over ``total`` items: ``update(n)`` after each chunk, ``close()`` at the end.

    Args:
      total: number of items.
      initial: items already done (resumed), excluded from the rate.
      desc: label.
      stream: where to draw (default stderr); ``None`` disables output.
      clock: time source (injectable for tests).
      min_interval: seconds between redraws (the last update always draws).
      width: bar width in characters.
    """

    def __init__(self, total: int, initial: int = 0, desc: str = "", stream: TextIO | None = sys.stderr,
                 clock: Callable[[], float] = time.monotonic, min_interval: float = 0.5,
                 width: int = 24):
        self.total, self.initial, self.done = int(total), int(initial), int(initial)
        self.desc, self.stream, self.clock = desc, stream, clock
        self.min_interval, self.width = min_interval, width
        self.start = clock()
        self._last_draw = -float("inf")
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def eta(self) -> float | None:
        """Seconds left, from this run's rate; ``None`` before any progress."""
        fresh = self.done - self.initial
        if fresh <= 0:
            return None if self.done < self.total else 0.0
        return (self.total - self.done) * (self.clock() - self.start) / fresh

    def rate(self) -> float | None:
        dt = self.clock() - self.start
        fresh = self.done - self.initial
        return fresh / dt if dt > 0 and fresh > 0 else None

    def format(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        bar = "#" * fill + "." * (self.width - fill)
        rate = self.rate()
        rate_s = f"{rate:.3g}/s" if rate else "?/s"
        eta = self.eta()
        prefix = f"{self.desc} " if self.desc else ""
        return (f"{prefix}[{bar}] {self.done}/{self.total} {100 * frac:3.0f}% {rate_s} "
                f"elapsed {format_duration(self.clock() - self.start)} "
                f"ETA {format_duration(eta)}")

    def update(self, n: int = 1) -> None:
        self.done = min(self.total, self.done + int(n))
        now = self.clock()
        if now - self._last_draw >= self.min_interval or self.done >= self.total:
            self._draw()
            self._last_draw = now

    def _draw(self, end: str = "") -> None:
        if self.stream is None:
            return
        line = self.format()
        if self._tty:
            self.stream.write("\r" + line + end)
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None and self._tty:
            self._draw(end="\n")
