"""Page assembly of ``wheelchair-ros report``: one self-contained ``index.html``.

Everything the page needs is inside it: the styles and the animation's script inline, every figure
an inline base64 PNG (a file:// page cannot fetch, and no network is used). Files written beside it
(the animation's GIF for slides) are linked, never loaded by the page. A page is built in memory
(:class:`Page`) and written only when complete (:func:`write_page`: a temporary file renamed onto
``index.html``), so a failed build never leaves a page that looks complete.
"""

from __future__ import annotations

import base64
import html
import io
import os
from dataclasses import dataclass, field
from pathlib import Path

STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1000px;color:#222;line-height:1.4}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.8em}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.9em;color:#444}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f4f4f4}
td.l,th.l{text-align:left}
.warn{background:#fff4e0;border-left:4px solid #e90;padding:.3em .8em}
.meta{font-size:.85em;color:#555}
#anim canvas{border:1px solid #ccc;background:#fff}
"""


@dataclass(frozen=True)
class Figure:
    """A matplotlib figure as PNG bytes and its one-line caption (what it shows, which thesis figure)."""

    png: bytes
    caption: str

    def html(self) -> str:
        data = base64.b64encode(self.png).decode("ascii")
        cap = html.escape(self.caption)
        return f'<figure><img src="data:image/png;base64,{data}" alt="{cap}"><figcaption>{cap}</figcaption></figure>'


@dataclass(frozen=True)
class Table:
    """A table: a header, rows of cells (str or number), an optional caption; first column left-aligned."""

    header: tuple[str, ...]
    rows: tuple[tuple, ...]
    caption: str = ""

    def html(self) -> str:
        def cell(v, tag, k):
            cls = ' class="l"' if k == 0 or isinstance(v, str) and not _numeric(v) else ""
            return f"<{tag}{cls}>{html.escape(_fmt(v))}</{tag}>"
        head = "".join(cell(h, "th", k) for k, h in enumerate(self.header))
        body = "".join("<tr>" + "".join(cell(v, "td", k) for k, v in enumerate(r)) + "</tr>" for r in self.rows)
        cap = f"<caption>{html.escape(self.caption)}</caption>" if self.caption else ""
        return f"<table>{cap}<tr>{head}</tr>{body}</table>"


def _numeric(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _fmt(v) -> str:
    if isinstance(v, float):
        return "–" if v != v else f"{v:.4g}" if abs(v) < 1e4 else f"{v:.6g}"
    return str(v)


@dataclass(frozen=True)
class Section:
    """A heading and its parts (Figure, Table, raw HTML strings, or plain text paragraphs via :func:`para`)."""

    heading: str
    parts: tuple = ()

    def html(self) -> str:
        inner = "".join(p if isinstance(p, str) else p.html() for p in self.parts)
        return f"<section><h2>{html.escape(self.heading)}</h2>{inner}</section>"


@dataclass(frozen=True)
class Page:
    """A report page: its title, what it was made from (``meta`` lines), warnings (shown first,
    never hidden), its sections, and the files written beside it (name -> bytes)."""

    title: str
    meta: tuple[str, ...]
    sections: tuple[Section, ...]
    warnings: tuple[str, ...] = ()
    beside: dict[str, bytes] = field(default_factory=dict)

    def html(self) -> str:
        meta = "".join(f"<div>{html.escape(m)}</div>" for m in self.meta)
        warn = ("<div class=\"warn\"><b>Warnings</b><ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in self.warnings)
                + "</ul></div>") if self.warnings else ""
        body = "".join(s.html() for s in self.sections)
        return (f"<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(self.title)}"
                f"</title><style>{STYLE}</style></head><body><h1>{html.escape(self.title)}</h1>"
                f"<div class=\"meta\">{meta}</div>{warn}{body}</body></html>\n")


def para(text: str) -> str:
    """A paragraph of plain text (escaped)."""
    return f"<p>{html.escape(text)}</p>"


def bullets(items) -> str:
    """A list of plain-text items (escaped); nothing for none."""
    items = list(items)
    return "<ul>" + "".join(f"<li>{html.escape(str(i))}</li>" for i in items) + "</ul>" if items else ""


def png(fig, *, dpi: int = 90) -> bytes:
    """A matplotlib figure as PNG bytes (the figure is closed)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def write_page(page: Page, out: Path) -> Path:
    """Write ``page`` as ``out/index.html`` with its files beside it; returns the page's path.

    The files beside it come first; the page is written to a temporary name and renamed, so
    ``index.html`` appears only complete."""
    out.mkdir(parents=True, exist_ok=True)
    for name, data in page.beside.items():
        (out / name).write_bytes(data)
    index = out / "index.html"
    tmp = out / ".index.html.partial"
    tmp.write_text(page.html(), encoding="utf-8")
    os.replace(tmp, index)
    return index
