"""``stagelab dualstage ...``: the [Pechgraber2025] dual-stage command group.

This module only aggregates: each command group keeps its commands in its own module
(``dualstage_model`` for ``modes``; control, simulation and identification
add theirs) exposing ``register(group)``, listed in :data:`COMMAND_MODULES`.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    help="[Pechgraber2025] dual-stage metrology platform: model, modes, control, simulation, identification.",
    no_args_is_help=True,
)

#: Modules adding commands to the group; each has ``register(group: typer.Typer)``.
COMMAND_MODULES = (
    "stagelab.cli.dualstage_model",
    "stagelab.cli.dualstage_control",
    "stagelab.cli.dualstage_simulate",
    "stagelab.cli.dualstage_identify",
    "stagelab.cli.dualstage_robustness",
)

for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app)


def register(root: typer.Typer) -> None:
    """Add the ``dualstage`` group to the root ``stagelab`` app."""
    root.add_typer(app, name="dualstage")
