"""Figures of the dual-stage control design (take results, return a matplotlib Figure).

:func:`decoupled_plant_figure` is Fig. 8 of [Pechgraber2025]: the decoupled
plant ``G = (s^2 I + s D' + K_dec)^-1`` per regime, diagonal in colour,
cross-coupling (through ``D'``) faint in the colour of its row.
:func:`loops_figure` shows plant, controller and loop per channel. Both
draw into ``axes`` when given (else a new figure) and return the Figure.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from stagelab.plots.figure import GRID, finish, new_figure

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["decoupled_plant_figure", "loops_figure", "CHANNEL_COLORS"]

CHANNEL_COLORS = {"yaw": "tab:blue", "pitch": "tab:red", "translation": "tab:olive"}


def decoupled_plant_figure(data: dict, axes: Any = None) -> Figure:
    """Fig. 8-style Bode plot of the decoupled plant, both regimes.

    Parameters
    ----------
    data : dict
        Output of :func:`stagelab.dualstage.control.loops.bode_data`.
    axes : 2 x 2 array-like of matplotlib Axes, optional
        Draw into these (rows: magnitude, phase; columns: stiction, sliding)
        instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude and phase of each decoupled channel, one column per regime.
    """
    f = data["f_hz"]
    names = data["channels"]
    fig, ax = new_figure(axes, nrows=2, ncols=2, figsize=(10, 6), sharex=True, sharey="row")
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
        ax[0, col].grid(True, which="both", **GRID)
        ax[1, col].grid(True, which="both", **GRID)
    ax[0, 0].set_ylabel("magnitude [s^2] (unit modal mass)")
    ax[1, 0].set_ylabel("phase [deg]")
    ax[0, 0].legend(fontsize=8, loc="lower left")  # the magnitudes fall with frequency, as in loops_figure
    return finish(fig, axes is None, "Decoupled plant (cross-coupling faint), cf. [Pechgraber2025] Fig. 8")


def _loop_phase_deg(L, f, fc):
    """Unwrapped phase of ``L`` [deg], shifted by whole turns so that it lies in (-360, 0] at ``fc``."""
    ph = np.degrees(np.unwrap(np.angle(L)))
    if np.isfinite(fc):
        at = np.interp(np.log(fc), np.log(f), ph)
        ph = ph - 360.0 * np.ceil(at / 360.0)
    return ph


def loops_figure(data: dict, analysis: Any = None, axes: Any = None) -> Figure:
    """Bode plots of plant, controller and loop per channel and regime (cf. Fig. 8).

    Rows: decoupled plant ``|G_ij|`` (diagonal in colour, cross-coupling through
    ``D'`` faint in the colour of its row, as in Fig. 8), controller ``|C_i|``,
    loop ``|L_i| = |C_i G_ii|`` with the crossover marked, and ``arg L_i``
    (unwrapped, -180 deg line; the phase margin is the distance to it at the
    crossover).

    Parameters
    ----------
    data : dict
        Output of :func:`~stagelab.dualstage.control.loops.bode_data`.
    analysis : LoopAnalysis, optional
        Marks each channel's crossover and phase margin.
    axes : 4 x 2 array-like of matplotlib Axes, optional
        Draw into these (rows: plant, controller, loop, loop phase; columns:
        stiction, sliding) instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        Plant, controller, loop and loop-phase rows; one column per regime.
    """
    f = data["f_hz"]
    names = data["channels"]
    fig, ax = new_figure(axes, nrows=4, ncols=2, figsize=(11, 11), sharex=True, sharey="row")
    kind = f"discrete, fs = {data['fs_hz']:g} Hz" if data.get("discrete") else "continuous"
    for col, reg in enumerate(("stiction", "sliding")):
        d = data[reg]
        G = d["G"]
        for i, ni in enumerate(names):
            for j in range(len(names)):
                if i != j:
                    ax[0, col].loglog(f, np.abs(G[:, i, j]), color=CHANNEL_COLORS.get(ni, "gray"), alpha=0.25, lw=0.8)
        same_c = all(np.allclose(d["C"][0], d["C"][i]) for i in range(len(names)))
        for i, n in enumerate(names):
            c = CHANNEL_COLORS.get(n)
            ax[0, col].loglog(f, np.abs(G[:, i, i]), color=c, lw=1.5, label=f"G{i + 1}{i + 1} ({n})")
            if i == 0 or not same_c:
                ax[1, col].loglog(f, np.abs(d["C"][i]), color="k" if same_c else c, lw=1.2,
                                  label="C (all channels)" if same_c else f"C ({n})")
            ax[2, col].loglog(f, np.abs(d["L"][i]), color=c, lw=1.4, label=f"L ({n})")
            fc = math.nan
            if analysis is not None:
                m = analysis.margins[reg][n]
                fc = m.crossover_hz
                if np.isfinite(fc):
                    ax[2, col].axvline(fc, color=c, lw=0.6, alpha=0.6)
                    ax[3, col].plot([fc], [-180.0 + m.phase_margin_deg], "o", color=c, ms=4)
            ax[3, col].semilogx(f, _loop_phase_deg(d["L"][i], f, fc), color=c, lw=1.2)
        ax[2, col].axhline(1.0, color="gray", lw=0.8)
        ax[3, col].axhline(-180.0, color="gray", lw=0.8)
        ax[0, col].set_title(f"{reg} regime ({kind})")
        ax[3, col].set_xlabel("frequency [Hz]")
        for a in ax[:, col]:
            a.grid(True, which="both", **GRID)
    ax[0, 0].set_ylabel("|G| plant [s^2] (unit modal mass)")
    ax[1, 0].set_ylabel("|C| controller [1/s^2]")
    ax[2, 0].set_ylabel("|L| loop [-]")
    ax[3, 0].set_ylabel("arg L [deg]")
    ax[3, 0].set_ylim(-540, 90)
    for r in range(3):
        ax[r, 0].legend(fontsize=7, loc="lower left")
    return finish(fig, axes is None,
                  "Decoupled plant (cross-coupling faint), controller and loop, cf. [Pechgraber2025] Fig. 8")
