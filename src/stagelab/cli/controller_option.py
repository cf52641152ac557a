"""``--controller FILE`` of the dual-stage commands, and the controller a command applies.

Shared by ``loop``, ``tune``, ``export``, ``simulate``, ``robustness`` and
``sensitivity``; kept apart from the loop-shaping commands so that a command
which only applies a controller (``simulate``) does not import them::

    from stagelab.cli.controller_option import ControllerOption, resolve_controller
"""

from __future__ import annotations

from typing import Optional

import typer

from stagelab.dualstage import load
from stagelab.dualstage.control.spec import ControllerSpec, read_controller

__all__ = ["ControllerOption", "resolve_controller", "DEFAULT_CONTROLLER_STAGE"]

#: The stage whose controller a stage file without a ``[controller]`` table gets.
DEFAULT_CONTROLLER_STAGE = "pechgraber2025"

ControllerOption = typer.Option(
    None, "--controller", metavar="FILE",
    help="Controller file (TOML with a [controller] table), or a stage (bundled name or file) with one: its own "
         "transforms and gains are applied to STAGE without re-decoupling. Default: STAGE's own [controller] "
         "(decoupled on STAGE), or Table 1's of the bundled pechgraber2025 stage for a stage file without one.")


def resolve_controller(doc, controller: Optional[str]) -> tuple[ControllerSpec, str]:
    """The controller a command applies to the stage document ``doc``, and a label saying which one it is."""
    if controller is not None:
        spec = read_controller(controller)
        return spec, f"controller {spec.name or controller!r} of {controller}"
    if "controller" in doc.data:
        spec = read_controller(doc)
        return spec, f"controller {spec.name!r}"
    spec = read_controller(DEFAULT_CONTROLLER_STAGE).with_design(load(doc))
    return spec, f"controller {spec.name!r} of {DEFAULT_CONTROLLER_STAGE} (the stage file has none)"
