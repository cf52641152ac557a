"""Figures of yaw responses in the style of [Cho2022] Figs. 10 and 12.

Plot functions take results and return a matplotlib Figure (Agg backend);
they never compute the model.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from stagelab.lmstage.simulate import YawResult

__all__ = ["yaw_response_figure"]


def yaw_response_figure(
    results: YawResult | Sequence[YawResult],
    labels: Sequence[str] | None = None,
    title: str | None = None,
    band: bool = True,
):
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

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    if isinstance(results, YawResult):
        results = [results]
    fig = Figure(figsize=(7.0, 4.2), constrained_layout=True)
    ax = fig.add_subplot()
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
    ax.legend(fontsize=8)
    ax.set_title(title or f"stagelab: yaw of {r0.stage.name} ({r0.formulation}, numerics {r0.numerics})", fontsize=9)
    return fig
