"""The ``stagelab`` command line: a Typer app.

Command groups live in their own modules, listed in :data:`COMMANDS`:
``stage`` (bundled stage files), ``reproduce`` (paper tables), the LM-guide
commands (``yaw``, ``sweep``, ``design``, ``repeatability``) and the
``dualstage`` group. A command's module is imported only when the command runs
(:mod:`stagelab.cli.lazy`), so ``stagelab --help`` and ``stagelab yaw`` do not
import the dual-stage model, the control toolbox or the web app.
"""

from __future__ import annotations

import typer

import stagelab
from stagelab.cli import collection
from stagelab.cli.group import StagelabGroup
from stagelab.cli.lazy import lazy_group

#: Command name -> (module whose ``register(app)`` adds it, the one-line help listed by ``stagelab --help``).
COMMANDS = {
    "reproduce": ("stagelab.cli.reproduce", "Reproduce the papers' tables and figures and say how well each one matches."),
    "yaw": ("stagelab.cli.lmstage",
            "Simulate the yaw of a stage: converged yaw, settling time, yaw-induced position error."),
    "sweep": ("stagelab.cli.lmstage_studies",
              "Sweep stage or study parameters (grid or seeded random) and write an xarray netCDF file."),
    "design": ("stagelab.cli.lmstage_studies",
               "Balancing weight and guide design: minimise the worst-case yaw-induced error ([Cho2022] Table 11)."),
    "repeatability": ("stagelab.cli.lmstage_studies",
                      "Monte Carlo of the 15-point x 25-cycle repeatability test ([Cho2022] Figs. 27-28)."),
    "app": ("stagelab.cli.webapp",
            "Serve the web app (LM-stage yaw, loop tuner, identification) on 127.0.0.1 until Ctrl+C."),
    "stage": ("stagelab.cli.stage", "List the bundled stage files, or print one to copy as a template."),
    "dualstage": ("stagelab.cli.dualstage",
                  "[Pechgraber2025] dual-stage metrology platform: model, modes, control, simulation, identification."),
}

app = typer.Typer(
    name="stagelab",
    help="Model, simulate, design and control precision linear stages ([Cho2022], [Pechgraber2025]).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    cls=lazy_group(COMMANDS, StagelabGroup),
)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"stagelab {stagelab.__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", "-V", callback=_version_callback, is_eager=True, expose_value=False,
                                 help="Print the version and exit."),
) -> None:
    """stagelab command line."""


def main() -> None:
    """Entry point of the ``stagelab`` console script and of ``python -m stagelab``.

    The garbage collector pauses while the command line starts and skips the
    start-up objects afterwards (:mod:`stagelab.cli.collection`).
    """
    collection.pause()
    try:
        app()
    finally:
        collection.finish()
