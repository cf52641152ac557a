"""``--controller FILE`` of the dual-stage commands.

Shared by ``loop``, ``tune``, ``export``, ``simulate``, ``robustness`` and
``sensitivity``; kept apart from the loop-shaping commands so that a command
which only applies a controller (``simulate``) does not import them. The
controller a command applies is
:func:`stagelab.dualstage.control.spec.resolve_controller`::

    from stagelab.cli.controller_option import ControllerOption
"""

from __future__ import annotations

import typer

__all__ = ["ControllerOption"]

ControllerOption = typer.Option(
    None, "--controller", metavar="FILE",
    help="Controller file (TOML with a [controller] table), or a stage (bundled name or file) with one: its own "
         "transforms and gains are applied to STAGE without re-decoupling. Default: STAGE's own [controller] "
         "(decoupled on STAGE), or Table 1's of the bundled pechgraber2025 stage for a stage file without one.")
