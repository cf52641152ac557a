"""Figures of a fixed controller's robustness and of its sensitivity functions (take results, return a Figure).

:func:`robustness_figure` draws a :func:`stagelab.dualstage.robustness` Dataset:
phase-margin histograms per regime, the phase margin against each uncertain
parameter, the gain-margin histogram and the spread of eps_m.
:func:`sensitivity_figure` draws :class:`stagelab.dualstage.closed_loop.Sensitivities`:
``|S|`` and ``|T|`` with their peaks, the loop's Bode magnitude and phase,
and its Nyquist curve with the circle of the modulus margin.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from stagelab.plots.control import CHANNEL_COLORS
from stagelab.plots.figure import GRID, finish, legend_beside, new_figure

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["robustness_figure", "sensitivity_figure"]

_MARKERS = {"stiction": "o", "sliding": "^"}
_LABELS = {"phase_margin_deg": "phase margin [deg]", "gain_margin_db": "gain margin [dB]",
           "crossover_hz": "crossover [Hz]", "modulus_margin": "modulus margin [-]"}


def _hist(ax, ds, var: str, regime: str | None) -> None:
    for ch in ds["channel"].values.tolist():
        regs = [regime] if regime else ds["regime"].values.tolist()
        x = np.concatenate([ds[var].sel(regime=r, channel=ch).values for r in regs])
        x = x[np.isfinite(x)]
        if x.size:
            ax.hist(x, bins=min(30, max(5, x.size // 4)), histtype="step", lw=1.4, color=CHANNEL_COLORS.get(ch),
                    label=ch)
    ax.set_xlabel(_LABELS[var])
    ax.set_ylabel("samples")
    ax.set_title(regime or "both regimes", fontsize=9)
    ax.grid(True, **GRID)


def robustness_figure(ds: Any, axes: Any = None) -> Figure:
    """Margins over the drawn plants and the spread of eps_m.

    Parameters
    ----------
    ds : xarray.Dataset
        :meth:`stagelab.dualstage.robustness.RobustnessResult.to_dataset`.
    axes : array-like of matplotlib Axes, optional
        ``3 * max(2, k)`` axes (``k`` uncertain parameters), row-major: phase-margin histograms
        (stiction, sliding); phase margin against each parameter; gain-margin histogram and
        eps_m (or the crossover histogram without a simulation).

    Returns
    -------
    matplotlib.figure.Figure
    """
    params = [k for k in ds.coords if ds.coords[k].dims == ("sample",) and k != "sample"]
    ncols = max(2, len(params))
    fig, ax = new_figure(axes, nrows=3, ncols=ncols, figsize=(4.0 * ncols, 9.5))
    for col, reg in enumerate(ds["regime"].values.tolist()[:2]):
        _hist(ax[0, col], ds, "phase_margin_deg", reg)
    for col, name in enumerate(params):
        a = ax[1, col]
        x = ds[name].values
        for reg in ds["regime"].values.tolist():
            for ch in ds["channel"].values.tolist():
                a.plot(x, ds["phase_margin_deg"].sel(regime=reg, channel=ch).values, _MARKERS.get(reg, "."),
                       ms=3, alpha=0.5, color=CHANNEL_COLORS.get(ch), label=f"{ch}, {reg}")
        unit = ds[name].attrs.get("units", "")
        a.set_xlabel(f"{name} [{unit}]" if unit else name)
        a.set_ylabel("phase margin [deg]")
        a.grid(True, **GRID)
    _hist(ax[2, 0], ds, "gain_margin_db", None)
    if "eps_m_rms_um" in ds:
        eps = ds["eps_m_rms_um"].values
        eps = eps[np.isfinite(eps)]
        ax[2, 1].hist(eps, bins=min(30, max(5, eps.size // 4)), color="tab:gray")
        ax[2, 1].set_xlabel("eps_m rms [um]")
        ax[2, 1].set_ylabel("samples")
        ax[2, 1].grid(True, **GRID)
        ax[2, 1].set_title(f"closed-loop traverse at {1e3 * float(ds.attrs.get('simulate_velocity_m_s', 0)):g} mm/s",
                           fontsize=9)
    else:
        _hist(ax[2, 1], ds, "crossover_hz", None)
    for r in range(3):
        for c in range(ncols):
            if not ax[r, c].has_data():
                ax[r, c].set_axis_off()
    legend_beside(ax[0, 1], [*ax[0], *ax[2]], fontsize=7)  # the channels of the histograms, in every row
    legend_beside(ax[1, ncols - 1], ax[1], fontsize=6)  # the margins may stand anywhere over the parameters
    stable = 100.0 * float(np.mean(ds["stable"].values))
    return finish(fig, axes is None, f"Fixed controller on {ds.sizes['sample']} drawn plants "
                                     f"({ds.attrs.get('uncertainty', '')}): {stable:.1f} % MIMO stable")


def sensitivity_figure(sens: Any, axes: Any = None) -> Figure:
    """``|S|``, ``|T|`` with their peaks, Bode of ``L`` and its Nyquist curve, per channel.

    Parameters
    ----------
    sens : Sensitivities
        :func:`stagelab.dualstage.closed_loop.sensitivities`.
    axes : 2 x 2 array-like of matplotlib Axes, optional
        ``|S|`` and ``|T|``; ``|L|``; ``arg L``; Nyquist of ``L``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_figure(axes, nrows=2, ncols=2, figsize=(11, 8))
    f = sens.f_hz
    theta = np.linspace(0.0, 2.0 * np.pi, 361)
    for i, ch in enumerate(sens.channels):
        c = CHANNEL_COLORS.get(ch)
        L, S, T = sens.L[i], sens.S[i], sens.T[i]
        pk = sens.peaks[ch]
        ax[0, 0].loglog(f, np.abs(S), color=c, lw=1.4, label=f"|S| {ch}: Ms {pk['Ms']:.2f} @ {pk['Ms_hz']:.0f} Hz")
        ax[0, 0].loglog(f, np.abs(T), color=c, lw=1.0, ls="--", label=f"|T| {ch}: Mt {pk['Mt']:.2f} @ {pk['Mt_hz']:.0f} Hz")
        ax[0, 0].plot([pk["Ms_hz"]], [pk["Ms"]], "o", color=c, ms=5)
        ax[0, 0].plot([pk["Mt_hz"]], [pk["Mt"]], "s", color=c, ms=4)
        ax[0, 1].loglog(f, np.abs(L), color=c, lw=1.4, label=f"|L| {ch}")
        if np.isfinite(pk["crossover_hz"]):
            ax[0, 1].axvline(pk["crossover_hz"], color=c, lw=0.6, alpha=0.6)
        ax[1, 0].semilogx(f, np.degrees(np.unwrap(np.angle(L))), color=c, lw=1.2)
        ax[1, 1].plot(L.real, L.imag, color=c, lw=1.2, label=ch)
        ax[1, 1].plot(L.real, -L.imag, color=c, lw=0.6, alpha=0.4)
        mm = 1.0 / pk["Ms"]
        ax[1, 1].plot(-1.0 + mm * np.cos(theta), mm * np.sin(theta), color=c, lw=0.6, ls=":")
    ax[0, 0].set_ylabel("|S|, |T| [-]")
    ax[0, 1].axhline(1.0, color="gray", lw=0.8)
    ax[0, 1].set_ylabel("|L| [-]")
    ax[1, 0].axhline(-180.0, color="gray", lw=0.8)
    ax[1, 0].set_ylabel("arg L [deg]")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xlabel("frequency [Hz]")
        a.grid(True, which="both", **GRID)
    ax[1, 1].plot([-1.0], [0.0], "k+", ms=10)
    ax[1, 1].set_xlim(-3.0, 1.5)
    ax[1, 1].set_ylim(-2.5, 2.5)
    ax[1, 1].set_aspect("equal", adjustable="box")
    ax[1, 1].set_xlabel("Re L")
    ax[1, 1].set_ylabel("Im L")
    ax[1, 1].set_title("Nyquist (dotted: |1 + L| = 1/Ms)", fontsize=9)
    ax[1, 1].grid(True, **GRID)
    ax[0, 0].legend(fontsize=6, loc="lower center")  # |S| rises and |T| falls around the crossover
    ax[1, 1].legend(fontsize=7, loc="center left")  # the curves close in on -1 from the right
    return finish(fig, axes is None, f"Sensitivity of the channel loops, {sens.regime} regime ({sens.stage})")
