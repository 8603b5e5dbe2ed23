"""Run every tutorial in docs/tutorials: its ```python blocks, in order, in one namespace; then
build the docs site, whose tutorials show those outputs and figures.

A tutorial runs in a fresh temporary working directory, so the files it writes stay there. Its
outputs are stored for the site build (docs/hooks/tutorials.py), which then needs not run it again.
"""

import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
sys.path.insert(0, str(DOCS / "hooks"))
import tutorials as hook  # noqa: E402  (the mkdocs hook: docs tooling, not a studio module)


@pytest.mark.parametrize("tutorial", TUTORIALS, ids=[t.stem for t in TUTORIALS])
def test_tutorial_runs(tutorial, tmp_path):
    text = tutorial.read_text()
    assert hook.python_blocks(text), f"{tutorial.name} has no python blocks"
    outputs = hook.run_blocks(tutorial.name, text, tmp_path)  # raises naming the block that failed
    assert len(outputs) == len(hook.python_blocks(text))
    hook.store(tutorial.name, text, outputs)


def test_render_puts_outputs_after_their_blocks():
    text = "intro\n\n```python\nprint(1)\n```\n\nmiddle\n\n```python\nx = 2\n```\nend\n"
    out = hook.render(text, [{"stdout": "1\n", "images": [{"name": "a.png", "png": "AAAA"}]},
                             {"stdout": "", "images": []}])
    assert out.index("print(1)") < out.index("Output:") < out.index("data:image/png;base64,AAAA") < out.index("middle")
    assert out.count("Output:") == 1 and out.endswith("x = 2\n```\nend\n")


def test_mkdocs_site_builds(tmp_path):
    """The docs site builds in strict mode with every nav page present, the API reference from
    the docstrings, and the tutorials with their outputs and figures."""
    import shutil
    import subprocess

    pytest.importorskip("mkdocs")
    root = DOCS.parent
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q", "-f", str(root / "mkdocs.yml"),
                           "-d", str(tmp_path / "site")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    site = tmp_path / "site"
    assert (site / "index.html").exists()
    api = (site / "api" / "index.html").read_text()
    assert "run_case" in api and "peak ground acceleration" in api  # rendered from the docstrings
    page = (site / "tutorials" / "40-compare-controllers" / "index.html").read_text()
    assert "Output:" in page and "LPV design: gamma =" in page and "data:image/png;base64," in page
    assert not (site / "hooks").exists()
    shutil.rmtree(site)
