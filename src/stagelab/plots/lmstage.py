"""Figures of the [Cho2022] LM-guide stage: yaw responses and the design studies.

Every function takes results (:class:`~stagelab.lmstage.results.YawResult`,
xarray Datasets, dataclasses), draws into ``ax`` / ``axes`` when given (else
a new figure from :func:`stagelab.plots.figure.new_figure`) and returns the
:class:`matplotlib.figure.Figure`; nothing is computed here. Titles name the
figure of the paper they reproduce; axes carry units.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np

from stagelab.lmstage.results import YawResult
from stagelab.plots.figure import GRID, finish, legend_beside, new_figure, single_axes

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = [
    "yaw_response_figure",
    "family_figure",
    "repeatability_figure",
    "design_figure",
    "waveforms_figure",
    "settling_figure",
]


def yaw_response_figure(
    results: YawResult | Sequence[YawResult],
    labels: Sequence[str] | None = None,
    title: str | None = None,
    band: bool = True,
    ax: Any = None,
) -> Figure:
    """Yaw [urad] against time [ms] (Figs. 10/12), with the settling band around the converged yaw.

    Parameters
    ----------
    results : YawResult or sequence of YawResult
        Responses to draw.
    labels : sequence of str, optional
        Legend entries.
    title : str, optional
        Figure title (label the source: paper figure reproduced, or stagelab prediction).
    band : bool
        Draw the +-band around the converged yaw and mark the settling time of the first result.
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The yaw response with its settling band.
    """
    if isinstance(results, YawResult):
        results = [results]
    fig, ax = single_axes(ax, figsize=(7.0, 4.2))
    for i, r in enumerate(results):
        label = labels[i] if labels else f"{r.stage.name} ({r.formulation}, {r.numerics})"
        ax.plot(r.t * 1e3, r.theta * 1e6, lw=1.0, label=label)
    r0 = results[0]
    if band:
        y0 = r0.yaw * 1e6
        b = r0.band * 1e6
        ax.axhspan(y0 - b, y0 + b, color="0.85", zorder=0, label=f"band +-{b:g} urad")
        if np.isfinite(r0.settling_time) and r0.settling_time > 0:
            ax.axvline(r0.settling_time * 1e3, color="k", ls="--", lw=0.8, label=f"settling {r0.settling_time * 1e3:.1f} ms")
        ax.axvline(r0.t_conv * 1e3, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("yaw angle [urad]")
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, loc="upper right")  # the yaw settles at 0 or below in the deceleration: a free corner
    ax.set_title(title or f"stagelab: yaw of {r0.stage.name} ({r0.formulation}, numerics {r0.numerics})", fontsize=9)
    return fig



def settling_figure(results: Mapping[str, YawResult], *, title: str, ylim_urad: tuple[float, float] | None = None,
                    ax: Any = None) -> Figure:
    """Yaw up to the end of the acceleration with each run's settling band and time ([Cho2022] Fig. 12).

    Parameters
    ----------
    results : mapping of label -> YawResult
        The runs, one line each (e.g. one per formulation).
    title : str
        Axes title (name the paper figure reproduced).
    ylim_urad : (float, float), optional
        Yaw range shown [urad] (the zoom of Fig. 12).
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        One curve per result, with the settling band.
    """
    fig, ax = single_axes(ax)
    for label, r in results.items():
        keep = r.t <= r.t_conv + 1e-12
        (line,) = ax.plot(r.t[keep] * 1e3, r.theta[keep] * 1e6, label=f"{label}: settling {r.settling_time * 1e3:.1f} ms")
        ax.axhspan((r.yaw - r.band) * 1e6, (r.yaw + r.band) * 1e6, color=line.get_color(), alpha=0.15)
        ax.axvline(r.settling_time * 1e3, color=line.get_color(), ls="--", lw=1)
    if ylim_urad is not None:
        ax.set_ylim(*ylim_urad)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("yaw angle [urad]")
    ax.set_title(title, fontsize="medium")
    ax.grid(True, **GRID)
    ax.legend(fontsize="small", loc="upper right")  # the overshoot is on the left, the band at mid height
    return fig


def family_figure(
    x: Sequence[float],
    curves: Mapping[str, Sequence[float]],
    *,
    xlabel: str,
    ylabel: str,
    title: str,
    paper: Mapping[str, Sequence[float]] | None = None,
    paper_x: Sequence[float] | None = None,
    panels: Mapping[str, Mapping[str, Sequence[float]]] | None = None,
    axes: Any = None,
) -> Figure:
    """Lines of a family of curves (one per label), with the paper's points as markers.

    Parameters
    ----------
    x : sequence of float
        Abscissa of every curve (in the unit of ``xlabel``).
    curves : mapping of label -> sequence of float
        The curves (in the unit of ``ylabel``), one panel.
    xlabel, ylabel, title : str
        Axis labels with units, and the title.
    paper : mapping of label -> sequence of float, optional
        The paper's points, drawn as open markers in the colour of their curve, in every panel.
    paper_x : sequence of float, optional
        Abscissa of the paper's points (default ``x``).
    panels : mapping of panel title -> curves, optional
        Several side-by-side panels sharing ``x`` (e.g. the two formulations), instead of ``curves``.
    axes : sequence of matplotlib Axes, optional
        One axes per panel to draw into instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per set of curves, with the paper's points.
    """
    sets = panels if panels is not None else {title: curves}
    fig, grid = new_figure(axes, ncols=len(sets), figsize=(6.4 * len(sets), 4.4))
    for ax, (ptitle, cset) in zip(grid.flat, sets.items()):
        colours = {}
        for label, y in cset.items():
            (line,) = ax.plot(x, y, "-", label=f"{label}")
            colours[label] = line.get_color()
        if paper:
            px = x if paper_x is None else paper_x
            for label, y in paper.items():
                ax.plot(px, y, "o", mfc="none", color=colours.get(label, "k"), label=f"{label} (paper)")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(ptitle if panels is not None else title, fontsize="medium")
        ax.grid(True, **GRID)
    legend_beside(grid.flat[len(sets) - 1], grid.flat[:len(sets)], fontsize="x-small")
    return finish(fig, axes is None and panels is not None, title)


def waveforms_figure(t: np.ndarray, curves: Mapping[str, np.ndarray], *, title: str, t_unit: str = "ms",
                     y_unit: str = "urad", t_label: str = "time", ax: Any = None) -> Figure:
    """Yaw waveforms against time (e.g. [Cho2022] Fig. 23).

    Parameters
    ----------
    t : ndarray
        Time [s].
    curves : mapping of label -> ndarray
        Yaw angles [rad], one curve per label.
    title : str
        Axes title.
    t_unit, y_unit : {"ms", "s"}, {"urad", "rad"}
        Units of the axes.
    t_label : str
        Names the time origin (e.g. "time from the start of deceleration").
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The curves against time.
    """
    fig, ax = single_axes(ax)
    ts = 1e3 if t_unit == "ms" else 1.0
    ys = 1e6 if y_unit == "urad" else 1.0
    for label, y in curves.items():
        ax.plot(np.asarray(t) * ts, np.asarray(y) * ys, label=label)
    ax.set_xlabel(f"{t_label} [{t_unit}]")
    ax.set_ylabel(f"yaw angle [{y_unit}]")
    ax.set_title(title, fontsize="medium")
    ax.grid(True, **GRID)
    legend_beside(ax, fontsize="small")
    return fig


def repeatability_figure(results: Sequence[Any], titles: Sequence[str] | None = None, tolerance_um: float = 1.0,
                         axes: Any = None, title: str | None = None) -> Figure:
    """Scatter of the measured points like [Cho2022] Fig. 28 (one panel per result).

    The deviations of every point from its mean position are overlaid, with
    the +-``tolerance_um`` target box.

    Parameters
    ----------
    results : sequence of RepeatabilityResult
        From :func:`stagelab.lmstage.repeatability.run_repeatability`, one panel each.
    titles : sequence of str, optional
        Panel titles (default: with / without balancing weight).
    tolerance_um : float
        Half width of the target box [um].
    axes : sequence of matplotlib Axes, optional
        One axes per result to draw into instead of a new figure.
    title : str, optional
        Figure title (default: the [Cho2022] Fig. 28 comparison it reproduces).

    Returns
    -------
    matplotlib.figure.Figure
        One scatter panel per result.
    """
    fig, grid = new_figure(axes, ncols=len(results), figsize=(4.8 * len(results), 4.8))
    lim = tolerance_um * 1.5
    for r in results:
        lim = max(lim, float(np.nanmax(np.abs(r.dev_x_um))) * 1.1, float(np.nanmax(np.abs(r.dev_y_um))) * 1.1)
    for k, (ax, r) in enumerate(zip(grid.flat, results)):
        for i in range(r.dev_x_um.shape[0]):
            ax.plot(r.dev_x_um[i], r.dev_y_um[i], ".", ms=4, alpha=0.7)
        t = tolerance_um
        ax.plot([-t, t, t, -t, -t], [-t, -t, t, t, -t], "k--", lw=1, label=f"+-{t:g} um target")
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        ax.set_xlabel("x deviation [um]")
        ax.set_ylabel("y deviation [um]")
        name = titles[k] if titles else ("with balancing weight" if r.balancing else "without balancing weight")
        ax.set_title(
            f"{name}\nsigma x {r.sigma_x_um:.3f} um ({r.sigma_level_x:.2f} sigma), "
            f"y {r.sigma_y_um:.3f} um ({r.sigma_level_y:.2f} sigma)",
            fontsize="small",
        )
        ax.legend(fontsize="x-small", loc="lower left")
    return finish(fig, axes is None,
                  title or f"[Cho2022] Fig. 28: {results[0].points} points x {results[0].cycles} cycles (simulated)")


def design_figure(result: Any, ax: Any = None) -> Figure:
    """Worst-case yaw error of the best design of every guide combination ([Cho2022] Table 11 analysis).

    Parameters
    ----------
    result : DesignResult
        From :func:`stagelab.lmstage.design.optimise`; the stage as given is the dashed line.
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The worst-case error of each guide combination.
    """
    fig, ax = single_axes(ax)
    feasible = [c for c in result.candidates if c.get("feasible")]
    names = [", ".join(c["guides"]) for c in feasible]
    ax.bar(np.arange(len(feasible)), [c["yaw_error_um"] for c in feasible], color="0.6")
    ax.axhline(result.baseline_yaw_error * 1e6, color="k", ls="--", lw=1, label="stage as given")
    ax.set_xticks(np.arange(len(feasible)), names, rotation=30, ha="right", fontsize="small")
    ax.set_ylabel("worst-case yaw-induced error [um]")
    ax.grid(True, axis="y", **GRID)
    legend_beside(ax, fontsize="small")  # the bars may stand anywhere
    ax.set_title(f"design of {result.stage.name} ({result.formulation}): best balancing weight per guide combination",
                 fontsize="medium")
    return fig
