"""[Pechgraber2025]: the 3-DoF dual-stage metrology platform.

- :func:`load`: a stage (bundled name or file, plus ``"dotted.key=VALUE"`` overrides) as a :class:`DualStage`;
- :mod:`~stagelab.dualstage.params`: :class:`DualStage`, the validated stage parameters (Table 1);
- :mod:`~stagelab.dualstage.model.equations`: the nonlinear 5-coordinate model, Eq. (21) (generated code);
- :mod:`~stagelab.dualstage.model.linear`: the stiction and sliding linear models, Eqs. (23)-(25);
- :mod:`~stagelab.dualstage.model.analysis`: modes, damping, linearisation checks;
- :mod:`~stagelab.dualstage.model.kernels`: numba-compiled model kernels (imports numba; not imported here);
- :mod:`~stagelab.dualstage.model.derive`: the SymPy derivation (imports SymPy; not imported here);
- :func:`simulate_batch`: many closed-loop runs in one compiled call (:mod:`~stagelab.dualstage.sim.batch`).

Each name here is imported on first use (:mod:`stagelab._lazy`): ``import stagelab.dualstage``
loads none of the model, and ``from stagelab.dualstage import load`` not the simulation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stagelab._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (stagelab._lazy); listed here for type checkers and the API pages
    from stagelab.dualstage.model.linear import (
        REGIMES,
        LinearModel,
        linear_matrices_from_vector,
        linear_model,
        paper_matrices,
        param_vector,
        stiction_matrices,
    )
    from stagelab.dualstage.model.equations import (
        COORD_NAMES,
        INPUT_NAMES,
        PARAM_NAMES,
        energy,
        gravity_preload,
        input_matrix,
        mass_matrix,
        rhs,
    )
    from stagelab.dualstage.loader import load
    from stagelab.dualstage.model.analysis import modal_analysis, modes
    from stagelab.dualstage.params import IDENT_PARAM_NAMES, DualStage
    from stagelab.dualstage.sim.batch import simulate_batch

__all__ = [
    "COORD_NAMES",
    "DualStage",
    "energy",
    "gravity_preload",
    "IDENT_PARAM_NAMES",
    "input_matrix",
    "INPUT_NAMES",
    "linear_matrices_from_vector",
    "linear_model",
    "LinearModel",
    "load",
    "mass_matrix",
    "modal_analysis",
    "modes",
    "paper_matrices",
    "PARAM_NAMES",
    "param_vector",
    "REGIMES",
    "rhs",
    "simulate_batch",
    "stiction_matrices",
]

__getattr__, __dir__ = lazy_exports(__name__, __all__)
