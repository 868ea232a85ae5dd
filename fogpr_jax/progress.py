"""The sweep's progress bar: ``tqdm.auto`` (a text line on a terminal or log, a widget in a
notebook) with rate and ETA.

The ETA counts only work done in this run: items found already finished (a resumed sweep)
are shown but excluded from the rate (tqdm's ``initial``; no smoothing), so a resume does not
promise an absurdly short wait.

    ETA = (total - done) * elapsed / (done - initial)
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

from tqdm import asyncio as _tqdm_text
from tqdm.auto import tqdm

__all__ = ["Progress"]

# tqdm.auto picks its notebook class inside a Jupyter kernel, else the text one.
_WIDGET = tqdm is not _tqdm_text.tqdm


class Progress:
    """Progress over ``total`` items: ``update(n)`` after each chunk, ``close()`` at the end.

    Args:
      total: number of items.
      initial: items already done (resumed), excluded from the rate.
      desc: label.
      stream: where a text bar draws (default stderr); ``None`` disables the bar. A notebook
        draws its widget instead.
      clock: time source (injectable for tests).
      min_interval: seconds between redraws (the last update always draws).
    """

    def __init__(self, total: int, initial: int = 0, desc: str = "", stream: TextIO | None = sys.stderr,
                 clock: Callable[[], float] = time.monotonic, min_interval: float = 0.5):
        self.total, self.initial, self.done = int(total), int(initial), int(initial)
        self._bar = tqdm(total=self.total, initial=self.initial, desc=desc or None, file=stream,
                         disable=stream is None, mininterval=min_interval, miniters=1, smoothing=0,
                         unit="item", dynamic_ncols=True)
        # The rate and ETA on the injected clock (tqdm reads its own ``_time``).
        self._bar._time = clock
        self._bar.start_t = self._bar.last_print_t = clock()
        self.clock, self.start = clock, self._bar.start_t
        # A text bar holds the end of its line: a message written to the same stream must start
        # on a new line (the sweep's "interrupted ..." notes).
        self._tty = stream is not None and not _WIDGET

    def eta(self) -> float | None:
        """Seconds left, from this run's rate; ``None`` before any progress."""
        fresh = self.done - self.initial
        if fresh <= 0:
            return None if self.done < self.total else 0.0
        return (self.total - self.done) * (self.clock() - self.start) / fresh

    def rate(self) -> float | None:
        """Items per second done in this run; ``None`` before any."""
        dt = self.clock() - self.start
        fresh = self.done - self.initial
        return fresh / dt if dt > 0 and fresh > 0 else None

    def format(self) -> str:
        """The bar as a line of text."""
        return str(self._bar)

    def update(self, n: int = 1) -> None:
        n = min(int(n), self.total - self.done)
        if n <= 0:
            return
        self.done += n
        if not self._bar.update(n) and self.done >= self.total:
            self._bar.refresh()  # the last update always draws, whatever the interval

    def close(self) -> None:
        self._bar.close()
