"""The document model of a report: its tables and figures, and what each input becomes.

:func:`as_result_tables` and :func:`as_figure` turn what a command hands to
the report (mappings, row lists, reproduction tables, xarray Datasets,
matplotlib Figures, PNG files) into :class:`ResultTable` and :class:`Figure`
records, the plain data the template lays out. :func:`table_html` and
:func:`reproduction_html` give the notebook HTML of reproductions.
"""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from stagelab.results import Reproduction, Table

__all__ = [
    "ResultTable",
    "Figure",
    "StageSection",
    "ErrataText",
    "as_result_tables",
    "as_figure",
    "from_reprotable",
    "cell",
    "status_class",
    "reproduction_summary",
    "table_html",
    "reproduction_html",
]

#: CSS class of each status label (also used for provenance tags).
_STATUS_CLASS = {
    "reproduced": "ok",
    "predicted": "ok",
    "calibrated": "cal",
    "not reproducible": "bad",
}

#: Words of row labels and their CSS class (checked in this order).
_ROW_STATUS_WORDS = (
    (("not reproduc", "fail", "refuted", "unstable", "violat"), "bad"),
    (("erratum", "errata", "misprint", "missing", "refined", "differs"), "cal"),
    (("agree", "confirm", "reproduc", "match", "pass", "ok", "stable", "true"), "ok"),
)


@dataclass
class ResultTable:
    """One table of a report.

    Attributes
    ----------
    title : str
        Caption of the table.
    columns : list of str
        Column keys, in order.
    rows : list of dict
        One mapping per row (missing keys render as ``-``).
    status : str or None
        Label of the whole table (``reproduced``, ``calibrated``, ...), if any.
    note : str
        Why the label is what it is; free text otherwise.
    key : str
        Short identifier (anchor in the page, JSON key of a reproduction).
    paper : str
        Paper the table belongs to (reproductions only).
    """

    title: str
    columns: list[str]
    rows: list[dict[str, Any]]
    status: str | None = None
    note: str = ""
    key: str = ""
    paper: str = ""


@dataclass
class Figure:
    """An embedded figure: caption and a ``data:`` URI."""

    caption: str
    data_uri: str
    source: str = ""


@dataclass
class StageSection:
    """A stage file as shown in a report.

    Attributes
    ----------
    name, kind : str
        Stage name and kind (``lmstage`` / ``dualstage``).
    source : str
        Where it was read from.
    meta : dict
        ``description``, ``reference`` ... of the file.
    parameters : list of dict
        ``{"key", "value", "source", "note"}`` per parameter, in file order.
    counts : dict
        Number of parameters per provenance tag.
    overrides : list of str
        ``--set`` overrides applied.
    text : str
        The raw file text (empty when unavailable).
    """

    name: str
    kind: str
    source: str
    meta: dict[str, str]
    parameters: list[dict[str, str]]
    counts: dict[str, int]
    overrides: list[str] = field(default_factory=list)
    text: str = ""


@dataclass
class ErrataText:
    """The errata document and where it was read from."""

    text: str
    origin: str  # "repository" or "bundled snapshot"
    path: str
    sha256: str


# ---------------------------------------------------------------------------
# results and figures
# ---------------------------------------------------------------------------
def cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, Enum):
        return str(value.value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, np.generic):
        return cell(value.item())
    if isinstance(value, np.ndarray):
        return cell(value.tolist())
    if isinstance(value, (list, tuple)):
        if len(value) > 12:
            return "[" + ", ".join(cell(v) for v in value[:12]) + f", … ({len(value)} values)]"
        return "[" + ", ".join(cell(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {cell(v)}" for k, v in value.items())
    return str(value)


def status_class(status: Any) -> str:
    """CSS class of a status label (colour only; the text is always shown).

    The table labels of :class:`~stagelab.results.Status` first
    (``"reproduced (misprint)"`` counts as reproduced), then the row labels the
    reproductions use: ``agrees``/``confirmed`` green, ``erratum``/``missing``/
    ``refined`` amber, ``fails``/``refuted`` red.
    """
    text = str(status.value if isinstance(status, Enum) else status).strip().lower()
    for label, css in sorted(_STATUS_CLASS.items(), key=lambda kv: -len(kv[0])):
        if text.startswith(label):
            return css
    for words, css in _ROW_STATUS_WORDS:
        if any(w in text for w in words):
            return css
    return "plain"


def _status_text(value: Any) -> str | None:
    if value is None:
        return None
    return str(value.value) if isinstance(value, Enum) else str(value)


def _flatten(mapping: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in mapping.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping) and v and len(_flatten(v)) <= 40:
            out.extend(_flatten(v, key))
        else:
            out.append((key, v))
    return out


def from_reprotable(t: Any, paper: str = "") -> ResultTable:
    columns = list(t.columns)
    if any("status" in r for r in t.rows) and "status" not in columns:
        columns.append("status")
    return ResultTable(
        title=t.title,
        columns=columns,
        rows=[dict(r) for r in t.rows],
        status=_status_text(t.status),
        note=t.note or "",
        key=t.key,
        paper=paper,
    )


def _from_dataset(ds: Any, title: str | None) -> ResultTable:
    """An xarray Dataset: every cell when small, per-variable statistics otherwise."""
    dims = ", ".join(f"{d}={n}" for d, n in ds.sizes.items())
    attrs = "; ".join(f"{k}={cell(v)}" for k, v in ds.attrs.items())
    n = int(np.prod(list(ds.sizes.values()))) if ds.sizes else 1
    if n <= 200:
        frame = ds.to_dataframe().reset_index()
        columns = [str(c) for c in frame.columns]
        rows = [dict(zip(columns, r)) for r in frame.itertuples(index=False, name=None)]
    else:
        columns = ["variable", "min", "mean", "max"]
        rows = []
        for name, var in ds.data_vars.items():
            values = np.asarray(var.values, dtype=float)
            rows.append(
                {
                    "variable": name,
                    "min": float(np.nanmin(values)),
                    "mean": float(np.nanmean(values)),
                    "max": float(np.nanmax(values)),
                }
            )
    return ResultTable(title=title or f"Dataset ({dims})", columns=columns, rows=rows, note=attrs)


def as_result_tables(item: Any) -> list[ResultTable]:
    """Normalise one ``results`` entry into tables (see :func:`write_report`)."""
    title = None
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
        title, item = item
    if isinstance(item, ResultTable):
        return [item]
    if isinstance(item, Table):
        table = from_reprotable(item)
        if title:
            table.title = title
        return [table]
    if isinstance(item, Reproduction):
        return [from_reprotable(t, item.paper) for t in item.tables]
    if hasattr(item, "data_vars") and hasattr(item, "to_dataframe"):
        return [_from_dataset(item, title)]
    if isinstance(item, Mapping):
        if "rows" in item and "columns" in item:
            return [
                ResultTable(
                    title=str(item.get("title", title or "")),
                    columns=list(item["columns"]),
                    rows=[dict(r) for r in item["rows"]],
                    status=_status_text(item.get("status")),
                    note=str(item.get("note", "")),
                )
            ]
        rows = [{"quantity": k, "value": v} for k, v in _flatten(item)]
        return [ResultTable(title=title or "Results", columns=["quantity", "value"], rows=rows)]
    if isinstance(item, Sequence) and item and all(isinstance(r, Mapping) for r in item):
        columns: list[str] = []
        for r in item:
            columns.extend(str(k) for k in r if str(k) not in columns)
        return [ResultTable(title=title or "Results", columns=columns, rows=[dict(r) for r in item])]
    raise TypeError(
        f"cannot show a {type(item).__name__} as a results table; give a mapping, a list of row "
        "mappings, a ReproTable, a Reproduction, an xarray Dataset or a ResultTable"
    )


def _data_uri(data: bytes, name: str = "") -> str:
    if data[:8] == b"\x89PNG\r\n\x1a\n":
        mime = "image/png"
    elif data[:3] == b"\xff\xd8\xff":
        mime = "image/jpeg"
    elif b"<svg" in data[:2000]:
        mime = "image/svg+xml"
    else:
        raise ValueError(f"figure {name or '(bytes)'} is not a PNG, JPEG or SVG image")
    return f"data:{mime};base64," + base64.b64encode(data).decode("ascii")


def as_figure(item: Any) -> Figure:
    caption = None
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
        caption, item = item
    if isinstance(item, (str, Path)):
        path = Path(item)
        data = path.read_bytes()
        return Figure(caption or path.stem.replace("_", " "), _data_uri(data, str(path)), str(path))
    if isinstance(item, (bytes, bytearray)):
        return Figure(caption or "figure", _data_uri(bytes(item)))
    if hasattr(item, "savefig"):  # a matplotlib Figure
        buf = io.BytesIO()
        item.savefig(buf, format="png", dpi=100, bbox_inches="tight")
        suptitle = getattr(getattr(item, "_suptitle", None), "get_text", lambda: "")()
        if not suptitle and getattr(item, "axes", None):
            suptitle = item.axes[0].get_title()
        return Figure(caption or suptitle or "figure", _data_uri(buf.getvalue()))
    raise TypeError(f"cannot embed a {type(item).__name__} as a figure; give a PNG path, PNG bytes or a matplotlib Figure")


def reproduction_summary(reproductions: Iterable[Any]) -> list[dict[str, Any]]:
    """One row per reproduced table: paper, key, title, status, note, rows.

    Parameters
    ----------
    reproductions : iterable of Reproduction

    Returns
    -------
    list of dict
        ``{"paper", "key", "title", "status", "note", "rows"}``; the status as text.
    """
    out = []
    for rep in reproductions:
        for t in rep.tables:
            out.append(
                {
                    "paper": rep.paper,
                    "key": t.key,
                    "title": t.title,
                    "status": _status_text(t.status),
                    "note": t.note or "",
                    "rows": len(t.rows),
                }
            )
    return out



# ---------------------------------------------------------------------------
# notebook HTML (used by Reproduction._repr_html_ / ReproTable._repr_html_)
# ---------------------------------------------------------------------------
def table_html(table: Any, paper: str = "") -> str:
    """An HTML ``<table>`` of a ``ReproTable`` (or :class:`ResultTable`), for notebooks."""
    t = table if isinstance(table, ResultTable) else from_reprotable(table, paper)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns)
    body = []
    for row in t.rows:
        cells = []
        for c in t.columns:
            text = html.escape(cell(row.get(c)))
            if c == "status":
                cells.append(f'<td class="{status_class(text)}">{text}</td>')
            else:
                cells.append(f"<td>{text}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    label = f"[{html.escape(t.paper)}] " if t.paper else ""
    caption = f"{label}{html.escape(t.title)}"
    if t.status:
        caption += f" — <b>{html.escape(t.status)}</b>"
    if t.note:
        caption += f": {html.escape(t.note)}"
    return (
        f'<table class="stagelab-table"><caption style="text-align:left">{caption}</caption>'
        f"<thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
    )


def reproduction_html(rep: Any) -> str:
    """HTML of a whole ``Reproduction``: a summary line per table, then the tables."""
    parts = [f"<div><h4>Reproduction of [{html.escape(rep.paper)}]: {len(rep.tables)} table(s)</h4><ul>"]
    for t in rep.tables:
        status = _status_text(t.status) or ""
        parts.append(f"<li><b>{html.escape(t.key)}</b> {html.escape(t.title)}: {html.escape(status)}</li>")
    parts.append("</ul>")
    parts.extend(table_html(t, rep.paper) for t in rep.tables)
    if rep.figures:
        parts.append("<p>figures: " + ", ".join(html.escape(str(p)) for p in rep.figures) + "</p>")
    parts.append("</div>")
    return "".join(parts)
