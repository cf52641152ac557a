"""``stagelab stage list|show``: the bundled stage files."""

from __future__ import annotations

import tomllib

import typer

from stagelab.config import bundled_stages, stage_text
from stagelab.cli.common import handle_errors, print_table

app = typer.Typer(help="List the bundled stage files, or print one to copy as a template.", no_args_is_help=True)


@app.command("list")
@handle_errors
def list_stages() -> None:
    """Name the bundled stages with their kind and description."""
    rows = []
    for name, path in bundled_stages().items():
        data = tomllib.loads(path.read_text(encoding="utf-8"))
        rows.append([name, data.get("kind", "?"), data.get("description", "")])
    print_table("bundled stages", ["name", "kind", "description"], rows)


@app.command("show")
@handle_errors
def show(name: str = typer.Argument(..., help="Bundled stage name (see `stagelab stage list`).")) -> None:
    """Print a bundled stage file (redirect it to a file to start your own)."""
    typer.echo(stage_text(name), nl=False)  # byte for byte, so `> my.toml` is an exact copy


def register(root: typer.Typer) -> None:
    """Add the ``stage`` group to the root ``stagelab`` app."""
    root.add_typer(app, name="stage")
