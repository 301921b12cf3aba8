"""Tables for a terminal or a pipe (``morlbench list …``).

On a terminal a table is laid out to the terminal's width with one rule: an identifier (env,
algorithm, config hash, key, …) is never wrapped or cut, so every name can be copied and grepped
whole. Text columns wrap at spaces, never inside a word. When the identifiers and the longest
words cannot all fit, the least important columns are left out (their names go to stderr) rather
than broken; ``--json`` shows everything. When stdout is not a terminal the rows are written as
plain tab-separated lines (a header line first), nothing cut, no colours, no borders.

Columns are plain data (:class:`Col`), so a command can add one (a run's progress, its budget)
by appending a ``Col`` and a value per row.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import IO, Any

#: Characters between two columns on a terminal: one space of padding and the (blank) divider.
GAP = 2
#: Narrowest a ``fold`` column gets: its longer words are folded at this width.
FOLD_MIN = 12


@dataclass(frozen=True, slots=True)
class Col:
    """A column: its header, whether it holds identifiers, and when it may be left out."""

    name: str
    ident: bool = False
    """Identifiers are never wrapped or cut (the column is as wide as its longest cell)."""
    fold: bool = False
    """Free text (notes, error messages) whose words longer than ``FOLD_MIN`` may be folded."""
    drop: int = 0
    """0: always shown. Higher numbers are left out first when a terminal is too narrow."""
    justify: str = "left"
    terminal: Callable[[str], str] | None = None
    """A shorter form of a cell for the terminal only (tab-separated rows and JSON keep the value)."""


def short_steps(n: int) -> str:
    """``2000`` -> ``2k``, ``3000000`` -> ``3M``, ``1500000`` -> ``1.5M``, ``1234`` -> ``1,234``."""
    for size, suffix in ((1_000_000, "M"), (1_000, "k")):
        if n >= size and (n * 100) % size == 0:
            return f"{n / size:g}{suffix}"
    return f"{n:,}"


def short_counts(text: str) -> str:
    """``"1500000/3000000"`` -> ``"1.5M/3M"``: every integer between slashes in :func:`short_steps` form."""
    return "/".join(short_steps(int(p)) if p.isdigit() else p for p in text.split("/"))


def cell_text(value: Any) -> str:
    """One line of text for a cell (no tabs or newlines, ``None`` as empty)."""
    if value is None:
        return ""
    return " ".join(str(value).split()) if isinstance(value, str) else str(value)


def _terminal_text(col: Col, value: Any) -> str:
    text = cell_text(value)
    return col.terminal(text) if col.terminal is not None and text else text


def tsv(cols: Sequence[Col], rows: Sequence[Sequence[Any]]) -> str:
    """Header line and rows, tab-separated, one line each."""
    lines = ["\t".join(c.name for c in cols)]
    lines += ["\t".join(cell_text(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def _min_width(col: Col, cells: Sequence[str]) -> int:
    header = max((len(w) for w in col.name.split()), default=0)
    if col.ident:
        return max([header, *(len(c) for c in cells)])
    longest = max([0, *(len(w) for c in cells for w in c.split())])
    return max(header, min(longest, FOLD_MIN) if col.fold else longest)


def _natural_width(cells: Sequence[str]) -> int:
    """The width that wraps no cell (headers may still wrap at their spaces)."""
    return max([0, *(len(c) for c in cells)])


def layout(cols: Sequence[Col], rows: Sequence[Sequence[Any]], width: int) -> tuple[list[int], list[int | None]]:
    """``(shown column indices, width per column or None when hidden)`` for a terminal ``width``.

    Every shown column gets at least its minimum (identifiers whole, text's longest word); the
    rest of the width completes the text columns closest to their natural width first. Columns are
    left out, highest ``drop`` first, until the minima fit; if even the columns that are never
    dropped do not fit, they are kept at their minima (the terminal then wraps whole lines).
    """
    cells = [[_terminal_text(c, r[i]) for r in rows] for i, c in enumerate(cols)]
    mins = [_min_width(c, cells[i]) for i, c in enumerate(cols)]
    natural = [max(m, _natural_width(cells[i])) for i, m in enumerate(mins)]
    shown = list(range(len(cols)))

    def need(idx: list[int]) -> int:
        return sum(mins[i] for i in idx) + GAP * max(0, len(idx) - 1)

    droppable = sorted((i for i, c in enumerate(cols) if c.drop > 0), key=lambda i: (-cols[i].drop, -i))
    for i in droppable:
        if need(shown) <= width:
            break
        shown.remove(i)
    widths: list[int | None] = [None] * len(cols)
    for i in shown:
        widths[i] = mins[i]
    spare = width - need(shown)
    # Water-filling: the columns closest to their natural width are completed first, the rest
    # share what is left equally.
    wanting = sorted((natural[i] - mins[i], i) for i in shown if not cols[i].ident and natural[i] > mins[i])
    for k, (deficit, i) in enumerate(wanting):
        give = min(deficit, max(0, spare) // (len(wanting) - k))
        widths[i] = mins[i] + give
        spare -= give
    return shown, widths


def render(cols: Sequence[Col], rows: Sequence[Sequence[Any]], *, title: str | None, width: int,
           file: IO[str], color: bool = True) -> list[str]:
    """Print the table for a terminal of ``width`` columns on ``file``; return the hidden column names."""
    from rich import box
    from rich.console import Console
    from rich.table import Table
    from rich.text import Text

    shown, widths = layout(cols, rows, width)
    total = sum(w or 0 for w in widths) + GAP * max(0, len(shown) - 1)
    console = Console(file=file, width=max(width, total), highlight=False, soft_wrap=False,
                      color_system="auto" if color else None, force_terminal=color or None)
    table = Table(title=Text(title) if title else None, box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False,
                  padding=(0, 1, 0, 0), collapse_padding=True, title_justify="left",
                  header_style="bold" if color else "")
    for i in shown:
        c = cols[i]
        table.add_column(Text(c.name), width=widths[i], no_wrap=c.ident, overflow="fold", justify=c.justify)
    for row in rows:
        table.add_row(*[Text(_terminal_text(cols[i], row[i])) for i in shown])
    console.print(table)
    return [cols[i].name for i in range(len(cols)) if i not in shown]


def emit(cols: Sequence[Col], rows: Sequence[Sequence[Any]], *, title: str | None = None,
         file: IO[str] | None = None) -> None:
    """A table on stdout: laid out for the terminal, or tab-separated when stdout is not one."""
    out = file if file is not None else sys.stdout
    isatty = getattr(out, "isatty", None)
    if not (isatty is not None and isatty()):
        out.write(tsv(cols, rows))
        out.flush()
        return
    import shutil

    width = shutil.get_terminal_size((80, 24)).columns
    hidden = render(cols, rows, title=title, width=width, file=out)
    if hidden:
        print(f"(left out at {width} columns: {', '.join(hidden)}; a wider terminal or --json shows them)",
              file=sys.stderr)
