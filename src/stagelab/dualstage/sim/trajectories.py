"""Reference trajectories of the dual-stage platform, [Pechgraber2025] section 6.3.

* :func:`traverse`: the piecewise-polynomial profile of Fig. 11: an
  acceleration phase over a fixed distance (10 mm), the measurement phase at
  constant velocity, and a deceleration phase over the same distance, over
  0 ... 0.7 m at any velocity; with the regime cross-fade gamma(t) of Eq. (28)
  (duration T = 1 s) started at the start of the acceleration and of the
  deceleration phase.
* :func:`steps`: fast position changes of the decoupled coordinates nu in the
  stiction regime (Fig. 10), each coordinate in turn, with model-based
  feed-forward of the main-diagonal decoupled plant.
* :func:`static`: holding a constant position.

The acceleration phase uses a quintic (minimum-jerk) velocity blend
``v(t) = v s(t/T_a)``, ``s(u) = 10u^3 - 15u^4 + 6u^5``, so position, velocity
and acceleration are continuous; the phase covers ``v T_a / 2`` of distance,
hence ``T_a = 2 d_acc / v``. The paper does not print its polynomial; this
choice is an assumption (any C2 blend over 10 mm gives the same measurement
phase).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from stagelab.errors import StageConfigError

__all__ = ["Trajectory", "traverse", "steps", "static", "min_jerk", "crossfade_schedule"]


def min_jerk(u) -> np.ndarray:
    """Minimum-jerk blend ``6u^5 - 15u^4 + 10u^3`` on [0, 1], clipped outside.

    [Pechgraber2025] Eq. (28) (the regime transition gamma(t) with u = t/T).
    """
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _min_jerk_d(u):
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return 30.0 * u * u * (1.0 - u) ** 2


def _min_jerk_dd(u):
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)


def _check_pos(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise StageConfigError(f"expected a positive finite value, received {value!r}", key=name)
    return v


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A sampled reference for the closed-loop simulation.

    Sampled at the controller rate ``fs``: the position reference with its
    derivatives, the regime cross-fade and the measurement phase.

    Attributes
    ----------
    kind : str
        ``"traverse"``, ``"steps"`` or ``"static"``.
    fs : float
        Controller sample rate [Hz]; sample k is at ``t = k/fs``.
    t : ndarray, shape (N,)
        Sample times [s].
    q_ref : ndarray, shape (N, 3)
        Desired ``(y1, y2, theta)`` [m, m, rad].
    qd_ref, qdd_ref : ndarray, shape (N, 3)
        Their first and second derivatives.
    gamma : ndarray, shape (N,)
        Regime blend: 0 = stiction transforms, 1 = sliding, Eq. (28).
    measuring : ndarray of bool, shape (N,)
        The measurement phase (constant velocity, or the whole hold).
    nu_ref : ndarray, shape (N, 3) or None
        Decoupled reference (``steps`` only) [m sqrt(kg)].
    f_ff_dec : ndarray, shape (N, 3) or None
        Feed-forward in decoupled coordinates [N/sqrt(kg)] (``steps``).
    info : dict
        Settings (velocity, distances, durations).
    """

    kind: str
    fs: float
    t: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    gamma: np.ndarray
    measuring: np.ndarray
    nu_ref: np.ndarray | None = None
    f_ff_dec: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        for name in ("q_ref", "qd_ref", "qdd_ref"):
            if getattr(self, name).shape != (n, 3):
                raise StageConfigError(f"expected shape ({n}, 3), received {getattr(self, name).shape}", key=name)
        if self.gamma.shape != (n,) or self.measuring.shape != (n,):
            raise StageConfigError("gamma and measuring must have one value per sample", key="gamma")

    @property
    def n(self) -> int:
        """Number of controller samples."""
        return int(self.t.shape[0])

    @property
    def y_d(self) -> np.ndarray:
        """Desired translation ``(y1_d + y2_d)/2`` [m]."""
        return 0.5 * (self.q_ref[:, 0] + self.q_ref[:, 1])

    @property
    def v_d(self) -> np.ndarray:
        """Desired velocity [m/s]."""
        return 0.5 * (self.qd_ref[:, 0] + self.qd_ref[:, 1])


def crossfade_schedule(t, starts_up, starts_down, T: float = 1.0) -> np.ndarray:
    """gamma(t): Eq. (28) rising from each ``starts_up`` time, falling from each ``starts_down``.

    Parameters
    ----------
    t : array_like
        Times [s].
    starts_up, starts_down : sequence of float
        Start times [s] of stiction->sliding and sliding->stiction blends.
    T : float
        Blend duration [s] (paper: 1 s).
    """
    t = np.asarray(t, dtype=float)
    g = np.zeros_like(t)
    events = sorted([(s, +1) for s in starts_up] + [(s, -1) for s in starts_down])
    for s, sign in events:
        sel = t >= s
        blend = min_jerk((t[sel] - s) / T)  # [Pechgraber2025] Eq. (28)
        g[sel] = blend if sign > 0 else 1.0 - blend
    return g


def traverse(
    velocity: float,
    *,
    start: float = 0.0,
    stop: float = 0.7,
    d_acc: float = 0.010,
    t_pre: float = 0.5,
    t_post: float = 0.5,
    fs: float = 10_000.0,
    T_blend: float = 1.0,
) -> Trajectory:
    """The section 6.3 traverse: accelerate over ``d_acc``, constant ``velocity``, decelerate over ``d_acc``.

    Parameters
    ----------
    velocity : float
        Measurement-phase velocity [m/s], > 0 (paper: 0.01 ... 0.1 m/s).
    start, stop : float
        Start and end position [m] (paper: 0 ... 0.7 m).
    d_acc : float
        Distance of the acceleration and of the deceleration phase [m] (paper: 10 mm).
    t_pre, t_post : float
        Holding before the start and after the stop [s].
    fs : float
        Controller sample rate [Hz].
    T_blend : float
        Duration T of the regime cross-fade, Eq. (28) [s] (paper: 1 s).

    Returns
    -------
    Trajectory
        With ``measuring`` = the constant-velocity phase.
    """
    v = _check_pos("velocity", velocity)
    d_acc = _check_pos("d_acc", d_acc)
    fs = _check_pos("fs", fs)
    length = float(stop) - float(start)
    if not length > 2 * d_acc:
        raise StageConfigError(
            f"the travel {length:g} m must exceed twice the acceleration distance {d_acc:g} m", key="stop"
        )
    if t_pre < 0 or t_post < 0:
        raise StageConfigError("holding times must be >= 0", key="t_pre")
    Ta = 2.0 * d_acc / v  # distance of the quintic blend is v*Ta/2
    Tc = (length - 2.0 * d_acc) / v
    t1 = t_pre
    t2 = t1 + Ta
    t3 = t2 + Tc
    t4 = t3 + Ta
    t_end = t4 + t_post
    n = int(math.floor(t_end * fs)) + 1
    t = np.arange(n) / fs
    y = np.full(n, float(start))
    yd = np.zeros(n)
    ydd = np.zeros(n)
    # acceleration phase
    sel = (t >= t1) & (t < t2)
    u = (t[sel] - t1) / Ta
    # position of the blend: v*Ta*int_0^u s = v*Ta*(2.5u^4 - 3u^5 + u^6)
    y[sel] = start + v * Ta * u**4 * (2.5 - 3.0 * u + u * u)
    yd[sel] = v * min_jerk(u)
    ydd[sel] = v / Ta * _min_jerk_d(u)
    sel = (t >= t2) & (t < t3)
    y[sel] = start + d_acc + v * (t[sel] - t2)
    yd[sel] = v
    sel = (t >= t3) & (t < t4)
    u = (t[sel] - t3) / Ta
    y[sel] = stop - d_acc + v * Ta * (u - u**4 * (2.5 - 3.0 * u + u * u))
    yd[sel] = v * (1.0 - min_jerk(u))
    ydd[sel] = -v / Ta * _min_jerk_d(u)
    sel = t >= t4
    y[sel] = stop
    q = np.column_stack([y, y, np.zeros(n)])
    qd = np.column_stack([yd, yd, np.zeros(n)])
    qdd = np.column_stack([ydd, ydd, np.zeros(n)])
    gamma = crossfade_schedule(t, [t1], [t3], T_blend)
    measuring = (t >= t2) & (t < t3)
    info = dict(velocity=v, start=float(start), stop=float(stop), d_acc=d_acc, t_acc=Ta, t_const=Tc,
                t_phases=[t1, t2, t3, t4], t_pre=float(t_pre), t_post=float(t_post), T_blend=float(T_blend))
    return Trajectory("traverse", fs, t, q, qd, qdd, gamma, measuring, info=info)


def static(duration: float, *, position: float = 0.0, fs: float = 10_000.0, t_settle: float = 0.0) -> Trajectory:
    """Hold ``position`` for ``duration`` [s] (stiction regime, gamma = 0).

    ``measuring`` excludes the first ``t_settle`` seconds.
    """
    duration = _check_pos("duration", duration)
    fs = _check_pos("fs", fs)
    n = int(math.floor((duration + t_settle) * fs)) + 1
    t = np.arange(n) / fs
    q = np.zeros((n, 3))
    q[:, :2] = position
    z = np.zeros((n, 3))
    return Trajectory("static", fs, t, q, z, z.copy(), np.zeros(n), t >= t_settle,
                      info=dict(duration=duration, position=float(position), t_settle=float(t_settle)))


def steps(
    U: np.ndarray,
    D_dec: np.ndarray,
    K_dec: np.ndarray,
    *,
    size: float | tuple[float, float, float] = 5.0e-5,
    t_rise: float = 0.02,
    t_dwell: float = 0.3,
    fs: float = 10_000.0,
    feedforward: bool = True,
) -> Trajectory:
    """Fast steps of each decoupled coordinate in turn (Fig. 10), stiction regime.

    Coordinate i steps from 0 to ``size[i]`` (minimum-jerk, ``t_rise``), dwells,
    and returns to 0, then the next coordinate follows. The feed-forward is the
    model of the main-diagonal decoupled plant, ``f_ff,i = nu_i'' + D'_ii nu_i' +
    K_dec,ii nu_i`` ([Pechgraber2025] section 6.3, Eq. (27)).

    Parameters
    ----------
    U : ndarray, shape (3, 3)
        Stiction modal matrix, ``q_r = U nu``.
    D_dec, K_dec : ndarray, shape (3, 3)
        ``U^T D U`` and ``U^T K U`` of the stiction model.
    size : float or 3 floats
        Step size per coordinate [m sqrt(kg)] (assumed: the paper's Fig. 10
        does not print its step sizes; 5e-5 m sqrt(kg) moves y1 by about 30 um).
    t_rise, t_dwell : float
        Rise time and dwell time of each step [s].
    fs : float
        Controller sample rate [Hz].
    feedforward : bool
        Add the model-based feed-forward.
    """
    t_rise = _check_pos("t_rise", t_rise)
    t_dwell = _check_pos("t_dwell", t_dwell)
    sizes = np.broadcast_to(np.asarray(size, dtype=float), (3,)).copy()
    seg = 2 * (t_rise + t_dwell)
    t_end = 0.1 + 3 * seg
    n = int(math.floor(t_end * fs)) + 1
    t = np.arange(n) / fs
    nu = np.zeros((n, 3))
    nud = np.zeros((n, 3))
    nudd = np.zeros((n, 3))
    for i in range(3):
        t0 = 0.1 + i * seg
        for ts, sign in ((t0, 1.0), (t0 + t_rise + t_dwell, -1.0)):
            u = (t - ts) / t_rise
            base = 0.0 if sign > 0 else sizes[i]
            sel = t >= ts
            nu[sel, i] = base + sign * sizes[i] * min_jerk(u[sel])
            inside = (u >= 0) & (u <= 1)
            nud[inside, i] = sign * sizes[i] / t_rise * _min_jerk_d(u[inside])
            nudd[inside, i] = sign * sizes[i] / t_rise**2 * _min_jerk_dd(u[inside])
    U = np.asarray(U, dtype=float)
    q = nu @ U.T
    qd = nud @ U.T
    qdd = nudd @ U.T
    ff = np.zeros((n, 3))
    if feedforward:
        d = np.diag(np.asarray(D_dec, dtype=float))
        k = np.diag(np.asarray(K_dec, dtype=float))
        ff = nudd + nud * d + nu * k
    return Trajectory("steps", fs, t, q, qd, qdd, np.zeros(n), np.ones(n, dtype=bool), nu_ref=nu, f_ff_dec=ff,
                      info=dict(size=sizes.tolist(), t_rise=t_rise, t_dwell=t_dwell, feedforward=bool(feedforward)))
