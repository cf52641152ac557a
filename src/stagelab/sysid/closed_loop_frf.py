"""Simulated closed-loop FRF measurement (as [Pechgraber2025] Section 5.3 measures it).

The plant is stabilised by a low-bandwidth decentralised PD controller, a
random-phase multisine is added at one plant input at a time, and the FRF is
estimated from the period-averaged spectra as ``G = T_yr T_ur^-1`` (the input
sensitivity ``S_i = T_ur`` divided out), with the covariance of each line.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
from scipy.signal import cont2discrete

from stagelab.errors import ModelError, StageConfigError
from stagelab.linear.discretize import zoh
from stagelab.linear.frd import FRD
from stagelab.sysid._lsim import lsim
from stagelab.sysid.leastsq import whitening
from stagelab.sysid.model import GreyBoxModel

__all__ = ["simulate_closed_loop_frf"]


def _multisine(n_period: int, bins: np.ndarray, rms: float, rng: np.random.Generator) -> np.ndarray:
    k = np.arange(n_period)
    phases = rng.uniform(0, 2 * math.pi, bins.size)
    x = np.cos(2 * math.pi * np.outer(k, bins) / n_period + phases).sum(axis=1)
    return x * (rms / np.sqrt(np.mean(x**2)))


def simulate_closed_loop_frf(
    model: GreyBoxModel,
    values: Mapping[str, float] | np.ndarray | None = None,
    *,
    dt: float = 1e-3,
    period_samples: int = 4096,
    periods: int = 10,
    transient_periods: int = 2,
    f_min: float = 1.0,
    f_max: float = 150.0,
    n_lines: int = 80,
    amplitude: float = 0.2,
    bandwidth_hz: float = 3.0,
    noise: Sequence[float] | np.ndarray | None = None,
    seed: int = 0,
    output_transform: np.ndarray | None = None,
    input_transform: np.ndarray | None = None,
) -> tuple[FRD, dict[str, Any]]:
    """Simulate the closed-loop FRF measurement of [Pechgraber2025] Section 5.3.

    The platform is held by a low-bandwidth decentralised PD controller in the
    coordinates (``f_q = -diag(M) (w_c^2 q + 2 zeta w_c q')``, derivative filtered,
    Tustin-discretised, mapped to the actuators by ``W^-1``). A random-phase
    multisine ``r`` is added to one actuator force at a time (three experiments);
    the plant input ``u`` and the measured outputs ``y`` (with white sensor noise)
    are recorded. Per excited frequency,

        G = T_yr T_ur^-1 = (G S_i)(S_i)^-1,

    with ``T_yr = Y R^-1`` and the input sensitivity ``S_i = T_ur = U R^-1``
    estimated from the period-averaged spectra ([Pechgraber2025] ref. [26],
    closed-loop FRF identification). The estimate is the ZOH-discrete plant, so
    the returned FRD carries ``dt``.

    Parameters
    ----------
    model : GreyBoxModel
    values : mapping or ndarray, optional
        True parameters of the simulated plant (default: nominal).
    dt : float
        Sample time [s].
    period_samples, periods, transient_periods : int
        Multisine period length, periods averaged, periods discarded.
    f_min, f_max : float
        Excited band [Hz].
    n_lines : int
        Number of (log-spaced) excited lines.
    amplitude : float
        RMS of the excitation of each actuator [N].
    bandwidth_hz : float
        Bandwidth of the stabilising controller [Hz].
    noise : sequence of float or ndarray (n_out, n_out), optional
        Sensor noise of the outputs [SI]: standard deviations or a covariance
        (:func:`sensor_noise_cov`); None: noise-free.
    seed : int
        Seed of the phases and the noise.
    output_transform, input_transform : ndarray, optional
        Report the FRF in other coordinates, ``T_out G T_in`` (e.g. the decoupled
        plant of Fig. 8: ``U^-1`` and ``W_r^-1 U^-T``, Eq. (27)); the FRD carries
        them so that a fit uses them.

    Returns
    -------
    frd : FRD
        With ``cov`` and ``std`` when there is noise: the error of each line is
        linear in the averaged noise spectra, ``dG = N U^-1``; the white sensor
        noise's spectral covariance is estimated from the residuals
        ``Y_p - G U_p`` pooled over periods, lines and experiments.
    info : dict
        ``controller_bandwidth_hz``, ``periods``, ``transient_periods``, ``lines``,
        ``resolution_hz``, ``amplitude_rms_N``, ``method``.
    """
    rng = np.random.default_rng(seed)
    p = values if isinstance(values, np.ndarray) else model.vector(values)
    loop = _stabilised_loop(model, p, dt, bandwidth_hz)
    f0, bins = _excited_lines(dt, period_samples, f_min, f_max, n_lines)
    Lnoise = np.zeros((model.n_out,) * 2) if noise is None else np.linalg.inv(whitening(noise, model.n_out))
    Yf, Uf = _record_spectra(loop, bins, period_samples, periods, transient_periods, amplitude, Lnoise, rng)
    Ybar = Yf.mean(axis=0)
    Ubar = Uf.mean(axis=0)
    ny, nu = model.n_out, model.n_in
    Tout = np.eye(ny) if output_transform is None else np.asarray(output_transform, dtype=float)
    Tin = np.eye(nu) if input_transform is None else np.asarray(input_transform, dtype=float)
    Binv = np.linalg.inv(Ubar)
    Gq = Ybar @ Binv
    G = Tout @ Gq @ Tin
    std = cov = None
    if np.any(Lnoise != 0) and periods > 1:
        cov, std = _line_covariance(Yf, Uf, Gq, Binv, Tout, Tin, G, periods)
    info = {
        "controller_bandwidth_hz": bandwidth_hz,
        "periods": periods,
        "transient_periods": transient_periods,
        "lines": int(bins.size),
        "resolution_hz": f0,
        "amplitude_rms_N": amplitude,
        "method": "closed-loop, G = T_yr T_ur^-1 ([Pechgraber2025] Section 5.3, ref. [26])",
    }
    return FRD(bins * f0, G, dt=dt, std=std, cov=cov,
               output_transform=output_transform, input_transform=input_transform), info


def _excited_lines(dt: float, period_samples: int, f_min: float, f_max: float,
                   n_lines: int) -> tuple[float, np.ndarray]:
    """Resolution ``f0`` [Hz] of one period and the log-spaced excited DFT bins from ``f_min`` to ``f_max`` [Hz]."""
    f0 = 1.0 / (period_samples * dt)
    k_lo = max(1, int(math.ceil(f_min / f0)))
    k_hi = min(period_samples // 2 - 1, int(math.floor(f_max / f0)))
    if k_hi <= k_lo:
        raise StageConfigError(f"no excited line between {f_min} and {f_max} Hz at resolution {f0:.3g} Hz")
    return f0, np.unique(np.round(np.geomspace(k_lo, k_hi, n_lines)).astype(int))


def _record_spectra(loop: tuple, bins: np.ndarray, period_samples: int, periods: int, transient_periods: int,
                    amplitude: float, Lnoise: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One experiment per plant input (multisine ``r`` there, sensor noise ``Lnoise n``): the spectra per period.

    ``loop`` is :func:`_stabilised_loop`'s output. Returns ``Yf`` (periods, lines, n_out, n_in) and ``Uf``
    (periods, lines, n_in, n_in) at ``bins``: column ``e`` from the experiment exciting input ``e``, the
    transient periods left out.
    """
    Acl, Bcl, Cx, Ck, Dk = loop
    n, nc = Cx.shape[1], Acl.shape[0] - Cx.shape[1]
    ny, nu = Cx.shape[0], Ck.shape[0]
    total = periods + transient_periods
    N = total * period_samples
    Yf = np.empty((periods, bins.size, ny, nu), dtype=complex)
    Uf = np.empty((periods, bins.size, nu, nu), dtype=complex)
    for e in range(nu):
        r1 = _multisine(period_samples, bins, amplitude, rng)
        r = np.zeros((N, nu))
        r[:, e] = np.tile(r1, total)
        nz = rng.standard_normal((N, ny)) @ Lnoise.T
        X = lsim(Acl, Bcl, np.ascontiguousarray(np.hstack([r, nz])), np.zeros(n + nc))
        y = X[:, :n] @ Cx.T + nz
        uu = r + X[:, n:] @ Ck.T + y @ Dk.T
        ys = y[transient_periods * period_samples :].reshape(periods, period_samples, ny)
        us = uu[transient_periods * period_samples :].reshape(periods, period_samples, nu)
        Yf[:, :, :, e] = np.fft.fft(ys, axis=1)[:, bins, :]
        Uf[:, :, :, e] = np.fft.fft(us, axis=1)[:, bins, :]
    return Yf, Uf


def _stabilised_loop(model: GreyBoxModel, p: np.ndarray, dt: float, bandwidth_hz: float):
    """The ZOH plant closed by a decentralised PD in the coordinates (derivative filtered, Tustin).

    ``f_q = -diag(M) (w_c^2 q + 2 zeta w_c q')``, mapped to the inputs by ``W^-1``.

    Returns
    -------
    Acl, Bcl : ndarray
        Closed loop, state ``[x, x_c]``, inputs ``[r, n]`` (excitation, sensor noise).
    Cx, Ck, Dk : ndarray
        Plant output matrix, controller output and feedthrough (from the measured y).

    Raises
    ------
    ModelError
        If the controller does not stabilise the plant.
    """
    M, _, _, W = (np.asarray(a, dtype=float) for a in model.matrices(p))
    A, B, Cx = model.state_space(p)
    Ad, Bd = zoh(A, B, dt)
    nq = model.n_q
    nu = model.n_in
    wc = 2 * math.pi * bandwidth_hz
    wf = 10 * wc
    m = np.diag(M)
    kp = m * wc**2
    kd = 2 * 0.7 * m * wc
    # PD with filtered derivative per coordinate: out = kp e + kd (wf e - wf^2 xc), xc' = -wf xc + e
    Ac = -wf * np.eye(nq)
    Bc = np.eye(nq)
    Cc = np.diag(-kd * wf**2)
    Dc = np.diag(kp + kd * wf)
    Acd, Bcd, Ccd, Dcd, _ = cont2discrete((Ac, Bc, Cc, Dc), dt, method="bilinear")
    Cp = np.linalg.pinv(model.output_matrix)
    Wi = np.linalg.solve(W, np.eye(nq)) if W.shape[0] == W.shape[1] else np.linalg.pinv(W)
    # controller from measured y: e = -Cp y; u_c = Wi (Ccd xc + Dcd e)
    Bk = -Bcd @ Cp
    Ck = Wi @ Ccd
    Dk = -Wi @ Dcd @ Cp
    nc = Acd.shape[0]
    Acl = np.block([[Ad + Bd @ Dk @ Cx, Bd @ Ck], [Bk @ Cx, Acd]])
    Bcl = np.block([[Bd, Bd @ Dk], [np.zeros((nc, nu)), Bk]])
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1.0:
        raise ModelError(f"the {bandwidth_hz} Hz stabilising controller does not stabilise the plant; lower bandwidth_hz")
    return Acl, Bcl, Cx, Ck, Dk


def _line_covariance(Yf, Uf, Gq, Binv, Tout, Tin, G, periods: int) -> tuple[np.ndarray, np.ndarray]:
    """Covariance of ``vec(G)`` per line and the standard deviation of each entry.

    ``G_hat = G + N U^-1`` with N the period-averaged sensor-noise spectra: the
    error of each line is linear in N. The sensor noise is white, so its
    spectral covariance is estimated once, pooled over periods, lines and
    experiments, from the residuals ``Y_p - G_hat U_p``; then, per line
    (row-major vec), ``cov(vec dG) = (T_out S T_out^T) kron (C^T conj(C)) / P``,
    ``C = U^-1 T_in``.
    """
    n_lines, nu = Uf.shape[1], Uf.shape[2]
    Ep = Yf - Gq[None] @ Uf
    S = np.einsum("pfie,pfje->ij", Ep, Ep.conj()) / ((periods - 1) * n_lines * nu)
    Sy = Tout @ S @ Tout.T
    Cm = Binv @ Tin
    CC = np.einsum("fei,fej->fij", Cm, Cm.conj())  # C^T conj(C)
    cov = np.einsum("ab,fij->faibj", Sy, CC).reshape(n_lines, Sy.shape[0] * CC.shape[1], -1) / periods
    std = np.sqrt(np.abs(np.diagonal(cov, axis1=1, axis2=2))).reshape(G.shape)
    std = np.maximum(std, 1e-12 * np.abs(G).max())
    return cov, std
