"""``stagelab sweep|design|repeatability``: the [Cho2022] design studies.

The commands only parse arguments, call :mod:`stagelab.lmstage.studies`,
:mod:`stagelab.lmstage.design` and :mod:`stagelab.lmstage.repeatability`,
and print or write the results.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from stagelab.config import load_stage
from stagelab.cli.common import JsonOption, PlotOption, SetOption, console, handle_errors, option_error, print_table
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.lmstage import STUDY_OPTIONS, yaw_options
from stagelab.cli.progress_option import QuietOption
from stagelab.cli.report_option import HtmlOption
from stagelab.errors import StageConfigError
from stagelab.lmstage import load, pack
from stagelab.lmstage.design import balancing_index, optimise, space_from_table, write_design
from stagelab.lmstage.motion import STUCK_FRACTION, require_drive
from stagelab.lmstage.repeatability import check_track_size, run_repeatability, spec_from_table
from stagelab.lmstage.studies import SIMPLY_SUPPORTED, rail_list, run_study
from stagelab.physics.guides import catalog
from stagelab.progress import task
from stagelab.results import column_unit
from stagelab.sweep import scheduler_address
from stagelab.units import engineering_unit, parse_quantity
from stagelab.plots.lmstage import repeatability_figure
from stagelab.plots.sweep import sweep_figure

__all__ = ["register", "sweep", "design", "repeatability"]

_FORMULATION = typer.Option("newton-euler", "--formulation", help="newton-euler (default) or cho2022 (Eq. 10 as printed).")
_NUMERICS = typer.Option("accurate", "--numerics", help="accurate (default) or cho2022 (the paper's integrator).")


def _fraction(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    try:
        return parse_quantity(float(value), "1", key)  # finite and plausible, as a stage file's number
    except ValueError:
        return parse_quantity(value, "1", key)


def _length(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    return parse_quantity(value, "m", key)


def _damping(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    return parse_quantity(value, "N*s/m", key)


def _check_fixed(stage: str, overrides, fixed: dict, written: dict) -> None:
    """The fixed study values of a sweep, checked before any work as ``stagelab yaw`` checks them (errors name the option)."""
    if not fixed:
        return
    try:
        load(stage, tuple(overrides or ())).with_study(**fixed)
    except StageConfigError as exc:
        if exc.key in STUDY_OPTIONS:
            raise option_error(exc, STUDY_OPTIONS[exc.key], written.get(exc.key)) from None
        raise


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
    seed: Optional[int] = typer.Option(None, "--seed", min=0, help="Seed of the random designs (with --random; default 0)."),
    refine: Optional[bool] = typer.Option(
        None, "--refine/--no-refine",
        help="Integrate every design as stagelab yaw does, step-halving check included (default for grids: cells equal "
        "stagelab yaw bit for bit; --random sweeps default to the fast chunk step, --refine makes them exact too); "
        "--no-refine is about 3x faster and differs by up to 1e-4 relative where stagelab yaw refines.",
    ),
    chunk_size: Optional[int] = typer.Option(None, "--chunk-size", help="Designs per chunk (default: about 1/16 of the sweep, at most 4096)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address tcp://HOST:PORT (default $STAGELAB_SCHEDULER; else in-process).", metavar="ADDR"),
    resume: bool = typer.Option(False, "--resume", help="Reuse the finished chunks of the same sweep; compute only the missing ones."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar for runs over about a second."),
    plot: Optional[Path] = PlotOption,
    json_path: Optional[Path] = JsonOption,
    set_: Optional[List[str]] = SetOption,
    html_dir: Optional[Path] = HtmlOption,
    quiet: bool = QuietOption,
) -> None:
    """Sweep stage or study parameters (grid or seeded random) and write an xarray netCDF file."""
    _sweep(**locals())


def _warn_not_following(ds) -> None:
    """One warning line when some cells' platform does not follow its profile (marked in ``travel_fraction``)."""
    frac = np.asarray(ds["travel_fraction"].values, dtype=float)
    bad = np.isfinite(frac) & (frac < STUCK_FRACTION)
    if bad.any():
        console.print(f"[yellow]warning:[/] in {int(bad.sum())} of {frac.size} cells the platform does not follow its "
                      f"profile (travel_fraction {float(frac[bad].min()):.3g} to {float(frac[bad].max()):.3g} < "
                      f"{STUCK_FRACTION:g}: friction at or above the drive force); their yaw is that of a platform "
                      "standing still", soft_wrap=True)


@handle_errors
def _sweep(stage, grid, out, fo, cm, cs, pa, mu, damping, metric, formulation, numerics, pa_model, random, seed,
           refine, chunk_size, scheduler, resume, progress, plot, json_path, set_, html_dir=None, quiet=False) -> None:
    started = time.time()
    if seed is not None and random is None:
        raise StageConfigError(f"{seed} has no effect without --random (it seeds the random designs)", "--seed")
    seed = 0 if seed is None else seed
    check_outputs(json_path=json_path, plot_path=plot, files={"--out": out}, suffixes={"--out": (".nc",)},
                  inputs={"STAGE": stage})
    model, num = yaw_options(formulation, numerics, pa_model)
    if refine and not num.refines:
        raise StageConfigError(f"the step-halving check is part of --numerics accurate; --numerics {numerics} "
                               "integrates with a fixed step", "--refine")
    metrics = list(metric) if metric else ["yaw_urad", "settling_ms", "yaw_error_um"]
    fixed = _fixed(fo, cm, cs, pa, mu, damping)
    _check_fixed(stage, set_, fixed, {"fo": fo, "cm": cm, "cs": cs, "pa": pa, "mu": mu, "damping": damping})
    try:
        study = run_study(stage, grid, model, num, fixed=fixed, random=random, seed=seed, metrics=metrics,
                          refine=refine, overrides=tuple(set_ or ()), out=out, scheduler=scheduler_address(scheduler),
                          resume=resume, progress=progress, chunk_size=chunk_size)
    except KeyboardInterrupt as exc:  # Ctrl+C or SIGTERM: say where the finished chunks are
        parts = Path(f"{out}.parts")
        if parts.is_dir():
            exc.note = f"the finished chunks are kept in {str(parts)!r}: the same command with --resume goes on"
        raise
    ds, stats = study.dataset, study.stats
    _print_sweep(ds, metrics)
    _warn_not_following(ds)
    console.print(
        f"{stats.n_points} designs in {stats.n_chunks} chunks ({stats.computed_chunks} computed, "
        f"{stats.loaded_chunks} reused) {stats.backend}, {stats.seconds:.2f} s -> {out}"
    )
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
        if ds[metrics[0]].dims == ("design",):
            payload["points"] = {c: ds[c].values.tolist() for c in ds.coords if c != "design"}
    emit(payload, json_path=json_path, plot_path=plot, html_dir=html_dir,
         figure=lambda: _sweep_figure(ds, metrics[0]),
         report=Report(f"Sweep of {ds.attrs.get('stage', stage)}", stages=[load_stage(stage, tuple(set_ or ()))],
                       results=[("Sweep", ds)], errata_keys=["cho2022"], seeds=seed if random else None,
                       started=started))


def _sweep_figure(ds, metric: str):
    """One metric of the sweep, in the style of [Cho2022] Figs. 18-21."""

    return sweep_figure(ds, metric)


def _summary(values: np.ndarray) -> dict:
    v = np.asarray(values, float)
    fin = np.isfinite(v)
    if not fin.any():
        return {"min": None, "max": None, "mean": None, "n_nan": int(v.size)}
    return {"min": float(np.nanmin(v)), "max": float(np.nanmax(v)), "mean": float(np.nanmean(v)), "n_nan": int((~fin).sum())}


def _print_sweep(ds, metrics) -> None:
    """The sweep's metrics: a min/mean/max summary for large or random sweeps, else every cell (units in the headers)."""
    da = ds[metrics[0]]
    if da.dims == ("design",) or da.ndim > 2 or da.size > 400:
        rows = [[m, *(_summary(ds[m].values)[k] for k in ("min", "mean", "max")), _unit(ds, m), _summary(ds[m].values)["n_nan"]]
                for m in metrics]
        print_table(f"sweep of {ds.attrs.get('stage')}", ["metric", "min", "mean", "max", "unit", "NaN cells [-]"], rows)
        return
    for m in metrics:
        da = ds[m]
        if da.ndim == 1:
            (d,) = da.dims
            scale, unit = _coord_unit(ds, d)
            print_table(m, [d, m], [[_coord(v, scale), float(x)] for v, x in zip(ds[d].values, da.values)],
                        units={d: unit, m: _unit(ds, m)})
        else:
            d0, d1 = da.dims
            (s0, u0), (s1, u1) = _coord_unit(ds, d0), _coord_unit(ds, d1)
            cols = [f"{d0} \\ {d1}"] + [str(_coord(v, s1)) for v in ds[d1].values]
            rows = [[_coord(v, s0)] + [float(x) for x in da.values[i]] for i, v in enumerate(ds[d0].values)]
            print_table(f"{m} [{_unit(ds, m)}] over {d0} [{u0}] x {d1} [{u1}]", cols, rows,
                        units={cols[0]: u0, "*": _unit(ds, m)})


def _unit(ds, name: str) -> str:
    """The unit of a sweep variable or coordinate: its ``units`` attribute, else what its name states ('-': a fraction)."""
    unit = str(ds[name].attrs.get("units") or column_unit(name) or "-")
    return "-" if unit in ("1", "") else unit


def _coord_unit(ds, name: str) -> tuple[float, str]:
    """Factor and unit to show a coordinate in (``pa`` in m -> µm)."""
    values = ds[name].values
    if values.dtype.kind not in "fi":
        return 1.0, ""
    return engineering_unit(values, _unit(ds, name))


def _coord(v, scale: float = 1.0):
    return v if isinstance(v, str) else float(f"{float(v) * scale:.12g}")


def _range(value: Optional[str], unit: str, key: str) -> Optional[tuple[float, float]]:
    """``"LO:HI"`` with units (``"-150 mm:150 mm"``) or a single value (``"0.4 m"``) -> (lo, hi) [SI]."""
    if value is None:
        return None
    parts = value.split(":")
    if len(parts) > 2 or not all(p.strip() for p in parts):
        raise StageConfigError(f"expected LO:HI (e.g. '-150 mm:150 mm') or one value, got {value!r}", key)

    def one(text: str) -> float:
        try:
            number = float(text)
        except ValueError:
            return parse_quantity(text.strip(), unit, key)
        return parse_quantity(number, unit, key)

    vals = [one(p) for p in parts]
    return (vals[0], vals[-1])


def _mass(value: Optional[str], key: str) -> Optional[float]:
    if value is None:
        return None
    try:
        number = float(value)
    except ValueError:
        return parse_quantity(value, "kg", key)
    return parse_quantity(number, "kg", key)


def _guides(specs: Optional[List[str]], n_rails: int) -> Optional[tuple]:
    if not specs:
        return None
    allowed = tuple(catalog()) + (SIMPLY_SUPPORTED,)
    out = [list(allowed) for _ in range(n_rails)]
    for spec in specs:
        name, _, body = spec.partition("=")
        name = name.strip().lower()
        if not name.startswith("rail") or not name[4:].isdigit() or not 1 <= int(name[4:]) <= n_rails:
            raise StageConfigError(f"--guides {spec!r}: expected railN=MODEL,MODEL with N in 1..{n_rails}", "--guides")
        models = [m.strip() for m in body.split(",") if m.strip()]
        if not models:
            raise StageConfigError(f"--guides {spec!r}: no guide model given", "--guides")
        out[int(name[4:]) - 1] = models
    return tuple(tuple(m) for m in out)


def design(
    stage: str = typer.Argument(..., help="Bundled stage name or a stage TOML file (may carry a [design] table)."),
    budget: Optional[str] = typer.Option(None, "--budget", help="Largest balancing mass (e.g. '30 kg'); default: twice the current one."),
    region_y: Optional[str] = typer.Option(None, "--region-y", help="Where the balancing mass may be mounted, LO:HI in y (e.g. '0.2 m:0.4475 m') or one position."),
    guides: Optional[List[str]] = typer.Option(None, "--guides", help="Allowed models of a rail: rail2=HSR20L,simply_supported (repeatable; default: the whole catalogue + simply_supported)."),
    moving_mass: Optional[str] = typer.Option(None, "--moving-mass", help="Mass travelling on the platform (the y-stage), e.g. '13.5 kg'."),
    stroke: Optional[str] = typer.Option(None, "--stroke", help="Its lateral travel about its position, LO:HI (e.g. '-150 mm:150 mm')."),
    moving: Optional[str] = typer.Option(None, "--moving", help="Name of the point mass that travels (default: only its first moment moves)."),
    pa: Optional[str] = typer.Option(None, "--pa", help="Parallelism error of the rail under block 4 (e.g. '10 um'); default the stage's."),
    formulation: str = _FORMULATION,
    numerics: str = _NUMERICS,
    pa_model: Optional[str] = typer.Option(None, "--pa-model", help="physical (default) or paper (cho2022 only)."),
    out: Optional[Path] = typer.Option(None, "--out", help="Stage TOML of the optimised design (default: NAME-design.toml here, never replaced without --force).", metavar="FILE.toml"),
    force: bool = typer.Option(False, "--force", help="Replace an existing NAME-design.toml (the default --out)."),
    json_path: Optional[Path] = JsonOption,
    set_: Optional[List[str]] = SetOption,
    html_dir: Optional[Path] = HtmlOption,
    quiet: bool = QuietOption,
) -> None:
    """Balancing weight and guide design: minimise the worst-case yaw-induced error ([Cho2022] Table 11)."""
    _design(**locals())


@handle_errors
def _design(stage, budget, region_y, guides, moving_mass, stroke, moving, pa, formulation, numerics, pa_model, out,
            json_path, set_, html_dir=None, quiet=False, force=False) -> None:
    started = time.time()
    check_outputs(json_path=json_path, files={"--out": out}, suffixes={"--out": (".toml",)}, inputs={"STAGE": stage})
    model, num = yaw_options(formulation, numerics, pa_model)
    doc = load_stage(stage, tuple(set_ or ()))
    st = load(doc)
    path = Path(out) if out is not None else Path(f"{st.name}-design.toml")
    if out is None and path.exists() and not force:
        raise StageConfigError(f"{str(path)!r} exists (an earlier design); pass --force to replace it, or --out FILE.toml "
                               "to write elsewhere", "--out")
    check_outputs(json_path=json_path, files={"--out": path}, inputs={"STAGE": stage})
    space = space_from_table(
        st,
        st.study_tables.get("design"),
        budget=_mass(budget, "--budget"),
        region_y=_range(region_y, "m", "--region-y"),
        guides=_guides(guides, len(rail_list(st))),
        moving_mass=_mass(moving_mass, "--moving-mass"),
        stroke=_range(stroke, "m", "--stroke"),
        moving=moving,
        pa=_length(pa, "--pa"),
        written={"region_y": region_y, "moving_mass": moving_mass, "stroke": stroke, "moving": moving,
                 "budget": budget, "pa": pa},
    )
    require_drive(pack(st, model, num), f"{st.name} as given")  # before the search prints or computes anything
    n_combos = int(np.prod([len(g) for g in space.guides]))
    console.print(f"[dim]{n_combos} guide combination(s), balancing mass 0..{space.budget:g} kg, "
                  f"{len(space.stroke_positions())} stroke position(s), {formulation}[/]")
    with task(f"design ({n_combos} guide combination(s))", total=n_combos, counts="combination"):
        res = optimise(st, space, model, num)
    write_design(res, path, st.name, document=doc)
    row = res.table11_row()
    rail_names = [name for name, _ in rail_list(st)]
    t11 = print_table(
        "[Cho2022] Table 11 row of the optimised design",
        ["axis", "length [mm]", "width [mm]", "l/w [-]", "balancing weight [kg]", "FO [%]", "yaw error [um]"],
        [[row["axis"], row["length_mm"], row["width_mm"], row["l_w"], row["balancing_weight_kg"], row["fo_pct"],
          f"+-{row['yaw_error_um']:.4g}"]],
    )
    versus = print_table(
        "design vs the stage as given",
        ["", "balancing [kg]", "at y [mm]", "guides", "worst-case yaw error [um]", "worst case in", "CM range [%]"],
        [
            ["as given", res.baseline["balancing_mass_kg"], res.baseline["balancing_y_m"] * 1e3, ", ".join(res.baseline["guides"]),
             res.baseline["yaw_error_um"], res.baseline["worst_phase"],
             f"{res.baseline['cm_range'][0] * 100:.3g}..{res.baseline['cm_range'][1] * 100:.3g}"],
            ["optimum", res.balancing_mass, res.balancing_y * 1e3, ", ".join(res.guides), res.yaw_error * 1e6, res.worst_phase,
             f"{res.cm_range[0] * 100:.3g}..{res.cm_range[1] * 100:.3g}"],
        ],
    )
    console.print(f"wrote {path} (check: stagelab yaw {path}" + (f" --formulation {formulation})" if formulation != "newton-euler" else ")"))
    payload = {
        "stage": st.name,
        "formulation": formulation,
        "numerics": numerics,
        "yaw_error_um": res.yaw_error * 1e6,
        "baseline_yaw_error_um": res.baseline_yaw_error * 1e6,
        "balancing_mass_kg": res.balancing_mass,
        "balancing_y_m": res.balancing_y,
        "guides": dict(zip(rail_names, res.guides)),
        "design_file": str(path),
        "worst_phase": res.worst_phase,
        "worst_stroke_m": res.worst_stroke,
        "cm_range": list(res.cm_range),
        "table11_row": row,
        "baseline": res.baseline,
        "space": {
            "budget_kg": space.budget, "region_y_m": list(space.region_y), "moving_mass_kg": space.moving_mass,
            "stroke_m": list(space.stroke), "pa_m": space.pa, "guides": [list(g) for g in space.guides],
        },
        "candidates": res.candidates,
    }
    # the report: the tables printed, every candidate, the stage as given and the written design
    emit(payload, json_path=json_path, html_dir=html_dir,
         report=Report(f"Design of {st.name}", stages=[doc, path],
                       results=[t11, versus, ("Candidates (best design of each guide combination)", res.candidates)],
                       errata_keys=["cho2022/table 11"], started=started))


# ---------------------------------------------------------------------------
# repeatability
# ---------------------------------------------------------------------------
def repeatability(
    stage: str = typer.Argument(..., help="Bundled stage name or a stage TOML file (may carry a [repeatability] table)."),
    cycles: Optional[int] = typer.Option(None, "--cycles", help="Repetitions of the track (default 25)."),
    points: Optional[int] = typer.Option(None, "--points", help="Points of the track (default 15, Fig. 27)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the random effects (same seed, same numbers)."),
    no_balancing: bool = typer.Option(False, "--no-balancing", help="Remove the balancing weight (Fig. 28a)."),
    moving_mass: Optional[str] = typer.Option(None, "--moving-mass", help="Mass moved by the y rows of the track (the y-stage)."),
    formulation: str = _FORMULATION,
    numerics: str = _NUMERICS,
    plot: Optional[Path] = typer.Option(None, "--plot", help="PNG of the scatter without and with the balancing weight side by side (Fig. 28).", metavar="PATH"),
    json_path: Optional[Path] = JsonOption,
    set_: Optional[List[str]] = SetOption,
    html_dir: Optional[Path] = HtmlOption,
    quiet: bool = QuietOption,
) -> None:
    """Monte Carlo of the 15-point x 25-cycle repeatability test ([Cho2022] Figs. 27-28)."""
    _repeatability(**locals())


#: [repeatability] key -> the option that sets it.
_REPEATABILITY_OPTIONS = {"repeatability.cycles": "--cycles", "repeatability.points": "--points",
                          "repeatability.moving_mass": "--moving-mass"}


def _repeatability_spec(st, cycles, points, moving_mass):
    """The track of the stage's [repeatability] table with the options applied (an option's error names the option)."""
    given = {"--cycles": cycles, "--points": points, "--moving-mass": moving_mass}
    try:
        spec = spec_from_table(st.study_tables.get("repeatability"), cycles=cycles, points=points,
                               moving_mass=_mass(moving_mass, "--moving-mass"))
        check_track_size(spec, len(st.blocks))
        return spec
    except StageConfigError as exc:
        option = _REPEATABILITY_OPTIONS.get(exc.key or "")
        if option is not None and given[option] is not None:
            raise option_error(exc, option, str(given[option])) from None
        raise


@handle_errors
def _repeatability(stage, cycles, points, seed, no_balancing, moving_mass, formulation, numerics, plot, json_path, set_,
                   html_dir=None, quiet=False) -> None:
    started = time.time()
    check_outputs(json_path=json_path, plot_path=plot, inputs={"STAGE": stage})
    model, num = yaw_options(formulation, numerics, None)
    st = load(stage, tuple(set_ or ()))
    spec = _repeatability_spec(st, cycles, points, moving_mass)
    ib = balancing_index(st)
    weight = st.platform.point_masses[ib].mass if ib is not None else 0.0
    with task(f"repeatability ({spec.points} points x {spec.cycles} cycles)", delay=0):
        res = run_repeatability(st, spec, model, num, seed=seed, balancing=not no_balancing and weight > 0)
        results = {res.balancing: res}
        if plot is not None and weight > 0:
            results[not res.balancing] = run_repeatability(st, spec, model, num, seed=seed, balancing=no_balancing)
    title = f"repeatability of {st.name}: {spec.points} points x {spec.cycles} cycles, seed {seed} ({formulation})"
    table = _repeatability_table(title, results, weight)
    payload = {"stage": st.name, **res.to_json()}
    if weight <= 0:
        payload["balancing_weight"] = NO_WEIGHT
    if len(results) == 2:
        other = results[not res.balancing]
        payload["with_balancing" if other.balancing else "without_balancing"] = other.to_json()
    # the Fig. 28 figure needs both cases: computed when --plot asks for it, and then in the report too
    if weight > 0:
        figure = (lambda: _repeatability_figure([results[False], results[True]])) if len(results) == 2 else None
    else:
        figure = lambda: _repeatability_figure([res], titles=["no balancing weight"],  # noqa: E731
                                               title=f"{st.name}: {spec.points} points x {spec.cycles} cycles")
    emit(payload, json_path=json_path, plot_path=plot, html_dir=html_dir, figure=figure,
         report=Report(f"Repeatability of {st.name}", stages=[load_stage(stage, tuple(set_ or ()))], results=[table],
                       errata_keys=["cho2022/figs. 27-28"], seeds=seed, started=started))


#: What a stage without a balancing point mass (or with mass 0) reports instead of a with/without comparison.
NO_WEIGHT = "the stage has no balancing weight: nothing to compare with and without"


def _repeatability_table(title: str, results: dict, weight: float):
    """The sigma and range of each case run; one row and a note when the stage has no balancing weight."""
    rows = []
    for bal in (False, True):
        if bal in results:
            r = results[bal]
            label = "none" if weight <= 0 else ("with" if bal else "without")
            rows.append([label, r.balancing_mass_kg, r.sigma_x_um, r.sigma_y_um, r.range_x_um,
                         r.range_y_um, r.sigma_level_x, r.sigma_level_y])
    caption = (f"sigma level = +-{results[next(iter(results))].spec.tolerance * 1e6:g} um tolerance / sigma; "
               + (f"{NO_WEIGHT} ([Cho2022] Fig. 28 compares a stage with and without one)" if weight <= 0 else
                  "[Cho2022]: x 1.62 -> 5.51, y 3.68 -> 3.21 (without -> with)"))
    return print_table(
        title,
        ["balancing weight", "mass [kg]", "sigma x [um]", "sigma y [um]", "range x [um]", "range y [um]",
         "sigma level x [-]", "sigma level y [-]"],
        rows,
        caption=caption,
    )


def _repeatability_figure(results, titles=None, title=None):
    """[Cho2022] Fig. 28: the scatter without and with the balancing weight (one panel when there is none)."""
    return repeatability_figure(results, titles=titles, title=title)


def register(app: typer.Typer) -> None:
    """Add ``sweep``, ``design`` and ``repeatability`` to the ``stagelab`` app."""
    app.command("sweep")(sweep)
    for name in ("design", "repeatability"):
        if name in globals():
            app.command(name)(globals()[name])
