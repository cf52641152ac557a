"""Figures of the dual-stage simulation in the style of [Pechgraber2025] Figs. 10-12.

Plot functions take simulation results (xarray Datasets from
:func:`stagelab.dualstage.sim.simulate.simulate`), draw into ``ax`` / ``axes``
when given (else a new figure) and return the matplotlib Figure; they never
compute the simulation.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from stagelab.plots.figure import finish, new_figure, single_axes
from stagelab.signals import highpass, psd, spatial_psd

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["steps_figure", "traverse_figure", "spectra_figure", "static_hold_figure", "friction_figure"]

_UM = 1e6


def _shade(ax, ds):
    info = ds.attrs.get("trajectory_info")
    if not info:
        return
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


def steps_figure(ds: Any, axes: Any = None) -> Figure:
    """Fast steps of the decoupled coordinates (Fig. 10): nu and references, and the motion errors.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``steps`` run of :func:`stagelab.dualstage.sim.simulate.simulate`.
    axes : 2 array-like of matplotlib Axes, optional
        Draw into these (nu, relative error) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_figure(axes, nrows=2, figsize=(9, 6), sharex=True)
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
    return finish(fig, axes is None, f"[Pechgraber2025] Fig. 10 (simulated, {_disturbance_label([ds])}): steps of "
                  "the decoupled coordinates, stiction regime")


def traverse_figure(ds: Any, spindle: Any = None, hp_fc: float = 0.5, axes: Any = None) -> Figure:
    """Traverse (Fig. 11): y_d and gamma, position errors, eps_m (DS, and SD if given), actuator forces.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``traverse`` run of :func:`stagelab.dualstage.sim.simulate.simulate`.
    spindle : xarray.Dataset, optional
        The spindle-drive run of the same traverse (adds a panel).
    hp_fc : float
        Corner of the high-pass applied to the spindle-drive error [Hz].
    axes : array-like of 4 (5 with ``spindle``) matplotlib Axes, optional
        Draw into these, top to bottom, instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    n = 4 if spindle is None else 5
    fig, ax = new_figure(axes, nrows=n, figsize=(10, 2.0 * n + 1), sharex=True)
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
    return finish(fig, axes is None,
                  f"[Pechgraber2025] Fig. 11 (simulated, {_disturbance_label(runs)}): {v * 1e3:.0f} mm/s traverse")


def spectra_figure(datasets: Sequence[Any], key: str = "eps_m", axes: Any = None) -> Figure:
    """PSD and CAS of eps_m over temporal (left) and spatial (right) frequency (Fig. 12).

    The legend gives each run's rms over the measurement phase. The CAS ends
    slightly below it where the error is not stationary: at 100 mm/s the
    regime cross-fade runs 0.8 s into the measurement phase (docs/errata.md),
    and Welch's Hann-windowed segments weight that start less (CAS 12.05 um
    against 12.30 um rms).

    Parameters
    ----------
    datasets : sequence of xarray.Dataset
        Traverse runs, one line each.
    key : str
        Data variable whose spectra are drawn [m].
    axes : 2 x 2 array-like of matplotlib Axes, optional
        Draw into these (rows: PSD, CAS; columns: temporal, spatial) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    datasets = list(datasets)
    fig, ax = new_figure(axes, nrows=2, ncols=2, figsize=(11, 7))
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
    ax[0, 0].legend(fontsize=8, loc="lower left")  # the PSD falls with frequency above the disturbance lines
    return finish(fig, axes is None,
                  f"[Pechgraber2025] Fig. 12 (simulated, {_disturbance_label(datasets)}): PSD and CAS of eps_m")


def static_hold_figure(ds: Any, ax: Any = None) -> Figure:
    """Static holding: eps_m over time.

    Parameters
    ----------
    ds : xarray.Dataset
        A ``static`` run of :func:`stagelab.dualstage.sim.simulate.simulate`.
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    own = ax is None
    fig, ax = new_figure(ax, figsize=(9, 3))
    ax[0, 0].plot(ds.t.values, ds.eps_m.values * 1e9, lw=0.5)
    ax[0, 0].set_xlabel("t [s]")
    ax[0, 0].set_ylabel("eps_m [nm]")
    return finish(fig, own, f"Static holding ({_disturbance_label([ds])})")


def friction_figure(data: Mapping[str, Any], ax: Any = None) -> Figure:
    """Static friction of a cart against its velocity ([Pechgraber2025] Fig. 5, Eq. (22)).

    Parameters
    ----------
    data : mapping
        ``{"v": velocity [m/s], "F": friction force [N], "params": {"r_c", "r_s", "r_v", "v0"},
        "source": provenance of the values}``, as
        :func:`stagelab.reproduce.pechgraber2025_model.friction_curve` returns it.
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = single_axes(ax, figsize=(5, 3.2))
    pos = data["v"] > 0
    neg = data["v"] < 0
    ax.plot(data["v"][pos] * 1e3, data["F"][pos], "C0")  # the two branches: no vertical line through v = 0
    ax.plot(data["v"][neg] * 1e3, data["F"][neg], "C0")
    prm = data["params"]
    ax.set_xlabel("cart velocity v [mm/s]")
    ax.set_ylabel("friction force F_r [N]")
    ax.set_title(f"[Pechgraber2025] Eq. (22), {data['source']} values: r_c = {prm['r_c']:g} N, "
                 f"r_s = {prm['r_s']:g} N,\nr_v = {prm['r_v']:g} N s/m, v0 = {prm['v0'] * 1e3:g} mm/s", fontsize=8)
    ax.axhline(0, color="0.7", lw=0.5)
    ax.axvline(0, color="0.7", lw=0.5)
    return fig
