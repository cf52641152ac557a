"""The document model of a report: its tables and figures, and what each input becomes.

:func:`as_result_tables` and :func:`as_figure` turn what a command hands to
the report (mappings, row lists, reproduction tables, xarray Datasets,
matplotlib Figures, PNG files) into :class:`stagelab.results.Table` and
:class:`Figure` records, the plain data the template lays out. A table
renders itself (:meth:`stagelab.results.Table.to_html`), in a report as in a
notebook.
"""

from __future__ import annotations

import base64
import dataclasses
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from stagelab.results import SUFFIX_UNITS, Reproduction, Status, Table, column_unit, format_value

__all__ = [
    "Figure",
    "StageSection",
    "ErrataText",
    "as_result_tables",
    "as_figure",
    "from_reprotable",
    "quantity_table",
    "reproduction_summary",
]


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
def _label(key: str) -> tuple[str, str]:
    """A JSON key as a quantity and its unit: ``yaw_urad`` -> (``yaw``, ``µrad``), ``inputs.fo`` -> (``inputs: fo``, ``-``)."""
    *path, last = key.split(".")
    unit = column_unit(last)
    for suffix in SUFFIX_UNITS:
        if unit and last.endswith(suffix) and len(last) > len(suffix):
            last = last[: -len(suffix)]
            break
    name = last.replace("_", " ")
    return (": ".join([*path, name]) if path else name), unit


def _flatten(mapping: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for k, v in mapping.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, Mapping) and v and len(_flatten(v)) <= 40:
            out.extend(_flatten(v, key))
        elif not (isinstance(v, (list, tuple, Mapping)) and not v) and v is not None:
            out.append((key, v))
    return out


def quantity_table(mapping: Mapping[str, Any], title: str = "Results") -> Table:
    """A mapping of named numbers as a quantity / value / unit table (units from the keys' suffixes; integers are counts)."""
    rows = []
    for key, value in _flatten(mapping):
        name, unit = _label(key)
        counted = isinstance(value, int) and not isinstance(value, bool)
        rows.append({"quantity": name, "value": value, "unit": unit or ("-" if counted else "")})
    return Table("", title, ["quantity", "value", "unit"], rows)


def from_reprotable(t: Table, paper: str = "") -> Table:
    """A reproduced table as the report lays it out: its paper set, a ``status`` column where rows carry one."""
    columns = list(t.columns)
    if any("status" in r for r in t.rows) and "status" not in columns:
        columns.append("status")
    return dataclasses.replace(t, columns=columns, rows=[dict(r) for r in t.rows], paper=paper or t.paper)


def _from_dataset(ds: Any, title: str | None) -> Table:
    """An xarray Dataset: every cell when small, per-variable statistics otherwise (units from the ``units`` attributes)."""
    dims = ", ".join(f"{d}={n}" for d, n in ds.sizes.items())
    attrs = "; ".join(f"{k}={format_value(v)}" for k, v in ds.attrs.items())
    n = int(np.prod(list(ds.sizes.values()))) if ds.sizes else 1
    units = {str(k): str(v.attrs["units"]) for k, v in {**ds.coords, **ds.data_vars}.items() if v.attrs.get("units")}
    if n <= 200:
        frame = ds.to_dataframe().reset_index()
        columns = [str(c) for c in frame.columns]
        rows = [dict(zip(columns, r)) for r in frame.itertuples(index=False, name=None)]
        return Table("", title or f"Dataset ({dims})", columns, rows, note=attrs, units=units)
    rows = []
    for name, var in ds.data_vars.items():
        values = np.asarray(var.values, dtype=float)
        rows.append({"variable": name, "min": float(np.nanmin(values)), "mean": float(np.nanmean(values)),
                     "max": float(np.nanmax(values)), "unit": units.get(str(name)) or column_unit(str(name)) or "-"})
    return Table("", title or f"Dataset ({dims})", ["variable", "min", "mean", "max", "unit"], rows, note=attrs)


def as_result_tables(item: Any) -> list[Table]:
    """Normalise one ``results`` entry into tables (see :func:`write_report`)."""
    title = None
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
        title, item = item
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
            status = item.get("status")
            return [Table("", str(item.get("title", title or "")), list(item["columns"]), [dict(r) for r in item["rows"]],
                          None if status is None else Status(status), str(item.get("note", "")),
                          units=dict(item.get("units", {})))]
        return [quantity_table(item, title or "Results")]
    if isinstance(item, Sequence) and item and all(isinstance(r, Mapping) for r in item):
        columns: list[str] = []
        for r in item:
            columns.extend(str(k) for k in r if str(k) not in columns)
        return [Table("", title or "Results", columns, [dict(r) for r in item])]
    raise TypeError(
        f"cannot show a {type(item).__name__} as a results table; give a mapping, a list of row "
        "mappings, a Table, a Reproduction or an xarray Dataset"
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
                    "status": t.status_text or None,
                    "note": t.note or "",
                    "rows": len(t.rows),
                }
            )
    return out
