"""``stagelab dualstage ...``: the [Pechgraber2025] dual-stage command group.

This module only lists the commands: each one lives in its own module
(``dualstage_model`` for ``modes``; control, simulation, identification and
robustness add theirs) exposing ``register(group)``, and is imported only when
it runs or its ``--help`` is asked for (:mod:`stagelab.cli.lazy`), so
``stagelab dualstage simulate`` does not import the loop-shaping toolbox.
"""

from __future__ import annotations

import typer

from stagelab.cli.lazy import lazy_group

#: Command name -> (module whose ``register(group)`` adds it, the one-line help listed by ``stagelab dualstage --help``).
COMMANDS = {
    "modes": ("stagelab.cli.dualstage_model",
              "Print the stiction and sliding matrices ([Pechgraber2025] Eqs. (23)-(25)) and the modal table."),
    "loop": ("stagelab.cli.dualstage_control",
             "Loop table of the controller per decoupled channel and regime (margins, MIMO stability)."),
    "tune": ("stagelab.cli.dualstage_control",
             "Tune PID gains for a crossover and phase margin (notches kept) and report the loop table."),
    "export": ("stagelab.cli.dualstage_control",
               "Write the discrete controller: per-channel SOS, U^-1 and W_r^-1 U^-T of both regimes, cross-fade, "
               "coarse gain."),
    "simulate": ("stagelab.cli.dualstage_simulate",
                 "Simulate the sampled-data closed loop at 10 kHz and report the measurement error "
                 "(Eqs. (34)-(35))."),
    "experiment": ("stagelab.cli.dualstage_identify",
                   "Design the force steps of [Pechgraber2025] Fig. 6 (each generalised force in turn, carts kept "
                   "in stiction)."),
    "simulate-data": ("stagelab.cli.dualstage_identify",
                      "Simulate what the rig would record for given force inputs (model + seeded interferometer "
                      "noise)."),
    "simulate-frf": ("stagelab.cli.dualstage_identify",
                     "Simulate the closed-loop FRF measurement of [Pechgraber2025] Section 5.3 (Fig. 8 data)."),
    "identify": ("stagelab.cli.dualstage_identify",
                 "Grey-box fit of the stiction-model parameters to data ([Pechgraber2025] Section 4, MATLAB "
                 "greyest)."),
    "robustness": ("stagelab.cli.dualstage_robustness",
                   "Margins and MIMO stability of a controller, kept fixed, on plants drawn around STAGE."),
    "sensitivity": ("stagelab.cli.dualstage_robustness",
                    "Sensitivity S and complementary sensitivity T per channel (one loop at a time), with their "
                    "peaks."),
}

app = typer.Typer(
    help="[Pechgraber2025] dual-stage metrology platform: model, modes, control, simulation, identification.",
    no_args_is_help=True,
    cls=lazy_group(COMMANDS),
)


def register(root: typer.Typer) -> None:
    """Add the ``dualstage`` group to the root ``stagelab`` app."""
    root.add_typer(app, name="dualstage")
