"""An independent reference for the compiled integrators: scipy LSODA on the same right-hand side.

The drive force of the reference profile jumps at its breakpoints (end of
acceleration, cruise, deceleration), so the reference integrates piecewise
over the profile's segments, each with the segment's constant reference
acceleration, and restarts from the state at each breakpoint. The tests and
the benchmarks compare :func:`stagelab.lmstage.simulate_batch` with it.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from stagelab.lmstage.model import reference, rhs
from stagelab.lmstage.pack import Packed, initial_state

__all__ = ["rhs_function", "solve_ivp_reference"]

_EDGE = 1e-12  # a sample within this of a breakpoint belongs to the next segment [s]


def rhs_function(packed: Packed, design: int = 0) -> Callable[[float, np.ndarray, float], np.ndarray]:
    """``f(t, z, a_ref)`` of the design ``design`` of ``packed`` (the model's own right-hand side, a new array per call).

    Parameters
    ----------
    packed : Packed
        Kernel inputs (:func:`stagelab.lmstage.pack`).
    design : int
        Row of ``packed``.
    """
    out = np.empty(6)
    p, flags = packed.params[design], packed.flags[design]

    def f(t: float, z: np.ndarray, a_ref: float) -> np.ndarray:
        rhs(p, flags, t, z, a_ref, out)
        return out.copy()

    return f


def _segment_edges(packed: Packed, t_end: float, design: int) -> list[float]:
    """``0``, the profile's breakpoints before ``t_end``, and ``t_end`` [s]."""
    edges = [0.0]
    for tb in np.cumsum([packed.column(c)[design] for c in ("tacc", "tcruise", "tdec")]):
        if edges[-1] < tb < t_end - _EDGE:
            edges.append(float(tb))
    edges.append(float(t_end))
    return edges


def solve_ivp_reference(packed: Packed, t_end: float, t_eval: np.ndarray, *, rtol: float = 1e-10,
                        atol: float | np.ndarray = 1e-14, design: int = 0) -> np.ndarray:
    """The states of one design at ``t_eval`` by LSODA, piecewise over the profile segments.

    Parameters
    ----------
    packed : Packed
        Kernel inputs (:func:`stagelab.lmstage.pack`).
    t_end : float
        End of the simulation [s].
    t_eval : ndarray
        Sample times in ``[0, t_end]``, ascending [s].
    rtol, atol : float or ndarray
        LSODA's tolerances (``atol`` per state, in the states' units).
    design : int
        Row of ``packed``.

    Returns
    -------
    ndarray, shape (6, len(t_eval))
        The states (the kernels' order) at ``t_eval``.
    """
    f = rhs_function(packed, design)
    edges = _segment_edges(packed, t_end, design)
    t_eval = np.asarray(t_eval, dtype=float)
    z = initial_state(packed)[design].copy()
    ys = []
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        a_ref = reference(packed.params[design], 0.5 * (a + b))[0]
        last = i == len(edges) - 2
        sel = t_eval[(t_eval >= a - _EDGE) & ((t_eval < b - _EDGE) | last)]
        sel = np.clip(sel, a, b)
        tev = np.concatenate([sel, [b]]) if len(sel) == 0 or sel[-1] < b - _EDGE else sel
        sol = solve_ivp(f, (a, b), z, method="LSODA", rtol=rtol, atol=atol, args=(a_ref,), t_eval=tev)
        ys.append(sol.y[:, : len(sel)])
        z = sol.y[:, -1]
    return np.concatenate(ys, axis=1)
