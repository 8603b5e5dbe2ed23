"""The one progress display of long commands (``studio reproduce``, ``studio sweep``).

A command runs sections in order; each section has a number of units of work (closed loops,
solves, cases). The display shows the section, its bar, the units done, the rate and the
section's ETA, and the whole command's elapsed time and ETA once the remaining sections' times
are known (from the last run of the same command, kept in ``$STUDIO_CACHE/progress``). On a
terminal the bar is redrawn in place and notes print above it; otherwise (a log file, CI) a line
per section start, per 10 % and per section end. ``quiet`` prints nothing at all.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import time
from pathlib import Path

from studio.jit import cache_dir


def _cpu() -> float:
    """CPU seconds of this process and of the children it waited for (compilers, workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def _clock(seconds: float) -> str:
    if seconds != seconds or seconds == float("inf"):
        return "?"
    seconds = max(0, int(round(seconds)))
    return f"{seconds // 60}:{seconds % 60:02d}"


class Progress:
    """Sections with a bar, an ETA and notes on ``stream`` (default stderr).

    Parameters
    ----------
    command : the command's name (the key of the remembered section times, e.g. ``"reproduce"``)
    sections : names of the sections in order (for "section k/n" and the overall ETA); optional
    quiet : print nothing
    stream : where to draw (default ``sys.stderr``)
    width : bar width in characters
    remember : keep the section times of this run for the next run's overall ETA
    """

    def __init__(self, command: str, sections: list[str] | None = None, quiet: bool = False, stream=None,
                 width: int = 24, remember: bool = True):
        self.command, self.sections, self.quiet = command, list(sections or []), quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.width, self.remember = width, remember
        self.t0 = time.perf_counter()
        self.times: dict[str, float] = {}
        self.cpu_times: dict[str, float] = {}
        self._previous = self._load() if remember else {}
        self._name, self._total, self._done, self._initial, self._unit = None, 0, 0, 0, ""
        self._t_section, self._last_decile, self._drawn = 0.0, -1, False

    # -- sections ---------------------------------------------------------------------------
    def start(self, name: str, total: int, unit: str = "steps", initial: int = 0) -> None:
        """Begin section ``name`` with ``total`` units of work, ``initial`` of them already done
        (e.g. study cases found stored)."""
        if self._name is not None:
            self.finish()
        if name not in self.sections:
            self.sections.append(name)
        self._name, self._total, self._done, self._initial = name, max(0, int(total)), int(initial), int(initial)
        self._unit, self._t_section, self._last_decile = unit, time.perf_counter(), -1
        self._cpu_section = _cpu()
        self._draw(force=True)

    def advance(self, n: int = 1) -> None:
        """``n`` more units of the current section are done."""
        self._done = min(self._total, self._done + n) if self._total else self._done + n
        self._draw()

    def add(self, n: int) -> None:
        """The current section turned out to have ``n`` more units (e.g. a batch split up)."""
        self._total += n
        self._draw()

    def finish(self) -> float:
        """End the current section; returns its seconds."""
        if self._name is None:
            return 0.0
        seconds = time.perf_counter() - self._t_section
        self.times[self._name] = seconds
        self.cpu_times[self._name] = _cpu() - self._cpu_section
        self._done = max(self._done, self._total)
        if not self.quiet:
            if self.tty:
                self._write("\r\x1b[K" + self._line(final=True) + "\n")
            else:
                self._write(self._line(final=True) + "\n")
        self._name, self._drawn = None, False
        return seconds

    def close(self) -> dict[str, float]:
        """Finish the last section, remember the section times, return them (s)."""
        self.finish()
        if self.remember and self.times:
            self._save()
        return dict(self.times)

    def note(self, message: str) -> None:
        """A line of information, printed above the bar."""
        if self.quiet:
            return
        if self.tty and self._drawn:
            self._write("\r\x1b[K" + message + "\n")
            self._draw(force=True)
        else:
            self._write(message + "\n")

    @contextlib.contextmanager
    def captured(self):
        """Inside, lines other code prints to ``sys.stderr`` become notes (so that they do not
        break the bar); with ``quiet`` they are dropped."""
        progress = self

        class _Lines(io.TextIOBase):
            def __init__(self):
                self.buf = ""

            def write(self, text):
                self.buf += text
                while "\n" in self.buf:
                    line, self.buf = self.buf.split("\n", 1)
                    if line.strip():
                        progress.note(line)
                return len(text)

        lines = _Lines()
        with contextlib.redirect_stderr(lines):  # self.stream keeps the stream the bar draws on
            yield self
        if lines.buf.strip():
            self.note(lines.buf.strip())

    # -- drawing ----------------------------------------------------------------------------
    def eta(self) -> float:
        """Seconds left in the current section (nan until a unit is done)."""
        done = self._done - self._initial
        left = self._total - self._done
        elapsed = time.perf_counter() - self._t_section
        return left * elapsed / done if done > 0 else float("nan")

    def overall_eta(self) -> float:
        """Seconds left in the command: this section's ETA plus the remembered times of the sections after it."""
        if self._name is None or not self._previous:
            return float("nan")
        later = self.sections[self.sections.index(self._name) + 1:]
        if any(s not in self._previous for s in later):
            return float("nan")
        eta = self.eta()
        if eta != eta:
            eta = max(0.0, self._previous.get(self._name, float("nan")) - (time.perf_counter() - self._t_section))
        return eta + sum(self._previous[s] for s in later)

    def _line(self, final: bool = False) -> str:
        k = self.sections.index(self._name) + 1 if self._name in self.sections else 0
        head = f"[{self.command} {k}/{len(self.sections)}] {self._name}" if self.sections else f"[{self.command}] {self._name}"
        elapsed = time.perf_counter() - self._t_section
        if final:
            return f"{head}: done, {self._total} {self._unit} in {elapsed:.1f} s (total {_clock(time.perf_counter() - self.t0)})"
        frac = self._done / self._total if self._total else 0.0
        filled = int(round(frac * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        fresh = self._done - self._initial
        count = f"{self._done}/{self._total} {self._unit}"
        if self._initial:
            count += f" ({self._initial} stored, {fresh} new)"
        rate = fresh / elapsed if elapsed > 0 and fresh > 0 else 0.0
        text = f"{head} [{bar}] {count}"
        if rate:
            text += f", {rate:.3g}/s" if rate < 10 else f", {rate:.0f}/s"
        text += f", eta {_clock(self.eta())}"
        overall = self.overall_eta()
        text += f" | total {_clock(time.perf_counter() - self.t0)}" + (f", eta {_clock(overall)}" if overall == overall else "")
        return text

    def _draw(self, force: bool = False) -> None:
        if self.quiet or self._name is None:
            return
        if self.tty:
            self._write("\r\x1b[K" + self._line())
            self._drawn = True
            return
        decile = int(10 * self._done / self._total) if self._total else 0
        if force or decile > self._last_decile:
            self._last_decile = decile
            if not force or self._done == self._initial:
                self._write(self._line() + "\n")

    def _write(self, text: str) -> None:
        self.stream.write(text)
        self.stream.flush()

    # -- remembered section times ------------------------------------------------------------
    def _file(self) -> Path:
        return cache_dir() / "progress" / f"{self.command.replace(' ', '_')}.json"

    def _load(self) -> dict[str, float]:
        try:
            data = json.loads(self._file().read_text())
        except (OSError, ValueError):
            return {}
        return {str(k): float(v) for k, v in data.items()} if isinstance(data, dict) else {}

    def _save(self) -> None:
        try:
            path = self._file()
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(json.dumps({**self._previous, **self.times}, indent=1))
        except OSError:  # a read-only cache only costs the next run its overall ETA
            pass
