"""``stagelab dualstage experiment|simulate-data|simulate-frf|identify``: grey-box identification.

[Pechgraber2025] Section 4 (Fig. 6) and Section 5.3 (Fig. 8). Registered on
the ``dualstage`` Typer group by ``register(group)``. The commands only parse
arguments, call :mod:`stagelab.dualstage.identify` and friends, and print or
write the results.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer
from rich.markup import escape

from stagelab import sysid
from stagelab.config import load_stage
from stagelab.dualstage import identify as idf
from stagelab.dualstage.control.modal import modal_decoupling
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.dualstage.identify_nonlinear import simulate_record_nonlinear
from stagelab.dualstage.loader import load
from stagelab.dualstage.iodata import FRD_CHANNELS, FRD_COMMENT, read_record, write_csv, write_netcdf
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.params import IDENT_PARAM_NAMES
from stagelab.errors import StageConfigError
from stagelab.memory import check_allocation
from stagelab.linear.frd import is_frd_file, read_frd, write_frd_csv, write_frd_netcdf
from stagelab.progress import task
from stagelab.sysid.leastsq import check_start, resolve_free
from stagelab.sysid.results import MIN_FIT_PERCENT, format_value
from stagelab.units import parse_quantity
from stagelab.cli.common import (DualSetOption, JsonOption, PlotOption, atomic_write_bytes, check_input_file, console,
                                 err_console,
                                 handle_errors, print_table)
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.progress_option import QuietOption
from stagelab.cli.report_option import HtmlOption
from stagelab.plots.sysid import identification_figure

__all__ = ["register", "experiment", "simulate_data", "simulate_frf", "identify"]

#: Suffixes of the record and FRD files written: CSV or netCDF.
_RECORD_SUFFIXES = (".csv", ".nc")

_STAGE = typer.Argument("pechgraber2025", help="Bundled stage name or path to a dualstage TOML file.")


def _quantity(text: str, unit: str, key: str) -> float:
    return parse_quantity(text, unit, key)


def _noise(text: str) -> float:
    """``--noise`` [m]: a standard deviation, so not negative."""
    n = _quantity(text, "m", "--noise")
    if n < 0:
        raise StageConfigError(f"expected a non-negative noise level (a standard deviation), got {text!r}", "--noise")
    return n


def _load(stage: str, overrides):
    doc = load_stage(stage, list(overrides or ()))
    return doc, load(doc)


@handle_errors
def _experiment(stage, overrides, out, dt, step, lead, safety, json_path, html_dir):
    started = time.time()
    check_outputs(json_path=json_path, files={"--out": out}, suffixes={"--out": (".csv",)}, inputs={"STAGE": stage})
    doc, st = _load(stage, overrides)
    dt_s, step_s, lead_s = _quantity(dt, "s", "--dt"), _quantity(step, "s", "--step"), _quantity(lead, "s", "--lead")
    if not dt_s > 0:
        raise StageConfigError(f"expected a positive sample time, got {dt!r}", key="--dt")
    if not step_s > 10 * dt_s:
        raise StageConfigError(f"expected a step longer than 10 samples (10 x {dt}), got {step!r}", key="--step")
    if not lead_s >= 0:
        raise StageConfigError(f"expected a non-negative lead time, got {lead!r}", key="--lead")
    if dt_s > 0:  # 12 levels after the lead; per sample the forces, the record and its CSV line
        check_allocation((lead_s + 12 * step_s) / dt_s, 200, f"the step sequence ({dt} steps)", "--dt",
                         noun="samples")
    exp = step_experiment(st, dt=dt_s, step_duration=step_s, lead=lead_s, safety=safety)
    write_csv(exp.record, out, units={"y1": "um"})
    payload = exp.to_json()
    a = exp.amplitudes
    table = print_table(
        f"step experiment for {st.name} ([Pechgraber2025] Fig. 6)",
        ["generalised force", "amplitude", "unit"],
        [["f_y1", float(a[0]), "N"], ["f_y2", float(a[1]), "N"], ["f_theta", float(a[2]), "N m"]],
        caption=(
            f"peak cart force {exp.peak_cart_force:.3g} N <= {safety:g} x r_s = {safety * exp.stiction_force:.3g} N "
            f"(r_s {st.source('friction.r_s')}); peak actuator force {exp.peak_actuator_force:.3g} N "
            f"(F_max {exp.F_max:g} N, {st.source('F_max')}); {exp.record.n_samples} samples"
        ),
    )
    console.print(f"wrote {out}")
    emit(payload, json_path=json_path, html_dir=html_dir,
         report=Report(f"Identification experiment for {st.name}", stages=[doc], results=[table],
                       errata_keys=["pechgraber2025/identification"], started=started))


def experiment(
    stage: str = _STAGE,
    out: Path = typer.Option(..., "--out", help="CSV file of the step sequence (t [s], F_a, F_b, F_c [N]).", metavar="PATH"),
    dt: str = typer.Option("1 ms", "--dt", help="Sample time of the sequence."),
    step: str = typer.Option("2 s", "--step", help="Duration of each level."),
    lead: str = typer.Option("0.5 s", "--lead", help="Rest at the start."),
    safety: float = typer.Option(0.5, "--safety", help="Peak cart force as a fraction of the stiction force r_s."),
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Design the force steps of [Pechgraber2025] Fig. 6 (each generalised force in turn, carts kept in stiction)."""
    _experiment(stage, overrides, out, dt, step, lead, safety, json_path, html_dir)


@handle_errors
def _simulate_data(stage, overrides, inputs, noise, seed, out, resample, model, html_dir=None):
    started = time.time()
    check_outputs(files={"--out": out}, suffixes={"--out": _RECORD_SUFFIXES}, inputs={"STAGE": stage, "--inputs": inputs})
    check_input_file(inputs, "--inputs", "record of actuator forces")
    n = _noise(noise)
    if seed is not None and n == 0:
        raise StageConfigError(f"{seed} has no effect without sensor noise (it seeds the noise; --noise is 0)", "--seed")
    seed = 0 if seed is None else seed
    doc, st = _load(stage, overrides)
    rec = read_record(inputs, resample=resample)
    for w in rec.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}", soft_wrap=True)
    if model == "linear":
        data = idf.simulate_record(st, rec, noise=n, seed=seed)
    elif model == "nonlinear":

        data = simulate_record_nonlinear(st, rec, noise=n, seed=seed)
        console.print(f"nonlinear open-loop model, dynamic LuGre carts: peak cart friction {data.metadata['peak_cart_friction']}, "
                      f"largest cart motion {1e6 * float(abs(data.carts).max()):.3g} um")
    else:
        raise StageConfigError(f"--model must be 'linear' or 'nonlinear', got {model!r}", "--model")
    if str(out).endswith(".nc"):
        write_netcdf(data, out)
    else:
        write_csv(data, out)
    console.print(f"simulated {data.n_samples} samples of {st.name} ({data.metadata.get('noise')}); wrote {out}")
    console.print(f"[yellow]note:[/] simulated data ({model} model + sensor noise), not a measurement")
    emit(html_dir=html_dir,
         report=Report(f"Simulated record of {st.name} (not a measurement)", stages=[doc],
                       results=[("Record", {"samples": data.n_samples, "model": model, "out": str(out),
                                            **data.metadata})],
                       errata_keys=["pechgraber2025/identification"], seeds=seed, started=started))


def simulate_data(
    stage: str = _STAGE,
    inputs: Path = typer.Option(..., "--inputs", help="CSV/netCDF of actuator forces (e.g. from `experiment`).", metavar="PATH"),
    noise: str = typer.Option("1 nm", "--noise", help="Interferometer noise per beam (standard deviation)."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, help="Seed of the sensor noise (default 0)."),
    out: Path = typer.Option(..., "--out", help="Output record (.csv, or .nc for netCDF).", metavar="PATH"),
    resample: bool = typer.Option(False, "--resample", help="Resample non-uniform input files."),
    model: str = typer.Option("linear", "--model", help="linear: stiction model (Eq. (23)), exact ZOH; nonlinear: Eq. (21) open loop with dynamic LuGre carts (assumed sigma0, sigma1) and beam geometry."),
    overrides: Optional[List[str]] = DualSetOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Simulate what the rig would record for given force inputs (model + seeded interferometer noise)."""
    _simulate_data(stage, overrides, inputs, noise, seed, out, resample, model, html_dir)


@handle_errors
def _simulate_frf(stage, overrides, noise, seed, out, bandwidth, periods, dt, coordinates, html_dir=None):
    started = time.time()
    check_outputs(files={"--out": out}, suffixes={"--out": _RECORD_SUFFIXES}, inputs={"STAGE": stage})
    n = _noise(noise)
    doc, st = _load(stage, overrides)
    model = idf.stiction_model(st)
    if coordinates == "q":
        Tout = Tin = None
    elif coordinates == "decoupled":
        # the rig measures the decoupled plant of Fig. 8 through the nominal modal transforms (Eq. (27))

        md = modal_decoupling(linear_model(st, "stiction"))
        Tout, Tin = md.U_inv, md.force_transform
    else:
        raise StageConfigError(f"--coordinates must be 'q' or 'decoupled', got {coordinates!r}", "--coordinates")
    dt_s = _quantity(dt, "s", "--dt")
    if not dt_s > 0:
        raise StageConfigError(f"expected a positive sample time, got {dt!r}", "--dt")
    if periods < 1:
        raise StageConfigError(f"expected at least 1 multisine period, got {periods}", "--periods")
    record = (periods + FRF_TRANSIENT_PERIODS) * FRF_PERIOD_SAMPLES
    check_allocation(record, FRF_BYTES_PER_SAMPLE, f"the multisine record ({periods} periods of {FRF_PERIOD_SAMPLES} "
                     "samples per input)", "--periods", noun="samples")
    try:
        frd, info = sysid.simulate_closed_loop_frf(
            model, noise=idf.sensor_noise_cov(st, n) if n > 0 else None, seed=seed,
            bandwidth_hz=_quantity(bandwidth, "Hz", "--bandwidth"), periods=periods, dt=dt_s,
            period_samples=FRF_PERIOD_SAMPLES, transient_periods=FRF_TRANSIENT_PERIODS,
            output_transform=Tout, input_transform=Tin,
        )
    except StageConfigError as exc:
        if exc.key is None and "no excited line" in exc.message:  # the resolution 1 / (period x dt) set by --dt
            raise StageConfigError(f"{exc.message}: a sample time of {dt} is too short or too long for the "
                                   f"1-150 Hz band", "--dt") from None
        raise
    if str(out).endswith(".nc"):
        write_frd_netcdf(frd, out)  # keeps the full per-line covariance
    else:
        write_frd_csv(frd, out, FRD_CHANNELS, comment=FRD_COMMENT)  # per-entry std only
        if frd.cov is not None:
            console.print("[yellow]note:[/] CSV keeps the per-entry std only, not the correlation of the entries: "
                          "standard errors of a fit to it are about 30 % optimistic; write .nc to keep the covariance")
    console.print(
        f"simulated closed-loop FRF of {st.name}: {info['lines']} lines, {info['periods']} periods, "
        f"stabilised at {info['controller_bandwidth_hz']:g} Hz ({info['method']}); wrote {out}"
    )
    console.print("[yellow]note:[/] simulated measurement ([Pechgraber2025] Section 5.3 procedure), not measured data")
    emit(html_dir=html_dir,
         report=Report(f"Simulated closed-loop FRF of {st.name} (not measured data)", stages=[doc],
                       results=[("FRF measurement", {"coordinates": coordinates, "out": str(out), **info})],
                       errata_keys=["pechgraber2025/identification"], seeds=seed, started=started))


#: The multisine of ``simulate-frf``: samples per period, periods discarded before averaging, and the memory a
#: sample of the record takes while one input is excited (forces, noise, closed-loop states, outputs, FFTs) [bytes].
FRF_PERIOD_SAMPLES, FRF_TRANSIENT_PERIODS, FRF_BYTES_PER_SAMPLE = 4096, 2, 512


def simulate_frf(
    stage: str = _STAGE,
    noise: str = typer.Option("1 nm", "--noise", help="Interferometer noise per beam (standard deviation)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the multisine phases and the noise."),
    out: Path = typer.Option(..., "--out", help="Frequency-response data: .csv (per-entry std) or .nc (full covariance, for correct standard errors).", metavar="PATH"),
    bandwidth: str = typer.Option("3 Hz", "--bandwidth", help="Bandwidth of the stabilising controller."),
    periods: int = typer.Option(10, "--periods", help="Multisine periods averaged."),
    dt: str = typer.Option("1 ms", "--dt", help="Sample time."),
    coordinates: str = typer.Option("q", "--coordinates", help="q: y1, y2, theta per F_a, F_b, F_c; decoupled: nu per f_dec (Fig. 8, Eq. (27), nominal U)."),
    overrides: Optional[List[str]] = DualSetOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Simulate the closed-loop FRF measurement of [Pechgraber2025] Section 5.3 (Fig. 8 data)."""
    _simulate_frf(stage, overrides, noise, seed, out, bandwidth, periods, dt, coordinates, html_dir)


def _estimate_rows(result):
    """Table rows: values with the digits their standard error supports, and what each estimate means."""
    rows = []
    for e in result.parameters:
        rows.append([e.name, format_value(e.value, e.std), None if e.std is None else f"{e.std:.3g}", e.unit,
                     f"{e.initial:.6g}", result.status(e.name)])
    for name, c in result.combinations.items():
        rows.append([name, format_value(c["value"], c["std"]), f"{c['std']:.3g}", c["unit"], "", "identifiable combination"])
    return rows


#: Exit code of ``identify`` when the fit did not converge or fits an output below ``--min-fit``.
EXIT_FIT_FAILED = 3


def _start_values(model, free_names, perturb: float, seed: Optional[int], starts) -> Optional[dict]:
    """The fit's start values from ``--perturb`` and ``--start``, checked against the parameters' bounds."""
    if seed is not None and not perturb:
        raise StageConfigError(f"{seed} has no effect without --perturb (it seeds the signs of the perturbation)",
                               "--seed")
    initial: dict[str, float] = {}
    if perturb:
        rng = np.random.default_rng(0 if seed is None else seed)
        for n in free_names or list(IDENT_PARAM_NAMES):
            nominal = model.nominal[model.index(n)]
            initial[n] = nominal * (1 + perturb * rng.choice([-1.0, 1.0]))
        _check_start(model, initial, "--perturb", lambda n: f"the stage's {model.nominal[model.index(n)]:.6g} "
                                                             f"{model.unit(n)} perturbed by {perturb:g}")
    for item in starts or ():
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not text.strip():
            raise StageConfigError(f"expected NAME=VALUE (e.g. k1='40000 N/m'), got {item!r}", "--start")
        free = free_names or list(IDENT_PARAM_NAMES)
        if name not in free:
            what = "unknown parameter" if name not in model.names else "not a free parameter"
            raise StageConfigError(f"{what} {name!r} in {item!r}; the fit estimates {', '.join(free)} "
                                   "(--set changes a held value)", "--start")
        value = {name: parse_quantity(text.strip(), model.unit(name), f"--start {name}")}
        _check_start(model, value, "--start", lambda n, item=item: f"given as {item!r}")
        initial.update(value)
    return initial or None


def _check_start(model, values: dict, option: str, origin) -> None:
    try:
        check_start(model, model.vector(values), list(values))
    except StageConfigError as exc:
        raise StageConfigError(f"{exc.message} ({origin(exc.key)})", option) from None


def _check_domain_options(domain: str, channels: Optional[str], allow_gaps: bool, resample: bool) -> str:
    """Refuse the options the chosen domain would ignore; the ``--channels`` value to use."""
    if domain == "time":
        if channels is not None:
            raise StageConfigError(f"{channels!r} applies to frequency-response data only (--domain freq)",
                                   "--channels")
        return "all"
    for flag, on in (("--allow-gaps", allow_gaps), ("--resample", resample)):
        if on and domain == "freq":
            raise StageConfigError("applies to time-domain records only, not to frequency-response data", flag)
    return channels or "all"


def _default_stage_out(data: Path, stage_out: Optional[Path], force: bool) -> Path:
    """``--stage-out`` or DATA.identified.toml; an existing default file is replaced only with ``--force``."""
    if stage_out is not None:
        return Path(stage_out)
    path = Path(data).with_name(Path(data).stem + ".identified.toml")
    if path.exists() and not force:
        raise StageConfigError(f"{str(path)!r} exists (an earlier result); pass --force to replace it, or "
                               "--stage-out PATH to write elsewhere", "--stage-out")
    return path


def _fit(model, data, domain, free_names, initial, allow_gaps, resample, channels):
    """Read the data and run the fit of the domain: (result, inputs for the figure)."""
    if domain == "time":
        if is_frd_file(data):
            raise StageConfigError(f"{data} holds frequency-response data; use --domain freq", "--domain")
        rec = read_record(data, allow_gaps=allow_gaps, resample=resample, require_outputs=True)
        with task("identify (time domain)", counts="evaluation", delay=0):
            result = sysid.fit_time_domain(model, rec, free_names, initial)
        return result, rec.inputs
    if domain == "freq":
        if not is_frd_file(data):
            raise StageConfigError(
                f"{data} is not frequency-response data (first column 'f [Hz]'); simulate it with "
                "`stagelab dualstage simulate-frf` or use --domain time", "--domain")
        frd = read_frd(data, FRD_CHANNELS)
        if channels == "diagonal":
            frd = dataclasses.replace(frd, mask=np.eye(frd.G.shape[1], frd.G.shape[2], dtype=bool))
        elif channels != "all":
            raise StageConfigError(f"--channels must be 'all' or 'diagonal', got {channels!r}", "--channels")
        with task("identify (frequency domain)", counts="evaluation", delay=0):
            result = sysid.fit_frequency_domain(model, frd, free_names, initial)
        return result, None
    raise StageConfigError(f"--domain must be 'time' or 'freq', got {domain!r}", "--domain")


def _print_fit(result, st, data, domain):
    """Print the estimates and the fit per output; the two tables (for the report)."""
    estimates = print_table(
        f"grey-box identification of {st.name} from {data} ({domain} domain, [Pechgraber2025] Section 4)",
        ["name", "value", "std", "unit", "initial", "status"],
        _estimate_rows(result),
        caption=f"{result.nfev} evaluations in {result.elapsed_s:.2f} s; {result.message}",
    )
    fit = print_table("fit", ["output", "NRMSE [-]", "fit [%]"], [[k, v, f"{100 * (1 - v):.4f}"] for k, v in result.nrmse.items()],
                      caption="fit = 100 (1 - NRMSE), MATLAB's FitPercent")
    for name in result.unidentifiable:
        console.print(f"[yellow]unidentifiable:[/] {escape(name)}: {escape(result.reasons.get(name, ''))}")
    for w in result.warnings:
        console.print(f"[yellow]warning:[/] {escape(w)}")
    return estimates, fit


@handle_errors
def _identify(data, stage, overrides, free, domain, json_path, plot_path, stage_out, allow_gaps, resample,
              perturb, seed, html_dir, channels=None, force=False, min_fit=MIN_FIT_PERCENT, starts=()):
    started = time.time()
    if not (math.isfinite(min_fit) and min_fit <= 100.0):
        raise StageConfigError(f"expected a fit in percent up to 100, got {min_fit:g}", "--min-fit")
    check_outputs(json_path=json_path, plot_path=plot_path, files={"--stage-out": stage_out},
                  suffixes={"--stage-out": (".toml",)}, inputs={"DATA": data, "--stage": stage})
    check_input_file(data, "DATA", "record or frequency-response file")
    channels = _check_domain_options(domain, channels, allow_gaps, resample)
    doc, st = _load(stage, overrides)
    model = idf.stiction_model(st)
    free_names = [f.strip() for f in free.split(",") if f.strip()] if free is not None else None
    if free_names is not None:
        free_names = resolve_free(model, free_names)  # unknown or repeated names: one-line error before reading data
    initial = _start_values(model, free_names, perturb, seed, starts)
    stage_out = _default_stage_out(data, stage_out, force)
    result, inputs = _fit(model, data, domain, free_names, initial, allow_gaps, resample, channels)
    estimates, fit = _print_fit(result, st, data, domain)
    why = result.failure(min_fit)
    if why is not None:  # nothing written: a failed fit never replaces a result
        err_console.print(f"[bold red]error:[/] {escape(why)}; nothing written (exit code {EXIT_FIT_FAILED})",
                          soft_wrap=True)
        raise typer.Exit(code=EXIT_FIT_FAILED)
    payload = result.to_json()
    payload["data"] = str(data)
    payload["stage"] = st.name
    atomic_write_bytes(stage_out, idf.identified_stage_toml(doc, result, min_fit=min_fit).encode("utf-8"))
    payload["identified_stage"] = str(stage_out)
    console.print(f"wrote {stage_out} (estimates tagged source = \"identified\")")
    emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
         figure=lambda: _figure(result, inputs),
         report=Report(
             f"Identification from {data}",
             stages=[doc, stage_out],
             results=[estimates, fit],
             errata_keys=["pechgraber2025/plant model", "pechgraber2025/identification"],
             seeds=seed if perturb else None,
             started=started,
         ))


def _figure(result, inputs):
    """Measured and fitted responses ([Pechgraber2025] Fig. 6 or Fig. 8 style)."""

    return identification_figure(result, inputs)


def identify(
    data: Path = typer.Argument(..., help="Measured record (CSV/netCDF with units) or, with --domain freq, FRF CSV."),
    stage: str = typer.Option("pechgraber2025", "--stage", help="Stage file giving the geometry and the initial values."),
    free: Optional[str] = typer.Option(None, "--free", help="Comma-separated parameters to estimate (default: m_p,J_xx,J_zz,x_g,y_g,z_g,k1,k2,k3,d1,d2,d3)."),
    domain: str = typer.Option("time", "--domain", help="time (step responses, Fig. 6) or freq (FRF, Fig. 8)."),
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    stage_out: Optional[Path] = typer.Option(None, "--stage-out", help="Updated stage TOML (default: DATA.identified.toml beside DATA, never replaced without --force).", metavar="PATH"),
    force: bool = typer.Option(False, "--force", help="Replace an existing DATA.identified.toml (the default --stage-out)."),
    min_fit: float = typer.Option(MIN_FIT_PERCENT, "--min-fit", help="Smallest acceptable fit of every output, 100 (1 - NRMSE) in %; a fit below it or one that did not converge writes nothing and exits with code 3."),
    allow_gaps: bool = typer.Option(False, "--allow-gaps", help="Fit around NaN gaps in the outputs instead of refusing them."),
    resample: bool = typer.Option(False, "--resample", help="Resample non-uniformly sampled data (warns when samples are filled in)."),
    channels: Optional[str] = typer.Option(None, "--channels", help="Frequency domain only: fit all FRF channels (default) or only the diagonal (e.g. of the decoupled plant)."),
    perturb: float = typer.Option(0.0, "--perturb", help="Start from the stage values perturbed by this fraction (random signs; a round-trip check)."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, help="Seed of --perturb (default 0)."),
    starts: Optional[List[str]] = typer.Option(None, "--start", help="Start value of a parameter, NAME=VALUE with a unit, e.g. k1='40000 N/m' (repeatable; applied after --perturb).", metavar="NAME=VALUE"),
    overrides: Optional[List[str]] = DualSetOption,
    html_dir: Optional[Path] = HtmlOption,
    quiet: bool = QuietOption,
) -> None:
    """Grey-box fit of the stiction-model parameters to data ([Pechgraber2025] Section 4, MATLAB greyest).

    Exit codes: 0 written, 2 refused input, 3 the fit did not converge or fits below --min-fit (nothing written).
    """
    _identify(data, stage, overrides, free, domain, json_path, plot_path, stage_out, allow_gaps, resample,
              perturb, seed, html_dir, channels, force, min_fit, starts)


def register(group: typer.Typer) -> None:
    """Add ``experiment``, ``simulate-data``, ``simulate-frf`` and ``identify`` to the ``dualstage`` group."""
    group.command("experiment")(experiment)
    group.command("simulate-data")(simulate_data)
    group.command("simulate-frf")(simulate_frf)
    group.command("identify")(identify)
