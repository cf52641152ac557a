"""Open-loop nonlinear stand-in for the rig of [Pechgraber2025] Section 4 (Fig. 6 data).

:func:`stagelab.dualstage.identify.simulate_record` produces identification
data from the linear stiction model. This module produces them from the full
model instead: the 5-coordinate Euler-Lagrange model (Eq. (21), generated
code compiled in :mod:`stagelab.dualstage.model.kernels`), the carts held by the
*dynamic* LuGre friction of the stage file (bristle stiffness sigma0 and
damping sigma1, whose steady state is Eq. (22)), open-loop actuator forces
held between samples (no controller: Fig. 6 applies force steps), started
at the static equilibrium under gravity, and read by the three
interferometer beams (nonlinear geometry, Eq. (5)) with white noise,
converted to y1, y2, theta by the linear beam matrix as a rig would.

Against the linear stiction model this adds what a real rig adds: the carts
are not rigidly held (they move on the bristles, 1/sigma0 ~ 1 um/N with the
assumed sigma0), the geometry is nonlinear and the platform sags under the
gravity torque m_p g y_g. Fitting the linear model to these data shows how
the stiction-regime assumption biases the estimates (see docs/errata.md,
Identification).

Integration: classical RK4 with ``nsub`` substeps per sample (default: steps of
at most 0.1 ms, below the bristle mode's stability limit), numba.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from stagelab.dualstage.loader import load
from stagelab.dualstage.model.equations import potential_gradient
from stagelab.dualstage.model.kernels import accelerations
from stagelab.errors import SimulationError, StageConfigError

__all__ = ["static_equilibrium", "simulate_open_loop", "simulate_record_nonlinear"]


@njit(cache=True)
def _deriv(p, fr, x, u3, out):  # pragma: no cover - compiled
    r_c, r_s, r_v, v0, s0, s1 = fr[0], fr[1], fr[2], fr[3], fr[4], fr[5]
    u5 = np.empty(5)
    for i in range(3):
        u5[i] = u3[i]
    for c in range(2):
        v = x[6 + 2 * c]  # cart rates yc1', yc2' (q = [y1, yc1, y2, yc2, theta])
        z = x[10 + c]
        g = r_c + (r_s - r_c) * math.exp(-(v / v0) ** 2)
        dz = v - s0 * abs(v) * z / g  # LuGre bristle state, steady state = Eq. (22)
        u5[3 + c] = s0 * z + s1 * dz + r_v * v
        out[10 + c] = dz
    acc = np.empty(5)
    accelerations(p, x[:5], x[5:10], u5, acc)
    for i in range(5):
        out[i] = x[5 + i]
        out[5 + i] = acc[i]
    return out


@njit(cache=True)
def _run(p, fr, x0, u, dt, nsub):  # pragma: no cover - compiled
    N = u.shape[0]
    X = np.empty((N, 12))
    x = x0.copy()
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    xt = np.empty(12)
    h = dt / nsub
    for k in range(N):
        for i in range(12):
            X[k, i] = x[i]
        uk = u[k]
        for _ in range(nsub):
            _deriv(p, fr, x, uk, k1)
            for i in range(12):
                xt[i] = x[i] + 0.5 * h * k1[i]
            _deriv(p, fr, xt, uk, k2)
            for i in range(12):
                xt[i] = x[i] + 0.5 * h * k2[i]
            _deriv(p, fr, xt, uk, k3)
            for i in range(12):
                xt[i] = x[i] + h * k3[i]
            _deriv(p, fr, xt, uk, k4)
            for i in range(12):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return X


def static_equilibrium(stage) -> np.ndarray:
    """Rest state (12,) under gravity with zero actuator force: platform sagged, carts at 0 on their bristles.

    Solves dU/dq = 0 for (y1, y2, theta) with yc1 = yc2 = 0 (Newton), then sets the
    bristle deflections z_i so that the friction holds the flexure force on each cart.
    """
    st = load(stage)
    p = st.param_vector()
    q = np.zeros(5)
    idx = [0, 2, 4]
    for _ in range(20):
        r = potential_gradient(p, q)[idx]
        J = np.empty((3, 3))
        for j, k in enumerate(idx):
            h = 1e-9
            dq = q.copy()
            dq[k] += h
            J[:, j] = (potential_gradient(p, dq)[idx] - r) / h
        step = np.linalg.solve(J, -r)
        q[idx] += step
        if np.max(np.abs(step)) < 1e-15:
            break
    dU = potential_gradient(p, q)
    # cart rows: 0 = -F_r,i - dU/dyc_i (friction enters as -F_r, Eq. (15))
    z = np.array([-dU[1], -dU[3]]) / st.friction.sigma0
    return np.concatenate([q, np.zeros(5), z])


def _beams(st, Q: np.ndarray) -> np.ndarray:
    """Beam readings for coordinates Q (N, 5): world y of the beam points, [Pechgraber2025] Eq. (5)."""
    y1, y2, th = Q[:, 0], Q[:, 2], Q[:, 4]
    psi = (y1 - y2) / st.B
    out = np.empty((Q.shape[0], 3))
    for i, (x, z) in enumerate(st.interferometer_beams()):
        out[:, i] = 0.5 * (y1 + y2) + np.cos(th) * np.sin(psi) * x - np.sin(th) * z
    return out


def simulate_open_loop(stage, u: np.ndarray, dt: float, nsub: int | None = None) -> dict:
    """Integrate the open-loop nonlinear model with dynamic LuGre carts from the gravity equilibrium.

    Parameters
    ----------
    stage : str, Path, StageDocument or DualStage
    u : ndarray, shape (N, 3)
        Actuator forces [N], held over each sample.
    dt : float
        Sample time [s].
    nsub : int, optional
        RK4 substeps per sample (default: steps of at most 0.1 ms).

    Returns
    -------
    dict
        ``q`` (N, 5) coordinates [m, rad], ``qd`` (N, 5), ``z`` (N, 2) bristle states [m],
        ``q_eq`` (5,) the rest state, ``cart_force`` (N, 2) friction force holding the carts [N].
    """
    st = load(stage)
    p = st.param_vector()
    fr = st.friction
    frv = np.array([fr.r_c, fr.r_s, fr.r_v, fr.v0, fr.sigma0, fr.sigma1], dtype=float)
    nsub = int(nsub or max(1, math.ceil(dt / 1e-4)))
    x0 = static_equilibrium(st)
    X = _run(p, frv, x0, np.ascontiguousarray(u, dtype=float), float(dt), nsub)
    if not np.all(np.isfinite(X)):
        raise SimulationError("the open-loop nonlinear simulation diverged (non-finite state); reduce dt or nsub")
    z = X[:, 10:12]
    return {"q": X[:, :5], "qd": X[:, 5:10], "z": z, "q_eq": x0[:5], "cart_force": fr.sigma0 * z}


def simulate_record_nonlinear(stage, inputs, *, noise: float = 0.0, seed: int = 0):
    """What the rig would record for ``inputs``, from the nonlinear model (see the module docstring).

    Parameters
    ----------
    stage, inputs, noise, seed
        As :func:`stagelab.dualstage.identify.simulate_record`: the stage, its uniformly
        sampled actuator forces (IORecord), white noise per interferometer beam [m] and its seed.

    Returns
    -------
    IORecord
        Outputs y1, y2, theta (zeroed at the start, from the beams through the
        linear beam matrix) and the cart positions yc1, yc2.
    """
    if not float(noise) >= 0:
        raise StageConfigError(f"expected a non-negative noise level [m] (a standard deviation), got {noise!r}", "noise")
    inputs.require_uniform()
    st = load(stage)
    sim = simulate_open_loop(st, inputs.inputs, inputs.dt)
    Q = sim["q"]
    s = _beams(st, Q) - _beams(st, sim["q_eq"][None, :])
    if noise > 0:
        s = s + np.random.default_rng(seed).standard_normal(s.shape) * noise
    y = s @ np.linalg.inv(st.interferometer_matrix()).T
    carts = Q[:, [1, 3]] - sim["q_eq"][[1, 3]]
    peak = float(np.max(np.abs(sim["cart_force"])))
    return inputs.with_outputs(
        y,
        carts,
        source=("simulated: [Pechgraber2025] Eq. (21) nonlinear model, open loop, dynamic LuGre carts "
                "(sigma0, sigma1 assumed), RK4, from the gravity equilibrium (not a measurement)"),
        stage=st.name,
        noise=f"{noise:.6g} m per interferometer beam, seed {seed}",
        peak_cart_friction=f"{peak:.4g} N (r_s = {st.friction.r_s:g} N)",
    )
