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

The errata come from ``docs/errata.md`` of the source tree, else the bundled
snapshot ``stagelab/report/templates/errata.md`` (:mod:`stagelab.report.errata`);
the report states which source it used.

Computing is kept apart from rendering: :mod:`stagelab.report.model` (tables,
figures), :mod:`stagelab.report.provenance` (stage parameters, versions, seeds)
and :mod:`stagelab.report.errata` return plain data; :mod:`stagelab.report.render`
fills the Jinja2 template ``report/templates/report.html.j2`` with it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stagelab._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (stagelab._lazy); listed here for type checkers and the API pages
    from stagelab.report.errata import errata_sections, load_errata
    from stagelab.report.model import ErrataText, Figure, StageSection, quantity_table, reproduction_summary
    from stagelab.report.provenance import environment, stage_parameters
    from stagelab.report.render import render_report, write_report

__all__ = [
    "write_report",
    "render_report",
    "Figure",
    "StageSection",
    "ErrataText",
    "stage_parameters",
    "load_errata",
    "errata_sections",
    "environment",
    "reproduction_summary",
    "quantity_table",
]

__getattr__, __dir__ = lazy_exports(__name__, __all__)
