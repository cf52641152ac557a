"""``stagelab app [STAGE]``: the local web app (Panel) on 127.0.0.1.

(The module is not called ``app``: a submodule of that name would replace the
Typer ``app`` of :mod:`stagelab.cli` on import.)
"""

from __future__ import annotations

from typing import Optional

import typer

from stagelab.app.startup import check_port, check_stage
from stagelab.cli.common import handle_errors
from stagelab.errors import StageConfigError

__all__ = ["app_cmd", "register"]


@handle_errors
def app_cmd(
    stage: Optional[str] = typer.Argument(None, help="Bundled stage name or TOML file the matching page starts with."),
    port: int = typer.Option(5006, "--port", help="TCP port on 127.0.0.1 (0: any free port)."),
    no_browser: bool = typer.Option(False, "--no-browser", help="Do not open a browser."),
) -> None:
    """Serve the web app (LM-stage yaw, loop tuner, identification) on 127.0.0.1 until Ctrl+C."""
    check_port(port)  # a bad stage or port is refused in one line before Panel is imported
    if stage is not None:
        check_stage(stage)
    try:
        from stagelab.app.server import serve  # keeps Panel and Bokeh (the app extra) off the import path
    except ImportError as exc:
        raise StageConfigError(f"the app needs Panel ({exc}); install stagelab[app]", "app") from None
    serve(stage, port=port, show=not no_browser)


def register(root: typer.Typer) -> None:
    """Add ``app`` to the root ``stagelab`` app."""
    root.command("app")(app_cmd)
