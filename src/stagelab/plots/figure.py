"""The one figure factory of :mod:`stagelab.plots`.

Every plot function of the package gets its figure and axes from
:func:`new_figure`: a :class:`matplotlib.figure.Figure` built directly (no
pyplot state, no backend chosen: the figure saves through any format's
canvas and shows in a notebook as it is), with constrained layout, or the
axes a caller passes in (``ax=`` / ``axes=``), so a figure of stagelab can be
one panel of the user's own figure.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from stagelab.errors import StageConfigError

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["new_figure", "single_axes", "finish", "legend_beside", "GRID"]

#: Grid style of every panel (light, behind the data), as in the papers' figures.
GRID = {"alpha": 0.3}


def new_figure(
    ax: Any = None,
    *,
    nrows: int = 1,
    ncols: int = 1,
    figsize: tuple[float, float] = (6.4, 4.4),
    sharex: bool | str = False,
    sharey: bool | str = False,
) -> tuple[Figure, np.ndarray]:
    """A new figure with a grid of axes, or the figure of the axes given.

    Parameters
    ----------
    ax : Axes or array-like of Axes, optional
        Draw into these axes instead (``nrows * ncols`` of them, in row-major
        order); the figure returned is theirs.
    nrows, ncols : int
        Panels of the grid.
    figsize : (float, float)
        Size of a new figure [in].
    sharex, sharey : bool or {"row", "col", "all", "none"}
        Shared axes of a new figure (as :meth:`matplotlib.figure.Figure.subplots`).

    Returns
    -------
    fig : matplotlib.figure.Figure
        The new figure, or the one holding ``ax``.
    axes : ndarray of Axes, shape (nrows, ncols)
        Always two-dimensional.

    Raises
    ------
    StageConfigError
        When ``ax`` holds another number of axes than ``nrows * ncols``.
    """
    if ax is not None:
        axes = np.asarray(ax, dtype=object)
        if axes.size != nrows * ncols:
            raise StageConfigError(
                f"expected {nrows * ncols} axes ({nrows} x {ncols}) for this figure, received {axes.size}", "axes")
        axes = axes.reshape(nrows, ncols)
        return axes.flat[0].figure, axes
    from matplotlib.figure import Figure  # matplotlib only when a figure is drawn (import cost ~0.5 s)

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=sharex, sharey=sharey, squeeze=False)
    return fig, axes


def single_axes(ax: Any = None, *, figsize: tuple[float, float] = (6.4, 4.4)) -> tuple[Figure, Any]:
    """One panel: a new figure with one axes, or the figure of the axes given.

    Parameters
    ----------
    ax : Axes, optional
        Draw into this axes instead.
    figsize : (float, float)
        Size of a new figure [in].

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes
    """
    fig, axes = new_figure(ax, figsize=figsize)
    return fig, axes[0, 0]


def legend_beside(ax: Any, axes: Any = None, **legend_kw: Any) -> Any:
    """The legend to the right of ``ax``, top-aligned: outside the data, wherever the curves run.

    Every legend of :mod:`stagelab.plots` has a fixed place: a corner the curves of the figure
    leave free, or this one where their shape depends on the data. Matplotlib's ``loc="best"``
    (its default) searches the positions against every data point each time the figure is
    drawn (about 0.4 s for a yaw response of 48,001 points).

    Parameters
    ----------
    ax : Axes
        The panel the legend stands beside.
    axes : iterable of Axes, optional
        Panels whose entries it lists (default ``ax``'s); an entry is listed once per label.
    **legend_kw
        Passed to :meth:`matplotlib.axes.Axes.legend` (``fontsize``, ``ncol``, ...).

    Returns
    -------
    matplotlib.legend.Legend
    """
    entries: dict = {}
    for a in ([ax] if axes is None else list(np.ravel(np.asarray(axes, dtype=object)))):
        for handle, label in zip(*a.get_legend_handles_labels()):
            entries.setdefault(label, handle)
    return ax.legend(list(entries.values()), list(entries), loc="upper left", bbox_to_anchor=(1.02, 1.0),
                     borderaxespad=0.0, **legend_kw)


def finish(fig: Figure, own: bool, title: str | None = None, **title_kw: Any) -> Figure:
    """Give a figure the plot made itself its title (``fig.suptitle``); leave a caller's figure untitled.

    Parameters
    ----------
    fig : Figure
        The figure drawn into.
    own : bool
        True when :func:`new_figure` created it (no ``ax``/``axes`` given).
    title : str, optional
        The figure title.

    Returns
    -------
    Figure
        ``fig``.
    """
    if own and title:
        fig.suptitle(title, **title_kw)
    return fig
