"""Markdown tables padded so that their columns line up in a terminal, and the phrases the
tables' headers share.

A cell is padded to its column's width in terminal cells (`wcwidth`-free: every character
the tables print, arrows, ±, ², en dashes, counts as one), the separator row as wide, so the
file reads as a table in `cat` and renders the same in any Markdown viewer.
"""

from __future__ import annotations

from collections.abc import Sequence


def _escape(cell: str) -> str:
    return str(cell).replace("|", r"\|").replace("\n", " ")


def table(head: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    """The lines of a Markdown table, every column as wide as its widest cell."""
    rows = [[_escape(c) for c in head], *([_escape(c) for c in r] for r in body)]
    if any(len(r) != len(head) for r in rows):
        raise ValueError(f"every Markdown row needs {len(head)} cells")
    widths = [max(len(r[k]) for r in rows) for k in range(len(head))]

    def line(cells: list[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    separator = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return [line(rows[0]), separator, *(line(r) for r in rows[1:])]


def cells(line: str) -> list[str]:
    """A table line's cells, stripped (the inverse of `table` for one row)."""
    return [c.strip() for c in line.strip().strip("|").split(" | ")]


def count(n: int) -> str:
    """An integer with thousands separators: 96000 -> '96,000'."""
    return f"{n:,}"


def listed(values: Sequence, describe=str, none: str = "not recorded") -> str:
    """'a', 'a or b', 'a, b or c' of the distinct values; `none` when there are none."""
    texts = [describe(v) for v in values]
    if not texts:
        return none
    return texts[0] if len(texts) == 1 else ", ".join(texts[:-1]) + " or " + texts[-1]
