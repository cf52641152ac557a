"""``--html DIR`` for every command: a self-contained HTML report of the run.

A command adds the option and hands a :class:`stagelab.cli.emit.Report` to
:func:`stagelab.cli.emit.emit` at its end::

    from stagelab.cli.emit import Report, emit
    from stagelab.cli.report_option import HtmlOption

    def yaw(..., html_dir: Optional[Path] = HtmlOption) -> None:
        started = time.time()
        ...                                   # compute, print
        emit(payload, json_path=json_path, html_dir=html_dir, figure=lambda: figure(res),
             report=Report(f"Yaw of {doc.name}", stages=[doc], results=[("Yaw", payload)],
                           errata_keys=["cho2022"], seeds=seed, started=started))

See :func:`stagelab.report.write_report` for what each field accepts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from stagelab.cli.common import check_output_dir
from stagelab.errors import StageConfigError
from stagelab.fileio import check_target

__all__ = ["HtmlOption", "check_html_dir"]


def check_html_dir(html_dir: Optional[Path]) -> Optional[Path]:
    """Fail before any computation if ``--html DIR`` cannot receive ``DIR/index.html``.

    DIR must be a directory or not exist yet (it is created) under a writable
    parent (:func:`stagelab.cli.common.check_output_dir`), and ``DIR/index.html``
    must not be a directory or a device. Runs as the option's
    callback, so every command that uses :data:`HtmlOption` checks it while
    parsing its arguments.

    Raises
    ------
    typer.BadParameter
        Naming what is wrong (exit code 2, like any bad option).
    """
    if html_dir is None:
        return None
    try:
        check_output_dir(html_dir, "--html", holds="index.html")
        check_target(Path(html_dir) / "index.html")
    except StageConfigError as exc:
        raise typer.BadParameter(exc.message) from None
    return html_dir


HtmlOption = typer.Option(
    None,
    "--html",
    help="Write a self-contained HTML report (stage with provenance, tables, figures, errata, versions) to DIR/index.html.",
    metavar="DIR",
    callback=check_html_dir,
)

