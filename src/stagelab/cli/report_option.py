"""``--html DIR`` for every command: a self-contained HTML report of the run.

A command adds the option and one call at its end::

    from stagelab.cli.report_option import HtmlOption, maybe_write_report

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

import os
from pathlib import Path
from typing import Any, Optional, Sequence

import typer

__all__ = ["HtmlOption", "maybe_write_report", "check_html_dir"]


def check_html_dir(html_dir: Optional[Path]) -> Optional[Path]:
    """Fail before any computation if ``--html DIR`` cannot receive ``DIR/index.html``.

    DIR must be a directory or not exist yet (it is created) under a writable
    parent, and ``DIR/index.html`` must not be a directory. Runs as the option's
    callback, so every command that uses :data:`HtmlOption` checks it while
    parsing its arguments.

    Raises
    ------
    typer.BadParameter
        Naming what is wrong (exit code 2, like any bad option).
    """
    if html_dir is None:
        return None
    d = Path(html_dir)
    if d.exists() and not d.is_dir():
        raise typer.BadParameter(f"{str(d)!r} is a file; expected a directory for index.html")
    if (d / "index.html").is_dir():
        raise typer.BadParameter(f"{str(d / 'index.html')!r} is a directory")
    parent = d if d.exists() else d.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise typer.BadParameter(f"cannot write into {str(d)!r}: {str(parent)!r} is not a writable directory")
    return html_dir


HtmlOption = typer.Option(
    None,
    "--html",
    help="Write a self-contained HTML report (stage with provenance, tables, figures, errata, versions) to DIR/index.html.",
    metavar="DIR",
    callback=check_html_dir,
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
    from stagelab.report import write_report
    from stagelab.cli.common import console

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
