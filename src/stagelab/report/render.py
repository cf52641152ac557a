"""Rendering a report: the Jinja2 template filled with the document model.

:func:`render_report` gathers the tables, figures, stage sections, errata and
footer (see :mod:`stagelab.report.model`, :mod:`stagelab.report.provenance`,
:mod:`stagelab.report.errata`) and fills ``report/templates/report.html.j2``;
:func:`write_report` writes the page atomically as ``DIR/index.html``.
"""

from __future__ import annotations

import datetime as _dt
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from stagelab.fileio import atomic_write_bytes
from stagelab.report.errata import errata_sections, load_errata, markdown_html
from stagelab.report.model import ErrataText, Figure, as_figure, as_result_tables, from_reprotable, reproduction_summary
from stagelab.results import Table, format_value, status_class
from stagelab.report.provenance import PROVENANCE_ORDER, command_line, environment, seed_rows, stage_section, started_at

if TYPE_CHECKING:  # type hints only
    import jinja2

__all__ = ["render_report", "write_report"]


def _jinja_env() -> "jinja2.Environment":
    import jinja2  # jinja2 only when a report is rendered: keeps it off the import path of every command

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("stagelab.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["cell"] = format_value
    env.filters["status_class"] = status_class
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
    """The HTML text of a self-contained report (:func:`write_report` writes it to a file).

    Parameters
    ----------
    title : str
        Title of the page.
    reproductions : sequence of Reproduction
        Each table becomes a section (paper value, stagelab value, relative error,
        label and reason), its figures are embedded and the errata of its paper
        are included.
    results : sequence
        Further tables. Each entry is a :class:`stagelab.results.Table` (a
        command hands over the table it printed), a mapping of quantities
        (flattened to a quantity/value/unit table, units from the key
        suffixes), a ``{"title", "columns", "rows"}`` mapping, a list of row
        mappings, a ``Reproduction``, an xarray Dataset (all cells up to 200,
        per-variable statistics beyond), or a ``(title, entry)`` pair.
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
    errata : ErrataText, bool or None
        The errata text to quote (default ``True``: the repository's
        ``docs/errata.md``, else the packaged snapshot); ``False`` or ``None``: none.

    Returns
    -------
    str
        The page.
    """
    tables: list[Table] = []
    all_figures: list[Figure] = []
    keys = list(errata_keys)
    for rep in reproductions:
        tables.extend(from_reprotable(t, rep.paper) for t in rep.tables)
        all_figures.extend(as_figure(p) for p in rep.figures)
        if rep.paper not in keys:
            keys.append(rep.paper)
    for item in results:
        tables.extend(as_result_tables(item))
    all_figures.extend(as_figure(f) for f in figures)
    stage_sections = [stage_section(s) for s in stages]

    if errata is True:
        errata = load_errata()
    errata_html: list[tuple[str, str]] = []
    missing_keys: list[str] = []
    if errata and keys:
        found = errata_sections(errata.text, keys)
        errata_html = [(head, markdown_html(body) if body else "") for head, body in found]
        missing_keys = [k for k in keys if not errata_sections(errata.text, [k])]
    iso, elapsed = started_at(started)
    env = _jinja_env()
    template = env.get_template("report.html.j2")
    return without_machine_paths(template.render(
        title=title,
        summary=reproduction_summary(reproductions),
        tables=tables,
        figures=all_figures,
        stages=stage_sections,
        errata=errata or None,
        errata_sections=errata_html,
        errata_keys=keys,
        errata_missing=missing_keys,
        provenance_order=PROVENANCE_ORDER,
        env=environment(),
        command=command_line(command),
        seeds=seed_rows(seeds),
        started=iso,
        elapsed=None if elapsed is None else f"{elapsed:.1f} s",
        generated=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
    ))


#: An absolute POSIX path in the text: not after a word, a bracket or a slash (units "N s/m", tags "</td>", URLs).
_ABSOLUTE_PATH = re.compile(r"(?<![\w.\])/<:~\\])(?:~|/[^\s\"'<>&;,()|]+)(?:/[^\s\"'<>&;,()|]+)*")
_DATA_URI = re.compile(r"data:[\w/+.-]+;base64,[A-Za-z0-9+/=]+")


def _public_path(match: re.Match) -> str:
    """A path of this machine as the report may show it: relative to the working directory, else its name."""
    text = match.group(0)
    first = text.lstrip("/").split("/", 1)[0]
    if text.startswith("~") or not first or not (Path("/") / first).exists():
        return text if not text.startswith("~/") else Path(text).name
    path = Path(text)
    try:
        return str(path.relative_to(Path.cwd())) or "."
    except ValueError:
        return path.name or text


def without_machine_paths(text: str) -> str:
    """``text`` with every absolute path of this machine (home, temporary, install directories) made relative.

    A path under the working directory becomes relative to it, any other
    becomes its last component, so a report names its files without telling
    where the machine that wrote it keeps them. Embedded figures (``data:``
    URIs) are left as they are.
    """
    parts, last = [], 0
    for m in _DATA_URI.finditer(text):
        parts.append(_ABSOLUTE_PATH.sub(_public_path, text[last:m.start()]))
        parts.append(m.group(0))
        last = m.end()
    parts.append(_ABSOLUTE_PATH.sub(_public_path, text[last:]))
    return "".join(parts)


def write_report(directory: str | Path, **content: Any) -> Path:
    """Write a self-contained HTML report to ``directory/index.html``.

    Parameters
    ----------
    directory : str or Path
        Created if needed; ``index.html`` inside it is written atomically.
    **content
        What the page shows: the keyword arguments of :func:`render_report`
        (``title``, ``reproductions``, ``results``, ``stages``, ``figures``,
        ``errata_keys``, ``command``, ``seeds``, ``started``).

    Returns
    -------
    Path
        The written ``index.html``.
    """
    text = render_report(**content)
    return atomic_write_bytes(Path(directory) / "index.html", text.encode("utf-8"))


