"""``index.html``: every table and figure of a report on one self-contained page.

The page needs no network: the style sheet is inline, figures are the report's own PNG files by relative
path (``plots/…``), and no script is loaded. The text is deterministic (no timestamps), so two builds of
one store give the same page. Tables are rendered by :func:`morlbench.reports.tables.to_html`; each is a
``<table class="report-table" data-title="…">`` inside a ``<section>`` with an id, listed in the contents.
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

from morlbench.reports.tables import Table, to_html

INDEX = "index.html"

_STYLE = """
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: #1b1b1b; background: #fff; margin: 0 auto; max-width: 1180px; padding: 1.2em 1.6em 4em; }
h1 { font-size: 1.7em; margin: 0.3em 0 0.4em; }
h2 { font-size: 1.3em; margin: 2.0em 0 0.6em; padding-bottom: 0.2em; border-bottom: 1px solid #ccc; }
h3 { font-size: 1.05em; margin: 1.4em 0 0.4em; }
code { font: 0.92em ui-monospace, "DejaVu Sans Mono", monospace; background: #f3f3f3; padding: 0 0.2em; }
nav ol { columns: 2; font-size: 0.92em; }
.scroll { overflow-x: auto; }
table.report-table { border-collapse: collapse; font-size: 0.86em; margin: 0.3em 0 0.5em;
                     font-variant-numeric: tabular-nums; }
table.report-table th, table.report-table td { padding: 0.25em 0.6em; white-space: nowrap; }
table.report-table thead th { border-top: 2px solid #333; border-bottom: 1px solid #333; }
table.report-table tbody tr:last-child td { border-bottom: 2px solid #333; }
table.report-table tbody tr:nth-child(even) { background: #f6f7f9; }
.l { text-align: left; } .r { text-align: right; }
ul.notes { font-size: 0.82em; color: #444; margin: 0.2em 0 1em; padding-left: 1.3em; }
figure { margin: 1em 0 1.6em; }
figure img { max-width: 100%; height: auto; border: 1px solid #e3e3e3; }
figcaption { font-size: 0.85em; color: #555; }
ul.files { columns: 3; font-size: 0.85em; }
""".strip()


@dataclass(slots=True)
class Section:
    """One heading of the page: its tables, then its figures (``(caption, relative PNG path)``)."""

    anchor: str
    title: str
    tables: list[Table] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)
    text: list[str] = field(default_factory=list)


def slug(text: str) -> str:
    """An id from a title: lower case, runs of other characters as one ``-``."""
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"


def inline(text: str) -> str:
    """Escaped text with the report's Markdown backticks as ``<code>``."""
    parts = html.escape(text).split("`")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def page(title: str, intro: Sequence[str], sections: Sequence[Section], files: Sequence[str]) -> str:
    """The HTML text of the report page.

    Args:
        title: Page title and heading.
        intro: Summary paragraphs (Markdown-style text; blank entries separate paragraphs).
        sections: In page order.
        files: Relative paths of the report's files (linked at the end).
    """
    used: set[str] = set()

    def unique(anchor: str) -> str:
        base, k = anchor, 2
        while anchor in used:
            anchor, k = f"{base}-{k}", k + 1
        used.add(anchor)
        return anchor

    body = [f"<h1>{html.escape(title)}</h1>"]
    paragraphs = " ".join(line if line else "\n" for line in intro).split("\n")
    body += [f"<p>{inline(p.strip())}</p>" for p in paragraphs if p.strip()]
    anchors = [unique(s.anchor) for s in sections]
    body.append("<nav><h2>Contents</h2><ol>")
    body += [
        f'<li><a href="#{a}">{html.escape(s.title)}</a></li>' for a, s in zip(anchors, sections, strict=True)
    ]
    body.append("</ol></nav>")
    for anchor, section in zip(anchors, sections, strict=True):
        body.append(f'<h2 id="{anchor}">{html.escape(section.title)}</h2>')
        if section.text:
            body.append("<ul>" + "".join(f"<li>{inline(t)}</li>" for t in section.text) + "</ul>")
        for table in section.tables:
            body.append('<div class="scroll">' + to_html(table, unique(f"{anchor}-{slug(table.title)}")) + "</div>")
        for caption, src in section.figures:
            body.append(
                f'<figure><a href="{html.escape(src)}"><img src="{html.escape(src)}" alt="{html.escape(caption)}"></a>'
                f"<figcaption>{html.escape(caption)} (<code>{html.escape(src)}</code>; PDF beside it)</figcaption>"
                "</figure>"
            )
    body.append(f'<h2 id="{unique("files")}">Files</h2><ul class="files">')
    body += [f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>' for f in files]
    body.append("</ul>")
    head = (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{html.escape(title)}</title>\n<style>\n{_STYLE}\n</style>\n</head>\n<body>\n"
    )
    return head + "\n".join(body) + "\n</body>\n</html>\n"
