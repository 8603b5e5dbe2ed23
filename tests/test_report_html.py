"""The HTML report page: self-contained, every figure and table, checked in headless Chromium."""

import numpy as np
import pytest
from matplotlib.figure import Figure

from studio.report.html import Cell, Section, render, write
from browser import check_page, chromium, render as render_page

needs_chromium = pytest.mark.skipif(chromium() is None, reason="chromium not installed (.ci/setup-system)")


def _png(path):
    fig = Figure(figsize=(3, 2))
    ax = fig.subplots()
    ax.plot(np.arange(10), np.arange(10) ** 2)
    fig.savefig(path)
    return path


def test_page_is_self_contained_and_escaped(tmp_path):
    sec = Section("Results <1>", "take <this>").table("t", ["a", "b"], [[1.5, Cell("x", "bad")]])
    sec.figure(_png(tmp_path / "f.png"), "caption & more")
    html = render("title", [sec])
    assert "data:image/png;base64," in html and 'src="f.png"' not in html
    assert "Results &lt;1&gt;" in html and "take &lt;this&gt;" in html and "caption &amp; more" in html
    assert '<td class="bad text">x</td>' in html and "<b>Figure 1.</b>" in html


@needs_chromium
def test_browser_check_passes_a_good_page_and_fails_a_broken_image(tmp_path):
    good = Section("Good", "fine").table("t", ["a"], [[1]]).figure(_png(tmp_path / "f.png"), "a curve")
    page = write(tmp_path / "good" / "index.html", "good", [good])
    check_page(page, tmp_path / "good")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG not really")
    page = write(tmp_path / "bad" / "index.html", "bad", [Section("Bad").figure(bad, "broken")])
    r = render_page(page, tmp_path / "bad")
    assert r.body_attribute("data-images-loaded") == "0"
    assert any("image did not load" in line for line in r.console)


def test_blank_screenshot_is_detected(tmp_path):
    import matplotlib.image as mpimg

    from browser import blank

    white = np.ones((200, 300, 3))
    mpimg.imsave(tmp_path / "white.png", white)
    white[50:120, 40:260] = 0.2  # a block of text-coloured pixels
    mpimg.imsave(tmp_path / "drawn.png", white)
    assert blank(tmp_path / "white.png") and not blank(tmp_path / "drawn.png")
