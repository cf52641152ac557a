"""``--html DIR`` for every command: a self-contained HTML report of the run.

A command adds the option and one call at its end::

    from .report_option import HtmlOption, maybe_write_report

    def yaw(..., html_dir: Optional[Path] = HtmlOption) -> None:
        started = time.time()
        ...                                   # compute, print, --json as before
        maybe_write_report(
            html_dir,
            title=f"Yaw of {doc.name}",
            stages=[doc],                     # StageDocument(s), names or paths
            results=[("Yaw", payload)],       # the --json payload, tables, Datasets
            figures=[fig],                    # matplotlib Figures or PNG paths
            errata_keys=["cho2022"],
            seeds=seed,
            started=started,
        )

See ``docs/requests-report.md`` for each command and
:func:`stagelab.report.write_report` for what each argument accepts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Optional, Sequence

import typer

__all__ = ["HtmlOption", "maybe_write_report"]

HtmlOption = typer.Option(
    None,
    "--html",
    help="Write a self-contained HTML report (stage with provenance, tables, figures, errata, versions) to DIR/index.html.",
    metavar="DIR",
)


def maybe_write_report(
    html_dir: Optional[Path],
    *,
    title: str,
    results: Sequence[Any] = (),
    stages: Sequence[Any] = (),
    figures: Sequence[Any] = (),
    errata_keys: Sequence[str] = (),
    reproductions: Sequence[Any] = (),
    seeds: Any = None,
    started: Any = None,
    command: Any = None,
) -> Optional[Path]:
    """Write the report when ``--html DIR`` was given; do nothing otherwise.

    Parameters
    ----------
    html_dir : Path or None
        The value of ``--html``.
    title, results, stages, figures, errata_keys, reproductions, seeds, started, command
        As :func:`stagelab.report.write_report`; ``command`` defaults to the
        command line of this process.

    Returns
    -------
    Path or None
        The written ``index.html``, or None without ``--html``.
    """
    if html_dir is None:
        return None
    from ..report import write_report
    from .common import console

    path = write_report(
        html_dir,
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
    console.print(f"wrote {path}")
    return path
