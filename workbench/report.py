"""Table output shared by every CLI command: ``--format table|csv|json``.

``table`` fits the terminal: at most ``TABLE_WIDTH`` (100) columns. Long text cells (notes,
statuses, parameters) become numbered footnotes ``[n]`` printed below the table; a row label
(first column) longer than ``LABEL_WIDTH`` is cut to ``...[n]`` and given in full in footnote
``[n]``; a table still too wide is split into column blocks, each repeating the first (key)
column. ``--wide``
(``TABLE_WIDTH = None``) prints the unwrapped layout. ``csv`` and ``json`` are never wrapped:
``json`` is one document (a list of row objects), ``csv`` one table.
"""

from __future__ import annotations

import math
import textwrap
from typing import TYPE_CHECKING, Any

import numpy as np

from . import jsonio

if TYPE_CHECKING:  # annotations only: ``workbench scenario`` and ``--version`` load no pandas
    import pandas as pd

FORMATS = ("table", "csv", "json")
#: Width of ``table`` output in characters; None: no limit (``--wide``). The CLI sets it.
TABLE_WIDTH: int | None = 100
#: A text cell longer than this goes to a footnote in the narrow layout.
FOOTNOTE_AFTER = 24
#: A row label (first column) longer than this is cut, its full text in a footnote.
LABEL_WIDTH = 48


def _cell_text(v: Any, float_format: str) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if math.isnan(v) else float_format.format(v)
    return str(v)


def render(df: pd.DataFrame, fmt: str = "table", *, float_format: str = "{:.6g}",
           width: int | None | str = "default") -> str:
    """The DataFrame as an aligned text table, CSV, or a JSON list of row objects.

    ``width`` (table only): maximum line length, None for the wide layout; by default
    ``TABLE_WIDTH``.
    """
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {list(FORMATS)}, got {fmt!r}")
    if fmt == "json":
        # jsonio's rule: NaN and ±inf cells are null; default=str for complex, timestamps, pd.NA
        return jsonio.dumps(df.to_dict(orient="records"), indent=2, default=str)
    if fmt == "csv":
        return df.to_csv(index=False)
    width = TABLE_WIDTH if width == "default" else width
    text = df.astype(object).map(lambda v: _cell_text(v, float_format)) if len(df.columns) else df
    if width is None:
        return text.to_string(index=False) if len(df.columns) else df.to_string(index=False)
    return narrow_table(text, int(width))


def narrow_table(text: pd.DataFrame, width: int = 100) -> str:
    """A table of strings in at most ``width`` columns: footnotes, then column blocks."""
    if not len(text.columns):
        return text.to_string(index=False)
    notes: dict[str, int] = {}

    def footnote(s: str) -> str:
        if len(s) <= FOOTNOTE_AFTER:
            return s
        n = notes.setdefault(s, len(notes) + 1)
        return f"[{n}]"

    def cut_label(s: str) -> str:
        # the label keeps its start (it names the row) and points at its full text; numbered
        # with the notes, in one sequence, so that "[n]" below the table has one meaning
        if len(s) <= LABEL_WIDTH:
            return s
        mark = f"...[{notes.setdefault(s, len(notes) + 1)}]"
        return s[:LABEL_WIDTH - len(mark)] + mark

    first = text.columns[0]
    body = text.copy()
    body[first] = body[first].map(cut_label)  # first: labels are read before the cells
    for c in body.columns:
        if c != first:
            body[c] = body[c].map(footnote)
    widths = {c: max([len(str(c))] + [len(s) for s in body[c]]) for c in body.columns}
    blocks, current, used = [], [], widths[first]
    for c in body.columns[1:]:
        if current and used + 2 + widths[c] > width:
            blocks.append(current)
            current, used = [], widths[first]
        current.append(c)
        used += 2 + widths[c]
    blocks.append(current)
    out = []
    for i, cols in enumerate(blocks):
        if len(blocks) > 1:
            out.append(f"({i + 1}/{len(blocks)})")
        out.append(body[[first, *cols]].to_string(index=False))
    lines = "\n".join(out)
    if notes:
        foot = []
        for s, n in notes.items():
            foot += textwrap.wrap(s, width, initial_indent=f"[{n}] ", subsequent_indent="    ",
                                  break_on_hyphens=False) or [f"[{n}]"]
        lines += "\n\n" + "\n".join(foot)
    return lines
