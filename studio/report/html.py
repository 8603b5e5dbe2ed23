"""A self-contained HTML report: sections with a "what to take from this" paragraph, tables and
figures with captions; figures embedded as data URIs, so ``index.html`` can be mailed or
archived alone.

The page carries a few lines of script that, once everything has loaded, count the images that
decoded and the tables, and log an error to the console for an image that did not: a headless
browser then checks the page (see ``tests/test_report_browser.py``).
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path

MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}


@dataclass(frozen=True)
class Cell:
    """A table cell: ``text`` and an optional CSS class (``good``, ``bad``, ``note``)."""

    text: str
    cls: str = ""


@dataclass
class Table:
    """``header`` (one or more rows) and ``rows`` of cells (str, number, None or :class:`Cell`)."""

    caption: str
    header: list[list]
    rows: list[list]
    note: str = ""


@dataclass
class Figure:
    path: Path
    caption: str


@dataclass
class Section:
    """A titled part of the report: the takeaway first, then paragraphs, tables and figures."""

    title: str
    takeaway: str = ""
    blocks: list = field(default_factory=list)
    anchor: str = ""

    def paragraph(self, text: str) -> "Section":
        self.blocks.append(str(text))
        return self

    def table(self, caption: str, header, rows, note: str = "") -> "Section":
        header = header if header and isinstance(header[0], (list, tuple)) else [header]
        self.blocks.append(Table(caption, [list(h) for h in header], [list(r) for r in rows], note))
        return self

    def figure(self, path, caption: str) -> "Section":
        self.blocks.append(Figure(Path(path), caption))
        return self


def fmt(x, digits: int = 1) -> str:
    """A number with a fixed number of decimals, ``-`` for None or NaN."""
    if x is None:
        return "–"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, (int,)) and not isinstance(x, bool):
        return f"{x:,}".replace(",", " ")
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if v != v:
        return "–"
    return f"{v:.{digits}f}"


def pct(x, digits: int = 1) -> Cell:
    """A signed percentage cell (``+12.3 %``)."""
    if x is None or x != x:
        return Cell("–")
    return Cell(f"{x:+.{digits}f} %", "num")


def data_uri(path: Path) -> str:
    mime = MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0; color: #1d1d1f;
       background: #fafafa; line-height: 1.45; }
main { max-width: 1180px; margin: 0 auto; padding: 1.2em 1.6em 3em; background: #fff; }
h1 { font-size: 1.6em; margin: 0.3em 0 0.1em; }
h2 { font-size: 1.25em; border-bottom: 2px solid #d0d7de; padding-bottom: 0.2em; margin-top: 2.2em; }
.subtitle { color: #555; margin-top: 0; }
.takeaway { background: #eef6ff; border-left: 4px solid #2f6fba; padding: 0.6em 0.9em; margin: 0.8em 0; }
.takeaway::before { content: "What to take from this: "; font-weight: 600; }
nav ol { columns: 2; font-size: 0.95em; }
table { border-collapse: collapse; margin: 0.6em 0 0.3em; font-size: 0.86em; }
caption { caption-side: top; text-align: left; font-weight: 600; padding: 0.3em 0; }
th, td { border: 1px solid #d0d7de; padding: 0.22em 0.5em; }
th { background: #f0f3f6; font-weight: 600; }
td.num, td.pct { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.text { text-align: left; }
tbody tr:nth-child(even) td { background: #f8f9fa; }
td.good { color: #116329; font-weight: 600; }
td.bad { color: #b42318; font-weight: 600; background: #fff1f0 !important; }
td.note { color: #666; }
.tablenote { font-size: 0.82em; color: #555; margin: 0 0 1em; max-width: 60em; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #e5e7eb; }
figcaption { font-size: 0.9em; color: #333; max-width: 62em; }
figcaption b { color: #000; }
.meta { font-size: 0.85em; color: #555; }
"""

SCRIPT = """
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images), ok = 0;
  imgs.forEach(function (img) {
    if (img.complete && img.naturalWidth > 0) { ok += 1; }
    else { console.error("image did not load: " + img.alt); }
  });
  document.body.setAttribute("data-images", String(imgs.length));
  document.body.setAttribute("data-images-loaded", String(ok));
  document.body.setAttribute("data-tables", String(document.querySelectorAll("table").length));
});
"""


def _cell(x, tag: str) -> str:
    if isinstance(x, Cell):
        cls = x.cls
        text = x.text
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        cls, text = "num", fmt(x, 0 if isinstance(x, int) else 2)
    elif x is None:
        cls, text = "num", "–"
    else:
        cls, text = "text", str(x)
    if tag == "td":
        if cls in ("good", "bad", "note"):
            cls += " num" if text[:1].isdigit() or text[:1] in "+-–" else " text"
        attr = f' class="{cls}"' if cls else ""
    else:
        attr = ""
    return f"<{tag}{attr}>{html.escape(text)}</{tag}>"


def _table(t: Table) -> str:
    head = "".join("<tr>" + "".join(_th(c) for c in row) + "</tr>" for row in t.header)
    body = "".join("<tr>" + "".join(_cell(c, "td") for c in row) + "</tr>" for row in t.rows)
    note = f'<p class="tablenote">{html.escape(t.note)}</p>' if t.note else ""
    return (f"<table><caption>{html.escape(t.caption)}</caption><thead>{head}</thead>"
            f"<tbody>{body}</tbody></table>{note}")


def _th(c) -> str:
    """A header cell; ``(text, span)`` spans columns."""
    if isinstance(c, tuple):
        text, span = c
        return f'<th colspan="{int(span)}">{html.escape(str(text))}</th>'
    return f"<th>{html.escape(str(c))}</th>"


def _figure(f: Figure, number: int) -> str:
    if not f.path.exists():
        raise FileNotFoundError(f"report figure missing: {f.path}")
    alt = html.escape(f"Figure {number}: {f.path.name}")
    return (f'<figure><img src="{data_uri(f.path)}" alt="{alt}">'
            f"<figcaption><b>Figure {number}.</b> {html.escape(f.caption)}</figcaption></figure>")


def _slug(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text.lower()).strip("-")


def render(title: str, sections: list[Section], subtitle: str = "", meta: str = "") -> str:
    """The whole page as a string."""
    parts, toc, n_fig = [], [], 0
    for s in sections:
        anchor = s.anchor or _slug(s.title)
        toc.append(f'<li><a href="#{anchor}">{html.escape(s.title)}</a></li>')
        body = [f'<h2 id="{anchor}">{html.escape(s.title)}</h2>']
        if s.takeaway:
            body.append(f'<p class="takeaway">{html.escape(s.takeaway)}</p>')
        for b in s.blocks:
            if isinstance(b, Table):
                body.append(_table(b))
            elif isinstance(b, Figure):
                n_fig += 1
                body.append(_figure(b, n_fig))
            else:
                body.append(f"<p>{html.escape(b)}</p>")
        parts.append("<section>" + "".join(body) + "</section>")
    sub = f'<p class="subtitle">{html.escape(subtitle)}</p>' if subtitle else ""
    metap = f'<p class="meta">{html.escape(meta)}</p>' if meta else ""
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{html.escape(title)}</title><style>{CSS}</style><script>{SCRIPT}</script></head>"
            f"<body><main><h1>{html.escape(title)}</h1>{sub}{metap}<nav><ol>{''.join(toc)}</ol></nav>"
            + "".join(parts) + "</main></body></html>\n")


def write(path: str | Path, title: str, sections: list[Section], subtitle: str = "", meta: str = "") -> Path:
    """Write the page to ``path`` (``index.html``); figures are read from their files and embedded."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(title, sections, subtitle, meta), encoding="utf-8")
    return path
