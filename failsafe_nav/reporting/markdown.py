"""Markdown tables, as every report and table command here writes them."""

from __future__ import annotations

from collections.abc import Iterable, Sequence


def pipe_table(headers: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A pipe table: the header row, its rule, one line per row of cells."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)
