"""``stagelab sweep|design|repeatability``: the [Cho2022] design studies.

The commands only parse arguments, call :mod:`stagelab.lmstage.studies`,
:mod:`stagelab.lmstage.design` and :mod:`stagelab.lmstage.repeatability`,
and print or write the results.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from .common import JsonOption, PlotOption, SetOption, console, handle_errors, print_table, write_json

__all__ = ["register", "sweep", "design", "repeatability"]

_FORMULATION = typer.Option("newton-euler", "--formulation", help="newton-euler (default) or cho2022 (Eq. 10 as printed).")
_NUMERICS = typer.Option("accurate", "--numerics", help="accurate (default) or cho2022 (the paper's integrator).")


def _fraction(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    from ..units import parse_quantity

    try:
        return float(value)
    except ValueError:
        return parse_quantity(value, "1", key)


def _length(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    from ..units import parse_quantity

    return parse_quantity(value, "m", key)


def _damping(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    from ..units import parse_quantity

    return parse_quantity(value, "N*s/m", key)


def _fixed(fo, cm, cs, pa, mu, damping) -> dict:
    out = {
        "fo": _fraction(fo, "--fo"),
        "cm": _fraction(cm, "--cm"),
        "cs": _fraction(cs, "--cs"),
        "pa": _length(pa, "--pa"),
        "mu": _fraction(mu, "--mu"),
        "damping": _damping(damping, "--damping"),
    }
    return {k: v for k, v in out.items() if v is not None}


# ---------------------------------------------------------------------------
# sweep
# ---------------------------------------------------------------------------
def sweep(
    stage: str = typer.Argument(..., help="Bundled stage name (stagelab stage list) or a stage TOML file."),
    grid: List[str] = typer.Option(
        ..., "--grid", help="NAME=VALUES: cm=0,0.2,0.4 | cs=0:1:0.2 (inclusive) | pa=0:20um:5um | rail2_guide=HSR20,simply_supported. Repeatable."
    ),
    out: Path = typer.Option(..., "--out", help="netCDF file of the results (written atomically).", metavar="FILE.nc"),
    fo: Optional[str] = typer.Option(None, "--fo", help="Fixed force offset FO (fraction, 0.8 = 80 %)."),
    cm: Optional[str] = typer.Option(None, "--cm", help="Fixed centre of mass CM (fraction)."),
    cs: Optional[str] = typer.Option(None, "--cs", help="Fixed centre of stiffness CS (fraction)."),
    pa: Optional[str] = typer.Option(None, "--pa", help="Fixed parallelism error PA (length, e.g. '10 um')."),
    mu: Optional[str] = typer.Option(None, "--mu", help="Fixed friction coefficient."),
    damping: Optional[str] = typer.Option(None, "--damping", help="Fixed lateral damping (e.g. '10 N*s/mm')."),
    metric: Optional[List[str]] = typer.Option(
        None, "--metric", help="yaw_urad, settling_ms, yaw_error_um, yaw_dec_urad, peak_urad (repeatable; default the first three)."
    ),
    formulation: str = _FORMULATION,
    numerics: str = _NUMERICS,
    pa_model: Optional[str] = typer.Option(None, "--pa-model", help="physical (default, as stagelab yaw) or paper (k4 PA with moment arm w as [Cho2022] Table 9; cho2022 formulation only)."),
    random: Optional[int] = typer.Option(None, "--random", help="Draw N seeded random designs instead of a grid (NAME=LO:HI uniform, lists choose)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the random designs."),
    chunk_size: Optional[int] = typer.Option(None, "--chunk-size", help="Designs per chunk (default: about 1/16 of the sweep, at most 4096)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address tcp://HOST:PORT (default $STAGELAB_SCHEDULER; else in-process).", metavar="ADDR"),
    resume: bool = typer.Option(False, "--resume", help="Reuse the finished chunks of the same sweep; compute only the missing ones."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar for runs over about a second."),
    plot: Optional[Path] = PlotOption,
    json_path: Optional[Path] = JsonOption,
    set_: Optional[List[str]] = SetOption,
) -> None:
    """Sweep stage or study parameters (grid or seeded random) and write an xarray netCDF file."""
    _sweep(**locals())


@handle_errors
def _sweep(stage, grid, out, fo, cm, cs, pa, mu, damping, metric, formulation, numerics, pa_model, random, seed,
           chunk_size, scheduler, resume, progress, plot, json_path, set_) -> None:
    from ..lmstage.studies import run_study
    from ..sweep import scheduler_address

    metrics = list(metric) if metric else ["yaw_urad", "settling_ms", "yaw_error_um"]
    ds, stats = run_study(
        stage,
        grid,
        fixed=_fixed(fo, cm, cs, pa, mu, damping),
        random=random,
        seed=seed,
        metrics=metrics,
        formulation=formulation,
        numerics=numerics,
        pa_model=pa_model,
        overrides=tuple(set_ or ()),
        out=out,
        scheduler=scheduler_address(scheduler),
        resume=resume,
        progress=progress,
        chunk_size=chunk_size,
        return_stats=True,
    )
    _print_sweep(ds, metrics)
    console.print(
        f"{stats.n_points} designs in {stats.n_chunks} chunks ({stats.computed_chunks} computed, "
        f"{stats.loaded_chunks} reused) {stats.backend}, {stats.seconds:.2f} s -> {out}"
    )
    if plot is not None:
        from ..plots_lmstage import save, sweep_figure

        save(sweep_figure(ds, metrics[0]), plot)
        console.print(f"wrote {plot}")
    if json_path is not None:
        payload = {
            "stage": ds.attrs.get("stage"),
            "formulation": formulation,
            "numerics": numerics,
            "pa_model": ds.attrs.get("pa_model"),
            "dims": list(ds[metrics[0]].dims),
            "shape": list(ds[metrics[0]].shape),
            "coords": {d: ds[d].values.tolist() for d in ds[metrics[0]].dims if d != "design"},
            "metrics": {m: _summary(ds[m].values) for m in metrics},
            "out": str(out),
            "n_designs": stats.n_points,
            "computed_chunks": stats.computed_chunks,
            "loaded_chunks": stats.loaded_chunks,
            "backend": stats.backend,
            "seconds": stats.seconds,
        }
        if stats.n_points <= 10000:
            payload["values"] = {m: ds[m].values.tolist() for m in metrics}
        write_json(json_path, payload)
        console.print(f"wrote {json_path}")


def _summary(values: np.ndarray) -> dict:
    v = np.asarray(values, float)
    fin = np.isfinite(v)
    if not fin.any():
        return {"min": None, "max": None, "mean": None, "n_nan": int(v.size)}
    return {"min": float(np.nanmin(v)), "max": float(np.nanmax(v)), "mean": float(np.nanmean(v)), "n_nan": int((~fin).sum())}


def _print_sweep(ds, metrics) -> None:
    da = ds[metrics[0]]
    if da.dims == ("design",) or da.ndim > 2 or da.size > 400:
        rows = [[m, *(_summary(ds[m].values)[k] for k in ("min", "mean", "max", "n_nan"))] for m in metrics]
        print_table(f"sweep of {ds.attrs.get('stage')}", ["metric", "min", "mean", "max", "n_nan"], rows)
        return
    for m in metrics:
        da = ds[m]
        if da.ndim == 1:
            d = da.dims[0]
            print_table(m, [d, m], [[_coord(v), float(x)] for v, x in zip(ds[d].values, da.values)])
        else:
            d0, d1 = da.dims
            cols = [f"{d0} \\ {d1}"] + [str(_coord(v)) for v in ds[d1].values]
            rows = [[_coord(v)] + [float(x) for x in da.values[i]] for i, v in enumerate(ds[d0].values)]
            print_table(f"{m} [{da.attrs.get('units', '')}]", cols, rows)


def _coord(v):
    return v if isinstance(v, str) else float(v)


def register(app: typer.Typer) -> None:
    """Add ``sweep``, ``design`` and ``repeatability`` to the ``stagelab`` app."""
    app.command("sweep")(sweep)
    for name in ("design", "repeatability"):
        if name in globals():
            app.command(name)(globals()[name])
