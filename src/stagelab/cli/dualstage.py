"""``stagelab dualstage ...``: the [Pechgraber2025] dual-stage command group.

This module only aggregates: each command group keeps its commands in its own module
(``dualstage_model`` for ``modes``; control, simulation and identification
add theirs) exposing ``register(group)``, listed in :data:`COMMAND_MODULES`.
"""

from __future__ import annotations

import typer

from stagelab.cli.group import register_modules

app = typer.Typer(
    help="[Pechgraber2025] dual-stage metrology platform: model, modes, control, simulation, identification.",
    no_args_is_help=True,
)

#: Modules adding commands to the group (``stagelab.cli.<name>``, each with ``register(group)``).
COMMAND_MODULES = ("dualstage_model", "dualstage_control", "dualstage_simulate", "dualstage_identify",
                   "dualstage_robustness")
register_modules(app, *COMMAND_MODULES)


def register(root: typer.Typer) -> None:
    """Add the ``dualstage`` group to the root ``stagelab`` app."""
    root.add_typer(app, name="dualstage")
