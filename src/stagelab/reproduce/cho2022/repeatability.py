"""[Cho2022] Figs. 27-28: the repeatability test, simulated with and without the balancing weight.

The random effects of the real stage are not in the paper; their
distributions are assumptions (:class:`~stagelab.lmstage.repeatability.RepeatabilitySpec`
defaults), so no cell is reachable.
"""

from __future__ import annotations

from stagelab.lmstage.params import LMStage
from stagelab.lmstage.repeatability import PAPER as FIG28, RepeatabilitySpec, run_repeatability
from stagelab.reproduce.cho2022.design import xstage_space
from stagelab.reproduce.cho2022.grids import stage_of
from stagelab.results import Cell, Table

__all__ = ["repeatability_table", "ASSUMED_EFFECTS"]

#: Why no cell of Fig. 28 can be reached.
ASSUMED_EFFECTS = ("the random effects' distributions are assumptions (RepeatabilitySpec defaults); "
                   "the paper's scatter comes from a real stage")


def repeatability_table(stage: str | LMStage = "cho2022-xstage", seed: int = 0) -> Table:
    """Fig. 28 Monte Carlo: sigma and sigma level without / with the balancing weight.

    The simulated results are kept on the table (``results``) for the figure.
    """
    st = stage_of(stage)
    spec = RepeatabilitySpec(moving_mass=xstage_space(st).moving_mass)
    rows, cells, results = [], [], []
    for k, bal in enumerate((False, True)):
        r = run_repeatability(st, spec, seed=seed, balancing=bal)
        results.append(r)
        cell = Cell(None, reachable=False, reason=ASSUMED_EFFECTS)
        cells.append(cell)
        rows.append({
            "balancing": "with" if bal else "without", "balancing_mass_kg": r.balancing_mass_kg,
            "sigma_x_um": r.sigma_x_um, "sigma_y_um": r.sigma_y_um, "range_x_um": r.range_x_um, "range_y_um": r.range_y_um,
            "sigma_level_x": r.sigma_level_x, "paper_sigma_level_x": FIG28["sigma_level_x"][k],
            "sigma_level_y": r.sigma_level_y, "paper_sigma_level_y": FIG28["sigma_level_y"][k],
            "status": cell.status.value,
        })
    tab = Table.from_cells(
        "repeatability", "Figs. 27-28: repeatability, 15 points x 25 cycles (simulated, seed %d)" % seed,
        ["balancing", "balancing_mass_kg", "sigma_x_um", "sigma_y_um", "range_x_um", "sigma_level_x", "paper_sigma_level_x",
         "sigma_level_y", "paper_sigma_level_y"],
        rows, cells,
        "with the assumed x-stage mass and weight position the weight moves the CM only from 58 % to 65 %, so the "
        "simulated x scatter barely changes",
    )
    tab.results = results
    return tab
