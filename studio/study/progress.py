"""The study's progress bar: the one progress display of long commands
(:class:`studio.report.progress.Progress`), one section "cases"."""

from __future__ import annotations

from studio.report.progress import Progress


class ProgressBar:
    """Counts finished cases of ``total``; ``initial`` of them were already stored (the display
    shows how many are stored and how many this run computed, with the rate and the ETA)."""

    def __init__(self, total: int, initial: int = 0, label: str = "study", stream=None, width: int = 30,
                 quiet: bool = False, unit: str = "cases"):
        self.total, self.done, self.initial = total, initial, initial
        self._progress = Progress(label, quiet=quiet, stream=stream, width=width, remember=False)
        self._progress.start(unit, total, unit, initial=initial)

    def update(self, n: int) -> None:
        self.done += n
        self._progress.advance(n)

    def close(self) -> None:
        self._progress.close()
