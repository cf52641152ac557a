"""The ``stagelab`` command line: a Typer app.

Command groups live in their own modules and are registered here:
``stage`` (bundled stage files), ``reproduce`` (paper tables), the LM-guide
commands (``yaw``, ``sweep``, ``design``, ``repeatability``) and the
``dualstage`` group.
"""

from __future__ import annotations

import typer

from stagelab import __version__
from stagelab.cli import reproduce as _reproduce
from stagelab.cli import stage as _stage
from stagelab.cli.group import StagelabGroup, register_modules

app = typer.Typer(
    name="stagelab",
    help="Model, simulate, design and control precision linear stages ([Cho2022], [Pechgraber2025]).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=StagelabGroup,
)
app.add_typer(_stage.app, name="stage")
app.command("reproduce")(_reproduce.reproduce)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"stagelab {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", "-V", callback=_version_callback, is_eager=True, expose_value=False,
                                 help="Print the version and exit."),
) -> None:
    """stagelab command line."""


# The command modules of the two systems and the web app.
register_modules(app, "lmstage", "lmstage_studies", "dualstage", "webapp")


def main() -> None:
    """Entry point of the ``stagelab`` console script."""
    app()
