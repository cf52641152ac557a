"""The quantities of one yaw run as a labelled table ([Cho2022] Sections 3.1.2-3.1.3).

One list of rows serves every place that shows a yaw run (the ``stagelab yaw``
table, its HTML report and the web app), so they print the same quantities
with the same labels and units.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

import numpy as np

from stagelab.lmstage.metrics import abbe_error, error_blocks, yaw_error
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.lmstage.params import LMStage
from stagelab.lmstage.results import YawResult

__all__ = ["YawRow", "yaw_rows"]


class YawRow(NamedTuple):
    """One quantity of a yaw run: label, value, unit and a machine key (``None`` for descriptive rows)."""

    quantity: str
    value: Any
    unit: str
    key: str | None


def yaw_rows(
    stage: LMStage,
    result: YawResult,
    model: YawModel,
    numerics: Numerics,
    points: Sequence[str] = (),
    unused_tables: Sequence[str] = (),
) -> list[YawRow]:
    """The rows of a yaw run: study point, models, drive, yaw [urad], settling [ms], errors [um].

    Parameters
    ----------
    stage : LMStage
        The stage as simulated (study parameters applied).
    result : YawResult
        Its simulated response.
    model : YawModel
        Formulation and parallelism reading that produced ``result``.
    numerics : Numerics
        Integration scheme that produced ``result``; the paper's scheme adds
        the damping as simulated ([Cho2022] Table 2's N s/mm read as N s/m).
    points : sequence of str
        Named points whose Abbe error (x, vs the drive line) is added [um].
    unused_tables : sequence of str
        Stage-file tables the yaw model does not read, listed in one row.

    Returns
    -------
    list of YawRow
        Yaw [urad], settling time [ms], yaw error and Abbe errors [um] with
        keys ``yaw_urad``, ``settling_ms``, ``yaw_error_um``, ``abbe_cm_um``,
        ``peak_yaw_urad`` and ``abbe_<point>_um``.
    """
    b2, b4 = error_blocks(stage)
    arm = model.lever_arm(stage)
    drive = stage.drive.mode if stage.drive.mode == "open-loop" else \
        f"servo, bandwidth {stage.drive.bandwidth / (2 * math.pi):.3g} Hz"
    rows = [
        YawRow("FO / CM / CS", f"{100 * stage.fo:.3g} / {100 * stage.cm:.3g} / {100 * stage.cs:.3g}", "%",
               "fo_cm_cs"),
        YawRow("formulation / numerics", f"{model.formulation} / {numerics.scheme}", "", None),
        YawRow("parallelism model", "physical (k PA on its block's lever arm)" if arm is None
               else f"paper (k PA on the moment arm w = {arm:.4g} m, Table 9's reading)", "", None),
        YawRow("drive", drive, "", None),
        YawRow(result.motion.yaw_label, result.yaw * 1e6, "urad", "yaw_urad"),
        YawRow("settling time (band 0.1 urad)", result.settling_time * 1e3, "ms", "settling_ms"),
        YawRow(f"yaw error (x of block {b2} - block {b4})", float(yaw_error(stage, result.yaw)) * 1e6, "um",
               "yaw_error_um"),
        YawRow("Abbe error at the CM (vs drive line)", float(abbe_error(stage, result.yaw, "cm")) * 1e6, "um",
               "abbe_cm_um"),
        YawRow("peak |yaw|", float(np.abs(result.theta).max()) * 1e6, "urad", "peak_yaw_urad"),
    ]
    if numerics.scheme == "cho2022":
        rows.append(YawRow("damping as simulated (N s/mm read as N s/m)",
                           ", ".join(f"{b.damping * numerics.damping_scale:.3g}" for b in stage.blocks), "N s/m",
                           None))
    for name in points:
        rows.append(YawRow(f"Abbe error at {name} (vs drive line)", float(abbe_error(stage, result.yaw, name)) * 1e6,
                           "um", f"abbe_{name}_um"))
    if unused_tables:
        rows.append(YawRow("stage-file tables not used by the yaw model", ", ".join(sorted(unused_tables)), "", None))
    return rows
