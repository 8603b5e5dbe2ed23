"""A text progress bar on stderr: redrawn in place on a terminal, a line per 10% otherwise."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Counts finished cases of ``total``; ``initial`` of them were already stored."""

    def __init__(self, total: int, initial: int = 0, label: str = "study", stream=None, width: int = 30,
                 unit: str = "cases"):
        self.total, self.done, self.initial = total, initial, initial
        self.unit = unit
        self.label, self.width = label, width
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last_decile = -1
        self._draw()

    def update(self, n: int) -> None:
        self.done += n
        self._draw()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
        elif self._last_decile < 10:
            self._draw(force=True)
        self.stream.flush()

    def _line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        filled = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.t0
        computed = self.done - self.initial
        rate = computed / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta_s = f"eta {eta:5.0f} s" if eta == eta else "eta     ? s"
        return (f"{self.label}: [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} {self.unit} "
                f"({self.initial} stored)  {rate:6.1f} {self.unit}/s  {eta_s}")

    def _draw(self, force: bool = False) -> None:
        if self.tty:
            self.stream.write("\r" + self._line())
            self.stream.flush()
            return
        decile = int(10 * self.done / self.total) if self.total else 10
        if force or decile > self._last_decile:
            self._last_decile = decile
            self.stream.write(self._line() + "\n")
            self.stream.flush()
