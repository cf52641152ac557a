"""Figures of the [Cho2022] design studies (sweeps, parallelism, design, repeatability).

Every function takes results (xarray Datasets, dataclasses) and returns a
:class:`matplotlib.figure.Figure`; nothing is computed here. Titles name the
figure of the paper they reproduce; axes carry units.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

__all__ = [
    "sweep_figure",
    "family_figure",
    "repeatability_figure",
    "waveforms_figure",
    "save",
]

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


def _figure(ncols: int = 1, width: float = 6.4, height: float = 4.4):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), constrained_layout=True)
    axes = [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]
    return fig, axes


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


def sweep_figure(ds, metric: str = "yaw_urad", title: str | None = None):
    """Plot one metric of a sweep.

    One swept dimension: a line. Two: one line per value of the second
    dimension against the first (the style of [Cho2022] Figs. 18-21). More:
    the first two dimensions at the first value of the others. A random
    sweep: the metric against the first drawn parameter.
    """
    fig, (ax,) = _figure()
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
            ax.legend(fontsize="small")
        if cat:
            ax.set_xticks(x, [str(v) for v in ds[dims[0]].values], rotation=30)
        ax.set_xlabel(xl)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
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
    import json

    try:
        fixed = json.loads(ds.attrs.get("fixed", "{}") or "{}")
    except (TypeError, ValueError):
        return []
    return [_shown(ds, k, v) for k, v in sorted(fixed.items())]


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
):
    """Lines of a family of curves (one per label), with the paper's points as markers.

    ``panels`` (``{panel title: curves}``) draws several side-by-side panels
    sharing ``x`` (e.g. the two formulations); ``paper`` is drawn in every panel.
    """
    sets = panels if panels is not None else {title: curves}
    fig, axes = _figure(len(sets))
    for ax, (ptitle, cset) in zip(axes, sets.items()):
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
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2)
    if panels is not None:
        fig.suptitle(title)
    return fig


def waveforms_figure(t: np.ndarray, curves: Mapping[str, np.ndarray], *, title: str, t_unit: str = "ms", y_unit: str = "urad",
                     t_label: str = "time"):
    """Yaw waveforms against time (e.g. [Cho2022] Fig. 23); ``t`` [s], curves [rad]; ``t_label`` names the time origin."""
    fig, (ax,) = _figure()
    ts = 1e3 if t_unit == "ms" else 1.0
    ys = 1e6 if y_unit == "urad" else 1.0
    for label, y in curves.items():
        ax.plot(np.asarray(t) * ts, np.asarray(y) * ys, label=label)
    ax.set_xlabel(f"{t_label} [{t_unit}]")
    ax.set_ylabel(f"yaw angle [{y_unit}]")
    ax.set_title(title, fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return fig


def repeatability_figure(results: Sequence[Any], titles: Sequence[str] | None = None, tolerance_um: float = 1.0):
    """Scatter of the measured points like [Cho2022] Fig. 28 (one panel per result).

    Each result is a :class:`stagelab.lmstage.repeatability.RepeatabilityResult`;
    the deviations of every point from its mean position are overlaid, with
    the +-``tolerance_um`` target box.
    """
    fig, axes = _figure(len(results), width=4.8, height=4.8)
    lim = tolerance_um * 1.5
    for r in results:
        lim = max(lim, float(np.nanmax(np.abs(r.dev_x_um))) * 1.1, float(np.nanmax(np.abs(r.dev_y_um))) * 1.1)
    for k, (ax, r) in enumerate(zip(axes, results)):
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
    fig.suptitle(f"[Cho2022] Fig. 28: {results[0].points} points x {results[0].cycles} cycles (simulated)")
    return fig


def save(fig, path) -> None:
    """Save a figure as PNG (creating the folder), atomically: a killed run leaves
    no half-written PNG under the name asked for."""
    from stagelab.fileio import atomic_save_figure

    atomic_save_figure(fig, path, dpi=120, format="png")
