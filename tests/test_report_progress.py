"""The one progress display: sections, counts that move, an ETA, notes, quiet."""

import io
import sys

from studio.report.progress import Progress


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_sections_counts_and_eta_in_a_log():
    out = io.StringIO()
    p = Progress("demo", ["first", "second"], stream=out, remember=False)
    p.start("first", 20, "loops", initial=5)
    for _ in range(15):
        p.advance()
    p.start("second", 2, "designs")
    p.note("a note")
    p.advance(2)
    times = p.close()
    lines = out.getvalue().splitlines()
    assert set(times) == {"first", "second"} and set(p.cpu_times) == set(times)
    assert lines[0].startswith("[demo 1/2] first [") and "5/20 loops (5 stored, 0 new)" in lines[0]
    assert any("20/20 loops (5 stored, 15 new)" in line for line in lines)  # the stored count stays, the new moves
    assert any(line.startswith("[demo 1/2] first: done, 20 loops") for line in lines)
    assert "a note" in lines and lines[-1].startswith("[demo 2/2] second: done")
    assert len([line for line in lines if line.startswith("[demo 1/2] first [")]) <= 12  # a line per 10 %, not per step


def test_terminal_redraws_in_place_and_notes_go_above():
    out = Tty()
    p = Progress("demo", stream=out, remember=False)
    p.start("only", 4, "steps")
    p.advance()
    p.note("hello")
    p.advance(3)
    p.close()
    text = out.getvalue()
    assert text.count("\n") == 2  # the note and the final line; the bar itself is redrawn with \r
    assert "\r\x1b[Khello\n" in text and "eta" in text


def test_quiet_prints_nothing_and_captures_stray_prints():
    out = io.StringIO()
    p = Progress("demo", stream=out, quiet=True, remember=False)
    with p.captured():
        p.start("s", 1)
        print("from elsewhere", file=sys.stderr)
        p.advance()
    p.close()
    assert out.getvalue() == ""
    loud = io.StringIO()
    p = Progress("demo", stream=loud, remember=False)
    with p.captured():
        p.start("s", 1)
        print("from elsewhere", file=sys.stderr)
    p.close()
    assert "from elsewhere\n" in loud.getvalue()


def test_remembered_section_times_give_an_overall_eta(tmp_path, monkeypatch):
    monkeypatch.setenv("STUDIO_CACHE", str(tmp_path))
    first = Progress("eta-demo", ["a", "b"], stream=io.StringIO())
    first.start("a", 1)
    first.advance()
    first.start("b", 1)
    first.advance()
    first.close()
    again = Progress("eta-demo", ["a", "b"], stream=io.StringIO())
    again.start("a", 2)
    eta = again.overall_eta()
    assert eta == eta and eta >= 0  # a number, not nan: the sections' times of the first run are known
