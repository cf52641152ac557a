"""Result tables shared by every command and report, and the status of a reproduction.

A :class:`Table` is a list of row mappings with column keys, a title, a
status and a note; it renders as text (``repr``), as a rich table
(:meth:`Table.rich`) and as HTML (:meth:`Table.to_html`, shown by Jupyter).
A :class:`Reproduction` holds the tables of one paper.

How a status is decided
-----------------------
Every status of a reproduction (a table, a figure, a statement row) is
computed by :func:`derive_status` from the :class:`Cell` flags of what it
contains; nothing states a label by hand. A cell is one value compared with
the paper (or one value the paper does not give) and carries:

``reachable``
    ``False`` when no reading of the paper's equations and inputs can give
    the printed value: the inputs or the measured data are not in the paper,
    the paper contradicts the value itself (an erratum), or the printed
    model structurally cannot produce it (for example no transient at all).
    The reason is required.
``within``
    whether the value lies within the cell's tolerance of the paper's value
    (``None`` when there is no paper value to compare with).
``calibrated_by``
    the parameter, reading or numerical setting chosen so that the paper's
    value follows (empty when nothing was chosen to match).
``predicted``
    the value is computed without fitting and the paper gives no number.
``workflow``
    a round trip on data simulated from the model itself: a check of the
    workflow, compared with no paper value, so it decides no label.

The rule, applied to the cells of a table (or to the single cell of a row):

1. every cell a round-trip check: no label (a supporting table, not a
   paper's table or figure; the note counts the checks that pass);
2. no other cell with a paper value (all predicted): ``predicted``;
3. no reachable cell among those with a paper value: ``not reproducible``
   (the reasons of the unreachable cells);
4. a reachable cell outside its tolerance: ``not reproducible``;
5. every reachable cell within its tolerance and at least one of them
   calibrated: ``calibrated`` (the note names what was chosen);
6. every reachable cell within its tolerance: ``reproduced``.

Round-trip checks beside other cells leave the label to those cells; the
note counts them, passed and failed, with the reasons of the failed ones.
Unreachable cells never make a table ``reproduced`` by themselves; the note
of the table counts them with their reasons (:func:`status_note`).
"""

from __future__ import annotations

import html
import math
import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Iterable, Sequence

from rich.markup import escape
from rich.table import Table as RichTable

from stagelab.errors import StageConfigError

__all__ = ["Status", "Cell", "Table", "Reproduction", "derive_status", "status_note", "relative_error", "within",
           "format_value", "status_class", "column_unit", "stated_unit", "is_numeric"]


class Status(str, Enum):
    """How a paper's table, figure or statement is matched (rule: :func:`derive_status`)."""

    REPRODUCED = "reproduced"
    CALIBRATED = "calibrated"
    NOT_REPRODUCIBLE = "not reproducible"
    PREDICTED = "predicted"


@dataclass(frozen=True)
class Cell:
    """The flags of one compared value (module docstring, 'How a status is decided').

    Attributes
    ----------
    within : bool or None
        The value lies within its tolerance of the paper's value; ``None``
        when the paper gives no value (then ``predicted`` must be set).
    reachable : bool
        ``False`` when no reading of the paper can give the printed value.
    calibrated_by : str
        What was chosen to match the paper (a parameter, reading or numerical setting).
    predicted : bool
        Computed without fitting; the paper gives no number to compare with.
    workflow : bool
        A round-trip check on data simulated from the model itself (decides no label).
    reason : str
        Why the cell is unreachable or outside its tolerance (required then).
    """

    within: bool | None = None
    reachable: bool = True
    calibrated_by: str = ""
    predicted: bool = False
    workflow: bool = False
    reason: str = ""

    def __post_init__(self) -> None:
        if self.within is None and not (self.predicted or not self.reachable):
            raise StageConfigError(
                "a cell without a comparison (within=None) must be predicted or unreachable", key="within"
            )
        if (not self.reachable or self.within is False) and not self.reason:
            raise StageConfigError(
                f"an unreachable or out-of-tolerance cell needs a reason; got reachable={self.reachable}, "
                f"within={self.within}, reason=''",
                key="reason",
            )

    @property
    def compared(self) -> bool:
        """The cell has a paper value (it is neither a prediction nor a round-trip check)."""
        return not (self.predicted or self.workflow)

    @property
    def status(self) -> Status | None:
        """The status of this cell alone (:func:`derive_status` of one cell; ``None`` for a round-trip check)."""
        return derive_status([self])


def within(value: float | None, reference: float | None, rel: float = 0.0, abs_: float = 0.0) -> bool:
    """``|value - reference| <= max(rel |reference|, abs_)``; ``False`` where either is missing or not finite."""
    if value is None or reference is None or not (math.isfinite(value) and math.isfinite(reference)):
        return False
    return abs(value - reference) <= max(rel * abs(reference), abs_)


def derive_status(cells: Iterable[Cell]) -> Status | None:
    """The status of a table, figure or row from its cells, by the rule of the module docstring.

    Parameters
    ----------
    cells : iterable of Cell
        The cells; at least one.

    Returns
    -------
    Status or None
        ``None`` when every cell is a round-trip check (nothing is compared with a paper).
    """
    cells = list(cells)
    if not cells:
        raise StageConfigError("a status needs at least one cell; got none", key="cells")
    if all(c.workflow for c in cells):
        return None
    compared = [c for c in cells if c.compared]
    if not compared:
        return Status.PREDICTED
    reachable = [c for c in compared if c.reachable]
    if not reachable or any(not c.within for c in reachable):
        return Status.NOT_REPRODUCIBLE
    if any(c.calibrated_by for c in reachable):
        return Status.CALIBRATED
    return Status.REPRODUCED


def status_note(cells: Sequence[Cell]) -> str:
    """Counts behind :func:`derive_status`: cells within tolerance, outside, unreachable, calibrated by what.

    Round-trip checks are counted apart (passed of all, the failed ones with
    their reasons); reasons are listed once each, in order of first appearance.
    """
    compared = [c for c in cells if c.compared]
    reach = [c for c in compared if c.reachable]
    parts = [f"{sum(bool(c.within) for c in reach)} of {len(compared)} cells within tolerance"] if compared else []
    groups = (
        ("outside tolerance", [c for c in reach if not c.within]),
        ("not reachable", [c for c in compared if not c.reachable]),
    )
    for label, group in groups:
        if group:
            parts.append(f"{len(group)} {label} ({_reasons(group)})")
    calibrated = list(dict.fromkeys(c.calibrated_by for c in reach if c.calibrated_by))
    if calibrated:
        parts.append(f"calibrated: {'; '.join(calibrated)}")
    checks = [c for c in cells if c.workflow]
    if checks:
        failed = [c for c in checks if not c.within]
        parts.append(f"round-trip checks on simulated data: {len(checks) - len(failed)} of {len(checks)} pass"
                     + (f", {len(failed)} fail ({_reasons(failed)})" if failed else ""))
    return "; ".join(parts)


def _reasons(cells: Sequence[Cell]) -> str:
    """The distinct reasons of ``cells``, in order of first appearance."""
    return "; ".join(dict.fromkeys(c.reason for c in cells))


def relative_error(value: float | None, reference: float | None) -> float | None:
    """(value - reference) / |reference|; None where undefined."""
    if value is None or reference is None:
        return None
    if not (math.isfinite(value) and math.isfinite(reference)) or reference == 0:
        return None
    return (value - reference) / abs(reference)


#: Unit of a column from the unit token of its JSON key (``yaw_urad`` -> µrad, ``pm_deg_discrete`` -> deg);
#: two-token units first.
SUFFIX_UNITS = {
    "_mm_s": "mm/s", "_um_s": "µm/s", "_m_s": "m/s", "_Nspmm": "N s/mm", "_Nspm": "N s/m", "_urad": "µrad",
    "_mrad": "mrad", "_rad": "rad", "_Nm": "N m", "_um": "µm", "_nm": "nm", "_mm": "mm", "_ms": "ms", "_us": "µs",
    "_kg": "kg", "_hz": "Hz", "_Hz": "Hz", "_deg": "deg", "_db": "dB", "_dB": "dB", "_pct": "%", "_N": "N",
    "_s": "s", "_m": "m",
}

#: Keys (or key tokens) of dimensionless columns: ratios, fractions, coefficients, counts; unit ``-``.
DIMENSIONLESS = frozenset({"fo", "cm", "cs", "mu", "l_w", "zeta", "seed", "points", "cycles", "evaluations",
                           "samples", "lines", "periods", "sections", "chunks"})
_DIMENSIONLESS_TOKENS = re.compile(
    r"(^|_)(rel_err(or)?|ratio|over_std|modulus_margin|nrmse|sigma_level|damping_ratio|fit_pct_of)(_|$)|^n_")

#: Cells that read as numbers (a value, a list or range of values, a +- bound) and so need a unit.
_NUMERIC_TEXT = re.compile(r"[-+±0-9.eE\s/,:;()\[\]]*\d[-+±0-9.eE\s/,:;()\[\]]*")

#: CSS class of each status label (also used for provenance tags).
_STATUS_CLASS = {"reproduced": "ok", "predicted": "ok", "calibrated": "cal", "not reproducible": "bad"}

#: Words of row labels and their CSS class (checked in this order).
_ROW_STATUS_WORDS = (
    (("not reproduc", "not recovered", "fail", "refuted", "unstable", "violat"), "bad"),
    (("erratum", "errata", "misprint", "missing", "refined", "differs"), "cal"),
    (("agree", "confirm", "reproduc", "recovered", "match", "pass", "ok", "stable", "true"), "ok"),
)


def column_unit(column: str) -> str:
    """The unit a column's key states: ``"length [mm]"`` -> mm, ``yaw_urad`` -> µrad, ``rel_error`` -> -, else ''.

    A key states its unit in brackets at its end, or as its last unit token
    (``eps_m_rms_um`` -> µm, ``pm_deg_discrete`` -> deg); ratios, fractions
    and counts (``rel_error``, ``damping_ratio``, ``fo``, ``n_free``) are
    dimensionless.
    """
    m = re.search(r"\[([^\]]*)\]\s*$", column)
    if m:
        return m.group(1)
    if column in DIMENSIONLESS or _DIMENSIONLESS_TOKENS.search(column):
        return "-"
    padded = f"_{column}_"
    best, unit = (-1, 0), ""
    for token, name in SUFFIX_UNITS.items():
        at = padded.rfind(token + "_")
        rank = (at + len(token), len(token))  # the rightmost token, the longer of two ending together
        if at > 1 and rank > best:
            best, unit = rank, name
    return unit


def stated_unit(text: str) -> str:
    """The unit a row's label states in brackets (``"f_c [Hz] (Sec. 6.1)"`` -> Hz), else ``-`` (a pure number)."""
    m = re.search(r"\[([^\]]+)\]", text)
    return m.group(1) if m else "-"


def is_numeric(value: Any) -> bool:
    """A cell that shows a number (a float, an int, or text made of numbers only) and so needs a unit."""
    if isinstance(value, (bool, Enum)) or value is None:
        return False
    if isinstance(value, (int, float)) or (hasattr(value, "dtype") and getattr(value, "ndim", 1) == 0):
        return isinstance(value, int) or math.isfinite(float(value))
    if isinstance(value, (list, tuple)):
        return any(is_numeric(v) for v in value)
    return isinstance(value, str) and _NUMERIC_TEXT.fullmatch(value.strip()) is not None


def status_class(status: Any) -> str:
    """CSS class of a status label (colour only; the text is always shown).

    The table labels of :class:`Status` first (``"reproduced (misprint)"``
    counts as reproduced), then the row labels the reproductions use:
    ``agrees``/``confirmed`` green, ``erratum``/``missing``/``refined`` amber,
    ``fails``/``refuted`` red.
    """
    text = str(status.value if isinstance(status, Enum) else status).strip().lower()
    for label, css in sorted(_STATUS_CLASS.items(), key=lambda kv: -len(kv[0])):
        if text.startswith(label):
            return css
    for words, css in _ROW_STATUS_WORDS:
        if any(w in text for w in words):
            return css
    return "plain"


@dataclass
class Table:
    """One table of results (a reproduced table or figure of a paper, or any command's result).

    Every table of stagelab, printed by a command, shown in a notebook or laid
    out in an HTML report, is one of these. Each column that holds numbers
    states its unit: in ``units``, in the column key (``"length [mm]"``, or a
    suffix such as ``yaw_urad``, see :func:`column_unit`), or row by row in a
    ``unit`` column; :meth:`unitless_columns` names those that do not.
    Text, rich console and HTML forms are rendered from the same rows, so
    every form shows the same numbers.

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
    status : Status or None
        Overall label. Derived from ``cells`` by :func:`derive_status` when
        cells are given (a given status must then agree).
    note : str
        Why the label is what it is (and the reason where not reproducible).
    cells : tuple of Cell
        The flags the status derives from (not part of the JSON rows).
    units : dict of str
        Column key -> unit shown in its header (``"-"`` for a dimensionless
        number); overrides what the key states. The key ``"*"`` gives the
        unit of every other numeric column (stated in the title, not the headers).
    labels : dict of str
        Column key -> header text (default: the key).
    paper : str
        The paper a reproduced table belongs to (``""`` otherwise).
    row_units : tuple of str
        The unit of each row's numbers, shown as a last ``unit`` column, for
        tables whose rows mix quantities (not part of the JSON rows).
    """

    key: str
    title: str
    columns: list[str]
    rows: list[dict[str, Any]]
    status: Status | None = None
    note: str = ""
    cells: tuple[Cell, ...] = field(default=(), repr=False, compare=False)
    units: dict[str, str] = field(default_factory=dict, repr=False, compare=False)
    labels: dict[str, str] = field(default_factory=dict, repr=False, compare=False)
    paper: str = field(default="", repr=False, compare=False)
    row_units: tuple[str, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.cells:
            derived = derive_status(self.cells)
            if self.status is not None and Status(self.status) is not derived:
                raise StageConfigError(
                    f"table {self.key!r}: status {Status(self.status).value!r} given, its cells give "
                    f"{'no label (round-trip checks only)' if derived is None else repr(derived.value)}",
                    key="status",
                )
            self.status = derived

    @classmethod
    def from_cells(
        cls, key: str, title: str, columns: list[str], rows: list[dict[str, Any]], cells: Sequence[Cell], note: str = "",
        units: dict[str, str] | None = None, row_units: Sequence[str] = (),
    ) -> "Table":
        """A table whose status derives from ``cells``; the counts of :func:`status_note` end the note."""
        counts = status_note(cells)
        full = "; ".join(p for p in (note, counts) if p)
        return cls(key, title, columns, rows, None, full, tuple(cells), dict(units or {}), row_units=tuple(row_units))

    @classmethod
    def from_lists(cls, title: str, columns: Sequence[str], rows: Iterable[Sequence[Any]], note: str = "",
                   key: str = "", units: dict[str, str] | None = None) -> "Table":
        """A table of positional rows (one value per column), as the commands print them.

        Raises
        ------
        ValueError
            When two columns share a header (the rows are keyed by header, so one would hide the other).
        """
        cols = [str(c) for c in columns]
        repeated = sorted({c for c in cols if cols.count(c) > 1})
        if repeated:
            raise ValueError(f"table {title!r}: column header(s) {repeated} given twice; each column needs its own")
        return cls(key, title, cols, [dict(zip(cols, r)) for r in rows], None, note, units=dict(units or {}))

    @property
    def status_text(self) -> str:
        """The status as text ('' when the table has none)."""
        if self.status is None:
            return ""
        return str(self.status.value if isinstance(self.status, Enum) else self.status)

    def unit(self, column: str) -> str:
        """The unit of ``column`` for the whole table ('' when none is stated, or it is given row by row).

        ``units["*"]``, else a unit in brackets ending the title
        (``"Table 3: yaw vs FO [urad]"``), is the unit of every numeric
        column that states none itself (a grid or comparison of one quantity).
        """
        return self.units.get(column) or column_unit(column) or self.units.get("*", "") or column_unit(self.title)

    def header(self, column: str) -> str:
        """The header of ``column``: its label, with ``[unit]`` unless the key already states it."""
        label = self.labels.get(column, column)
        unit = self.units.get(column) or ("" if re.search(r"\[[^\]]*\]\s*$", label) else column_unit(column))
        return f"{label} [{unit}]" if unit else label

    def unitless_columns(self) -> list[str]:
        """Columns holding numbers without a stated unit (in the header, or per row in a ``unit`` column)."""
        out = []
        for c in self.columns:
            if c == "unit" or self.unit(c):
                continue
            if any(is_numeric(r.get(c)) and not self._row_unit(i) for i, r in enumerate(self.rows)):
                out.append(c)
        return out

    def _row_unit(self, i: int) -> str:
        """The unit row ``i`` gives its numbers ('' when it gives none)."""
        if self.row_units:
            return self.row_units[i] if i < len(self.row_units) else ""
        return str(self.rows[i].get("unit") or "").strip() if "unit" in self.columns else ""

    def _shown(self) -> tuple[list[str], list[dict[str, Any]]]:
        """The columns and rows as displayed: ``row_units`` become a last ``unit`` column."""
        if not self.row_units or "unit" in self.columns:
            return list(self.columns), self.rows
        rows = [{**r, "unit": self._row_unit(i) or "-"} for i, r in enumerate(self.rows)]
        return [*self.columns, "unit"], rows

    def __repr__(self) -> str:
        """A readable text table (first rows), for the console and notebooks."""
        return self.text()

    def _caption(self) -> str:
        status = self.status_text
        return f"{status}: {self.note}" if status and self.note else (status or self.note)

    def text(self, max_rows: int = 20) -> str:
        """Plain text: a header line, then up to ``max_rows`` aligned rows."""
        head = f"Table {self.key!r}: {self.title} [{self.status_text}]" + (f" -- {self.note}" if self.note else "")
        columns, shown = self._shown()
        cells = [[self.header(c) for c in columns]]
        cells += [[format_value(r.get(c)) for c in columns] for r in shown[:max_rows]]
        widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
        lines = [head] + ["  " + "  ".join(v.rjust(w) for v, w in zip(row, widths)) for row in cells]
        if len(self.rows) > max_rows:
            lines.append(f"  ... {len(self.rows) - max_rows} more row(s)")
        return "\n".join(lines)

    def rich(self, paper: str = "") -> RichTable:
        """A :class:`rich.table.Table` of every row, the status and note as caption (markup escaped: units survive)."""
        paper = paper or self.paper
        title = f"[{paper}] {self.title}" if paper else self.title
        caption = self._caption()
        table = RichTable(title=escape(title), caption=escape(caption) if caption else None)
        columns, shown = self._shown()
        for col in columns:
            left = col in ("", "status", "name", "key", "quantity", "unit") or not any(
                is_numeric(r.get(col)) or re.match(r"[-+]?\.?\d", format_value(r.get(col))) for r in shown)
            table.add_column(escape(self.header(col)), justify="left" if left else "right")
        for row in shown:
            table.add_row(*[escape(format_value(row.get(c))) for c in columns])
        return table

    def to_html(self, paper: str = "", caption: bool = True) -> str:
        """An HTML ``<table>`` (caption: paper, title, status, note); status cells carry their CSS class."""
        paper = paper or self.paper
        columns, shown = self._shown()
        head = "".join(f"<th>{html.escape(self.header(c))}</th>" for c in columns)
        body = "".join("<tr>" + "".join(self._html_cell(r.get(c), c) for c in columns) + "</tr>" for r in shown)
        text = ""
        if caption:
            text = (f"[{html.escape(paper)}] " if paper else "") + html.escape(self.title)
            if self.status_text:
                text += f" — <b>{html.escape(self.status_text)}</b>"
            if self.note:
                text += f": {html.escape(self.note)}"
            text = f'<caption style="text-align:left">{text}</caption>'
        return f'<table class="stagelab-table results">{text}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'

    @staticmethod
    def _html_cell(value: Any, column: str) -> str:
        text = html.escape(format_value(value))
        if column == "status":
            return f'<td><span class="badge {status_class(text)}">{text}</span></td>'
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return f'<td class="num">{text}</td>'
        return f"<td>{text}</td>"

    def _repr_html_(self) -> str:
        """An HTML table, shown by Jupyter without printing."""
        return self.to_html()


@dataclass
class Reproduction:
    """All reproduced tables and figures of one paper."""

    paper: str
    tables: list[Table] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)

    def __repr__(self) -> str:
        """One line per table (key, title, rows, label), then the figures."""
        lines = [f"Reproduction of [{self.paper}]: {len(self.tables)} table(s), {len(self.figures)} figure(s)"]
        for t in self.tables:
            note = f" -- {t.note}" if t.note else ""
            lines.append(f"  {t.key}: {t.title} ({len(t.rows)} rows) [{t.status_text}]{note}")
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        """A summary and every table as HTML, shown by Jupyter without printing."""
        parts = [f"<div><h4>Reproduction of [{html.escape(self.paper)}]: {len(self.tables)} table(s)</h4><ul>"]
        for t in self.tables:
            parts.append(f"<li><b>{html.escape(t.key)}</b> {html.escape(t.title)}: {html.escape(t.status_text)}</li>")
        parts.append("</ul>")
        parts.extend(t.to_html(self.paper) for t in self.tables)
        if self.figures:
            parts.append("<p>figures: " + ", ".join(html.escape(str(p)) for p in self.figures) + "</p>")
        parts.append("</div>")
        return "".join(parts)

    def table(self, key: str) -> Table:
        """The table with JSON key ``key``."""
        for t in self.tables:
            if t.key == key:
                return t
        raise KeyError(f"{self.paper} has no table {key!r}; it has {[t.key for t in self.tables]}")

    def to_json(self) -> dict[str, Any]:
        """``{table_key: rows, ..., "status": {table_key: {"status", "note"}}, "figures": [...]}``."""
        out: dict[str, Any] = {t.key: t.rows for t in self.tables}
        out["status"] = {t.key: {"status": t.status_text, "note": t.note, "title": t.title} for t in self.tables}
        out["figures"] = [str(p) for p in self.figures]
        return out

    def print(self, console) -> None:
        """Print every table for people (rich ``console``)."""
        for t in self.tables:
            console.print(t.rich(self.paper))
        for p in self.figures:
            console.print(f"figure: {p}")


def format_value(value: Any) -> str:
    """One cell as text: ``-`` for missing or non-finite, 4 significant digits for floats, lists shortened."""
    if value is None:
        return "-"
    if isinstance(value, Enum):
        return str(value.value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if hasattr(value, "dtype") and hasattr(value, "tolist"):  # numpy scalars and arrays
        return format_value(value.tolist())
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        shown = ", ".join(format_value(v) for v in value[:12])
        return f"[{shown}, … ({len(value)} values)]" if len(value) > 12 else f"[{shown}]"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {format_value(v)}" for k, v in value.items())
    return str(value)
