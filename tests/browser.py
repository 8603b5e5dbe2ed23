"""Headless Chromium for the report tests: the page's DOM after load, its console messages and
a screenshot (Debian's chromium, installed by .ci/setup-system)."""

from __future__ import annotations

import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run", "--enable-logging=stderr", "--v=0"]
CONSOLE = re.compile(r":CONSOLE(?:\(\d+\)|:\d+)\]\s*(.*)")


def chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class Rendered:
    dom: str
    console: list[str]
    screenshot: Path

    def body_attribute(self, name: str) -> str | None:
        m = re.search(rf'<body[^>]*\s{name}="([^"]*)"', self.dom)
        return m.group(1) if m else None


def _run(page: Path, workdir: Path, extra: list[str], tag: str) -> subprocess.CompletedProcess:
    profile = workdir / f"profile-{tag}"  # a fresh user data dir per run
    cmd = [chromium(), *FLAGS, f"--user-data-dir={profile}", *extra, page.resolve().as_uri()]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180, cwd=workdir)


def render(page: Path, workdir: Path, width: int = 1280, height: int = 2000) -> Rendered:
    """Load ``page`` twice: once for the DOM after the load event, once for a screenshot."""
    dom = _run(page, workdir, ["--dump-dom"], "dom")
    shot = workdir / "screenshot.png"
    pic = _run(page, workdir, [f"--screenshot={shot}", f"--window-size={width},{height}"], "shot")
    console = [m.group(1) for log in (dom.stderr, pic.stderr) for m in CONSOLE.finditer(log)]
    return Rendered(dom.stdout, console, shot)


def blank(png: Path) -> bool:
    """True if the screenshot shows (nearly) nothing: under 0.2 % of its pixels differ from the
    most common colour (a blank or failed page is one colour)."""
    import matplotlib.image as mpimg
    import numpy as np

    img = (mpimg.imread(png)[..., :3] * 255).astype(int)
    flat = img.reshape(-1, 3) @ np.array([65536, 256, 1])
    values, counts = np.unique(flat, return_counts=True)
    return 1.0 - counts.max() / flat.size < 0.002


def check_page(page: Path, workdir: Path) -> Rendered:
    """Assert what a reader needs: no console message, every image decoded, every table
    there, a screenshot that is not blank. Returns the rendering for more checks."""
    html = page.read_text()
    r = render(page, workdir)
    assert r.console == [], f"console messages: {r.console[:5]}"
    n_img, n_table = html.count("<img "), html.count("<table>")
    assert r.body_attribute("data-images") == str(n_img), (r.body_attribute("data-images"), n_img)
    assert r.body_attribute("data-images-loaded") == str(n_img), "an image did not load"
    assert r.body_attribute("data-tables") == str(n_table)
    assert r.screenshot.exists() and not blank(r.screenshot), "blank screenshot"
    return r
