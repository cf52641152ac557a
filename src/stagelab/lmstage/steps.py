"""Time steps of the yaw integrators: fastest modes, the fixed step ladder, stiction sub-steps.

``rk4``
    :func:`stable_dt` with ``omega dt <= 0.1`` on the fastest mode of the
    moving stage (at most :data:`RK4_DT_MAX`); where the regularised stiction
    at rest is faster still, the steps near standstill are split into RK4
    sub-steps (:func:`stiction_substeps`).
``exact``
    ``omega_max dt <= 0.5`` (at most :data:`EXACT_DT_MAX`), RK4 sub-steps near
    a velocity reversal (:func:`exact_substeps`).
``implicit-euler``
    :data:`~stagelab.lmstage.options.CHO2022_DT`.

The ladder of steps is fixed, so a design simulated alone and inside a batch
of similar designs gets the same step (and the same result, bit for bit).
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Sequence

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.lmstage.options import CHO2022_DT, METHODS, check_choice
from stagelab.lmstage.pack import Packed, initial_state

__all__ = [
    "RK4_DT_MAX",
    "EXACT_DT_MAX",
    "STICTION_OMEGA_DT",
    "omega_max",
    "row_omegas",
    "stiction_substeps",
    "exact_substeps",
    "stable_dt",
    "resolve_method",
    "default_step",
    "default_steps",
]

#: Largest default steps [s]: RK4, and the exact discretisation (friction held over a step).
RK4_DT_MAX = 2.5e-5
EXACT_DT_MAX = 1.25e-4
#: The step rule of each integrator: (largest ``omega dt``, largest step [s]).
_STEP_RULE = {"rk4": (0.1, RK4_DT_MAX), "exact": (0.5, EXACT_DT_MAX)}
#: ``omega dt`` of the RK4 sub-steps that resolve the stiction at rest (as the RK4 step, :func:`stable_dt`).
STICTION_OMEGA_DT = 0.1
#: Regularisation velocity standing in for "no stiction" in :func:`row_omegas` [m/s].
_NO_STICTION_VS = 1e30


#: The states of :func:`_jacobians`: rest at the start, cruise at mid-travel, cruise and rest at the end.
_ALL_CASES = (0, 1, 2, 3)
#: The two at rest.
_REST_CASES = (0, 3)


def _jacobians(inputs: Packed, cases: Sequence[int] = _ALL_CASES) -> np.ndarray:
    """Finite-difference Jacobians of the right-hand side of every row, shape (n, len(cases), 6, 6) [1/s, ...].

    At up to four states per row (``cases``, indices into): rest at the start; cruise velocity at
    mid-travel; cruise velocity and rest at the end of the travel (yaw
    1e-6 rad in each, the ``cho2022`` pole at ``y_p(0)``). Forward
    differences with the step ``1e-7 max(|z_c|, 1e-6)`` in state ``c``; the
    right-hand side of all the states at once
    (:func:`stagelab.lmstage.kernels.rhs_rows`).
    """
    from stagelab.lmstage import kernels  # numba: loaded by the first step choice, so importing stagelab.lmstage stays light
    from stagelab.lmstage.model import FORMS  # numba, as the line above

    vmax = inputs.column("acc") * inputs.column("tacc")
    xend = 0.5 * vmax * inputs.column("tacc") + vmax * inputs.column("tcruise") + 0.5 * vmax * inputs.column("tdec")
    base = np.repeat(initial_state(inputs)[:, None, :], 4, axis=1)  # (n, case, state)
    nz = base.shape[2]
    base[:, 1, 0] = 0.5 * xend
    base[:, 2, 0] = base[:, 3, 0] = xend
    base[:, 1, 1] = base[:, 2, 1] = vmax
    base[:, :, 4] = 1e-6
    base = base[:, list(cases)]
    nc = base.shape[1]
    h = 1e-7 * np.where(np.abs(base) > 1e-6, np.abs(base), 1e-6)
    states = np.repeat(base[:, :, None, :], 1 + nz, axis=2)  # (n, case, 0: the state, 1 + c: state c moved by h_c, nz)
    cols = np.arange(nz)
    states[:, :, 1 + cols, cols] += h
    derivs = np.empty_like(states)
    for code, rows in inputs.formulation_rows():
        part = inputs if isinstance(rows, slice) else inputs.take(rows)
        flat = np.empty((part.n, nc * (1 + nz), nz))
        kernels.rhs_rows(FORMS[code], part.params, part.flags, states[rows].reshape(part.n, -1, nz), flat)
        derivs[rows] = flat.reshape(part.n, nc, 1 + nz, nz)
    return np.ascontiguousarray(((derivs[:, :, 1:, :] - derivs[:, :, :1, :]) / h[:, :, :, None]).swapaxes(2, 3))


def omega_max(inputs: Packed) -> float:
    """Largest |eigenvalue| of the linearised model over a batch [rad/s].

    Finite-difference Jacobians of the compiled right-hand side at rest, at
    mid-travel and at the end of the travel (the ``cho2022`` lever arms grow
    with the travel), at cruise velocity (friction sliding) and at rest
    (regularised stiction), then the eigenvalues of all of them at once.
    """
    return float(np.max(_row_omega_max(inputs)))


def _row_omega_max(inputs: Packed) -> np.ndarray:
    """:func:`omega_max` of each row alone [rad/s], shape (n,)."""
    lam = np.abs(np.linalg.eigvals(_jacobians(inputs))).reshape(inputs.n, -1)
    return np.maximum(lam.max(axis=1), 1.0)


def row_omegas(inputs: Packed) -> tuple[np.ndarray, np.ndarray]:
    """Per row: (largest |eigenvalue| of all the Jacobians of :func:`omega_max`, the same without the stiction) [rad/s].

    The second leaves out the regularised stiction at rest, the rate
    ``mu N / (m v_s)`` of the friction below ``v_s``: the Jacobians at rest are
    taken with the regularisation velocity made huge (the friction's slope at
    rest is its only term that depends on ``v_s``), those at cruise velocity as
    they are. ``max(first over the rows, 1)`` is :func:`omega_max`.
    """
    lam = np.abs(np.linalg.eigvals(_jacobians(inputs))).max(axis=-1)  # (n, 4)
    smooth = inputs.copy()
    smooth.column("vs")[:] = _NO_STICTION_VS
    lam_rest = np.abs(np.linalg.eigvals(_jacobians(smooth, _REST_CASES))).max(axis=-1)  # (n, 2): at rest only
    full = np.maximum(lam.max(axis=1), 1.0)
    moving = np.maximum(np.maximum(lam[:, 1], lam[:, 2]), np.maximum(lam_rest[:, 0], lam_rest[:, 1]))
    return full, np.maximum(np.minimum(moving, full), 1.0)


def _acceleration_bound(inputs: Packed) -> np.ndarray:
    """Largest profile acceleration of each row [m/s^2] (acceleration or deceleration)."""
    tdec = inputs.column("tdec")
    return inputs.column("acc") * np.maximum(1.0, inputs.column("tacc") / np.maximum(tdec, 1e-12))


def stiction_substeps(inputs: Packed, dt: float, full: np.ndarray, moving: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RK4 sub-steps per step near standstill and the velocity below which they are taken, per row.

    A row whose stiction at rest is faster than its other modes (``full >
    moving``) gets ``n_sub = ceil(full dt / max(0.1, moving dt))`` sub-steps, so
    that the sub-steps resolve the stiction as well as the step resolves the
    moving stage (``omega dt <= 0.1``), and ``v_switch = 2 a dt + 10 v_s`` with
    ``a`` a bound of the x-acceleration (profile, friction with up to twice the
    weight plus the parallelism loads ``sum k |e|``); other rows ``n_sub = 1``
    (the plain RK4 step, bit for bit).
    """
    n = inputs.n
    n_sub = np.ones(n, dtype=np.int64)
    v_switch = np.zeros(n)
    stiff = full > moving * (1.0 + 1e-9)
    if not np.any(stiff):
        return n_sub, v_switch
    used = inputs.block_used()
    lateral = np.where(used, inputs.block_column("k") * np.abs(inputs.block_column("e")), 0.0).sum(1) / inputs.column("m")
    a_fric = 3.0 * inputs.column("mu") * (inputs.column("g") + lateral)
    ratio = full * dt / np.maximum(STICTION_OMEGA_DT, moving * dt)
    n_sub = np.where(stiff, np.maximum(1, np.ceil(ratio - 1e-9)), 1).astype(np.int64)
    v_switch = np.where(n_sub > 1, 2.0 * (_acceleration_bound(inputs) + a_fric) * dt + 10.0 * inputs.column("vs"), 0.0)
    return n_sub, v_switch


def exact_substeps(inputs: Packed, dt: float, omega: float) -> tuple[int, float]:
    """``exact``: RK4 sub-steps per step near a velocity reversal and the |x'| below which they are taken [m/s].

    ``n_sub = ceil(omega dt / 0.1)``; ``v_switch = 2 (a + 3 mu g) dt + 10 v_s``
    with the batch's largest profile acceleration, friction and
    regularisation velocity.
    """
    n_sub = max(1, math.ceil(dt * omega / 0.1))
    a_max = float(np.max(_acceleration_bound(inputs)))
    mu_g = float(np.max(inputs.column("mu") * inputs.column("g")))
    v_switch = 2.0 * (a_max + mu_g * 3.0) * dt + 10.0 * float(np.max(inputs.column("vs")))
    return n_sub, v_switch


def _grid_unit(durations: Sequence[float]) -> float:
    """Largest time unit of which every duration is (nearly) an integer multiple [s]."""
    unit = Fraction(0)
    for d in durations:
        if d > 0:
            f = Fraction(d).limit_denominator(10**7)
            unit = f if unit == 0 else Fraction(math.gcd(unit.numerator * f.denominator, f.numerator * unit.denominator),
                                                 unit.denominator * f.denominator)
    return float(unit) if unit > 0 else 0.0


def stable_dt(
    inputs: Packed,
    t_acc: float,
    omega_dt: float = 0.1,
    omega: float | None = None,
    dt_max: float = RK4_DT_MAX,
) -> float:
    """Default time step of a batch [s].

    Start from ``dt_max`` shrunk so that every profile breakpoint of the first
    row lies on the grid, then halve until ``omega_max dt <= omega_dt`` on the
    fastest mode of the batch (default: the Jacobian bound including the
    stiction at rest; :func:`stagelab.lmstage.simulate.simulate_batch` passes
    the bound of the moving stage for RK4 and sub-steps the stiction, see
    :func:`default_step`). The ladder of steps is fixed, so a design
    simulated alone and inside a batch of similar designs gets the same step
    (and the same result, bit for bit).
    """
    w = omega_max(inputs) if omega is None else omega
    first = [float(inputs.column(c)[0]) for c in ("tcruise", "tdec", "tdwell")]
    return float(_halved(np.array([_ladder_top([t_acc] + first, dt_max)]), np.array([w]), omega_dt)[0])


def _ladder_top(durations: Sequence[float], dt_max: float) -> float:
    """``dt_max`` shrunk so that every profile duration (acceleration first) is a multiple of it [s]."""
    unit = _grid_unit(durations)
    if not unit > 0 or unit / dt_max > 1e7:
        unit = durations[0]
    return unit / math.ceil(unit / dt_max - 1e-9)


def _halved(dt: np.ndarray, w: np.ndarray, omega_dt: float) -> np.ndarray:
    """Each step ``dt`` halved until ``w dt <= omega_dt`` (per row) [s]."""
    dt = dt.copy()
    over = w * dt > omega_dt
    while np.any(over):
        dt[over] /= 2.0
        over = w * dt > omega_dt
    return dt


def _row_ladder(inputs: Packed, w: np.ndarray, omega_dt: float, dt_max: float) -> np.ndarray:
    """:func:`stable_dt` of each row alone on its fastest mode ``w`` [s], shape (n,)."""
    prof = np.stack([inputs.column(c) for c in ("tacc", "tcruise", "tdec", "tdwell")], axis=1)
    unique, inverse = np.unique(prof, axis=0, return_inverse=True)
    top = np.array([_ladder_top(row.tolist(), dt_max) for row in unique])[inverse.reshape(-1)]
    return _halved(top, w, omega_dt)


def resolve_method(inputs: Packed, method: str) -> str:
    """The integrator for ``method`` on these rows (``"auto"``: ``"exact"`` with the open-loop drive, else ``"rk4"``)."""
    check_choice(method, METHODS, "method")
    if method == "auto":
        method = "exact" if inputs.open_loop() else "rk4"
    if method == "exact" and not inputs.open_loop():
        raise StageConfigError("method 'exact' needs the open-loop drive in every row", "method")
    return method


def step_for(inputs: Packed, method: str, omega: float, omega_moving: float | None = None) -> float:
    """The default step of a resolved ``method`` given the batch's fastest modes [s] (:func:`default_step`)."""
    t_acc = float(inputs.column("tacc")[0])
    if method not in _STEP_RULE:
        return CHO2022_DT
    omega_dt, dt_max = _STEP_RULE[method]
    if method == "rk4" and omega_moving is not None:
        omega = omega_moving  # the step resolves the moving stage; the stiction at rest by sub-steps (stiction_substeps)
    return stable_dt(inputs, t_acc, omega_dt=omega_dt, omega=omega, dt_max=dt_max)


def default_steps(inputs: Packed, method: str = "auto") -> np.ndarray:
    """The step :func:`default_step` gives each row as a batch of its own [s], shape (n,), for all rows at once.

    ``method`` as :func:`default_step`; ``"auto"`` is resolved per row (open
    loop: ``exact``, servo: ``rk4``), as it is for a row alone.
    """
    check_choice(method, METHODS, "method")
    if method == "auto":
        per_row = np.where(inputs.flags["servo"], "rk4", "exact")
    else:
        per_row = np.full(inputs.n, resolve_method(inputs, method))
    steps = np.full(inputs.n, CHO2022_DT)
    for name, (omega_dt, dt_max) in _STEP_RULE.items():
        rows = per_row == name
        if np.any(rows):
            part = inputs.take(rows)
            omega = row_omegas(part)[1] if name == "rk4" else _row_omega_max(part)
            steps[rows] = _row_ladder(part, omega, omega_dt, dt_max)
    return steps


def default_step(inputs: Packed, method: str = "auto") -> float:
    """The time step [s] :func:`~stagelab.lmstage.simulate.simulate_batch` takes for these rows when ``dt`` is not given.

    Parameters
    ----------
    inputs : Packed
        Kernel inputs (:func:`stagelab.lmstage.pack.pack`); the step is that
        of the whole batch (its fastest row and the profile of its first row).
    method : {"auto", "exact", "rk4", "implicit-euler"}
        As ``simulate_batch`` (``"auto"`` resolved the same way).

    Returns
    -------
    float
        ``rk4``: :func:`stable_dt` (``omega dt <= 0.1``, at most
        :data:`RK4_DT_MAX`) on the fastest mode of the moving stage, i.e.
        without the regularised stiction at rest, which the integrator
        sub-steps near standstill where it is faster; ``exact``: ``omega_max dt <= 0.5``, at most
        :data:`EXACT_DT_MAX`; ``implicit-euler``: :data:`CHO2022_DT`. Rows with
        equal default steps (and the same profile) give bit for bit the same
        results alone and in one batch with ``rk4``, which is how a sweep can
        group designs to reproduce single :func:`~stagelab.lmstage.simulate` runs.
    """
    method = resolve_method(inputs, method)
    if method == "rk4":
        full, moving = row_omegas(inputs)
        return step_for(inputs, method, float(np.max(full)), float(np.max(moving)))
    omega = omega_max(inputs) if method != "implicit-euler" else 0.0
    return step_for(inputs, method, omega)
