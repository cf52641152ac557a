"""Figures of the grey-box identification, in the style of [Pechgraber2025] Figs. 6 and 8.

Plot functions take results, draw into ``axes`` when given (else a new
figure, no pyplot state) and return the :class:`matplotlib.figure.Figure`;
the caller saves it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from stagelab.sysid.freqfit import frequency_response
from stagelab.dualstage.iodata import SI_UNITS
from stagelab.errors import StageConfigError
from stagelab.plots.figure import finish, new_figure

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["time_fit_figure", "frequency_fit_figure", "identification_figure"]

_COLORS = ("tab:blue", "tab:red", "tab:green")
_GREY = "0.45"


def time_fit_figure(result: Any, inputs: np.ndarray | None = None, title: str | None = None,
                    axes: Any = None) -> Figure:
    """Measured (coloured) and simulated (grey) outputs over the input steps, like Fig. 6.

    Parameters
    ----------
    result : IdentificationResult
        A time-domain result (``result.t``, ``.measured``, ``.simulated``).
    inputs : ndarray, shape (N, 3), optional
        Actuator forces [N] for the top panel (the record's inputs).
    title : str, optional
    axes : array-like of 3 (4 with ``inputs``) matplotlib Axes, optional
        Draw into these, top to bottom, instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if result.t is None or result.measured is None:
        raise StageConfigError(f"time_fit_figure needs a time-domain IdentificationResult, received the "
                               f"{result.domain!r} domain", "result")
    n_top = 1 if inputs is not None else 0
    fig, grid = new_figure(axes, nrows=3 + n_top, figsize=(8.0, 1.9 * (3 + n_top) + 0.6), sharex=True)
    ax = grid[:, 0]
    t = result.t - result.t[0]
    if inputs is not None:
        for j, name in enumerate(result.model.input_names):
            ax[0].step(t, inputs[:, j], where="post", lw=1.0, color=_COLORS[j], label=name)
        ax[0].set_ylabel("force [N]")
        ax[0].legend(loc="upper right", ncol=3, fontsize=8)
        ax[0].set_title("input force steps ([Pechgraber2025] Fig. 6, top)", fontsize=9)
    scales = {"y1": (1e6, "y1 [um]"), "y2": (1e6, "y2 [um]"), "theta": (1e6, "theta [urad]")}
    for i, name in enumerate(result.model.output_names):
        a = ax[n_top + i]
        s, label = scales.get(name, (1.0, name))
        a.plot(t, result.measured[:, i] * s, color=_COLORS[i % 3], lw=1.2, label=f"{name} measured")
        a.plot(t, result.simulated[:, i] * s, color=_GREY, lw=0.9, ls="--", label="model, fitted")
        a.set_ylabel(label)
        a.legend(loc="upper right", fontsize=8, ncol=2, title=f"NRMSE {result.nrmse.get(name, float('nan')):.2g}", title_fontsize=8)
    ax[-1].set_xlabel("t [s]")
    return finish(fig, axes is None, title or f"grey-box fit, {result.model.label}", fontsize=10)


def frequency_fit_figure(result: Any, title: str | None = None, axes: Any = None) -> Figure:
    """Magnitude of the measured (coloured) and fitted (grey, dotted) FRF channels, like Fig. 8.

    Parameters
    ----------
    result : IdentificationResult
        A frequency-domain result (``result.frd``).
    title : str, optional
    axes : array-like of matplotlib Axes, optional
        One per FRF channel (outputs x inputs, row-major) to draw into instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    frd = result.frd
    if frd is None:
        raise StageConfigError(f"frequency_fit_figure needs a frequency-domain IdentificationResult, received the "
                               f"{result.domain!r} domain", "result")
    Tout = np.eye(frd.G.shape[1]) if frd.output_transform is None else frd.output_transform
    Tin = np.eye(frd.G.shape[2]) if frd.input_transform is None else frd.input_transform
    f_dense = frd.freqs_hz
    Gm = Tout @ frequency_response(result.model, f_dense, result.p, frd.dt) @ Tin
    n_out, n_in = frd.G.shape[1:]
    own = axes is None
    fig, axes = new_figure(axes, nrows=n_out, ncols=n_in, figsize=(10.0, 2.2 * n_out + 0.6), sharex=True)
    mask = np.ones((n_out, n_in), bool) if frd.mask is None else frd.mask
    decoupled_axes = frd.output_transform is not None or frd.input_transform is not None
    for i in range(n_out):
        for j in range(n_in):
            a = axes[i, j]
            if mask[i, j]:
                decoupled = frd.output_transform is not None or frd.input_transform is not None
                color = (_COLORS[i % 3] if i == j else "0.6") if decoupled else _COLORS[(i + j) % 3]
                a.loglog(frd.freqs_hz, np.abs(frd.G[:, i, j]), color=color, lw=1.2, label="measured")
            a.loglog(f_dense, np.abs(Gm[:, i, j]), color="k", lw=1.3, ls=":", label="model, fitted")
            a.set_title(f"G{i + 1}{j + 1}" + (" (decoupled, Eq. (27))" if i == j and frd.output_transform is not None else ""), fontsize=8)
            if j == 0:
                a.set_ylabel(_frf_label(result.model, i, j, decoupled_axes))
            if i == n_out - 1:
                a.set_xlabel("f [Hz]")
    axes[0, 0].legend(fontsize=7, loc="lower left")  # the magnitudes fall with frequency
    return finish(fig, own, title or f"frequency-domain fit, {result.model.label}", fontsize=10)


def _frf_label(model, i: int, j: int, transformed: bool) -> str:
    """``|G| [m/N]`` from the SI units of output i and input j (modal coordinates: SI of the transform)."""
    if transformed:
        return "|G| [SI, modal]"
    out = SI_UNITS.get(model.output_names[i]) if i < len(model.output_names) else None
    inp = SI_UNITS.get(model.input_names[j]) if j < len(model.input_names) else None
    return f"|G| [{out}/{inp}]" if out and inp else "|G|"


def identification_figure(result: Any, inputs: np.ndarray | None = None, title: str | None = None,
                          axes: Any = None) -> Figure:
    """:func:`time_fit_figure` or :func:`frequency_fit_figure`, by the result's domain.

    Parameters
    ----------
    result : IdentificationResult
        A time- or frequency-domain result.
    inputs : ndarray, shape (N, 3), optional
        Actuator forces [N] (time domain only).
    title : str, optional
    axes : array-like of matplotlib Axes, optional
        As the function chosen.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if result.domain == "time":
        return time_fit_figure(result, inputs, title, axes=axes)
    return frequency_fit_figure(result, title, axes=axes)
