"""Step-halving refinement of many designs at once: each equal to its single :func:`stagelab.lmstage.simulate`."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from stagelab.lmstage.options import ACCURATE_METHODS, REFINE_CHECKS, REFINE_TOL, check_choice
from stagelab.lmstage.pack import Packed, initial_state
from stagelab.lmstage.results import ConvergedBatch
from stagelab.lmstage.simulate import BAND, checked, simulate_batch
from stagelab.lmstage.steps import default_steps, resolve_method

__all__ = ["converge_batch"]

#: Largest recorded trajectories held at once by :func:`converge_batch` [bytes] (sub-batches below it).
_REFINE_BYTES = 64e6


def converge_batch(
    inputs: Packed, t_end: float, *, dt: float | None = None, method: str = "rk4", t_conv: float | None = None,
    band: float = BAND, t_window: float | None = None,
    tol: float = REFINE_TOL,
    checks: int = REFINE_CHECKS,
    sample_times: Sequence[float] = (),
    keep_states: bool = False,
    z0: np.ndarray | None = None,
) -> ConvergedBatch:
    """Simulate every design with the step-halving refinement of :func:`simulate` (``stagelab yaw``).

    For each design: run at its own default step (:func:`~stagelab.lmstage.steps.default_steps`: that of its
    row alone, or ``dt``), rerun at half the step; if the yaw trajectory changes
    by ``tol`` or more relative to its peak (``max |dtheta| / max |theta|``
    over the whole run), continue from the halved step, at most ``checks``
    checks. Designs with the same step are integrated in one compiled batch
    (a design's numbers do not depend on its batch), so every design's result
    equals a single :func:`simulate` of it bit for bit.

    Parameters
    ----------
    inputs : Packed
        Kernel inputs (:func:`stagelab.lmstage.pack.pack`), one time grid (same profile) for all.
    t_end : float
        Simulated time [s].
    dt : float, optional
        First step [s] (default: each design's :func:`default_step`).
    method : {"rk4", "exact", "auto"}
        Integrator (:func:`simulate_batch`).
    t_conv, band, t_window
        As :func:`simulate_batch`.
    tol : float
        Relative tolerance of the check.
    checks : int
        Largest number of checks.
    sample_times : sequence of float
        Times [s] at which to return the states (``samples``).
    keep_states : bool
        Also return each design's recorded trajectory.
    z0 : ndarray, optional
        Initial states, default :func:`initial_state`.

    Returns
    -------
    ConvergedBatch
    """
    inputs = checked(inputs)
    check_choice(method, ACCURATE_METHODS, "method")
    n = inputs.n
    z0 = initial_state(inputs) if z0 is None else np.ascontiguousarray(np.atleast_2d(z0), dtype=float)
    sample_times = [float(t) for t in sample_times]
    nan = lambda: np.full(n, np.nan)  # noqa: E731
    yaw, settling, peak, dts, dth, change, settling_half = (nan() for _ in range(7))
    converged = np.zeros(n, dtype=bool)
    final = np.full((n, 6), np.nan)
    samples = np.full((n, len(sample_times), 6), np.nan)
    t_rows: list = [None] * n
    states: list = [None] * n
    groups: dict[float, list[int]] = {}
    firsts = np.full(n, float(dt)) if dt is not None else default_steps(inputs, method)
    for i, first in enumerate(firsts.tolist()):
        groups.setdefault(first, []).append(i)

    def run(rows, step, every):
        return simulate_batch(inputs.take(rows), t_end, dt=step, method=method, t_conv=t_conv, band=band, t_window=t_window,
                              record_every=every, z0=z0[rows])

    for first, idx in groups.items():
        todo, step = np.asarray(idx), first
        for check in range(max(1, int(checks))):
            if todo.size == 0:
                break
            at_once = max(1, int(_REFINE_BYTES // (8.0 * 6 * 1.5 * (t_end / step + 1))))
            failed = []
            for a in range(0, todo.size, at_once):
                sel = todo[a : a + at_once]
                res = run(sel, step, 1)
                half = run(sel, res.dt / 2, 2)
                scale = np.maximum(np.max(np.abs(res.states[:, :, 4]), axis=1), 1e-15)
                ch = np.max(np.abs(half.states[:, :, 4] - res.states[:, :, 4]), axis=1) / scale
                ok = ch < tol
                last = check == max(1, int(checks)) - 1
                keep = ok | last
                for j, row in enumerate(sel):
                    if not keep[j]:
                        continue
                    yaw[row], settling[row], peak[row] = res.yaw[j], res.settling_time[j], res.peak[j]
                    dts[row], dth[row], change[row] = res.dt, half.dt, ch[j]
                    settling_half[row], converged[row], final[row] = half.settling_time[j], ok[j], res.final[j]
                    for k, ts in enumerate(sample_times):
                        samples[row, k] = res.states[j, min(int(round(ts / res.dt)), res.states.shape[1] - 1)]
                    if keep_states:
                        t_rows[row], states[row] = res.t, res.states[j].copy()
                failed.append(sel[~keep])
            todo, step = np.concatenate(failed), step / 2
    return ConvergedBatch(
        yaw=yaw, settling_time=settling, peak=peak, dt=dts, dt_half=dth, change=change, settling_half=settling_half,
        converged=converged, final=final, samples=samples, t=tuple(t_rows) if keep_states else None,
        states=tuple(states) if keep_states else None, method=resolve_method(inputs, method),
    )
