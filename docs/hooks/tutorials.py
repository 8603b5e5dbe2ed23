"""mkdocs hook: the tutorials rendered with their outputs and figures.

Each tutorial's ```python blocks run in order, in one namespace, in a fresh temporary folder
(as ``tests/test_docs.py`` runs them). After each block the page shows what it printed and the
PNG figures it wrote (embedded as data URIs, so the site needs no extra files).

Running the tutorials takes minutes, so the outputs are kept in ``$STUDIO_CACHE/tutorials``
under a hash of the tutorial's text and of studio's sources: the test suite runs every tutorial
and stores its outputs there (``tests/test_docs.py``), and the site build in the same run
reuses them; a tutorial or a studio source that changed is run again by the build. With
``STUDIO_DOCS_OUTPUTS=off`` the build shows the tutorials without outputs.
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import io
import json
import os
import re
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent.parent
BLOCK = re.compile(r"^```python\n(.*?)^```[ \t]*\n?", re.S | re.M)
MAX_OUTPUT_LINES = 60
MAX_IMAGES_PER_BLOCK = 4


def _cache_dir() -> Path:
    d = Path(os.environ.get("STUDIO_CACHE", Path.home() / ".cache" / "studio")) / "tutorials"
    d.mkdir(parents=True, exist_ok=True)
    return d


def source_hash(text: str) -> str:
    """Hash of a tutorial's text and of every studio source and data file it may run."""
    h = hashlib.sha256(text.encode())
    for f in sorted((ROOT / "studio").rglob("*")):
        if f.is_file() and f.suffix in (".py", ".toml", ".c", ".h", ".at2", ".AT2", ".txt"):
            h.update(f.relative_to(ROOT).as_posix().encode())
            h.update(f.read_bytes())
    return h.hexdigest()[:20]


def python_blocks(text: str) -> list[str]:
    return BLOCK.findall(text)


def run_blocks(name: str, text: str, workdir: Path) -> list[dict]:
    """Run the python blocks of ``text`` in ``workdir``; per block, what it printed and the PNG
    files it wrote (name and base64). An exception names the block that raised it."""
    import matplotlib

    matplotlib.use("Agg")
    namespace = {"__name__": "__tutorial__"}
    outputs = []
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        for i, code in enumerate(python_blocks(text)):
            before = {p: p.stat().st_mtime_ns for p in workdir.rglob("*.png")}
            buf = io.StringIO()
            try:
                with contextlib.redirect_stdout(buf):
                    exec(compile(code, f"{name}[block {i + 1}]", "exec"), namespace)
            except Exception as exc:  # name the block that failed
                raise AssertionError(f"{name}, block {i + 1} failed: {exc!r}") from exc
            new = [p for p in sorted(workdir.rglob("*.png")) if before.get(p) != p.stat().st_mtime_ns]
            outputs.append({"stdout": buf.getvalue(),
                            "images": [{"name": p.relative_to(workdir).as_posix(),
                                        "png": base64.b64encode(p.read_bytes()).decode("ascii")}
                                       for p in new[:MAX_IMAGES_PER_BLOCK]]})
    finally:
        os.chdir(cwd)
    return outputs


def store(name: str, text: str, outputs: list[dict]) -> Path:
    path = _cache_dir() / f"{Path(name).stem}-{source_hash(text)}.json"
    tmp = path.with_suffix(f".{os.getpid()}.tmp")
    tmp.write_text(json.dumps(outputs))
    os.replace(tmp, path)
    return path


def outputs_for(name: str, text: str) -> list[dict]:
    """The outputs of the tutorial: from the cache, else by running it (and storing them)."""
    path = _cache_dir() / f"{Path(name).stem}-{source_hash(text)}.json"
    if path.exists():
        return json.loads(path.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        outputs = run_blocks(name, text, Path(tmp))
    store(name, text, outputs)
    return outputs


def render(text: str, outputs: list[dict]) -> str:
    """``text`` with each python block followed by its output and figures."""
    pieces, pos = [], 0
    for match, out in zip(BLOCK.finditer(text), outputs):
        pieces.append(text[pos:match.end()])
        pos = match.end()
        extra = []
        lines = out["stdout"].rstrip("\n").splitlines()
        if lines:
            if len(lines) > MAX_OUTPUT_LINES:
                lines = lines[:MAX_OUTPUT_LINES] + [f"... ({len(lines) - MAX_OUTPUT_LINES} more lines)"]
            body = "\n".join(line.replace("```", "'''") for line in lines)
            extra.append(f'\n<div class="tutorial-output" markdown>\n\nOutput:\n\n```text\n{body}\n```\n\n</div>\n')
        for img in out["images"]:
            extra.append(f"\n![{img['name']}](data:image/png;base64,{img['png']})\n\n*{img['name']}, written by the "
                         "block above.*\n")
        pieces.append("".join(extra))
    pieces.append(text[pos:])
    return "".join(pieces)


def on_page_markdown(markdown, page, config, files):
    if not page.file.src_uri.startswith("tutorials/") or os.environ.get("STUDIO_DOCS_OUTPUTS") == "off":
        return markdown
    return render(markdown, outputs_for(page.file.src_uri, markdown))
