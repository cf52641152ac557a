"""Result objects of a reproduction: tables of paper value vs stagelab value."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

__all__ = ["Status", "ReproTable", "Reproduction", "relative_error"]


class Status(str, Enum):
    """How a paper figure is matched (DESIGN.md, 'Honest reproduction')."""

    REPRODUCED = "reproduced"
    CALIBRATED = "calibrated"
    NOT_REPRODUCIBLE = "not reproducible"
    PREDICTED = "predicted"


def relative_error(value: float | None, reference: float | None) -> float | None:
    """(value - reference) / |reference|; None where undefined."""
    if value is None or reference is None:
        return None
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return None
    return (value - reference) / abs(reference)


@dataclass
class ReproTable:
    """One reproduced table (or figure) of a paper.

    Attributes
    ----------
    key : str
        JSON key, e.g. ``"table3"``.
    title : str
        Human title naming the paper's table/figure.
    columns : list of str
        Keys of each row shown in the printed table, in order.
    rows : list of dict
        One dict per cell/row: inputs, ``paper``, stagelab value(s), errors, ``status``.
    status : Status
        Overall label of the table.
    note : str
        Why the label is what it is (and the reason where not reproducible).
    """

    key: str
    title: str
    columns: list[str]
    rows: list[dict[str, Any]]
    status: Status = Status.REPRODUCED
    note: str = ""

    def __repr__(self) -> str:
        """A readable text table (first rows), for the console and notebooks."""
        return _text_table(self)

    def _repr_html_(self) -> str:
        """An HTML table, shown by Jupyter without printing."""
        from stagelab.report import table_html

        return table_html(self)


@dataclass
class Reproduction:
    """All reproduced tables and figures of one paper."""

    paper: str
    tables: list[ReproTable] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)

    def __repr__(self) -> str:
        """One line per table (key, title, rows, label), then the figures."""
        lines = [f"Reproduction of [{self.paper}]: {len(self.tables)} table(s), {len(self.figures)} figure(s)"]
        for t in self.tables:
            status = t.status.value if isinstance(t.status, Enum) else str(t.status)
            note = f" -- {t.note}" if t.note else ""
            lines.append(f"  {t.key}: {t.title} ({len(t.rows)} rows) [{status}]{note}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        """A summary and every table as HTML, shown by Jupyter without printing."""
        from stagelab.report import reproduction_html

        return reproduction_html(self)

    def table(self, key: str) -> ReproTable:
        """The table with JSON key ``key``."""
        for t in self.tables:
            if t.key == key:
                return t
        raise KeyError(f"{self.paper} has no table {key!r}; it has {[t.key for t in self.tables]}")

    def to_json(self) -> dict[str, Any]:
        """``{table_key: rows, ..., "status": {table_key: {"status", "note"}}, "figures": [...]}``."""
        out: dict[str, Any] = {t.key: t.rows for t in self.tables}
        out["status"] = {t.key: {"status": t.status.value, "note": t.note, "title": t.title} for t in self.tables}
        out["figures"] = [str(p) for p in self.figures]
        return out

    def print(self, console) -> None:
        """Print every table for people (rich)."""
        from rich.table import Table

        for t in self.tables:
            table = Table(title=f"[{self.paper}] {t.title}", caption=f"{t.status.value}: {t.note}" if t.note else t.status.value)
            for col in t.columns:
                table.add_column(col, justify="right")
            for row in t.rows:
                table.add_row(*[_fmt(row.get(c)) for c in t.columns])
            console.print(table)
        for p in self.figures:
            console.print(f"figure: {p}")


def _text_table(t: ReproTable, max_rows: int = 20) -> str:
    status = t.status.value if isinstance(t.status, Enum) else str(t.status)
    head = f"ReproTable {t.key!r}: {t.title} [{status}]" + (f" -- {t.note}" if t.note else "")
    cells = [list(t.columns)] + [[_fmt(r.get(c)) for c in t.columns] for r in t.rows[:max_rows]]
    widths = [max(len(row[i]) for row in cells) for i in range(len(t.columns))]
    lines = [head] + ["  " + "  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
    if len(t.rows) > max_rows:
        lines.append(f"  ... {len(t.rows) - max_rows} more row(s)")
    return "\n".join(lines)


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, Enum):
        return str(value.value)
    return str(value)
