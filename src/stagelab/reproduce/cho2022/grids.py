"""Batched simulations behind the [Cho2022] tables: converged yaw and settling time of many stages.

Yaw values are read at the end of the acceleration phase (t = 0.1 s); the
settling times are taken with the acceleration held for
:data:`~stagelab.reproduce.cho2022.paper.HELD_ACCELERATION` seconds, because
several of the paper's values exceed the 0.1 s acceleration phase (docs/errata.md).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from stagelab.lmstage import LMStage, Numerics, YawModel, load, pack, simulate_batch
from stagelab.reproduce.cho2022.paper import HELD_ACCELERATION, PA_VALUES, STUDY

__all__ = ["stage_of", "yaw_grid", "settling_grid", "cm_cs_grid", "pa_grid"]


def stage_of(stage: str | LMStage) -> LMStage:
    """``stage`` itself, or the bundled stage of that name."""
    return stage if isinstance(stage, LMStage) else load(stage)


def _model(formulation: str, arm: float | None) -> YawModel:
    """The yaw model with the paper's PA reading on moment arm ``arm`` [m] (None: the physical lever arm)."""
    return YawModel(formulation) if arm is None else YawModel(formulation, "paper", pa_lever_arm=arm)


def yaw_grid(
    stages: Iterable[LMStage],
    formulation: str,
    numerics: str = "accurate",
    t_end: float | None = None,
    arm: float | None = None,
) -> np.ndarray:
    """Converged yaw (t = end of acceleration) of many stages in one batch [rad].

    Parameters
    ----------
    stages : iterable of LMStage
        Stages sharing one motion profile.
    formulation : str
        ``"cho2022"`` ([Cho2022] Eq. (10) as printed) or ``"newton-euler"``.
    numerics : str
        ``"accurate"`` or ``"cho2022"`` (the paper's integrator).
    t_end : float, optional
        End of the simulation [s]; the end of the acceleration by default.
    arm : float, optional
        Lever arm of the rail-offset force ``k4 PA`` [m]; block 4's own arm by default.
    """
    stages = list(stages)
    params = pack(stages, _model(formulation, arm), numerics)
    prof = stages[0].profile
    method = Numerics.coerce(numerics).integrator("auto")
    res = simulate_batch(params, prof.t_acc if t_end is None else t_end, method=method, t_conv=prof.t_acc)
    return res.yaw


def settling_grid(
    stages: Iterable[LMStage],
    formulation: str = "cho2022",
    numerics: str = "cho2022",
    held: float = HELD_ACCELERATION,
    arm: float | None = None,
) -> np.ndarray:
    """Settling time of the yaw vibration with the acceleration held for ``held`` seconds [s].

    Parameters as :func:`yaw_grid`; ``held`` is the settling window [s].
    """
    stages = list(stages)
    prof = stages[0].profile.step(held)
    params = pack(stages, _model(formulation, arm), numerics, prof)
    method = Numerics.coerce(numerics).integrator("auto")
    res = simulate_batch(params, held, method=method, t_conv=held, t_window=held)
    return res.settling_time


def cm_cs_grid(base: LMStage) -> list[tuple[float, float, LMStage]]:
    """``(cm, cs, stage)`` over the CM x CS grid of Tables 7-8 (rows CM, columns CS)."""
    return [(cm, cs, base.with_study(cm=cm, cs=cs)) for cm in STUDY for cs in STUDY]


def pa_grid(base: LMStage) -> list[tuple[float, float, LMStage]]:
    """``(cs, pa, stage)`` over the CS = CM x PA grid of Tables 9-10 (FO 80 %)."""
    return [(cs, pa, base.with_study(fo=0.8, cm=cs, cs=cs, pa=pa)) for cs in STUDY for pa in PA_VALUES]
