"""Table cells and deterministic writers: CSV (canonical, raw values), Markdown and LaTeX (booktabs).

A :class:`Table` holds typed cells; each writer (Markdown, LaTeX, HTML) renders them with fixed formatting,
so the same data give byte-identical files. Display tables may divide a column by a power of ten (the
paper's "HV (×10⁸)", chosen from the data by :func:`choose_scale`); CSV files are written from plain records
with raw values (:func:`write_csv`). Integer columns (counts of steps, updates) show whole numbers.

Number format (Markdown / LaTeX): two decimals for ``1e-2 <= |x| < 1e5`` and for 0, otherwise
``%.2e``; the std of a cell follows its mean's format. A cell of a seed statistic reads
``mean ± std (n/N; −s3, −s4)``: ``n`` seeds included of the ``N`` seeds the env has, then the excluded
seeds (reasons in the table notes); one seed shows its value without ``±``, none shows ``–``.
"""

from __future__ import annotations

import csv
import html
import io
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DASH = "–"
#: Mark of an interval from a row with a single run on some task (the bootstrap misses its seed variation).
SINGLE_RUN = "‡"


@dataclass(frozen=True, slots=True)
class Stat:
    """Mean ± std over seeds with its seed count: ``n`` of ``total`` included, ``excluded`` listed."""

    mean: float | None
    std: float | None
    n: int
    total: int
    excluded: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class Interval:
    """A point estimate with a confidence interval; ``flag`` (a mark such as ``‡``) follows the interval."""

    point: float
    low: float
    high: float
    flag: str = ""


@dataclass(frozen=True, slots=True)
class Column:
    """A display column: ``label``, divided by ``10**scale`` in Markdown / LaTeX / HTML, with an optional mark;
    ``integer`` columns round their numbers to whole ones."""

    label: str
    scale: int = 0
    mark: str = ""
    align: str = "r"
    integer: bool = False


@dataclass(slots=True)
class Table:
    """A display table: typed cells (``str``, ``int``, ``float``, :class:`Stat`, :class:`Interval`, None)."""

    title: str
    columns: list[Column]
    rows: list[list[Any]]
    notes: list[str] = field(default_factory=list)
    label: str = ""


def seed_stat(values: Mapping[int, float], seeds: Sequence[int]) -> Stat:
    """Mean ± sample std (ddof 1) of the finite ``values`` of ``seeds``; the other seeds are excluded."""
    included = [s for s in seeds if s in values and math.isfinite(values[s])]
    arr = np.asarray([values[s] for s in included], dtype=np.float64)
    mean = float(np.mean(arr)) if arr.size else None
    std = float(np.std(arr, ddof=1)) if arr.size > 1 else None
    return Stat(mean, std, len(included), len(seeds), tuple(s for s in seeds if s not in included))


# ---------------------------------------------------------------------------- numbers

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_FROM_SUPERSCRIPT = str.maketrans("⁻⁰¹²³⁴⁵⁶⁷⁸⁹", "-0123456789")


def times_ten(k: int) -> str:
    """``×10³``, ``×10⁻²``: the display factor of a column divided by ``10**k``."""
    return "×10" + str(int(k)).translate(_SUPERSCRIPT)


def choose_scale(values: Iterable[float | None], preferred: int = 0) -> int:
    """The power of ten to divide a column by so that its numbers read well with two decimals.

    ``preferred`` (the paper's factor for the column, 0 for none) is kept when the largest magnitude
    divided by it lies in [0.1, 10⁴); otherwise the factor comes from the data: 0 when the largest
    magnitude lies in [0.1, 10⁴), else the power of ten of the largest magnitude (so it reads 1.00–9.99).
    A column without finite non-zero values keeps ``preferred``.
    """
    finite = [abs(float(v)) for v in values if v is not None and math.isfinite(float(v)) and v != 0]
    if not finite:
        return preferred
    top = max(finite)
    if 0.1 <= top / 10.0**preferred < 1e4:
        return preferred
    if 0.1 <= top < 1e4:
        return 0
    return math.floor(math.log10(top))



def _fixed(x: float) -> bool:
    return x == 0.0 or 1e-2 <= abs(x) < 1e5


def fmt_num(x: float | None, *, like: float | None = None) -> str:
    """Fixed display format; ``like`` picks the style of another number (a std follows its mean)."""
    if x is None or not math.isfinite(x):
        return DASH
    ref = x if like is None or not math.isfinite(like) else like
    text = f"{x:.2f}" if _fixed(ref) else f"{x:.2e}"
    return "0.00" if text == "-0.00" else text


def raw_num(x: Any) -> str:
    """CSV format: ``%.10g`` for floats, empty for None / NaN, ``str`` otherwise."""
    if x is None:
        return ""
    if isinstance(x, bool):
        return str(x).lower()
    if isinstance(x, float | np.floating):
        return "" if not math.isfinite(x) else format(float(x), ".10g")
    return str(x)


def _scaled(x: float | None, scale: int) -> float | None:
    return None if x is None else x / 10.0**scale


def _seed_tags(excluded: Iterable[int]) -> str:
    return ", ".join(f"−s{s}" for s in excluded)


def render_stat(stat: Stat, scale: int = 0) -> str:
    """``2.36 ± 0.01 (4/5; −s3)`` in plain text (Markdown)."""
    mean, std = _scaled(stat.mean, scale), _scaled(stat.std, scale)
    count = f"{stat.n}/{stat.total}" + (f"; {_seed_tags(stat.excluded)}" if stat.excluded else "")
    if mean is None:
        return f"{DASH} ({count})"
    value = fmt_num(mean) if std is None else f"{fmt_num(mean)} ± {fmt_num(std, like=mean)}"
    return f"{value} ({count})"


def render_interval(iv: Interval, scale: int = 0) -> str:
    point, low, high = (_scaled(v, scale) for v in (iv.point, iv.low, iv.high))
    return f"{fmt_num(point)} [{fmt_num(low, like=point)}, {fmt_num(high, like=point)}]{iv.flag}"


def render_cell(cell: Any, scale: int = 0, *, integer: bool = False) -> str:
    if cell is None:
        return DASH
    if isinstance(cell, Stat):
        return render_stat(cell, scale)
    if isinstance(cell, Interval):
        return render_interval(cell, scale)
    if isinstance(cell, bool):
        return "yes" if cell else "no"
    if isinstance(cell, int | np.integer):
        return str(int(cell))
    if isinstance(cell, float | np.floating):
        if integer and math.isfinite(cell):
            return str(round(float(cell) / 10.0**scale))
        return fmt_num(_scaled(float(cell), scale))
    return str(cell)


def _render(cell: Any, col: Column) -> str:
    return render_cell(cell, col.scale, integer=col.integer)


# ---------------------------------------------------------------------------- CSV


def write_csv(header: Sequence[str], records: Iterable[Sequence[Any]]) -> str:
    """CSV text with ``\\n`` line ends, raw numbers (:func:`raw_num`)."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for record in records:
        writer.writerow([raw_num(v) for v in record])
    return buf.getvalue()


# ---------------------------------------------------------------------------- Markdown


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _md_header(col: Column) -> str:
    scale = f" ({times_ten(col.scale)})" if col.scale else ""
    return _md_escape(f"{col.label}{col.mark}{scale}")


def to_markdown(table: Table, *, level: int = 3) -> str:
    """A Markdown section: heading, pipe table, notes as a bullet list."""
    lines = [f"{'#' * level} {table.title}", ""]
    lines.append("| " + " | ".join(_md_header(c) for c in table.columns) + " |")
    lines.append("|" + "|".join(":---" if c.align == "l" else "---:" for c in table.columns) + "|")
    for row in table.rows:
        cells = [_md_escape(_render(v, c)) for v, c in zip(row, table.columns, strict=True)]
        lines.append("| " + " | ".join(cells) + " |")
    if table.notes:
        lines.append("")
        lines.extend(f"- {_md_escape(note)}" for note in table.notes)
    return "\n".join(lines) + "\n"


def markdown_document(title: str, tables: Sequence[Table], intro: Sequence[str] = ()) -> str:
    parts = [f"# {title}\n"]
    if intro:
        parts.append("\n".join(intro) + "\n")
    parts.extend(to_markdown(t) for t in tables)
    return "\n".join(parts)


# ---------------------------------------------------------------------------- LaTeX

_TEX_SPECIAL = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "±": r"$\pm$",
    "−": r"$-$",
    "–": "--",
    "×": r"$\times$",
    "†": r"$^\dagger$",
    "λ": r"$\lambda$",
    "Λ": r"$\Lambda$",
    "≥": r"$\geq$",
    "≤": r"$\leq$",
    "…": r"\ldots{}",
    "ᵀ": r"$^\top$",
    "·": r"$\cdot$",
    "½": r"$\frac{1}{2}$",
}


_TIMES_TEN = re.compile("×10([⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)")


def tex_escape(text: str) -> str:
    """LaTeX-safe text (special characters and the few non-ASCII symbols the report uses).

    A display factor ``×10³`` (:func:`times_ten`) becomes ``$\\times 10^{3}$``.
    """
    parts = _TIMES_TEN.split(text)
    out = []
    for i, part in enumerate(parts):
        if i % 2:
            out.append(f"$\\times 10^{{{part.translate(_FROM_SUPERSCRIPT)}}}$")
        else:
            out.append("".join(_TEX_SPECIAL.get(ch, ch) for ch in part))
    return "".join(out)


def _tex_header(col: Column) -> str:
    text = tex_escape(col.label) + tex_escape(col.mark)
    if col.scale:
        text += " (" + tex_escape(times_ten(col.scale)) + ")"
    return text


def to_latex(table: Table) -> str:
    """A ``table`` float with a booktabs ``tabular`` (\\toprule, \\midrule, \\bottomrule) and the notes."""
    spec = "".join("l" if c.align == "l" else "r" for c in table.columns)
    lines = [
        r"\begin{table}[t]",
        r"\centering",
        r"\small",
        f"\\caption{{{tex_escape(table.title)}}}",
    ]
    if table.label:
        lines.append(f"\\label{{{table.label}}}")
    lines += [f"\\begin{{tabular}}{{{spec}}}", r"\toprule"]
    lines.append(" & ".join(_tex_header(c) for c in table.columns) + r" \\")
    lines.append(r"\midrule")
    for row in table.rows:
        cells = [tex_escape(_render(v, c)) for v, c in zip(row, table.columns, strict=True)]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    if table.notes:
        lines.append(r"\par\smallskip\footnotesize")
        lines.extend(tex_escape(note) + r"\par" for note in table.notes)
    lines.append(r"\end{table}")
    return "\n".join(lines) + "\n"


def latex_document(tables: Sequence[Table], comment: str = "") -> str:
    """Tables for ``\\input`` (needs ``\\usepackage{booktabs}``)."""
    head = "% Generated by morlbench report; needs \\usepackage{booktabs}.\n"
    if comment:
        head += "".join(f"% {line}\n" for line in comment.splitlines())
    return head + "\n" + "\n".join(to_latex(t) for t in tables)


# ---------------------------------------------------------------------------- HTML


def _html_header(col: Column) -> str:
    scale = f" ({times_ten(col.scale)})" if col.scale else ""
    return html.escape(f"{col.label}{col.mark}{scale}")


def to_html(table: Table, anchor: str) -> str:
    """A ``<section>`` with the title, the table (class ``report-table``) and its notes, ids from ``anchor``."""
    aligns = ["l" if c.align == "l" else "r" for c in table.columns]
    lines = [
        f'<section class="table" id="{html.escape(anchor)}">',
        f"<h3>{html.escape(table.title)}</h3>",
        f'<table class="report-table" data-title="{html.escape(table.title)}">',
        "<thead><tr>"
        + "".join(f'<th class="{a}">{_html_header(c)}</th>' for c, a in zip(table.columns, aligns, strict=True))
        + "</tr></thead>",
        "<tbody>",
    ]
    for row in table.rows:
        cells = "".join(
            f'<td class="{a}">{html.escape(_render(v, c))}</td>'
            for v, c, a in zip(row, table.columns, aligns, strict=True)
        )
        lines.append(f"<tr>{cells}</tr>")
    lines += ["</tbody>", "</table>"]
    if table.notes:
        lines.append('<ul class="notes">' + "".join(f"<li>{html.escape(n)}</li>" for n in table.notes) + "</ul>")
    lines.append("</section>")
    return "\n".join(lines) + "\n"
