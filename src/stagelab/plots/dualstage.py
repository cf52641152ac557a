"""Figures of the dual-stage simulation in the style of [Pechgraber2025] Figs. 10-12.

Plot functions take simulation results (xarray Datasets from
:func:`stagelab.dualstage.sim.simulate.simulate`) and return matplotlib figures;
they never compute the simulation. Import with a non-interactive backend
(Agg) for files.
"""

from __future__ import annotations

import numpy as np

from stagelab.signals import highpass, psd, spatial_psd

__all__ = ["fig10_steps", "fig11_traverse", "fig12_spectra", "static_hold"]

_UM = 1e6


def _fig(nrows, ncols=1, figsize=(9, 7), **kw):
    import matplotlib.pyplot as plt

    return plt.subplots(nrows, ncols, figsize=figsize, constrained_layout=True, squeeze=False, **kw)


def _shade(ax, ds):
    info = ds.attrs.get("trajectory_info")
    if not info:
        return
    import json

    t = json.loads(info).get("t_phases")
    if t:
        ax.axvspan(t[0], t[1], color="0.9", zorder=0)
        ax.axvspan(t[2], t[3], color="0.9", zorder=0)


def _disturbance_label(datasets) -> str:
    """'disturbances calibrated', 'no disturbances' or 'custom disturbances', from the runs' attrs."""
    labels = {str(d.attrs.get("disturbances", "")) for d in datasets}
    if labels == {"none"}:
        return "no disturbances"
    if all("calibrated" in lab for lab in labels):
        return "disturbances calibrated"
    return "custom disturbances"


def fig10_steps(ds):
    """Fast steps of the decoupled coordinates (Fig. 10): nu and references, and the motion errors."""
    fig, ax = _fig(2, 1, figsize=(9, 6), sharex=True)
    t = ds.t.values
    names = ("yaw", "pitch", "translation")
    for i, n in enumerate(names):
        line, = ax[0, 0].plot(t, ds[f"nu_{n}"].values * 1e3, label=f"nu_{i + 1} ({n})")
        ax[0, 0].plot(t, ds[f"nu_{n}_ref"].values * 1e3, ":", color=line.get_color(),
                      label="reference (dotted)" if i == 2 else None)
        step = float(np.max(np.abs(ds[f"nu_{n}_ref"].values))) or 1.0
        ax[1, 0].plot(t, (ds[f"nu_{n}"].values - ds[f"nu_{n}_ref"].values) / step * 100, color=line.get_color())
    ax[0, 0].set_ylabel("nu [1e-3 m sqrt(kg)]")
    ax[0, 0].legend(loc="upper right")
    ax[1, 0].axhline(2.5, color="k", lw=0.6, ls="--", label="paper: < 2.5 %")
    ax[1, 0].axhline(-2.5, color="k", lw=0.6, ls="--")
    ax[1, 0].set_ylabel("error / step size [%]")
    ax[1, 0].legend(loc="upper right", fontsize=8)
    ax[1, 0].set_xlabel("t [s]")
    fig.suptitle(f"[Pechgraber2025] Fig. 10 (simulated, {_disturbance_label([ds])}): steps of the decoupled "
                 "coordinates, stiction regime")
    return fig


def fig11_traverse(ds, spindle=None, hp_fc: float = 0.5):
    """Traverse (Fig. 11): y_d and gamma, position errors, eps_m (DS, and SD if given), actuator forces."""
    n = 4 if spindle is None else 5
    fig, ax = _fig(n, 1, figsize=(10, 2.0 * n + 1), sharex=True)
    t = ds.t.values
    a = ax[0, 0]
    a.plot(t, ds.y_ref.values * 1e3, label="y_d [mm]")
    a2 = a.twinx()
    a2.plot(t, ds.gamma.values, color="C1", label="gamma")
    a2.set_ylabel("gamma [-]")
    a.set_ylabel("y_d [mm]")
    a = ax[1, 0]
    a.plot(t, (ds.y1.values - ds.y1_ref.values) * _UM, label="y1 - y1_d", lw=0.7)
    a.plot(t, (ds.y2.values - ds.y2_ref.values) * _UM, label="y2 - y2_d", lw=0.7)
    a.plot(t, ds.theta.values * ds.attrs.get("h_i", 0.55) * _UM, label="h_i theta", lw=0.7)
    a.set_ylabel("error [um]")
    a.legend(loc="upper right", fontsize=8)
    a = ax[2, 0]
    tag = "SD" if ds.attrs.get("mode") == "spindle" else "DS"
    a.plot(t, ds.eps_m.values * _UM, lw=0.7, label=f"eps_m ({tag}), Eq. (35)")
    a.set_ylabel("eps_m [um]")
    a.legend(loc="upper right", fontsize=8)
    k = 3
    if spindle is not None:
        a = ax[3, 0]
        ts = spindle.t.values
        e = spindle.eps_m.values
        a.plot(ts, e * _UM, color="C0", lw=0.7, label="eps_m (SD)")
        fs = 1.0 / (ts[1] - ts[0])
        a.plot(ts, highpass(e, fs, hp_fc) * _UM, color="C3", lw=0.7, label=f"eps_m (SD), high-pass {hp_fc} Hz")
        a.set_ylabel("eps_m SD [um]")
        a.legend(loc="upper right", fontsize=8)
        k = 4
    a = ax[k, 0]
    for name in ("F_a", "F_b", "F_c"):
        a.plot(t, ds[name].values, lw=0.5, label=name)
    a.set_ylabel("force [N]")
    a.set_xlabel("t [s]")
    a.legend(loc="upper right", fontsize=8)
    for row in ax[:, 0]:
        _shade(row, ds)
    v = ds.v_ref.values.max()
    runs = [ds] if spindle is None else [ds, spindle]
    fig.suptitle(f"[Pechgraber2025] Fig. 11 (simulated, {_disturbance_label(runs)}): {v * 1e3:.0f} mm/s traverse")
    return fig


def fig12_spectra(datasets, key: str = "eps_m"):
    """PSD and CAS of eps_m over temporal (left) and spatial (right) frequency (Fig. 12).

    The legend gives each run's rms over the measurement phase. The CAS ends
    slightly below it where the error is not stationary: at 100 mm/s the
    regime cross-fade runs 0.8 s into the measurement phase (docs/errata.md),
    and Welch's Hann-windowed segments weight that start less (CAS 12.05 um
    against 12.30 um rms).
    """
    datasets = list(datasets)
    fig, ax = _fig(2, 2, figsize=(11, 7))
    for ds in datasets:
        m = ds.measuring.values.astype(bool)
        e = ds[key].values[m]
        t = ds.t.values
        fs = 1.0 / (t[1] - t[0])
        v = float(ds.v_ref.values[m].mean())
        lab = f"{v * 1e3:.0f} mm/s (rms {np.sqrt(np.mean(e * e)) * 1e6:.2f} um)"
        s = psd(e, fs, nperseg=min(e.size, 2**15))
        ax[0, 0].loglog(s.f[1:], s.psd[1:] * 1e12, lw=0.7, label=lab)
        ax[1, 0].semilogx(s.f[1:], s.cas[1:] * _UM, lw=0.9, label=lab)
        sp = spatial_psd(ds.y_ref.values[m], e, nperseg=min(e.size, 2**15))
        ax[0, 1].loglog(sp.f[1:], sp.psd[1:] * 1e12, lw=0.7, label=lab)
        ax[1, 1].semilogx(sp.f[1:], sp.cas[1:] * _UM, lw=0.9, label=lab)
    for k in (1, 2, 3, 4, 5):
        ax[1, 1].axvline(k / 0.010, color="0.85", lw=3, zorder=0)
    ax[0, 0].set_ylabel("PSD [um^2/Hz]")
    ax[1, 0].set_ylabel("CAS [um]")
    ax[1, 0].set_xlabel("f [Hz]")
    ax[0, 1].set_ylabel("PSD [um^2 m]")
    ax[1, 1].set_ylabel("CAS [um]")
    ax[1, 1].set_xlabel("spatial frequency [1/m] (grey: multiples of 1/pitch)")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle(f"[Pechgraber2025] Fig. 12 (simulated, {_disturbance_label(datasets)}): PSD and CAS of eps_m")
    return fig


def static_hold(ds):
    """Static holding: eps_m over time."""
    fig, ax = _fig(1, 1, figsize=(9, 3))
    ax[0, 0].plot(ds.t.values, ds.eps_m.values * 1e9, lw=0.5)
    ax[0, 0].set_xlabel("t [s]")
    ax[0, 0].set_ylabel("eps_m [nm]")
    fig.suptitle(f"Static holding ({_disturbance_label([ds])})")
    return fig
