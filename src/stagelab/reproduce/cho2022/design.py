"""[Cho2022] Table 11: the design analysis of the improved x stage, in both formulations.

The x-stage scenario of Table 11 (assumptions, named in
:data:`~stagelab.reproduce.cho2022.paper.XSTAGE_SCENARIO`): the y-stage mass
follows from the paper's CM range (60-71 % over a 300 mm stroke with the
17.8 kg weight): ``m_y = 0.11 (w/2) M / 0.3 m``; parallelism 10 um (the
paper's "practical lower limit", Section 3.2.2); balancing budget 80 kg
mounted between y = 0.2 m and the rail-1 edge; guides HSR35L / HSR30L on
rail 1 and HSR20L / simply supported on rail 2. The paper does not give the
x stage's moving mass and CM, so its design's rows are not reachable; the
optimum is a prediction.
"""

from __future__ import annotations

from stagelab.lmstage.design import DesignSpace, balancing_index, optimise, worst_case_error
from stagelab.lmstage.params import LMStage
from stagelab.reproduce.cho2022.grids import stage_of
from stagelab.reproduce.cho2022.paper import PAPER, XSTAGE_SCENARIO
from stagelab.results import Cell, Table, relative_error

__all__ = ["table11", "xstage_space"]

#: Why the paper's design cannot be reached.
MISSING_INPUTS = "x-stage mass, CM and weight position not in the paper (assumed in the stage file)"


def xstage_space(st: LMStage, budget: float | None = None, guides=None) -> DesignSpace:
    """The design space of the Table 11 scenario for stage ``st`` (budget [kg], guides per rail)."""
    sc = XSTAGE_SCENARIO
    stroke = sc["stroke_m"][1] - sc["stroke_m"][0]
    moving_mass = sc["cm_span"] * st.platform.width / 2 * st.mass / stroke
    return DesignSpace(
        budget=sc["budget_kg"] if budget is None else budget,
        region_y=sc["region_y_m"],
        guides=sc["guides"] if guides is None else guides,
        moving_mass=moving_mass,
        stroke=sc["stroke_m"],
        n_stroke=3,
        pa=sc["pa_m"],
    )


def _design_row(st: LMStage, space: DesignSpace, form: str) -> dict:
    pm = st.platform.point_masses[balancing_index(st)]
    w = worst_case_error(st, space, pm.mass, pm.y, None, form)
    return {
        "case": "paper's design", "formulation": form, "length_mm": st.platform.length * 1e3,
        "width_mm": st.platform.width * 1e3, "l_w": st.platform.length / st.platform.width,
        "balancing_weight_kg": pm.mass, "balancing_y_mm": pm.y * 1e3, "fo_pct": st.fo * 100,
        "yaw_error_um": w["worst"] * 1e6, "guides": "HSR35L, simply_supported", "worst_phase": w["worst_phase"],
        "cm_range_pct": f"{w['cm'].min() * 100:.3g}..{w['cm'].max() * 100:.3g}",
        "rel_error": relative_error(w["worst"] * 1e6, PAPER["table11"]["yaw_error_um"]),
        "status": Cell(None, reachable=False, reason=MISSING_INPUTS).status.value,
        "note": MISSING_INPUTS,
    }


def _optimum_row(st: LMStage, space: DesignSpace, form: str) -> dict:
    r = optimise(st, space, form)
    row = r.table11_row()
    keys = ("length_mm", "width_mm", "l_w", "balancing_weight_kg", "fo_pct", "yaw_error_um")
    return {
        "case": "optimum", "formulation": form, **{k: row[k] for k in keys},
        "balancing_y_mm": r.balancing_y * 1e3, "guides": ", ".join(r.guides), "worst_phase": r.worst_phase,
        "cm_range_pct": f"{r.cm_range[0] * 100:.3g}..{r.cm_range[1] * 100:.3g}",
        "rel_error": relative_error(row["yaw_error_um"], PAPER["table11"]["yaw_error_um"]),
        "status": Cell(predicted=True).status.value,
        "note": f"budget {space.budget:g} kg in y {space.region_y[0]:g}..{space.region_y[1]:g} m, PA {space.pa * 1e6:g} um",
    }


def table11(stage: str | LMStage = "cho2022-xstage") -> Table:
    """[Cho2022] Table 11 design analysis in both formulations (the paper's design and the optimum)."""
    st = stage_of(stage)
    space = xstage_space(st)
    rows = [{"case": "paper (Eq. 10)", "formulation": "paper", **PAPER["table11"], "balancing_y_mm": None,
             "guides": "HSR35L, simply supported", "worst_phase": None, "cm_range_pct": "60..71", "status": "-",
             "note": "Table 11"}]
    cells = []
    for form in ("cho2022", "newton-euler"):
        rows.append(_design_row(st, space, form))
        cells.append(Cell(None, reachable=False, reason=MISSING_INPUTS))
        rows.append(_optimum_row(st, space, form))
        cells.append(Cell(predicted=True))
    return Table.from_cells(
        "table11",
        "Table 11: improved x stage, worst-case yaw error over acceleration, deceleration and the 300 mm y stroke [um]",
        ["case", "formulation", "balancing_weight_kg", "balancing_y_mm", "guides", "cm_range_pct", "yaw_error_um",
         "worst_phase", "status"],
        rows, cells,
        f"the x-stage mass and CM behind +-0.67 um are not in the paper; y-stage mass {space.moving_mass:.3g} kg from the "
        "60-71 % CM range; the cho2022 formulation barely depends on CM, so its optimum needs no balancing weight",
    )
