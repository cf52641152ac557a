"""Simulation of the yaw model: one stage, or a batch of designs.

Entry points
------------
:func:`simulate`
    One stage -> :class:`YawResult` (time series and metrics), accurate
    numerics with a step-halving convergence check by default.
:func:`simulate_batch`
    A batch of parameter vectors (``(n, P.SIZE)`` array, one design per row)
    -> :class:`BatchResult` with the metrics of every design and, optionally,
    the time series (:func:`simulate_stages` and :func:`yaw_metrics` take a
    list of stages). This is the entry point for sweeps and design studies:
    build the rows with :func:`parameter_vector` (or modify a row's entries
    directly, see :class:`stagelab.lmstage.model.P`) and run them all in one
    compiled, parallel call.

Numerics
--------
``"accurate"`` (default)
    :func:`simulate`: fixed-step RK4 (compiled) with ``omega dt <= 0.1``
    on the fastest mode of the moving stage and the profile breakpoints on
    the grid, checked by halving the step (:attr:`YawResult.convergence`).
    The regularised stiction at rest (rate ``mu N / (m v_s)``, newton-euler),
    which the motion leaves within microseconds, does not set the step: where
    it is the fastest mode, the steps near standstill are taken as RK4
    sub-steps that resolve it (``omega dt <= 0.1``), per design
    (:func:`default_step`).
    :func:`simulate_batch` (method ``"auto"``): the ``"exact"`` method for the
    open-loop drive (exact discretisation of the guide dynamics, 125 us
    steps; ``docs/lmstage.md``), RK4 for the servo.
``"cho2022"``
    The integrator that reproduces the settling times of [Cho2022] Tables 5
    and 8: implicit Euler with ``dt = 40 us`` and the damping given in N s/mm
    read as N s/m (the paper's numbers are set by the numerical damping of
    the integrator, not by the damper; ``docs/errata.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from stagelab.errors import SimulationError, StageConfigError
from stagelab.linear.discretize import zoh
from stagelab.linear.state_space import second_order_state_space
from stagelab.physics.profiles import Trapezoidal
from stagelab.lmstage import _kernels
from stagelab.lmstage.model import CHO2022, MAX_BLOCKS, NEWTON_EULER, BLK, P
from stagelab.lmstage.params import LMStage

__all__ = [
    "FORMULATIONS",
    "NUMERICS",
    "CHO2022_DT",
    "CHO2022_DAMPING_SCALE",
    "YawResult",
    "BatchResult",
    "parameter_vector",
    "initial_state",
    "stable_dt",
    "default_step",
    "PA_MODELS",
    "pa_model_lever_arm",
    "simulate",
    "simulate_batch",
    "ConvergedBatch",
    "converge_batch",
    "REFINE_TOL",
    "REFINE_CHECKS",
    "simulate_stages",
    "yaw_metrics",
    "exact_matrices",
]

FORMULATIONS = ("newton-euler", "cho2022")
NUMERICS = ("accurate", "cho2022")
#: Time step of the paper's integrator [s] (implicit Euler, GEKKO default collocation).
CHO2022_DT = 40e-6
#: The paper's damping "10 N s/mm" acts as 10 N s/m in its numbers: factor 1e-3.
CHO2022_DAMPING_SCALE = 1e-3
#: Default settling band [rad] ([Cho2022] Fig. 12: 0.1 urad).
BAND = 0.1e-6


def _check_choice(value: str, choices: Sequence[str], key: str) -> str:
    if value not in choices:
        raise StageConfigError(f"expected one of {', '.join(map(repr, choices))}, got {value!r}", key)
    return value


def parameter_vector(
    stage: LMStage,
    formulation: str = "newton-euler",
    numerics: str = "accurate",
    profile: Trapezoidal | None = None,
    *,
    pa_lever_arm: float | None = None,
    lateral_friction: bool = True,
    friction_velocity: float = 1e-4,
    travel_in_lever_arms: bool = True,
    lateral_mu_mg: bool = True,
) -> np.ndarray:
    """Flat parameter vector of ``stage`` for the compiled model.

    Parameters
    ----------
    stage : LMStage
        The stage.
    formulation : {"newton-euler", "cho2022"}
        Equations of motion (module :mod:`stagelab.lmstage.model`).
    numerics : {"accurate", "cho2022"}
        With ``"cho2022"`` the damping is scaled by :data:`CHO2022_DAMPING_SCALE`.
    profile : Trapezoidal, optional
        Motion profile (default: the stage's).
    pa_lever_arm : float, optional
        ``cho2022`` only: lever arm [m] of the rail-offset force ``k_n e_n``
        ([Cho2022] Fig. 15). None (default): its block's lever arm of Eq. (10),
        as the text describes; the platform width ``w`` is the reading that
        reproduces the numbers of Table 9 (docs/errata.md). The newton-euler
        formulation always uses the physical lever arm.
    lateral_friction : bool
        ``newton-euler``: the lateral reaction adds to the friction normal load.
    friction_velocity : float
        Regularisation velocity of the Coulomb friction [m/s].
    travel_in_lever_arms, lateral_mu_mg : bool
        ``cho2022`` only, for the checks of docs/errata.md (item 4): False drops
        the travel x_p from the lever arms of [Cho2022] Eqs. (3)-(4), resp. the
        printed lateral ``-mu m g`` of Eq. (10)'s y-equation. The defaults are
        the literal reading that reproduces Tables 3-4.

    Returns
    -------
    ndarray, shape (P.SIZE,)
    """
    _check_choice(formulation, FORMULATIONS, "formulation")
    _check_choice(numerics, NUMERICS, "numerics")
    prof = profile or stage.profile
    p = np.zeros(P.SIZE)
    m = stage.mass
    xc, yc = stage.platform.centre_of_mass
    ic = stage.platform.inertia
    p[P.M] = m
    p[P.IC] = ic
    p[P.XC] = xc
    p[P.YC] = yc
    p[P.D] = stage.drive.offset
    p[P.MU] = stage.mu
    p[P.G] = stage.gravity
    p[P.FORM] = NEWTON_EULER if formulation == "newton-euler" else CHO2022
    p[P.DRIVE] = 0.0 if stage.drive.mode == "open-loop" else 1.0
    p[P.WB] = stage.drive.bandwidth
    p[P.ZETA] = stage.drive.damping_ratio
    p[P.ACC] = prof.acceleration
    p[P.TACC] = prof.t_acc
    p[P.TCRUISE] = prof.t_cruise
    p[P.TDEC] = prof.t_dec
    p[P.TDWELL] = prof.t_dwell
    p[P.YP0] = stage.centre_of_stiffness[1]
    p[P.VS] = friction_velocity
    p[P.LATFRIC] = 1.0 if lateral_friction else 0.0
    p[P.CHOVAR] = (0.0 if travel_in_lever_arms else 1.0) + (0.0 if lateral_mu_mg else 2.0)
    p[P.PAARM] = 0.0 if pa_lever_arm is None else 1.0
    p[P.PAW] = 0.0 if pa_lever_arm is None else float(pa_lever_arm)
    p[P.NB] = len(stage.blocks)
    mass_matrix = np.array(
        [[m, 0.0, m * yc], [0.0, m, -m * xc], [m * yc, -m * xc, ic + m * (xc * xc + yc * yc)]]
    )
    p[P.MINV : P.MINV + 9] = np.linalg.inv(mass_matrix).ravel()
    scale = CHO2022_DAMPING_SCALE if numerics == "cho2022" else 1.0
    loads = stage.vertical_loads()
    for n, b in enumerate(stage.blocks):
        o = P.BLK0 + BLK.SIZE * n
        p[o + BLK.X] = b.x
        p[o + BLK.Y] = b.y
        p[o + BLK.K] = b.stiffness
        p[o + BLK.C] = b.damping * scale
        p[o + BLK.E] = b.rail_offset
        p[o + BLK.W] = loads[n]
    return p


#: Readings of the parallelism error PA ([Cho2022] Fig. 15, Table 9): the physical lever arm, or the paper's.
PA_MODELS = ("physical", "paper")


def pa_model_lever_arm(stage: LMStage, formulation: str, pa_model: str = "physical") -> float | None:
    """The ``pa_lever_arm`` of :func:`parameter_vector` for a named reading of the parallelism error [m].

    Parameters
    ----------
    stage : LMStage
        The stage (its rails give the lever arm of the paper's reading).
    formulation : {"newton-euler", "cho2022"}
    pa_model : {"physical", "paper"}
        ``"physical"`` (default, both formulations): the rail-offset force
        ``k_n e_n`` acts at its block, on the block's lever arm (newton-euler:
        the block's x; cho2022: Eq. (10)'s arm). ``"paper"``: the reading that
        reproduces [Cho2022] Table 9, the extra force on the moment arm ``w``
        (the rail spacing; docs/errata.md); only with ``formulation="cho2022"``,
        whose Eq. (10) it modifies.

    Returns
    -------
    float or None
        None for the physical lever arm, else the rail spacing [m] (the
        platform width if the stage has one rail).
    """
    _check_choice(formulation, FORMULATIONS, "formulation")
    _check_choice(pa_model, PA_MODELS, "pa_model")
    if pa_model == "physical":
        return None
    if formulation != "cho2022":
        raise StageConfigError(
            "pa_model 'paper' (k4 PA on the moment arm w, Table 9) is a reading of [Cho2022] Eq. (10); "
            "use formulation 'cho2022', or pa_model 'physical'",
            "pa_model",
        )
    ys = [float(np.mean([b.y for b in blocks])) for blocks in stage.rails().values()]
    return float(max(ys) - min(ys)) if len(ys) > 1 else stage.platform.width


def initial_state(params: np.ndarray) -> np.ndarray:
    """Initial states of a batch: at rest; the ``cho2022`` pole starts at the centre of stiffness."""
    params = np.atleast_2d(params)
    z0 = np.zeros((params.shape[0], 6))
    cho = params[:, P.FORM] == CHO2022
    z0[cho, 2] = params[cho, P.YP0]
    return z0


def _omega_max(params: np.ndarray) -> float:
    """Largest |eigenvalue| of the linearised model over a batch [rad/s].

    Finite-difference Jacobians of the compiled right-hand side at rest, at
    mid-travel and at the end of the travel (the ``cho2022`` lever arms grow
    with the travel), at cruise velocity (friction sliding) and at rest
    (regularised stiction), then the eigenvalues of all of them at once.
    """
    params = np.atleast_2d(params)
    jac = _kernels.jacobians_serial(np.ascontiguousarray(params))
    lam = np.abs(np.linalg.eigvals(jac))
    return float(max(np.max(lam), 1.0))


#: Regularisation velocity standing in for "no stiction" in :func:`_row_omegas` [m/s].
_NO_STICTION_VS = 1e30


def _row_omegas(params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row: (largest |eigenvalue| of all the Jacobians of :func:`_omega_max`, the same without the stiction) [rad/s].

    The second leaves out the regularised stiction at rest, the rate
    ``mu N / (m v_s)`` of the friction below ``v_s``: the Jacobians at rest are
    taken with the regularisation velocity made huge (the friction's slope at
    rest is its only term that depends on ``v_s``), those at cruise velocity as
    they are. ``max(first over the rows, 1)`` is :func:`_omega_max`.
    """
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=float)
    lam = np.abs(np.linalg.eigvals(_kernels.jacobians_serial(params))).max(axis=-1)  # (n, 4)
    smooth = params.copy()
    smooth[:, P.VS] = _NO_STICTION_VS
    lam_rest = np.abs(np.linalg.eigvals(_kernels.jacobians_serial(smooth))).max(axis=-1)
    full = np.maximum(lam.max(axis=1), 1.0)
    moving = np.maximum(np.maximum(lam[:, 1], lam[:, 2]), np.maximum(lam_rest[:, 0], lam_rest[:, 3]))
    return full, np.maximum(np.minimum(moving, full), 1.0)


#: ``omega dt`` of the RK4 sub-steps that resolve the stiction at rest (as the RK4 step, :func:`stable_dt`).
STICTION_OMEGA_DT = 0.1


def _stiction_substeps(params: np.ndarray, dt: float, full: np.ndarray, moving: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RK4 sub-steps per step near standstill and the velocity below which they are taken, per row.

    A row whose stiction at rest is faster than its other modes (``full >
    moving``) gets ``n_sub = ceil(full dt / max(0.1, moving dt))`` sub-steps, so
    that the sub-steps resolve the stiction as well as the step resolves the
    moving stage (``omega dt <= 0.1``), and ``v_switch = 2 a dt + 10 v_s`` with
    ``a`` a bound of the x-acceleration (profile, friction with up to twice the
    weight plus the parallelism loads ``sum k |e|``); other rows ``n_sub = 1``
    (the plain RK4 step, bit for bit).
    """
    params = np.atleast_2d(params)
    n = params.shape[0]
    n_sub = np.ones(n, dtype=np.int64)
    v_switch = np.zeros(n)
    stiff = full > moving * (1.0 + 1e-9)
    if not np.any(stiff):
        return n_sub, v_switch
    blk = params[:, P.BLK0 :].reshape(n, MAX_BLOCKS, BLK.SIZE)
    used = np.arange(MAX_BLOCKS)[None, :] < params[:, P.NB : P.NB + 1]
    lateral = np.where(used, blk[:, :, BLK.K] * np.abs(blk[:, :, BLK.E]), 0.0).sum(1) / params[:, P.M]
    a_ref = params[:, P.ACC] * np.maximum(1.0, params[:, P.TACC] / np.maximum(params[:, P.TDEC], 1e-12))
    a_fric = 3.0 * params[:, P.MU] * (params[:, P.G] + lateral)
    ratio = full * dt / np.maximum(STICTION_OMEGA_DT, moving * dt)
    n_sub = np.where(stiff, np.maximum(1, np.ceil(ratio - 1e-9)), 1).astype(np.int64)
    v_switch = np.where(n_sub > 1, 2.0 * (a_ref + a_fric) * dt + 10.0 * params[:, P.VS], 0.0)
    return n_sub, v_switch


def _grid_unit(durations: Sequence[float]) -> float:
    """Largest time unit of which every duration is (nearly) an integer multiple [s]."""
    from fractions import Fraction

    unit = Fraction(0)
    for d in durations:
        if d > 0:
            f = Fraction(d).limit_denominator(10**7)
            unit = f if unit == 0 else Fraction(math.gcd(unit.numerator * f.denominator, f.numerator * unit.denominator),
                                                 unit.denominator * f.denominator)
    return float(unit) if unit > 0 else 0.0


#: Largest default steps [s]: RK4, and the exact discretisation (friction held over a step).
RK4_DT_MAX = 2.5e-5
EXACT_DT_MAX = 1.25e-4


def stable_dt(
    params: np.ndarray,
    t_acc: float,
    omega_dt: float = 0.1,
    omega: float | None = None,
    dt_max: float = RK4_DT_MAX,
) -> float:
    """Default time step of a batch [s].

    Start from ``dt_max`` shrunk so that every profile breakpoint of the first
    row lies on the grid, then halve until ``omega_max dt <= omega_dt`` on the
    fastest mode of the batch (default: the Jacobian bound including the
    stiction at rest; :func:`simulate_batch` passes the bound of the moving
    stage for RK4 and sub-steps the stiction, see :func:`default_step`). The ladder of steps is fixed, so a design
    simulated alone and inside a batch of similar designs gets the same step
    (and the same result, bit for bit).
    """
    w = _omega_max(params) if omega is None else omega
    p0 = np.atleast_2d(params)[0]
    unit = _grid_unit([t_acc, p0[P.TCRUISE], p0[P.TDEC], p0[P.TDWELL]])
    if not unit > 0 or unit / dt_max > 1e7:
        unit = t_acc
    dt = unit / math.ceil(unit / dt_max - 1e-9)
    while w * dt > omega_dt:
        dt /= 2.0
    return dt


def _resolve_method(params: np.ndarray, method: str) -> str:
    """The integrator ``simulate_batch`` uses for ``method`` on these rows (``"auto"`` resolved)."""
    _check_choice(method, ("auto", "exact", "rk4", "implicit-euler"), "method")
    if method == "auto":
        method = "exact" if exact_applicable(params) else "rk4"
    if method == "exact" and not exact_applicable(params):
        raise StageConfigError("method 'exact' needs the open-loop drive in every row", "method")
    return method


def _default_step(params: np.ndarray, method: str, omega: float, omega_moving: float | None = None) -> float:
    t_acc = float(params[0, P.TACC])
    if method == "rk4":
        # the step resolves the moving stage; the stiction at rest is resolved by sub-steps (_stiction_substeps)
        return stable_dt(params, t_acc, omega=omega if omega_moving is None else omega_moving)
    if method == "exact":
        return stable_dt(params, t_acc, omega_dt=0.5, omega=omega, dt_max=EXACT_DT_MAX)
    return CHO2022_DT


def default_step(params: np.ndarray, method: str = "auto") -> float:
    """The time step [s] :func:`simulate_batch` takes for these rows when ``dt`` is not given.

    Parameters
    ----------
    params : ndarray, shape (n, P.SIZE) or (P.SIZE,)
        Parameter vectors (rows of :func:`parameter_vector`); the step is that
        of the whole batch (its fastest row and the profile of its first row).
    method : {"auto", "exact", "rk4", "implicit-euler"}
        As :func:`simulate_batch` (``"auto"`` resolved the same way).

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
        group designs to reproduce single :func:`simulate` runs.
    """
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=float)
    if params.shape[1] != P.SIZE:
        raise StageConfigError(f"parameter rows must have {P.SIZE} entries, got {params.shape[1]}")
    method = _resolve_method(params, method)
    if method == "rk4":
        full, moving = _row_omegas(params)
        return _default_step(params, method, float(np.max(full)), float(np.max(moving)))
    omega = _omega_max(params) if method != "implicit-euler" else 0.0
    return _default_step(params, method, omega)


_INTERLEAVED = np.array([0, 3, 1, 4, 2, 5])


def exact_matrices(params: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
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
    params = np.atleast_2d(params)
    n = params.shape[0]
    blk = params[:, P.BLK0 :].reshape(n, MAX_BLOCKS, BLK.SIZE)
    used = np.arange(MAX_BLOCKS)[None, :] < params[:, P.NB : P.NB + 1]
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


def exact_applicable(params: np.ndarray) -> bool:
    """Whether every row has the open-loop drive (the ``exact`` method's domain)."""
    params = np.atleast_2d(params)
    return bool(np.all(params[:, P.DRIVE] == 0.0))


@dataclass(frozen=True)
class BatchResult:
    """Result of :func:`simulate_batch`.

    Attributes
    ----------
    yaw : ndarray, shape (n,)
        Yaw at the end of the acceleration phase [rad] ("convergence value").
    settling_time : ndarray, shape (n,)
        Time from the acceleration step until the yaw vibration stays inside
        the band [s]; NaN if it does not within the window.
    peak : ndarray, shape (n,)
        Largest |yaw| within the settling window [rad].
    final : ndarray, shape (n, 6)
        Final states.
    t : ndarray or None
        Recorded times [s].
    states : ndarray or None, shape (n, nt, 6)
        Recorded states (x, x', y, y', theta, theta').
    dt : float
        Time step [s].
    method : str
        ``"rk4"`` or ``"implicit-euler"``.
    """

    yaw: np.ndarray
    settling_time: np.ndarray
    peak: np.ndarray
    final: np.ndarray
    t: np.ndarray | None
    states: np.ndarray | None
    dt: float
    method: str


def simulate_batch(
    params: np.ndarray,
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
    params : ndarray, shape (n, P.SIZE)
        Parameter vectors (rows of :func:`parameter_vector`).
    t_end : float
        Simulated time [s].
    dt : float, optional
        Time step [s]; default :func:`stable_dt` (rk4) or :data:`CHO2022_DT`.
    method : {"auto", "exact", "rk4", "implicit-euler"}
        Integrator. ``"exact"``: exact discretisation of the linear guide
        dynamics with the friction held over each step (newton-euler with the
        open-loop drive only); ``"rk4"``: compiled
        RK4 with :func:`stable_dt`; ``"implicit-euler"``: the paper's
        integrator. ``"auto"`` is ``"exact"`` where it applies, else ``"rk4"``.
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
        Initial states, default :func:`initial_state`.

    Returns
    -------
    BatchResult
    """
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=float)
    if params.shape[1] != P.SIZE:
        raise StageConfigError(f"parameter rows must have {P.SIZE} entries, got {params.shape[1]}")
    if not np.all(np.isfinite(params)):
        raise StageConfigError("parameter vectors contain non-finite values")
    method = _resolve_method(params, method)
    t_acc = float(params[0, P.TACC])
    if method == "rk4":
        full, moving = _row_omegas(params)
        omega = float(np.max(full))
        if dt is None:
            dt = _default_step(params, method, omega, float(np.max(moving)))
    else:
        omega = _omega_max(params) if method != "implicit-euler" else 0.0
        if dt is None:
            dt = _default_step(params, method, omega)
    if not (dt > 0 and math.isfinite(dt)) or t_end / dt > 5e7:
        raise SimulationError(
            f"time step {dt:g} s for {t_end:g} s of motion: the stage's fastest mode ({omega:g} rad/s) needs too many steps"
        )
    nsteps = int(round(t_end / dt))
    t_conv = t_acc if t_conv is None else t_conv
    t_window = t_conv if t_window is None else t_window
    i_conv = int(round(t_conv / dt))
    i_window = min(int(round(t_window / dt)), nsteps)
    n = params.shape[0]
    z0 = initial_state(params) if z0 is None else np.ascontiguousarray(np.atleast_2d(z0), dtype=float)
    nrec = nsteps // record_every + 1 if record_every > 0 else 1
    traces = np.zeros((n, nrec, 6)) if record_every > 0 else np.zeros((n, 1, 6))
    finals = np.zeros((n, 6))
    metrics = np.zeros((n, 3))
    code = {"rk4": _kernels.RK4, "implicit-euler": _kernels.IMPLICIT_EULER, "exact": _kernels.EXACT}[method]
    if method == "exact" and np.any(params[:, P.FORM] == NEWTON_EULER):
        phi, gam = exact_matrices(params, dt)
        phih, gamh = exact_matrices(params, dt / 2)
        n_sub = max(1, math.ceil(dt * omega / 0.1))
        a_max = float(np.max(params[:, P.ACC] * np.maximum(1.0, params[:, P.TACC] / np.maximum(params[:, P.TDEC], 1e-12))))
        v_switch = 2.0 * (a_max + float(np.max(params[:, P.MU] * params[:, P.G])) * 3.0) * dt + 10.0 * float(np.max(params[:, P.VS]))
    else:
        phi = np.zeros((n, 6, 6))
        gam = np.zeros((n, 6, 4))
        phih, gamh = phi, gam
        n_sub, v_switch = 1, 0.0
    if method == "rk4":
        n_subs, v_switches = _stiction_substeps(params, float(dt), full, moving)
    else:
        n_subs, v_switches = np.full(n, int(n_sub), dtype=np.int64), np.full(n, float(v_switch))
    _kernels.integrate_rows(
        params, z0, float(dt), nsteps, code, int(record_every), i_conv, i_window, float(band), traces, finals, metrics,
        phi, gam, phih, gamh, n_subs, v_switches
    )
    if not np.all(np.isfinite(finals)):
        bad = np.nonzero(~np.all(np.isfinite(finals), axis=1))[0]
        raise SimulationError(f"the simulation diverged for design(s) {bad[:10].tolist()} (dt = {dt:g} s)")
    t = np.arange(nrec) * dt * record_every if record_every > 0 else None
    return BatchResult(
        yaw=metrics[:, 0].copy(),
        settling_time=metrics[:, 1].copy(),
        peak=metrics[:, 2].copy(),
        final=finals,
        t=t,
        states=traces if record_every > 0 else None,
        dt=float(dt),
        method=method,
    )


#: Relative tolerance of the step-halving check of :func:`simulate` / :func:`converge_batch`.
REFINE_TOL = 1e-4
#: Largest number of step-halving checks (the step is halved at most this many times).
REFINE_CHECKS = 5
#: Largest recorded trajectories held at once by :func:`converge_batch` [bytes] (sub-batches below it).
_REFINE_BYTES = 64e6


@dataclass(frozen=True)
class ConvergedBatch:
    """Result of :func:`converge_batch`: each design at the coarsest step that passed the step-halving check.

    Attributes
    ----------
    yaw, settling_time, peak : ndarray, shape (n,)
        As :class:`BatchResult` [rad], [s], [rad], at step ``dt``.
    dt : ndarray, shape (n,)
        Step of each design's result [s].
    dt_half : ndarray, shape (n,)
        Step of its last check run (``dt / 2``) [s].
    change : ndarray, shape (n,)
        ``max |theta_half - theta| / max |theta|`` over the whole run at the last check.
    settling_half : ndarray, shape (n,)
        Settling time of the last check run [s].
    converged : ndarray of bool, shape (n,)
        ``change < tol``; where False, the values are those of the last (finest)
        pair of runs and :func:`simulate` would raise.
    final : ndarray, shape (n, 6)
        Final states.
    samples : ndarray, shape (n, len(sample_times), 6)
        States at ``sample_times`` (nearest step, clipped to the run).
    t, states : tuple of ndarray or None
        ``keep_states=True``: each design's time grid and recorded states (every step).
    method : str
        Integrator (as :attr:`BatchResult.method`).
    """

    yaw: np.ndarray
    settling_time: np.ndarray
    peak: np.ndarray
    dt: np.ndarray
    dt_half: np.ndarray
    change: np.ndarray
    settling_half: np.ndarray
    converged: np.ndarray
    final: np.ndarray
    samples: np.ndarray
    t: tuple | None
    states: tuple | None
    method: str


def converge_batch(
    params: np.ndarray,
    t_end: float,
    *,
    dt: float | None = None,
    method: str = "rk4",
    t_conv: float | None = None,
    band: float = BAND,
    t_window: float | None = None,
    tol: float = REFINE_TOL,
    checks: int = REFINE_CHECKS,
    sample_times: Sequence[float] = (),
    keep_states: bool = False,
    z0: np.ndarray | None = None,
) -> ConvergedBatch:
    """Simulate every design with the step-halving refinement of :func:`simulate` (``stagelab yaw``).

    For each design: run at its own default step (:func:`default_step` of its
    row alone, or ``dt``), rerun at half the step; if the yaw trajectory changes
    by ``tol`` or more relative to its peak (``max |dtheta| / max |theta|``
    over the whole run), continue from the halved step, at most ``checks``
    checks. Designs with the same step are integrated in one compiled batch
    (a design's numbers do not depend on its batch), so every design's result
    equals a single :func:`simulate` of it bit for bit.

    Parameters
    ----------
    params : ndarray, shape (n, P.SIZE)
        Parameter vectors, one time grid (same profile) for all.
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
    params = np.ascontiguousarray(np.atleast_2d(params), dtype=float)
    _check_choice(method, ("rk4", "exact", "auto"), "method")
    n = params.shape[0]
    z0 = initial_state(params) if z0 is None else np.ascontiguousarray(np.atleast_2d(z0), dtype=float)
    sample_times = [float(t) for t in sample_times]
    nan = lambda: np.full(n, np.nan)  # noqa: E731
    yaw, settling, peak, dts, dth, change, settling_half = (nan() for _ in range(7))
    converged = np.zeros(n, dtype=bool)
    final = np.full((n, 6), np.nan)
    samples = np.full((n, len(sample_times), 6), np.nan)
    t_rows: list = [None] * n
    states: list = [None] * n
    groups: dict[float, list[int]] = {}
    for i in range(n):
        first = float(dt) if dt is not None else default_step(params[i : i + 1], method)
        groups.setdefault(first, []).append(i)

    def run(rows, step, every):
        return simulate_batch(params[rows], t_end, dt=step, method=method, t_conv=t_conv, band=band, t_window=t_window,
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
        states=tuple(states) if keep_states else None, method=_resolve_method(params, method),
    )


@dataclass(frozen=True)
class YawResult:
    """Yaw response of one stage.

    Attributes
    ----------
    stage : LMStage
        The simulated stage (after study parameters).
    formulation, numerics : str
        How it was computed.
    t : ndarray
        Time [s].
    x, y, theta : ndarray
        Travel, lateral displacement [m] and yaw [rad] (for ``cho2022`` x, y are the pole).
    yaw : float
        Yaw at the end of the acceleration phase [rad].
    settling_time : float
        Time from the acceleration step until the yaw vibration stays within ``band`` [s] (NaN: not settled).
    band : float
        Settling band [rad].
    t_conv : float
        Time at which ``yaw`` is read [s].
    dt : float
        Time step [s].
    convergence : dict
        Step-halving check: ``{"dt_half": ..., "yaw_change": ..., "settling_change": ..., "converged": bool}``.
    """

    stage: LMStage
    formulation: str
    numerics: str
    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    yaw: float
    settling_time: float
    band: float
    t_conv: float
    dt: float
    convergence: dict = field(default_factory=dict)

    @property
    def yaw_urad(self) -> float:
        """Converged yaw [urad]."""
        return self.yaw * 1e6

    def to_dataset(self):
        """The time series as an xarray Dataset (SI units in attrs)."""
        import xarray as xr

        return xr.Dataset(
            {
                "x": ("time", self.x, {"units": "m"}),
                "y": ("time", self.y, {"units": "m"}),
                "theta": ("time", self.theta, {"units": "rad"}),
            },
            coords={"time": ("time", self.t, {"units": "s"})},
            attrs={
                "stage": self.stage.name,
                "formulation": self.formulation,
                "numerics": self.numerics,
                "yaw_rad": self.yaw,
                "settling_time_s": self.settling_time,
            },
        )


def simulate(
    stage: LMStage,
    *,
    formulation: str = "newton-euler",
    numerics: str = "accurate",
    profile: Trapezoidal | None = None,
    t_end: float | None = None,
    band: float = BAND,
    t_window: float | None = None,
    dt: float | None = None,
    check_convergence: bool = True,
    tol: float = 1e-4,
    pa_lever_arm: float | None = None,
    method: str | None = None,
) -> YawResult:
    """Simulate the yaw response of one stage.

    Parameters
    ----------
    stage : LMStage
        Stage (apply study parameters first with :meth:`LMStage.with_study`).
    formulation : {"newton-euler", "cho2022"}
        Equations of motion.
    numerics : {"accurate", "cho2022"}
        Integrator (module docstring).
    profile : Trapezoidal, optional
        Motion profile (default: the stage's).
    t_end : float, optional
        Simulated time [s] (default: the whole profile).
    band : float
        Settling band [rad], default 0.1 urad.
    t_window : float, optional
        End of the settling window [s], default the end of the acceleration phase.
    dt : float, optional
        Time step [s] (default: automatic / 40 us for ``numerics="cho2022"``).
    check_convergence : bool
        ``accurate`` only: rerun with half the
        step; if the yaw trajectory changes by more than ``tol`` relative to the
        peak yaw, continue with the halved step (up to 4 times, then raise
        SimulationError). The result is that of the coarsest step that passed.
    tol : float
        Relative tolerance of the convergence check.
    pa_lever_arm : float, optional
        See :func:`parameter_vector`.
    method : {"rk4", "exact", "auto"}, optional
        ``accurate`` only: integrator (:func:`simulate_batch`); default ``"rk4"``,
        the same as a sweep cell of :mod:`stagelab.lmstage.studies`.

    Returns
    -------
    YawResult
    """
    _check_choice(formulation, FORMULATIONS, "formulation")
    _check_choice(numerics, NUMERICS, "numerics")
    prof = profile or stage.profile
    t_end = prof.duration if t_end is None else float(t_end)
    p = parameter_vector(stage, formulation, numerics, prof, pa_lever_arm=pa_lever_arm)[None, :]
    if numerics == "cho2022":
        method = "implicit-euler"
    else:
        method = _check_choice(method or "rk4", ("rk4", "exact", "auto"), "method")
    t_conv = prof.t_acc
    t_window = t_conv if t_window is None else t_window
    conv: dict = {}
    if numerics == "accurate" and check_convergence:
        # step-halving check; refine (up to 4 halvings) until the yaw trajectory changes by < tol
        cb = converge_batch(p, t_end, dt=dt, method=method, t_conv=t_conv, band=band, t_window=t_window, tol=tol,
                            keep_states=True)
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
        t, st, yaw, settling, step = cb.t[0], cb.states[0], float(cb.yaw[0]), float(cb.settling_time[0]), float(cb.dt[0])
    else:
        res = simulate_batch(p, t_end, dt=dt, method=method, t_conv=t_conv, band=band, t_window=t_window, record_every=1)
        t, st, yaw, settling, step = res.t, res.states[0], float(res.yaw[0]), float(res.settling_time[0]), res.dt
    return YawResult(
        stage=stage,
        formulation=formulation,
        numerics=numerics,
        t=t,
        x=st[:, 0].copy(),
        y=st[:, 2].copy(),
        theta=st[:, 4].copy(),
        yaw=yaw,
        settling_time=settling,
        band=band,
        t_conv=t_conv,
        dt=step,
        convergence=conv,
    )


def simulate_stages(
    stages: Sequence[LMStage],
    *,
    formulation: str = "newton-euler",
    numerics: str = "accurate",
    profile: Trapezoidal | None = None,
    t_end: float | None = None,
    band: float = BAND,
    t_window: float | None = None,
    record_every: int = 0,
    pa_lever_arm: float | None = None,
) -> BatchResult:
    """Simulate many stages (same profile) in one batch; see :func:`simulate_batch`."""
    if not stages:
        raise StageConfigError("no stages to simulate")
    prof = profile or stages[0].profile
    params = np.stack([parameter_vector(s, formulation, numerics, prof, pa_lever_arm=pa_lever_arm) for s in stages])
    t_end = prof.duration if t_end is None else float(t_end)
    method = "auto" if numerics == "accurate" else "implicit-euler"
    return simulate_batch(
        params, t_end, method=method, t_conv=prof.t_acc, band=band, t_window=t_window, record_every=record_every
    )


def yaw_metrics(
    stages: Sequence[LMStage],
    *,
    formulation: str = "newton-euler",
    numerics: str = "accurate",
    profile: Trapezoidal | None = None,
    t_end: float | None = None,
    band: float = BAND,
    t_window: float | None = None,
    pa_lever_arm: float | None = None,
) -> dict[str, np.ndarray]:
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
    from stagelab.lmstage.metrics import yaw_error

    res = simulate_stages(
        stages, formulation=formulation, numerics=numerics, profile=profile, t_end=t_end, band=band,
        t_window=t_window, pa_lever_arm=pa_lever_arm,
    )
    err = np.array([yaw_error(s, y) for s, y in zip(stages, res.yaw)])
    return {
        "yaw_urad": res.yaw * 1e6,
        "settling_ms": res.settling_time * 1e3,
        "yaw_error_um": err * 1e6,
        "peak_yaw_urad": res.peak * 1e6,
        "dt_s": np.full(len(stages), res.dt),
        "method": res.method,
    }
