"""``--quiet`` for the commands that run long: no progress bars.

Progress bars (:mod:`stagelab.progress`) are drawn on stderr, and only when
stderr is a terminal; ``--quiet`` switches them off there too. The option's
callback sets the switch while the arguments are parsed, so a command only
adds the option::

    from stagelab.cli.progress_option import QuietOption

    def design(..., quiet: bool = QuietOption) -> None:
        ...
"""

from __future__ import annotations

import typer

from stagelab.progress import set_quiet

__all__ = ["QuietOption"]


def _quiet(value: bool) -> bool:
    set_quiet(value)
    return value


QuietOption = typer.Option(False, "--quiet", "-q", help="No progress bars (they are drawn on a terminal's stderr only).",
                           callback=_quiet)
