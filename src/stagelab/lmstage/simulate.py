"""Simulation of the yaw model: one stage, or a batch of designs.

Entry points
------------
:func:`simulate`
    One stage -> :class:`YawResult` (time series and metrics), accurate
    numerics with a step-halving convergence check by default.
:func:`simulate_batch`
    A batch of parameter vectors (``(n, P.SIZE)`` array, one design per row)
    -> :class:`BatchResult` with the metrics of every design and, optionally,
    the time series. This is the entry point for sweeps and design studies:
    build the rows with :func:`parameter_vector` (or modify a row's entries
    directly, see :class:`stagelab.lmstage.model.P`) and run them all in one
    compiled, parallel call.

Numerics
--------
``"accurate"`` (default)
    Fixed-step RK4 (compiled) with ``omega_max dt <= 0.1`` on the fastest
    undamped mode, the profile breakpoints on the grid, checked by halving
    the step (:attr:`YawResult.convergence`).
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

from ..errors import SimulationError, StageConfigError
from ..profiles import Trapezoidal
from . import _kernels
from .model import CHO2022, MAX_BLOCKS, NEWTON_EULER, BLK, P
from .params import LMStage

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
    "simulate",
    "simulate_batch",
    "simulate_stages",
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
        ``cho2022`` only: apply the rail-offset force ``k_n e_n`` with this lever
        arm [m] instead of its block's (the reading that matches [Cho2022] Table 9
        is the rail spacing ``w``).
    lateral_friction : bool
        ``newton-euler``: the lateral reaction adds to the friction normal load.
    friction_velocity : float
        Regularisation velocity of the Coulomb friction [m/s].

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


def initial_state(params: np.ndarray) -> np.ndarray:
    """Initial states of a batch: at rest; the ``cho2022`` pole starts at the centre of stiffness."""
    params = np.atleast_2d(params)
    z0 = np.zeros((params.shape[0], 6))
    cho = params[:, P.FORM] == CHO2022
    z0[cho, 2] = params[cho, P.YP0]
    return z0


def _omega_max(params: np.ndarray) -> float:
    """Fastest undamped (or damping) rate of a batch [rad/s], an upper bound."""
    out = 1.0
    for p in np.atleast_2d(params):
        nb_ = int(p[P.NB])
        blk = p[P.BLK0 : P.BLK0 + BLK.SIZE * nb_].reshape(nb_, BLK.SIZE)
        k, c, x, y = blk[:, BLK.K], blk[:, BLK.C], blk[:, BLK.X], blk[:, BLK.Y]
        m, ic = p[P.M], p[P.IC]
        w2 = k.sum() / m + (k * (x * x + y * y)).sum() / ic
        rate = c.sum() / m + (c * (x * x + y * y)).sum() / ic
        w = math.sqrt(w2) + rate + (p[P.WB] if p[P.DRIVE] else 0.0)
        out = max(out, w)
    return out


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


def stable_dt(params: np.ndarray, t_acc: float, omega_dt: float = 0.1) -> float:
    """RK4 step for a batch [s].

    ``omega_max dt <= omega_dt`` on the fastest mode, and every profile
    breakpoint of the first row on the grid (so no step straddles a jump of
    the drive force).
    """
    dt = omega_dt / _omega_max(params)
    p0 = np.atleast_2d(params)[0]
    unit = _grid_unit([t_acc, p0[P.TCRUISE], p0[P.TDEC], p0[P.TDWELL]])
    if not unit > 0 or unit / dt > 1e7:
        unit = t_acc
    return unit / math.ceil(unit / dt - 1e-9)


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
    method: str = "rk4",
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
    method : {"rk4", "implicit-euler"}
        Integrator.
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
    _check_choice(method, ("rk4", "implicit-euler"), "method")
    t_acc = float(params[0, P.TACC])
    if dt is None:
        dt = stable_dt(params, t_acc) if method == "rk4" else CHO2022_DT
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
    code = _kernels.RK4 if method == "rk4" else _kernels.IMPLICIT_EULER
    _kernels.integrate_batch(
        params, z0, float(dt), nsteps, code, int(record_every), i_conv, i_window, float(band), traces, finals, metrics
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
        ``accurate`` only: rerun with half the step and check that the yaw changes
        by less than ``tol`` relative to the peak yaw (raises SimulationError otherwise).
    tol : float
        Relative tolerance of the convergence check.
    pa_lever_arm : float, optional
        See :func:`parameter_vector`.

    Returns
    -------
    YawResult
    """
    _check_choice(formulation, FORMULATIONS, "formulation")
    _check_choice(numerics, NUMERICS, "numerics")
    prof = profile or stage.profile
    t_end = prof.duration if t_end is None else float(t_end)
    p = parameter_vector(stage, formulation, numerics, prof, pa_lever_arm=pa_lever_arm)[None, :]
    method = "rk4" if numerics == "accurate" else "implicit-euler"
    t_conv = prof.t_acc
    t_window = t_conv if t_window is None else t_window
    res = simulate_batch(p, t_end, dt=dt, method=method, t_conv=t_conv, band=band, t_window=t_window, record_every=1)
    conv: dict = {}
    if numerics == "accurate" and check_convergence:
        half = simulate_batch(p, t_end, dt=res.dt / 2, method=method, t_conv=t_conv, band=band, t_window=t_window, record_every=2)
        scale = max(float(np.max(np.abs(res.states[0, :, 4]))), 1e-15)
        change = float(np.max(np.abs(half.states[0, :, 4] - res.states[0, :, 4]))) / scale
        s0, s1 = float(res.settling_time[0]), float(half.settling_time[0])
        conv = {
            "dt": res.dt,
            "dt_half": half.dt,
            "yaw_change": change,
            "settling_change_s": (s1 - s0) if math.isfinite(s0) and math.isfinite(s1) else None,
            "converged": change < tol,
        }
        if not change < tol:
            raise SimulationError(
                f"the yaw changes by {change:.2e} (relative) when the step is halved from {res.dt:g} s; pass a smaller dt"
            )
    st = res.states[0]
    return YawResult(
        stage=stage,
        formulation=formulation,
        numerics=numerics,
        t=res.t,
        x=st[:, 0].copy(),
        y=st[:, 2].copy(),
        theta=st[:, 4].copy(),
        yaw=float(res.yaw[0]),
        settling_time=float(res.settling_time[0]),
        band=band,
        t_conv=t_conv,
        dt=res.dt,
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
) -> BatchResult:
    """Simulate many stages (same profile) in one batch; see :func:`simulate_batch`."""
    if not stages:
        raise StageConfigError("no stages to simulate")
    prof = profile or stages[0].profile
    params = np.stack([parameter_vector(s, formulation, numerics, prof) for s in stages])
    t_end = prof.duration if t_end is None else float(t_end)
    method = "rk4" if numerics == "accurate" else "implicit-euler"
    return simulate_batch(
        params, t_end, method=method, t_conv=prof.t_acc, band=band, t_window=t_window, record_every=record_every
    )
