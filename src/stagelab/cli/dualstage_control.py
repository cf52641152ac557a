"""``stagelab dualstage loop|tune|export``: control design of [Pechgraber2025].

Registered on the ``dualstage`` Typer group by ``register(group)``. The
commands only parse arguments, call :mod:`stagelab.dualstage.control.controller` and
print or write the results.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from typing import List, Optional

import typer

from stagelab.cli.common import (DualSetOption, JsonOption, PlotOption, check_input_file, console, err_console,
                                 handle_errors, print_table)
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.report_option import HtmlOption
from stagelab.control import loop_margins, place_notches, write_c_header
from stagelab.control import write_json as write_doc
from stagelab.dualstage import load
from stagelab.dualstage.control.controller import (
    TABLE1_NOTCHES,
    analyze_loops,
    bode_data,
    build_control,
    export_document,
    tune_control,
)
from stagelab.errors import StageConfigError
from stagelab.results import Table
from stagelab.linear.frd import read_frd_csv
from stagelab.plots.control import loops_figure

__all__ = ["register", "loop", "tune", "export"]

_STAGE = typer.Argument("pechgraber2025", help="Bundled stage name or path to a stage TOML file.")


def _os_errors(func):
    """File-system errors (unwritable --out/--json/--plot, missing --auto-notch file) as one-line CLI errors."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except OSError as exc:
            where = f" {exc.filename!s}" if getattr(exc, "filename", None) else ""
            raise StageConfigError(f"cannot write or read{where}: {exc.strerror or exc}", key="path") from None

    return wrapper


def _check_fs(fs: float) -> float:
    if not (math.isfinite(fs) and fs > 0):
        raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
    return fs


def _print_loop_table(analysis, title: str) -> "Table":
    cols = ["regime", "channel", "crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin [-]", "stable"]
    rows = [[r["regime"], r["channel"], r["crossover_hz"], r["phase_margin_deg"], r["gain_margin_db"],
             r["modulus_margin"], "yes" if r["stable"] else "NO"] for r in analysis.rows()]
    cap = f"MIMO closed loop with the full coupled D': {'stable' if analysis.all_mimo_stable else 'UNSTABLE'}"
    return print_table(title, cols, rows, caption=cap)


def _warn_unstable(analysis) -> None:
    bad = [reg for reg, ok in analysis.mimo_stable.items() if not ok]
    if bad:
        err_console.print(f"warning: the closed loop is UNSTABLE in the {' and '.join(bad)} regime(s) "
                          "(full coupled D'); do not run this controller", soft_wrap=True)


def _figure(ctrl, analysis, discrete, fs, delay):

    return loops_figure(bode_data(ctrl, discrete=discrete, fs=fs, delay=delay), analysis)


@handle_errors
@_os_errors
def loop(
    stage: str = _STAGE,
    discrete: bool = typer.Option(False, "--discrete", help="Sampled-data loops: ZOH plant, Tustin controller."),
    fs: float = typer.Option(10_000.0, "--fs", help="Sampling frequency [Hz] with --discrete."),
    delay: bool = typer.Option(False, "--delay", help="With --discrete: one-sample computation delay."),
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Loop table of Table 1's controller per decoupled channel and regime (margins, MIMO stability)."""
    started = time.time()
    _check_fs(fs)
    check_outputs(json_path=json_path, plot_path=plot_path, inputs={"STAGE": stage})
    st = load(stage, overrides or ())
    ctrl = build_control(st)
    a = analyze_loops(ctrl, discrete=discrete, fs=fs, delay=delay)
    kind = f"discrete, fs = {fs:g} Hz{', delay' if delay else ''}" if discrete else "continuous"
    loop_table = _print_loop_table(a, f"Loop analysis of {st.name}, Table 1 controller ({kind})")
    chk = ctrl.blend_check()
    console.print(f"cross-fade (Eq. (28)): smallest singular value over the blend {chk.min_sv_measurement:.4g} "
                  f"(U^-1) at gamma = {chk.gamma_measurement:.3g}, {chk.min_sv_force:.4g} (W_r^-1 U^-T); endpoints "
                  f"{min(chk.endpoint_sv_measurement):.4g}, {min(chk.endpoint_sv_force):.4g}; paired-mode M-cosines "
                  + ", ".join(f"{n} {c:.3f}" for n, c in zip(ctrl.channels, chk.pair_cosines)), soft_wrap=True)
    _warn_unstable(a)
    payload = a.to_json()  # exactly {"stiction": {"yaw": {...}, ...}, "sliding": {...}, "mimo_stable": bool}
    emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
         figure=lambda: _figure(ctrl, a, discrete, fs, delay),
         report=Report(f"Loop analysis of {st.name}", stages=[stage],
                       results=[loop_table], errata_keys=["pechgraber2025/control"], started=started))


@handle_errors
@_os_errors
def tune(
    stage: str = _STAGE,
    fc: float = typer.Option(80.0, "--fc", help="Target crossover frequency [Hz]."),
    pm: float = typer.Option(40.0, "--pm", help="Target phase margin [deg]."),
    on: str = typer.Option("unit-mass", "--on", help="Tune on: unit-mass (one controller, paper) | stiction | sliding (per channel)."),
    no_notches: bool = typer.Option(False, "--no-notches", help="Leave out Table 1's 14 notches."),
    auto_notch: Optional[Path] = typer.Option(
        None, "--auto-notch", metavar="FRD.csv",
        help="Place the notches from this frequency response (CSV: f_hz,re,im | f_hz,mag,phase_deg | "
             "f_hz,mag_db,phase_deg) with structural modes, instead of Table 1's."),
    notch_fmin: float = typer.Option(150.0, "--notch-fmin", help="With --auto-notch: leave modes below this [Hz]."),
    integral_ratio: float = typer.Option(10.0, "--integral-ratio", help="fc / integrator corner frequency."),
    discrete: bool = typer.Option(False, "--discrete", help="Design and analyse the sampled-data loop."),
    fs: float = typer.Option(10_000.0, "--fs", help="Sampling frequency [Hz] with --discrete."),
    delay: bool = typer.Option(False, "--delay", help="With --discrete: one-sample computation delay."),
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Tune PID gains for a crossover and phase margin (notches kept) and report the loop table."""
    started = time.time()
    _check_fs(fs)
    if auto_notch is not None and no_notches:
        raise StageConfigError("--auto-notch and --no-notches exclude each other", key="auto_notch")
    check_outputs(json_path=json_path, plot_path=plot_path, inputs={"STAGE": stage, "--auto-notch": auto_notch})
    check_input_file(auto_notch, "--auto-notch", "FRD file")
    st = load(stage, overrides or ())
    if auto_notch is not None:
        frd = read_frd_csv(auto_notch, min_points=16)
        f_frd, h_frd = frd.freqs_hz, frd.siso
        notches = place_notches(f_frd, h_frd, f_min=notch_fmin)
        notch_source = f"placed from {auto_notch}"
        print_table(f"Notches (Eq. (32)) placed from {auto_notch} above {notch_fmin:g} Hz",
                    ["notch", "f0 [Hz]", "D [-]", "xi [-]"],
                    [[f"notch {i + 1}", n.f0, n.depth, n.width] for i, n in enumerate(notches)],
                    caption=f"{len(notches)} structural mode(s) found")
    else:
        notches = () if no_notches else TABLE1_NOTCHES
        notch_source = "none" if no_notches else "Table 1"
    ctrl, results = tune_control(fc, pm, stage=st, on=on, notches=notches,
                                 fs=fs if discrete else None, delay=delay, integral_ratio=integral_ratio)
    gains = {}
    rows = []
    for name, r in results.items():
        p = r.pid
        gains[name] = {"kp": p.kp, "ki": p.ki, "kd": p.kd, "tf": p.tf, "alpha": r.alpha,
                       "design_crossover_hz": r.margins.crossover_hz,
                       "design_phase_margin_deg": r.margins.phase_margin_deg}
        rows.append([name, p.kp, p.ki, p.kd, p.tf, r.margins.crossover_hz, r.margins.phase_margin_deg])
    gains_table = print_table(f"Tuned PID (Eq. (31)) for fc = {fc:g} Hz, PM = {pm:g} deg on {on}",
                ["channel", "kp [1/s^2]", "kI [1/s^3]", "kd [1/s]", "Tt [s]", "fc [Hz]", "PM [deg]"], rows,
                caption="gains of the unit-mass decoupled channel: force per modal mass and coordinate")
    a = analyze_loops(ctrl, discrete=discrete, fs=fs, delay=delay)
    loop_table = _print_loop_table(a, "Loop table with the tuned controller")
    _warn_unstable(a)
    frd_loop = None
    if auto_notch is not None:
        c0 = ctrl.controllers[0]
        if discrete:
            d0 = c0.discretize(fs, delay=delay)
            keep = f_frd < 0.5 * fs
            m = loop_margins((f_frd[keep], d0.frequency_response(f_frd[keep]) * h_frd[keep]))
        else:
            m = loop_margins((f_frd, c0.frequency_response(f_frd) * h_frd))
        frd_loop = m.summary()
        print_table(f"Loop on the data of {auto_notch} (tuned controller x measured response)",
                    ["crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin [-]"],
                    [[m.crossover_hz, m.phase_margin_deg, m.gain_margin_db, m.modulus_margin]])
    payload = {"target": {"fc_hz": fc, "phase_margin_deg": pm, "on": on, "discrete": discrete,
                          "fs_hz": fs if discrete else None, "delay": delay,
                          "notches": len(notches), "notch_source": notch_source},
               "gains": gains,
               "notches": [{"f0_hz": n.f0, "depth": n.depth, "width": n.width} for n in notches],
               "loops": a.to_json(), "loop_details": a.details()}
    if frd_loop is not None:
        payload["frd_loop"] = frd_loop
    emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
         figure=lambda: _figure(ctrl, a, discrete, fs, delay),
         report=Report("Tuned controller", stages=[stage],
                       results=[gains_table, loop_table], errata_keys=["pechgraber2025/control"], started=started))


@handle_errors
@_os_errors
def export(
    stage: str = _STAGE,
    out: Path = typer.Option(..., "--out", help="Output file (.json or .h)."),
    fmt: str = typer.Option("json", "--format", help="json | c"),
    fs: float = typer.Option(10_000.0, "--fs", help="Sampling frequency [Hz]."),
    delay: bool = typer.Option(False, "--delay", help="Append the one-sample computation delay to each channel."),
    fc: Optional[float] = typer.Option(None, "--fc", help="Export a controller tuned for this crossover [Hz] instead of Table 1's."),
    pm: float = typer.Option(40.0, "--pm", help="Phase margin [deg] with --fc."),
    prefix: str = typer.Option("stagelab_ds", "--prefix", help="C identifier prefix."),
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Write the discrete controller: per-channel SOS, U^-1 and W_r^-1 U^-T of both regimes, cross-fade, coarse gain."""
    started = time.time()
    _check_fs(fs)
    if fmt not in ("json", "c"):
        raise StageConfigError(f"expected --format json or c, received {fmt!r}", key="format")
    check_outputs(json_path=json_path, files={"--out": out}, suffixes={"--out": (".json",) if fmt == "json" else (".h",)},
                  inputs={"STAGE": stage})
    st = load(stage, overrides or ())
    if fc is None:
        ctrl = build_control(st)
        source = "Table 1"
    else:
        ctrl, _ = tune_control(fc, pm, stage=st, fs=fs, delay=delay)
        source = f"tuned: fc = {fc:g} Hz, PM = {pm:g} deg"
    doc = export_document(ctrl, fs, delay=delay)
    doc["meta"]["controller"] = source
    path = write_doc(out, doc) if fmt == "json" else write_c_header(out, doc, prefix=prefix)
    rows = [[ch, c["n_sections"]] for ch, c in doc["channels"].items()]
    export_table = print_table(f"Exported controller ({source}, fs = {fs:g} Hz) -> {path}", ["channel", "SOS sections [-]"], rows,
                caption="matrices: " + ", ".join(doc["matrices"]))
    summary = {"out": str(path), "format": fmt, "fs_hz": fs, "delay": delay, "controller": source,
               "channels": {ch: c["n_sections"] for ch, c in doc["channels"].items()},
               "matrices": list(doc["matrices"]), "scalars": doc["scalars"]}
    emit(summary, json_path=json_path, html_dir=html_dir,
         report=Report("Exported controller", stages=[stage], results=[export_table, ("Export", summary)],
                       errata_keys=["pechgraber2025/control"], started=started))


def register(group: typer.Typer) -> None:
    """Add ``loop``, ``tune`` and ``export`` to the ``dualstage`` Typer group."""
    group.command("loop")(loop)
    group.command("tune")(tune)
    group.command("export")(export)
