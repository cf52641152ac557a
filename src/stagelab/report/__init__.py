"""Self-contained HTML reports of stagelab runs.

A report is one file, ``DIR/index.html``, that an engineer can mail, archive or
open offline: figures are embedded as base64 PNG data URIs, the CSS is inline,
there is no JavaScript and nothing is fetched from the network. It holds

1. a summary (for reproductions: every table with its label ``reproduced`` /
   ``calibrated`` / ``predicted`` / ``not reproducible`` and the reason);
2. the results tables (for reproductions: the paper's value, stagelab's value,
   the relative error and the label of each row where the reproduction gives one);
3. the figures;
4. the stage file(s), every parameter with its provenance (``paper``,
   ``assumed``, ``calibrated``, ``identified``, ``derived`` or *not stated*),
   its note, and the raw TOML text;
5. the errata of ``docs/errata.md`` that apply;
6. a footer with the stagelab and dependency versions, seeds, command line,
   start time and run time.

Where the errata come from
--------------------------
``docs/`` is not installed with the package. :func:`load_errata` reads
``docs/errata.md`` from the source tree stagelab runs from (an editable install
or a clean clone) or from the current directory when that is a stagelab
checkout; failing both it uses the snapshot bundled as
``stagelab/templates/errata.md`` (refreshed with ``python scripts/sync_errata.py``).
The report states which source it used.

Computing is kept apart from rendering: :func:`stage_parameters`,
:func:`errata_sections` and :func:`environment` return plain data, the Jinja2
template ``stagelab/templates/report.html.j2`` lays it out.
"""

from __future__ import annotations

import base64
import datetime as _dt
import hashlib
import html
import io
import math
import platform
import re
import shlex
import sys
import time
from dataclasses import dataclass, field
from enum import Enum
from importlib import metadata, resources
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

__all__ = [
    "write_report",
    "render_report",
    "ResultTable",
    "Figure",
    "StageSection",
    "ErrataText",
    "stage_parameters",
    "load_errata",
    "errata_sections",
    "environment",
    "reproduction_summary",
    "table_html",
    "reproduction_html",
]

#: Distributions whose versions the footer lists (those not installed are skipped).
DEPENDENCIES = (
    "numpy",
    "scipy",
    "sympy",
    "numba",
    "control",
    "xarray",
    "h5netcdf",
    "dask",
    "distributed",
    "matplotlib",
    "typer",
    "rich",
    "pint",
    "jinja2",
)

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

_PROVENANCE_ORDER = ("paper", "assumed", "calibrated", "identified", "derived", "override", "not stated")

#: Keys of a stage file shown in its header rather than as parameters.
_STAGE_META = ("kind", "name", "description", "reference")


# ---------------------------------------------------------------------------
# plain data passed to the template
# ---------------------------------------------------------------------------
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
# stage files
# ---------------------------------------------------------------------------
def _scalar_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        return "[" + ", ".join(_scalar_text(v) for v in value) + "]"
    return str(value)


def _walk(data: Mapping[str, Any], prefix: str, out: list[dict[str, str]]) -> None:
    for key, value in data.items():
        path = f"{prefix}.{key}" if prefix else str(key)
        if not prefix and key in _STAGE_META:
            continue
        if isinstance(value, dict) and "value" in value:
            out.append(
                {
                    "key": path,
                    "value": _scalar_text(value["value"]),
                    "source": str(value.get("source") or "not stated"),
                    "note": str(value.get("note") or ""),
                }
            )
        elif isinstance(value, dict):
            _walk(value, path, out)
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, item in enumerate(value):
                _walk(item, f"{path}[{i}]", out)
        else:
            source = "label" if str(key) == "name" else "not stated"
            out.append({"key": path, "value": _scalar_text(value), "source": source, "note": ""})


def stage_parameters(data: Mapping[str, Any]) -> list[dict[str, str]]:
    """Every parameter of a stage document with its provenance.

    Parameters
    ----------
    data : mapping
        The parsed TOML document (``StageDocument.data``).

    Returns
    -------
    list of dict
        ``{"key": dotted path, "value": as written, "source": provenance tag or
        "not stated", "note": note or ""}``, in document order. Quantities written
        as ``{value, source, note}`` tables give their tag; plain values are
        *not stated* (the report does not invent a provenance); ``name`` entries
        (of rails, blocks, point masses) are identifiers, tagged ``label``.
    """
    out: list[dict[str, str]] = []
    _walk(data, "", out)
    return out


def _object_section(stage: Any) -> StageSection:
    """A validated parameter object (``LMStage``, ``DualStage``): its SI fields, no file."""
    import dataclasses

    prov = dict(getattr(stage, "provenance", {}) or {})
    params = []
    for f in dataclasses.fields(stage):
        value = getattr(stage, f.name)
        if f.name in ("name", "provenance", "description") or not isinstance(value, (int, float, str, bool)):
            continue
        params.append({"key": f.name, "value": _scalar_text(value) + " (SI)", "source": str(prov.get(f.name) or "not stated"), "note": ""})
    counts: dict[str, int] = {}
    for p in params:
        counts[p["source"]] = counts.get(p["source"], 0) + 1
    return StageSection(
        name=str(getattr(stage, "name", type(stage).__name__)),
        kind=type(stage).__name__,
        source="(validated parameters in memory; scalar fields only)",
        meta={"description": str(getattr(stage, "description", "") or "")} if getattr(stage, "description", "") else {},
        parameters=params,
        counts=counts,
    )


def _stage_section(stage: Any) -> StageSection:
    import dataclasses

    from stagelab.config import StageDocument, load_stage

    if not isinstance(stage, (str, Path, StageDocument)) and dataclasses.is_dataclass(stage):
        return _object_section(stage)
    doc = stage if isinstance(stage, StageDocument) else load_stage(stage)
    params = stage_parameters(doc.data)
    counts = {tag: 0 for tag in _PROVENANCE_ORDER}
    for p in params:
        if p["source"] != "label":
            counts[p["source"]] = counts.get(p["source"], 0) + 1
    counts = {k: v for k, v in counts.items() if v}
    text = ""
    if doc.source is not None:
        try:
            text = Path(doc.source).read_text(encoding="utf-8")
        except OSError:
            text = ""
    meta = {k: _scalar_text(doc.data[k]) for k in _STAGE_META if k in doc.data and k not in ("kind", "name")}
    return StageSection(
        name=doc.name,
        kind=doc.kind,
        source=str(doc.source) if doc.source else "(in memory)",
        meta=meta,
        parameters=params,
        counts=counts,
        overrides=list(doc.overrides),
        text=text,
    )


# ---------------------------------------------------------------------------
# errata
# ---------------------------------------------------------------------------
def _source_tree_errata() -> list[Path]:
    here = Path(__file__).resolve()
    candidates = []
    # src/stagelab/report/__init__.py -> repository root three levels above the package
    root = here.parent.parent.parent.parent
    if (root / "pyproject.toml").is_file():
        candidates.append(root / "docs" / "errata.md")
    cwd = Path.cwd()
    pyproject = cwd / "pyproject.toml"
    if pyproject.is_file() and 'name = "stagelab"' in pyproject.read_text(encoding="utf-8", errors="replace"):
        candidates.append(cwd / "docs" / "errata.md")
    return candidates


def load_errata(prefer_repository: bool = True) -> ErrataText | None:
    """Read the errata document.

    Parameters
    ----------
    prefer_repository : bool
        Look for ``docs/errata.md`` of a stagelab source tree first (the one this
        module is imported from, then the current directory). When False, or
        when none is found, the snapshot bundled as ``stagelab/templates/errata.md``
        is used.

    Returns
    -------
    ErrataText or None
        None when neither exists.
    """
    if prefer_repository:
        for path in _source_tree_errata():
            if path.is_file():
                text = path.read_text(encoding="utf-8")
                return ErrataText(text, "repository", str(path), hashlib.sha256(text.encode()).hexdigest())
    snap = resources.files("stagelab") / "templates" / "errata.md"
    if snap.is_file():
        text = snap.read_text(encoding="utf-8")
        return ErrataText(text, "bundled snapshot", str(snap), hashlib.sha256(text.encode()).hexdigest())
    return None


def _norm(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "", text.lower())


def errata_sections(text: str, keys: Iterable[str]) -> list[tuple[str, str]]:
    """Extract the sections of the errata that apply.

    Parameters
    ----------
    text : str
        Markdown of ``docs/errata.md`` (one ``## [Paper]`` section per paper,
        entries below it as ``###`` headings).
    keys : iterable of str
        ``"cho2022"`` selects the whole ``## [Cho2022]`` section;
        ``"cho2022/table 7"`` selects the entries of that section whose title
        contains ``table 7`` (case, spaces and punctuation ignored); entries are
        the ``###`` subsections or, in a section without any, its top-level
        numbered items (titled by their bold lead).

    Returns
    -------
    list of (heading, markdown)
        In the order of ``keys``, without duplicates; a key that matches nothing
        gives no section (the template says so).
    """
    papers: dict[str, tuple[str, str]] = {}
    current: str | None = None
    lines: list[str] = []
    heading = ""

    def flush() -> None:
        if current is not None:
            papers[current] = (heading, "\n".join(lines).strip())

    for line in text.splitlines():
        m = re.match(r"^##\s+(?!#)(.*)$", line)
        if m:
            flush()
            heading = m.group(1).strip()
            current = _norm(heading)
            lines = []
        elif current is not None:
            lines.append(line)
    flush()

    out: list[tuple[str, str]] = []
    seen: set[tuple[str, str]] = set()
    for key in keys:
        paper, _, sub = key.partition("/")
        match = [k for k in papers if _norm(paper) and _norm(paper) in k]
        for k in match:
            head, body = papers[k]
            if not sub:
                item = (head, body)
            else:
                picked = [e for e in _entries(body) if _norm(sub) in _norm(_entry_title(e))]
                if not picked:
                    continue
                item = (f"{head} — {sub}", "\n\n".join(e.strip() for e in picked))
            if item not in seen:
                seen.add(item)
                out.append(item)
    return out


def _entries(body: str) -> list[str]:
    """The entries of a paper's section: its ``###`` subsections, else its top-level numbered items."""
    subsections = [e for e in re.split(r"(?m)^(?=###\s)", body) if e.startswith("###")]
    if subsections:
        return subsections
    return [e for e in re.split(r"(?m)^(?=\d+\.\s)", body) if re.match(r"\d+\.\s", e)]


def _entry_title(entry: str) -> str:
    """An entry's title: the ``###`` heading, or the bold lead of a numbered item (else its first line)."""
    first = entry.splitlines()[0]
    if first.startswith("###"):
        return first
    m = re.match(r"\d+\.\s+\*\*(.+?)\*\*", " ".join(entry.split()))
    return m.group(1) if m else first


def _markdown(text: str) -> str:
    """Markdown -> HTML (markdown-it-py, a dependency of rich; raw HTML escaped)."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    return md.render(text)


# ---------------------------------------------------------------------------
# results and figures
# ---------------------------------------------------------------------------
def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, Enum):
        return str(value.value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "-" if not math.isfinite(value) else f"{value:.4g}"
    try:  # numpy scalars
        import numpy as np

        if isinstance(value, np.generic):
            return _cell(value.item())
        if isinstance(value, np.ndarray):
            return _cell(value.tolist())
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    if isinstance(value, (list, tuple)):
        if len(value) > 12:
            return "[" + ", ".join(_cell(v) for v in value[:12]) + f", … ({len(value)} values)]"
        return "[" + ", ".join(_cell(v) for v in value) + "]"
    if isinstance(value, dict):
        return ", ".join(f"{k}: {_cell(v)}" for k, v in value.items())
    return str(value)


def _status_class(status: Any) -> str:
    """CSS class of a status label (colour only; the text is always shown).

    The table labels of :class:`~stagelab.reproduce.common.Status` first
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


def _from_reprotable(t: Any, paper: str = "") -> ResultTable:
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
    import numpy as np

    dims = ", ".join(f"{d}={n}" for d, n in ds.sizes.items())
    attrs = "; ".join(f"{k}={_cell(v)}" for k, v in ds.attrs.items())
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


def _as_result_tables(item: Any) -> list[ResultTable]:
    """Normalise one ``results`` entry into tables (see :func:`write_report`)."""
    from stagelab.reproduce.common import Reproduction, ReproTable

    title = None
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
        title, item = item
    if isinstance(item, ResultTable):
        return [item]
    if isinstance(item, ReproTable):
        table = _from_reprotable(item)
        if title:
            table.title = title
        return [table]
    if isinstance(item, Reproduction):
        return [_from_reprotable(t, item.paper) for t in item.tables]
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


def _as_figure(item: Any) -> Figure:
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


# ---------------------------------------------------------------------------
# summary and environment
# ---------------------------------------------------------------------------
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


def environment() -> dict[str, str]:
    """Versions of stagelab, Python, the platform and the dependencies."""
    out = {}
    for dist in ("stagelab",) + DEPENDENCIES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    out["python"] = platform.python_version()
    out["platform"] = platform.platform()
    return out


def _command_line(command: str | Sequence[str] | None) -> str:
    if command is None:
        argv = list(sys.argv)
        if argv and Path(argv[0]).name == "stagelab":
            argv[0] = "stagelab"
        return shlex.join(argv)
    if isinstance(command, str):
        return command
    return shlex.join(list(command))


def _started(started: Any) -> tuple[str, float | None]:
    """(ISO start time, elapsed seconds) from a datetime or a time.time() stamp."""
    now = time.time()
    if started is None:
        return "", None
    if isinstance(started, _dt.datetime):
        stamp = started.timestamp()
    else:
        stamp = float(started)
    iso = _dt.datetime.fromtimestamp(stamp, _dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    return iso, max(0.0, now - stamp)


def _seeds(seeds: Any) -> list[tuple[str, str]]:
    if seeds is None:
        return []
    if isinstance(seeds, Mapping):
        return [(str(k), _cell(v)) for k, v in seeds.items()]
    return [("seed", _cell(seeds))]


# ---------------------------------------------------------------------------
# rendering
# ---------------------------------------------------------------------------
def _jinja_env():
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("stagelab", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["cell"] = _cell
    env.filters["status_class"] = _status_class
    env.filters["slug"] = lambda s: re.sub(r"[^a-z0-9]+", "-", str(s).lower()).strip("-")
    return env


def render_report(
    *,
    title: str,
    reproductions: Sequence[Any] = (),
    results: Sequence[Any] = (),
    stages: Sequence[Any] = (),
    figures: Sequence[Any] = (),
    errata_keys: Sequence[str] = (),
    command: str | Sequence[str] | None = None,
    seeds: Any = None,
    started: Any = None,
    errata: ErrataText | None | bool = True,
) -> str:
    """Render the report and return the HTML text (see :func:`write_report`)."""
    tables: list[ResultTable] = []
    all_figures: list[Figure] = []
    keys = list(errata_keys)
    for rep in reproductions:
        tables.extend(_from_reprotable(t, rep.paper) for t in rep.tables)
        all_figures.extend(_as_figure(p) for p in rep.figures)
        if rep.paper not in keys:
            keys.append(rep.paper)
    for item in results:
        tables.extend(_as_result_tables(item))
    all_figures.extend(_as_figure(f) for f in figures)
    stage_sections = [_stage_section(s) for s in stages]

    if errata is True:
        errata = load_errata()
    errata_html: list[tuple[str, str]] = []
    missing_keys: list[str] = []
    if errata and keys:
        found = errata_sections(errata.text, keys)
        errata_html = [(head, _markdown(body) if body else "") for head, body in found]
        missing_keys = [k for k in keys if not errata_sections(errata.text, [k])]
    iso, elapsed = _started(started)
    env = _jinja_env()
    template = env.get_template("report.html.j2")
    return template.render(
        title=title,
        summary=reproduction_summary(reproductions),
        tables=tables,
        figures=all_figures,
        stages=stage_sections,
        errata=errata or None,
        errata_sections=errata_html,
        errata_keys=keys,
        errata_missing=missing_keys,
        provenance_order=_PROVENANCE_ORDER,
        env=environment(),
        command=_command_line(command),
        seeds=_seeds(seeds),
        started=iso,
        elapsed=None if elapsed is None else f"{elapsed:.1f} s",
        generated=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
    )


def write_report(
    directory: str | Path,
    *,
    title: str,
    reproductions: Sequence[Any] = (),
    results: Sequence[Any] = (),
    stages: Sequence[Any] = (),
    figures: Sequence[Any] = (),
    errata_keys: Sequence[str] = (),
    command: str | Sequence[str] | None = None,
    seeds: Any = None,
    started: Any = None,
) -> Path:
    """Write a self-contained HTML report to ``directory/index.html``.

    Parameters
    ----------
    directory : str or Path
        Created if needed; ``index.html`` inside it is written atomically.
    title : str
        Title of the page.
    reproductions : sequence of Reproduction
        Each table becomes a section (paper value, stagelab value, relative error,
        label and reason), its figures are embedded and the errata of its paper
        are included.
    results : sequence
        Further tables. Each entry is a mapping of quantities (flattened to a
        quantity/value table), a ``{"title", "columns", "rows"}`` mapping, a list
        of row mappings, a ``ReproTable``, a ``Reproduction``, an xarray Dataset
        (all cells up to 200, per-variable statistics beyond), a
        :class:`ResultTable`, or a ``(title, entry)`` pair.
    stages : sequence
        Bundled stage names, TOML paths or ``StageDocument`` objects; each is shown
        with every parameter's provenance and its raw text. A validated parameter
        object (``LMStage``, ``DualStage``) is shown by its scalar SI fields with
        the provenance it carries; pass the document to show the file.
    figures : sequence
        PNG paths, PNG bytes, matplotlib Figures or ``(caption, figure)`` pairs.
    errata_keys : sequence of str
        Which errata apply (see :func:`errata_sections`); the papers of
        ``reproductions`` are added.
    command : str or sequence of str, optional
        The command line shown in the footer (default: ``sys.argv``).
    seeds : int or mapping, optional
        Random seeds used.
    started : datetime or float, optional
        Start of the run (``time.time()``); the footer gives the run time from it.

    Returns
    -------
    Path
        The written ``index.html``.
    """
    from stagelab.fileio import atomic_write_bytes

    text = render_report(
        title=title,
        reproductions=reproductions,
        results=results,
        stages=stages,
        figures=figures,
        errata_keys=errata_keys,
        command=command,
        seeds=seeds,
        started=started,
    )
    return atomic_write_bytes(Path(directory) / "index.html", text.encode("utf-8"))


# ---------------------------------------------------------------------------
# notebook HTML (used by Reproduction._repr_html_ / ReproTable._repr_html_)
# ---------------------------------------------------------------------------
def table_html(table: Any, paper: str = "") -> str:
    """An HTML ``<table>`` of a ``ReproTable`` (or :class:`ResultTable`), for notebooks."""
    t = table if isinstance(table, ResultTable) else _from_reprotable(table, paper)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in t.columns)
    body = []
    for row in t.rows:
        cells = []
        for c in t.columns:
            text = html.escape(_cell(row.get(c)))
            if c == "status":
                cells.append(f'<td class="{_status_class(text)}">{text}</td>')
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
