"""Figures of parameter sweeps: one metric over one or two swept dimensions.

Axis labels carry the units of the swept parameters (FO, CM, CS in %, PA in um,
damping in N s/mm, ...); like every plot function here, :func:`sweep_figure` takes
``ax=`` and returns the Figure.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any

import numpy as np

from stagelab.plots.figure import GRID, legend_beside, single_axes

if TYPE_CHECKING:  # matplotlib is imported only when a figure is drawn
    from matplotlib.figure import Figure

__all__ = ["sweep_figure"]


_LABELS = {
    "fo": ("FO", "%", 100.0),
    "cm": ("CM", "%", 100.0),
    "cs": ("CS", "%", 100.0),
    "pa": ("PA", "um", 1e6),
    "mu": ("mu", "-", 1.0),
    "damping": ("damping", "N s/mm", 1e-3),
    "width": ("width w", "mm", 1e3),
    "length": ("length l", "mm", 1e3),
    "aspect": ("l/w", "-", 1.0),
    "acceleration": ("acceleration", "m/s^2", 1.0),
    "t_acc": ("acceleration time", "ms", 1e3),
}
_METRICS = {
    "yaw_urad": "convergence yaw angle [urad]",
    "settling_ms": "settling time [ms]",
    "yaw_error_um": "yaw-induced error [um]",
    "yaw_dec_urad": "yaw at the end of deceleration [urad]",
    "peak_urad": "peak |yaw| [urad]",
}


def _axis_label(name: str) -> tuple[str, float]:
    if name in _LABELS:
        label, unit, scale = _LABELS[name]
        return f"{label} [{unit}]", scale
    if name.endswith("_mass"):
        return f"{name} [kg]", 1.0
    if name.endswith("_x") or name.endswith("_y"):
        return f"{name} [mm]", 1e3
    return name, 1.0


def _values(ds, dim: str) -> tuple[np.ndarray, str, float, bool]:
    vals = ds[dim].values
    if vals.dtype.kind in "US":
        return np.arange(len(vals)), dim, 1.0, True
    label, scale = _axis_label(dim)
    return vals * scale, label, scale, False


def sweep_figure(ds: Any, metric: str = "yaw_urad", title: str | None = None, ax: Any = None) -> Figure:
    """Plot one metric of a sweep.

    One swept dimension: a line. Two: one line per value of the second
    dimension against the first (the style of [Cho2022] Figs. 18-21). More:
    the first two dimensions at the first value of the others. A random
    sweep: the metric against the first drawn parameter.

    Parameters
    ----------
    ds : xarray.Dataset
        Result of :func:`stagelab.lmstage.studies.run_study`.
    metric : str
        Data variable to draw (e.g. ``"yaw_urad"``).
    title : str, optional
        Axes title; default names the stage, formulation and the fixed parameters.
    ax : matplotlib Axes, optional
        Draw into this axes instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        The metric over the swept parameter(s).
    """
    fig, ax = single_axes(ax)
    ylabel = _METRICS.get(metric, metric)
    da = ds[metric]
    notes = _fixed_text(ds)
    if da.dims == ("design",):
        names = [c for c in ds.coords if c != "design" and ds[c].dims == ("design",)]
        if names:
            x, xl, _, cat = _values(ds, names[0])
            ax.plot(x, da.values, ".", ms=3)
            ax.set_xlabel(xl)
        else:
            ax.plot(da.values, ".", ms=3)
            ax.set_xlabel("design")
    else:
        dims = list(da.dims)
        if len(dims) > 2:
            for d in dims[2:]:  # the slice shown is named in the title
                notes.append(f"{_shown(ds, d, ds[d].values[0])} (1st of {ds.sizes[d]})")
            da = da.isel({d: 0 for d in dims[2:]})
            dims = dims[:2]
        x, xl, _, cat = _values(ds, dims[0])
        if len(dims) == 1:
            ax.plot(x, da.values, "o-")
        else:
            for j, v in enumerate(ds[dims[1]].values):
                ax.plot(x, da.isel({dims[1]: j}).values, "o-", label=_shown(ds, dims[1], v))
            legend_beside(ax, fontsize="small")
        if cat:
            ax.set_xticks(x, [str(v) for v in ds[dims[0]].values], rotation=30)
        ax.set_xlabel(xl)
    ax.set_ylabel(ylabel)
    ax.grid(True, **GRID)
    stage = ds.attrs.get("stage", "")
    if title is None:
        title = f"sweep of {stage} ({ds.attrs.get('formulation', '')}, numerics {ds.attrs.get('numerics', '')})"
        if notes:
            title += "\n" + ", ".join(notes)
    ax.set_title(title, fontsize="medium")
    return fig


def _shown(ds, dim: str, value) -> str:
    """``"CS = 20 %"``: a coordinate value in the units of the axis labels."""
    if isinstance(value, (str, np.str_)):
        return f"{dim} = {value}"
    label, scale = _axis_label(dim)
    name, _, unit = label.partition(" [")
    unit = unit.rstrip("]")
    return f"{name} = {float(value) * scale:.4g}" + (f" {unit}" if unit and unit != "-" else "")


def _fixed_text(ds) -> list[str]:
    """The parameters a sweep held fixed (Dataset attribute ``fixed``), as ``"FO = 80 %"``."""
    try:
        fixed = json.loads(ds.attrs.get("fixed", "{}") or "{}")
    except (TypeError, ValueError):
        return []
    return [_shown(ds, k, v) for k, v in sorted(fixed.items())]
