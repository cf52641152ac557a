"""Figures of the dual-stage control design (take results, return a matplotlib Figure).

:func:`plot_decoupled_plant` is Fig. 8 of [Pechgraber2025]: the decoupled
plant ``G = (s^2 I + s D' + K_dec)^-1`` per regime, diagonal in colour,
cross-coupling (through ``D'``) faint in the colour of its row.
:func:`plot_loops` shows plant, controller and loop per channel.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_decoupled_plant", "plot_loops", "CHANNEL_COLORS"]

CHANNEL_COLORS = {"yaw": "tab:blue", "pitch": "tab:red", "translation": "tab:olive"}


def _figure(nrows, ncols, **kw):
    from matplotlib.figure import Figure

    fig = Figure(figsize=kw.pop("figsize", (10, 6)), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=True, squeeze=False, **kw)
    return fig, axes


def plot_decoupled_plant(data: dict):
    """Fig. 8-style Bode plot of the decoupled plant, both regimes.

    Parameters
    ----------
    data : dict
        Output of :func:`stagelab.dualstage.controller.bode_data`.
    """
    f = data["f_hz"]
    names = data["channels"]
    fig, ax = _figure(2, 2, sharey="row")
    for col, reg in enumerate(("stiction", "sliding")):
        G = data[reg]["G"]
        for i, ni in enumerate(names):
            for j, nj in enumerate(names):
                if i == j:
                    continue
                ax[0, col].loglog(f, np.abs(G[:, i, j]), color=CHANNEL_COLORS.get(ni, "gray"), alpha=0.25, lw=0.8)
        for i, ni in enumerate(names):
            c = CHANNEL_COLORS.get(ni, None)
            ax[0, col].loglog(f, np.abs(G[:, i, i]), color=c, lw=1.6, label=f"G{i + 1}{i + 1} ({ni})")
            ax[1, col].semilogx(f, np.degrees(np.unwrap(np.angle(G[:, i, i]))), color=c, lw=1.6)
        ax[0, col].set_title(f"{reg} regime")
        ax[1, col].set_xlabel("frequency [Hz]")
        ax[0, col].grid(True, which="both", alpha=0.3)
        ax[1, col].grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("magnitude [m/N per unit modal mass]")
    ax[1, 0].set_ylabel("phase [deg]")
    ax[0, 0].legend(fontsize=8)
    fig.suptitle("Decoupled plant (cross-coupling faint), cf. [Pechgraber2025] Fig. 8")
    return fig


def plot_loops(data: dict, analysis=None):
    """Plant diagonal, controller and loop magnitude per channel and regime.

    Parameters
    ----------
    data : dict
        Output of :func:`~stagelab.dualstage.controller.bode_data`.
    analysis : LoopAnalysis, optional
        Marks each channel's crossover.
    """
    f = data["f_hz"]
    names = data["channels"]
    fig, ax = _figure(2, 2, sharey="row")
    for col, reg in enumerate(("stiction", "sliding")):
        d = data[reg]
        for i, n in enumerate(names):
            c = CHANNEL_COLORS.get(n)
            ax[0, col].loglog(f, np.abs(d["L"][i]), color=c, lw=1.5, label=f"L ({n})")
            ax[0, col].loglog(f, np.abs(d["G"][:, i, i]) * 1e5, color=c, lw=0.8, ls=":")
            ax[1, col].semilogx(f, np.degrees(np.angle(d["L"][i])), color=c, lw=1.2)
            if analysis is not None:
                fc = analysis.margins[reg][n].crossover_hz
                if np.isfinite(fc):
                    ax[0, col].axvline(fc, color=c, lw=0.6, alpha=0.6)
        ax[0, col].loglog(f, np.abs(d["C"][0]) * 1e-5, color="k", lw=0.8, ls="--", label="C x 1e-5")
        ax[0, col].axhline(1.0, color="gray", lw=0.6)
        ax[1, col].axhline(-180.0, color="gray", lw=0.6)
        kind = f"discrete, fs = {data['fs_hz']:g} Hz" if data.get("discrete") else "continuous"
        ax[0, col].set_title(f"{reg} ({kind})")
        ax[1, col].set_xlabel("frequency [Hz]")
        for a in ax[:, col]:
            a.grid(True, which="both", alpha=0.3)
    ax[0, 0].set_ylabel("|L|   (dotted: |G_ii| x 1e5)")
    ax[1, 0].set_ylabel("arg L [deg]")
    ax[0, 0].legend(fontsize=8)
    return fig
