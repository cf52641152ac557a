"""Simulation of a batch of designs in one compiled, parallel call.

:func:`simulate_batch` takes the kernel inputs of many designs
(:func:`stagelab.lmstage.pack.pack`, one row per design) and returns a
:class:`~stagelab.lmstage.results.BatchResult` with the metrics of every
design and, optionally, the time series. It is the entry point for sweeps and
design studies; :func:`stagelab.lmstage.simulate` (one stage, step-halving
check) and :func:`stagelab.lmstage.converge_batch` are built on it.

Numerics
--------
``"accurate"`` (:class:`~stagelab.lmstage.options.Numerics` default)
    Fixed-step RK4 (compiled) with ``omega dt <= 0.1`` on the fastest mode of
    the moving stage and the profile breakpoints on the grid, checked by
    halving the step (:attr:`YawResult.convergence`). The regularised
    stiction at rest (rate ``mu N / (m v_s)``, newton-euler), which the motion
    leaves within microseconds, does not set the step: where it is the
    fastest mode, the steps near standstill are taken as RK4 sub-steps that
    resolve it (``omega dt <= 0.1``), per design
    (:func:`stagelab.lmstage.steps.default_step`). :func:`simulate_batch`
    (method ``"auto"``): the ``"exact"`` method for the open-loop drive (exact
    discretisation of the guide dynamics, 125 us steps; ``docs/lmstage.md``),
    RK4 for the servo.
``"cho2022"``
    The integrator that reproduces the settling times of [Cho2022] Tables 5
    and 8: implicit Euler with ``dt = 40 us`` and the damping given in N s/mm
    read as N s/m (the paper's numbers are set by the numerical damping of
    the integrator, not by the damper; ``docs/errata.md``).
"""

from __future__ import annotations

import math
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import numpy as np

from stagelab.errors import SimulationError, StageConfigError
from stagelab.linear.discretize import zoh
from stagelab.linear.state_space import second_order_state_space
from stagelab.lmstage.metrics import window_settling
from stagelab.lmstage.pack import BLK, MAX_BLOCKS, FLAGS, P, Packed, initial_state
from stagelab.lmstage.results import BatchResult
from stagelab.lmstage.steps import exact_substeps, omega_max, resolve_method, row_omegas, step_for, stiction_substeps

__all__ = ["BAND", "simulate_batch", "exact_matrices", "KernelRun", "run_kernel"]

#: Default settling band [rad] ([Cho2022] Fig. 12: 0.1 urad).
BAND = 0.1e-6

#: Fewest rows per thread of a batch (below it the batch runs in the calling thread).
_ROWS_PER_THREAD = 8


def kernel_threads() -> int:
    """Threads a batch is shared between: ``NUMBA_NUM_THREADS`` if set, else one in a Dask worker's task, else the CPUs.

    On a Dask worker the cluster's worker threads are a sweep's parallelism
    (each runs a chunk), as they are for BLAS, which Dask starts with one
    thread: a chunk taking every CPU in each of them would oversubscribe the machine.
    """
    if os.environ.get("NUMBA_NUM_THREADS"):
        return max(1, int(os.environ["NUMBA_NUM_THREADS"]))
    return 1 if _in_dask_task() else max(1, os.cpu_count() or 1)


def _in_dask_task() -> bool:
    """True inside a task on a Dask worker (``distributed`` already imported there; never imported here)."""
    distributed = sys.modules.get("distributed")
    if distributed is None:
        return False
    try:
        distributed.get_worker()
    except ValueError:
        return False
    return True


def checked(inputs: Packed) -> Packed:
    """``inputs`` as contiguous arrays of the kernels' layout, else a :class:`StageConfigError`."""
    if not isinstance(inputs, Packed):
        raise StageConfigError(f"expected kernel inputs from stagelab.lmstage.pack.pack, got {type(inputs).__name__}",
                               "inputs")
    params = np.ascontiguousarray(np.atleast_2d(inputs.params), dtype=float)
    if params.shape[1] != P.SIZE:
        raise StageConfigError(f"parameter rows must have {P.SIZE} entries, got {params.shape[1]}", "inputs")
    flags = np.ascontiguousarray(np.atleast_1d(inputs.flags))
    if flags.dtype != FLAGS or flags.shape != (params.shape[0],):
        raise StageConfigError(f"expected {params.shape[0]} flag records of dtype FLAGS, got {flags.dtype} {flags.shape}",
                               "inputs")
    if not np.all(np.isfinite(params)):
        raise StageConfigError("parameter rows contain non-finite values", "inputs")
    return Packed(params, flags)


class KernelRun(NamedTuple):
    """Raw output of :func:`run_kernel`: metrics (n, 3), final states (n, 6), recorded states (n, nrec, 6)."""

    metrics: np.ndarray
    finals: np.ndarray
    traces: np.ndarray


def run_kernel(
    inputs: Packed,
    z0: np.ndarray,
    dt: float,
    nsteps: int,
    method: str,
    *,
    i_conv: int,
    i_window: int,
    band: float,
    record_every: int = 0,
    omega: float = 0.0,
    substeps: tuple[np.ndarray, np.ndarray] | None = None,
) -> KernelRun:
    """Integrate a batch on one time grid with a resolved ``method`` (``"rk4"``, ``"exact"``, ``"implicit-euler"``).

    ``exact``: the exact discretisation of the linear part over ``dt`` and
    ``dt / 2`` (:func:`exact_matrices`) and the sub-steps near a velocity
    reversal from ``omega`` (:func:`stagelab.lmstage.steps.exact_substeps`).
    ``rk4``: ``substeps = (n_sub, v_switch)`` per row
    (:func:`stagelab.lmstage.steps.stiction_substeps`; None: the plain step).
    """
    n = inputs.n
    nrec = nsteps // record_every + 1 if record_every > 0 else 1
    traces = np.zeros((n, nrec, 6))
    finals = np.zeros((n, 6))
    metrics = np.zeros((n, 3))
    window = np.zeros((n, max(0, min(i_window, nsteps)) + 1))  # the yaw over the settling window
    if method == "exact" and not np.all(inputs.is_cho2022()):
        phi, gam = exact_matrices(inputs, dt)
        phih, gamh = exact_matrices(inputs, dt / 2)
        n_sub, v_switch = exact_substeps(inputs, dt, omega)
        scheme = (phi, gam, phih, gamh, np.full(n, int(n_sub), dtype=np.int64), np.full(n, float(v_switch)))
    elif method == "exact":
        zeros = np.zeros((n, 6, 6)), np.zeros((n, 6, 4))
        scheme = (*zeros, *zeros, np.ones(n, dtype=np.int64), np.zeros(n))
    elif method == "rk4":
        n_subs, v_switches = substeps if substeps is not None else (np.ones(n, dtype=np.int64), np.zeros(n))
        scheme = (np.ascontiguousarray(n_subs, dtype=np.int64), np.ascontiguousarray(v_switches, dtype=float))
    else:
        scheme = ()
    grid = (float(dt), int(nsteps), int(record_every), int(i_conv), window.shape[1] - 1)
    for code, rows in inputs.formulation_rows():  # one compiled signature per formulation
        if isinstance(rows, slice):
            _integrate(code, inputs, z0, grid, (traces, finals, metrics, window), scheme)
            continue
        out = (traces[rows], finals[rows], metrics[rows], window[rows])
        _integrate(code, inputs.take(rows), z0[rows], grid, out, tuple(a[rows] for a in scheme))
        traces[rows], finals[rows], metrics[rows], window[rows] = out
    metrics[:, 1] = window_settling(window, float(dt), float(band), unsettled_nan=i_window <= nsteps)
    return KernelRun(metrics, finals, traces)


def _integrate(code: int, inputs: Packed, z0: np.ndarray, grid: tuple, out: tuple, scheme: tuple) -> None:
    """:func:`stagelab.lmstage.kernels.integrate_rows` on a batch of one formulation, its rows shared between threads."""
    from stagelab.lmstage import kernels  # numba: loaded by the first run, so importing stagelab.lmstage stays light
    from stagelab.lmstage.model import FORMS  # numba, as the line above

    def rows(lo: int, hi: int) -> None:
        work = np.empty((kernels.WORK_ROWS, 6))  # one per thread
        kernels.integrate_rows(FORMS[code], inputs.params, inputs.flags, z0, *grid, *out, scheme, work, lo, hi)

    n = inputs.n
    n_threads = min(kernel_threads(), max(1, n // _ROWS_PER_THREAD))
    if n_threads == 1:
        rows(0, n)
    else:
        edges = np.linspace(0, n, n_threads + 1).astype(int)
        with ThreadPoolExecutor(n_threads) as pool:
            list(pool.map(rows, edges[:-1], edges[1:]))


def simulate_batch(
    inputs: Packed,
    t_end: float,
    *,
    dt: float | None = None,
    method: str = "auto",
    t_conv: float | None = None,
    band: float = BAND,
    t_window: float | None = None,
    record_every: int = 0,
    z0: np.ndarray | None = None,
) -> BatchResult:
    """Simulate a batch of designs in one compiled, parallel call.

    Parameters
    ----------
    inputs : Packed
        Kernel inputs (:func:`stagelab.lmstage.pack.pack`).
    t_end : float
        Simulated time [s].
    dt : float, optional
        Time step [s]; default :func:`stagelab.lmstage.steps.default_step`.
    method : {"auto", "exact", "rk4", "implicit-euler"}
        Integrator. ``"exact"``: exact discretisation of the linear guide
        dynamics with the friction held over each step (newton-euler with the
        open-loop drive only); ``"rk4"``: compiled RK4 with
        :func:`~stagelab.lmstage.steps.stable_dt`; ``"implicit-euler"``: the
        paper's integrator. ``"auto"`` is ``"exact"`` where it applies, else ``"rk4"``.
    t_conv : float, optional
        Time at which the converged yaw is read [s]; default: end of the
        acceleration phase of the first row.
    band : float
        Settling band [rad].
    t_window : float, optional
        End of the settling window [s]; default ``t_conv``.
    record_every : int
        Record the state every this many steps (0: no time series, metrics only).
    z0 : ndarray, optional
        Initial states, default :func:`stagelab.lmstage.pack.initial_state`.

    Returns
    -------
    BatchResult
    """
    inputs = checked(inputs)
    method = resolve_method(inputs, method)
    t_acc = float(inputs.column("tacc")[0])
    substeps = None
    if method == "rk4":
        full, moving = row_omegas(inputs)
        omega = float(np.max(full))
        if dt is None:
            dt = step_for(inputs, method, omega, float(np.max(moving)))
    else:
        omega = omega_max(inputs) if method != "implicit-euler" else 0.0
        if dt is None:
            dt = step_for(inputs, method, omega)
    if not (dt > 0 and math.isfinite(dt)) or t_end / dt > 5e7:
        raise SimulationError(
            f"time step {dt:g} s for {t_end:g} s of motion: the stage's fastest mode ({omega:g} rad/s) needs too many "
            "steps; check the blocks' stiffness and damping (rails[].stiffness, rails[].damping, --damping) and the platform's "
            "mass and inertia for a wrong exponent or unit"
        )
    if method == "rk4":
        substeps = stiction_substeps(inputs, float(dt), full, moving)
    nsteps = int(round(t_end / dt))
    t_conv = t_acc if t_conv is None else t_conv
    t_window = t_conv if t_window is None else t_window
    z0 = initial_state(inputs) if z0 is None else np.ascontiguousarray(np.atleast_2d(z0), dtype=float)
    run = run_kernel(inputs, z0, float(dt), nsteps, method, i_conv=int(round(t_conv / dt)),
                     i_window=min(int(round(t_window / dt)), nsteps), band=band, record_every=record_every, omega=omega,
                     substeps=substeps)
    if not np.all(np.isfinite(run.finals)):
        bad = np.nonzero(~np.all(np.isfinite(run.finals), axis=1))[0]
        raise SimulationError(f"the simulation diverged for design(s) {bad[:10].tolist()} (dt = {dt:g} s): the state "
                              "is not finite; check the blocks' stiffness and damping and the friction coefficient mu")
    nrec = run.traces.shape[1]
    return BatchResult(
        yaw=run.metrics[:, 0].copy(),
        settling_time=run.metrics[:, 1].copy(),
        peak=run.metrics[:, 2].copy(),
        final=run.finals,
        t=np.arange(nrec) * dt * record_every if record_every > 0 else None,
        states=run.traces if record_every > 0 else None,
        dt=float(dt),
        method=method,
    )


_INTERLEAVED = np.array([0, 3, 1, 4, 2, 5])


def exact_matrices(inputs: Packed, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of the linear part of the newton-euler model over ``dt``.

    ``z' = A z + B u``, ``u = (F, f_sum, f_mom, 1)`` (drive force, friction
    force, friction moment about O, constant rail-offset forcing); with
    ``K``/``C`` the lateral stiffness/damping matrices on ``q = (X, Y, theta)``::

        K = [[0, 0, 0], [0, sum k, -sum k x], [0, -sum k x, sum k x^2]]   (C likewise with c)
        A = [[0, I], [-M^-1 K, -M^-1 C]]
        B = [[0], [M^-1 [G, Q_e]]],  G = [[1, 1, 0], [0, 0, 0], [d, 0, 1]],  Q_e = (0, sum k e, -sum k x e)
        expm([[A, B], [0, 0]] dt) = [[Phi, Gamma], [0, I]]

    Returns
    -------
    (Phi, Gamma) : ndarrays, shapes (n, 6, 6) and (n, 6, 4)
    """
    params = inputs.params
    n = params.shape[0]
    blk = params[:, P.BLK0 :].reshape(n, MAX_BLOCKS, BLK.SIZE)
    used = inputs.block_used()
    k = np.where(used, blk[:, :, BLK.K], 0.0)
    c = np.where(used, blk[:, :, BLK.C], 0.0)
    x = blk[:, :, BLK.X]
    e = blk[:, :, BLK.E]

    def lateral(v):
        out = np.zeros((n, 3, 3))
        out[:, 1, 1] = v.sum(1)
        out[:, 1, 2] = out[:, 2, 1] = -(v * x).sum(1)
        out[:, 2, 2] = (v * x * x).sum(1)
        return out

    minv = params[:, P.MINV : P.MINV + 9].reshape(n, 3, 3)
    G = np.zeros((n, 3, 4))
    G[:, 0, 0] = G[:, 0, 1] = 1.0
    G[:, 1, 3] = (k * e).sum(1)
    G[:, 2, 0] = params[:, P.D]
    G[:, 2, 2] = 1.0
    G[:, 2, 3] = -(k * x * e).sum(1)
    A, B = second_order_state_space(None, lateral(c), lateral(k), G, M_inv=minv)
    z = _INTERLEAVED  # x = (X, Y, theta, X', Y', theta') -> z = (X, X', Y, Y', theta, theta')
    return zoh(A[:, z[:, None], z[None, :]], B[:, z, :], dt)
