"""Yaw response of stages: one stage with the step-halving check, or many in one batch.

:func:`simulate`
    One stage -> :class:`~stagelab.lmstage.results.YawResult` (time series
    and metrics); accurate numerics with a step-halving convergence check by
    default (``stagelab yaw``).
:func:`simulate_stages`, :func:`yaw_metrics`
    Many stages (same profile) in one compiled batch.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from stagelab.errors import SimulationError, StageConfigError
from stagelab.lmstage.converge import converge_batch
from stagelab.lmstage.metrics import yaw_error
from stagelab.lmstage.motion import motion
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.lmstage.pack import pack
from stagelab.lmstage.params import LMStage
from stagelab.lmstage.results import BatchResult, YawResult
from stagelab.lmstage.simulate import BAND, simulate_batch
from stagelab.physics.profiles import Trapezoidal

__all__ = ["simulate", "simulate_stages", "yaw_metrics"]


def _converged(p, t_end: float, numerics: Numerics, method: str, t_conv: float, band: float, t_window: float):
    """The step-halving check of :func:`simulate`: (t, states, yaw, settling, dt, convergence dict)."""
    cb = converge_batch(p, t_end, dt=numerics.dt, method=method, t_conv=t_conv, band=band, t_window=t_window,
                        tol=numerics.tol, checks=numerics.checks, keep_states=True)
    change = float(cb.change[0])
    s0, s1 = float(cb.settling_time[0]), float(cb.settling_half[0])
    conv = {
        "method": cb.method,
        "dt": float(cb.dt[0]),
        "dt_half": float(cb.dt_half[0]),
        "yaw_change": change,
        "settling_change_s": (s1 - s0) if math.isfinite(s0) and math.isfinite(s1) else None,
        "converged": bool(cb.converged[0]),
    }
    if not cb.converged[0]:
        raise SimulationError(
            f"the yaw changes by {change:.2e} (relative) when the step is halved from {float(cb.dt[0]):g} s; "
            "pass a smaller dt"
        )
    return cb.t[0], cb.states[0], float(cb.yaw[0]), float(cb.settling_time[0]), float(cb.dt[0]), conv


def simulate(
    stage: LMStage,
    model: YawModel | str | None = None,
    numerics: Numerics | str | None = None,
    *,
    profile: Trapezoidal | None = None,
    t_end: float | None = None,
    band: float = BAND,
    t_window: float | None = None,
) -> YawResult:
    """Simulate the yaw response of one stage.

    The platform follows the stage's motion profile; the yaw is read at the end
    of the acceleration phase and the settling time from the band around it.

    Parameters
    ----------
    stage : LMStage
        Stage (apply study parameters first with :meth:`LMStage.with_study`).
    model : YawModel or str, optional
        Equations of motion and parallelism reading (a formulation name is
        ``YawModel(formulation)``; default ``YawModel()``, newton-euler).
    numerics : Numerics or str, optional
        Integrator (default ``Numerics()``: accurate, RK4 on the step ladder of
        :mod:`stagelab.lmstage.steps`, the same as a sweep cell of
        :mod:`stagelab.lmstage.studies`). With ``check_convergence`` (accurate
        only) the run is repeated at half the step; if the yaw trajectory
        changes by more than ``tol`` relative to the peak yaw, it continues
        with the halved step (up to ``checks`` times, then SimulationError).
        The result is that of the coarsest step that passed.
    profile : Trapezoidal, optional
        Motion profile (default: the stage's).
    t_end : float, optional
        Simulated time [s] (default: the whole profile).
    band : float
        Settling band [rad], default 0.1 urad.
    t_window : float, optional
        End of the settling window [s], default the end of the acceleration phase.

    Returns
    -------
    YawResult
    """
    model = YawModel.coerce(model)
    numerics = Numerics.coerce(numerics)
    prof = profile or stage.profile
    t_end = prof.duration if t_end is None else float(t_end)
    p = pack(stage, model, numerics, prof)
    method = numerics.integrator()
    t_conv = prof.t_acc
    t_window = t_conv if t_window is None else t_window
    conv: dict = {}
    if numerics.refines:
        t, st, yaw, settling, step, conv = _converged(p, t_end, numerics, method, t_conv, band, t_window)
    else:
        res = simulate_batch(p, t_end, dt=numerics.dt, method=method, t_conv=t_conv, band=band, t_window=t_window,
                             record_every=1)
        t, st, yaw, settling, step = res.t, res.states[0], float(res.yaw[0]), float(res.settling_time[0]), res.dt
    return YawResult(stage=stage, model=model, numerics=numerics, t=t,
                     x=st[:, 0].copy(), y=st[:, 2].copy(), theta=st[:, 4].copy(),
                     yaw=yaw, settling_time=settling, band=band, t_conv=t_conv, dt=step, convergence=conv,
                     motion=motion(p, [float(np.interp(t_conv, t, st[:, 0]))], t_conv).row(0))


def simulate_stages(stages: Sequence[LMStage], model: YawModel | str | None = None,
                    numerics: Numerics | str | None = None, *, profile: Trapezoidal | None = None,
                    t_end: float | None = None, band: float = BAND, t_window: float | None = None,
                    record_every: int = 0) -> BatchResult:
    """Simulate many stages (same profile) in one batch (integrator ``numerics.integrator("auto")``).

    See :func:`stagelab.lmstage.simulate.simulate_batch`; ``model`` and
    ``numerics`` as :func:`simulate`.
    """
    if not stages:
        raise StageConfigError("no stages to simulate", "stages")
    numerics = Numerics.coerce(numerics)
    prof = profile or stages[0].profile
    params = pack(list(stages), model, numerics, prof)
    t_end = prof.duration if t_end is None else float(t_end)
    return simulate_batch(params, t_end, dt=numerics.dt, method=numerics.integrator("auto"), t_conv=prof.t_acc,
                          band=band, t_window=t_window, record_every=record_every)


def yaw_metrics(stages: Sequence[LMStage], model: YawModel | str | None = None, numerics: Numerics | str | None = None,
                *, profile: Trapezoidal | None = None, t_end: float | None = None, band: float = BAND,
                t_window: float | None = None) -> dict[str, np.ndarray]:
    """The numbers of ``stagelab yaw`` for many stages in one batch.

    Returns
    -------
    dict of str to ndarray
        ``yaw_urad`` (yaw at the end of the acceleration), ``settling_ms``
        (NaN: not settled in the window), ``yaw_error_um`` ([Cho2022] Fig. 14,
        x of block 2 minus block 4), ``peak_yaw_urad``; plus ``dt_s`` and
        ``method`` (how they were computed). A single :func:`simulate` of the
        same stage agrees to within the step-size difference (relative 1e-4).
    """
    res = simulate_stages(stages, model, numerics, profile=profile, t_end=t_end, band=band, t_window=t_window)
    err = np.array([yaw_error(s, y) for s, y in zip(stages, res.yaw)])
    return {
        "yaw_urad": res.yaw * 1e6,
        "settling_ms": res.settling_time * 1e3,
        "yaw_error_um": err * 1e6,
        "peak_yaw_urad": res.peak * 1e6,
        "dt_s": np.full(len(stages), res.dt),
        "method": res.method,
    }
