"""``stagelab dualstage loop|tune|export``: control design of [Pechgraber2025].

Registered on the ``dualstage`` Typer group by ``register(group)``. The
commands only parse arguments, call :mod:`stagelab.dualstage.control.loops`,
:mod:`~stagelab.dualstage.control.tuning` and :mod:`~stagelab.dualstage.control.export` and print or write the results.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from typing import List, Optional

import typer

from stagelab.cli.controller_option import ControllerOption
from stagelab.cli.common import (DualSetOption, JsonOption, PlotOption, check_input_file, console, err_console,
                                 handle_errors, option_error, print_table)
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.report_option import HtmlOption
from stagelab.config import load_stage
from stagelab.control import loop_margins, place_notches, write_c_header
from stagelab.control.export import check_c_prefix
from stagelab.control import write_json as write_doc
from stagelab.dualstage import load
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.export import export_document
from stagelab.dualstage.control.loops import analyze_loops, bode_data, coupled_loop
from stagelab.dualstage.control.spec import ControllerSpec, resolve_controller, write_controller
from stagelab.dualstage.control.tuning import tune_control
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


def _check_fs(fs: Optional[float]) -> Optional[float]:
    if fs is not None and not (math.isfinite(fs) and fs > 0):
        raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
    return fs


def _print_loop_table(analysis, title: str) -> "Table":
    cols = ["regime", "channel", "crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin [-]", "stable"]
    rows = [[r["regime"], r["channel"], r["crossover_hz"], r["phase_margin_deg"], r["gain_margin_db"],
             r["modulus_margin"], "yes" if r["stable"] else "NO"] for r in analysis.rows()]
    cap = f"MIMO closed loop with the full coupled D': {'stable' if analysis.all_mimo_stable else 'UNSTABLE'}"
    return print_table(title, cols, rows, caption=cap)


def _print_coupled(coupled: dict) -> "Table":
    rows = [[reg, ch, m["crossover_hz"], m["phase_margin_deg"], m["gain_margin_db"], m["modulus_margin"]]
            for reg, v in coupled.items() for ch, m in v["loop_at_a_time"].items()]
    cap = "; ".join(f"{reg}: MIMO modulus margin 1/max sigma(S) = {v['modulus_margin']:.4g} at "
                    f"{v['modulus_margin_hz']:.4g} Hz" for reg, v in coupled.items())
    return print_table("Coupled loop (full plant): each channel broken with the other two closed",
                       ["regime", "channel", "crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin [-]"], rows,
                       caption=cap)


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
    fs: Optional[float] = typer.Option(None, "--fs", help="Sampling frequency [Hz] with --discrete (default: the controller's)."),
    delay: bool = typer.Option(False, "--delay", help="With --discrete: one-sample computation delay."),
    controller: Optional[str] = ControllerOption,
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Loop table of the controller per decoupled channel and regime (margins, MIMO stability)."""
    started = time.time()
    _check_fs(fs)  # before any work; None is the controller's own
    check_outputs(json_path=json_path, plot_path=plot_path, inputs={"STAGE": stage, "--controller": controller})
    doc = load_stage(stage, overrides or ())
    st = load(doc)
    spec, label = resolve_controller(doc, controller)
    fs = spec.fs if fs is None else fs
    ctrl = build_control(st, spec)
    a = analyze_loops(ctrl, discrete=discrete, fs=fs, delay=delay)
    kind = f"discrete, fs = {fs:g} Hz{', delay' if delay else ''}" if discrete else "continuous"
    fixed = ", its own transforms (not re-decoupled)" if ctrl.fixed else ""
    loop_table = _print_loop_table(a, f"Loop analysis of {st.name}, {label}{fixed} ({kind})")
    chk = ctrl.blend_check()
    console.print(f"cross-fade (Eq. (28)): smallest singular value over the blend {chk.min_sv_measurement:.4g} "
                  f"(U^-1) at gamma = {chk.gamma_measurement:.3g}, {chk.min_sv_force:.4g} (W_r^-1 U^-T); endpoints "
                  f"{min(chk.endpoint_sv_measurement):.4g}, {min(chk.endpoint_sv_force):.4g}; paired-mode M-cosines "
                  + ", ".join(f"{n} {c:.3f}" for n, c in zip(ctrl.channels, chk.pair_cosines)), soft_wrap=True)
    _warn_unstable(a)
    payload = a.to_json()  # exactly {"stiction": {"yaw": {...}, ...}, "sliding": {...}, "mimo_stable": bool}
    results = [loop_table]
    if controller is not None:  # a controller of its own: also the coupled loop, the controller and its transforms
        coupled = coupled_loop(ctrl, discrete=discrete, fs=fs, delay=delay)
        results.append(_print_coupled(coupled))
        payload.update(coupled=coupled, controller={"file": controller, "name": spec.name,
                                                     "fixed_transforms": ctrl.fixed})
    emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
         figure=lambda: _figure(ctrl, a, discrete, fs, delay),
         report=Report(f"Loop analysis of {st.name}", stages=[stage], results=results,
                       errata_keys=["pechgraber2025/control"], started=started))


def _notch_source(spec: ControllerSpec) -> str:
    """``"Table 1"`` for notches of the paper's table, else the controller's name."""
    return "Table 1" if spec.provenance.get("notches.f0") == "paper" else f"controller {spec.name!r}"


#: Exit code of ``tune`` when the target is not met (the best worst case is still written).
TARGET_NOT_MET = 3


def _notch_list(notches) -> list[dict]:
    return [{"f0_hz": n.f0, "depth": n.depth, "width": n.width} for n in notches]


def _split(values: Optional[List[str]]) -> list[str]:
    """Repeated and comma-separated option values as one list."""
    return [v.strip() for item in (values or ()) for v in item.split(",") if v.strip()]


def _tune_notches(spec, no_notches, auto_notch, notch_fmin):
    """(notches or None for each channel's own, source label, FRD data or None) from the notch options."""
    if auto_notch is None:
        return (() if no_notches else None), ("none" if no_notches else _notch_source(spec)), None
    frd = read_frd_csv(auto_notch, min_points=16)
    notches = place_notches(frd.freqs_hz, frd.siso, f_min=notch_fmin)
    print_table(f"Notches (Eq. (32)) placed from {auto_notch} above {notch_fmin:g} Hz",
                ["notch", "f0 [Hz]", "D [-]", "xi [-]"],
                [[f"notch {i + 1}", n.f0, n.depth, n.width] for i, n in enumerate(notches)],
                caption=f"{len(notches)} structural mode(s) found")
    return notches, f"placed from {auto_notch}", frd


def _gains(results) -> tuple[dict, list]:
    """Gains per channel (JSON) and the rows of the printed table, for either kind of tuning result."""
    gains, rows = {}, []
    for name, r in results.items():
        p = r.pid
        g = {"kp": p.kp, "ki": p.ki, "kd": p.kd, "tf": p.tf, "alpha": r.alpha}
        if hasattr(r, "met"):
            lo, hi = r.crossover_range_hz
            g.update(center_hz=r.center_hz, depth_exponents=list(r.depth_exponents), met=r.met,
                     worst_phase_margin_deg=r.worst_phase_margin_deg, crossover_hz_min=lo, crossover_hz_max=hi)
            rows.append([name, p.kp, p.ki, p.kd, p.tf, lo, hi, r.worst_phase_margin_deg, "yes" if r.met else "NO"])
        else:
            m = r.margins
            g.update(design_crossover_hz=m.crossover_hz, design_phase_margin_deg=m.phase_margin_deg)
            rows.append([name, p.kp, p.ki, p.kd, p.tf, m.crossover_hz, m.crossover_hz, m.phase_margin_deg, ""])
        gains[name] = g
    return gains, rows


def _frd_loop(ctrl, frd, discrete, fs, delay) -> dict:
    """The tuned yaw controller on measured data (``--auto-notch``), printed and as JSON."""
    f_frd, h_frd = frd.freqs_hz, frd.siso
    c0 = ctrl.controllers[0]
    if discrete:
        keep = f_frd < 0.5 * fs
        m = loop_margins((f_frd[keep], c0.discretize(fs, delay=delay).frequency_response(f_frd[keep]) * h_frd[keep]))
    else:
        m = loop_margins((f_frd, c0.frequency_response(f_frd) * h_frd))
    print_table("Loop on the measured data (tuned controller x measured response)",
                ["crossover [Hz]", "PM [deg]", "GM [dB]", "modulus margin [-]"],
                [[m.crossover_hz, m.phase_margin_deg, m.gain_margin_db, m.modulus_margin]])
    return m.summary()


def _plant(name: str):
    """A ``--plants`` stage; an error about the stage itself (not one of its keys) is keyed to ``--plants``."""
    try:
        return load(name)
    except StageConfigError as exc:
        if exc.key in (None, "stage"):
            raise option_error(exc, "--plants") from None
        raise


@handle_errors
@_os_errors
def tune(
    stage: str = _STAGE,
    fc: float = typer.Option(80.0, "--fc", help="Target crossover frequency [Hz]: the lowest allowed (worst case)."),
    pm: float = typer.Option(40.0, "--pm", help="Target phase margin [deg]: the smallest allowed (worst case)."),
    on: str = typer.Option("worst-case", "--on",
                           help="worst-case (per channel, over --regimes and --plants) | unit-mass (one controller, "
                                "paper) | stiction | sliding (per channel, exactly fc and PM in that regime)."),
    regimes: str = typer.Option("stiction,sliding", "--regimes", help="Worst case over these regimes."),
    plants: Optional[List[str]] = typer.Option(
        None, "--plants", metavar="STAGE",
        help="Worst case also over these plants (stage names or files; repeat or separate by commas), each seen "
             "through the controller's transforms."),
    notch_mode: str = typer.Option("fixed", "--notches", help="fixed | tune (worst case: also the notch depths)."),
    no_notches: bool = typer.Option(False, "--no-notches", help="Leave out the controller's notches."),
    auto_notch: Optional[Path] = typer.Option(
        None, "--auto-notch", metavar="FRD.csv",
        help="Place the notches from this frequency response (CSV: f_hz,re,im | f_hz,mag,phase_deg | "
             "f_hz,mag_db,phase_deg) with structural modes, instead of the controller's."),
    notch_fmin: float = typer.Option(150.0, "--notch-fmin", help="With --auto-notch: leave modes below this [Hz]."),
    integral_ratio: float = typer.Option(10.0, "--integral-ratio", help="fc / integrator corner frequency."),
    discrete: bool = typer.Option(False, "--discrete/--continuous", help="Design and analyse the sampled-data loop."),
    fs: Optional[float] = typer.Option(None, "--fs", help="Sampling frequency [Hz] with --discrete (default: the controller's)."),
    delay: bool = typer.Option(False, "--delay", help="With --discrete: one-sample computation delay."),
    controller: Optional[str] = ControllerOption,
    out: Optional[Path] = typer.Option(None, "--out", metavar="CTRL.toml", help="Write the tuned controller file."),
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Tune PID gains for a crossover and phase margin (notches kept) and report the loop table.

    Exit code 3 when the worst case does not meet the target: the best worst case found is still
    reported and written (JSON ``met: false``).
    """
    started = time.time()
    _check_fs(fs)  # before any work; None is the controller's own
    if notch_mode not in ("fixed", "tune"):
        raise StageConfigError(f"expected --notches fixed or tune, received {notch_mode!r}", key="notches")
    if auto_notch is not None and no_notches:
        raise StageConfigError("--auto-notch and --no-notches exclude each other", key="auto_notch")
    check_outputs(json_path=json_path, plot_path=plot_path, files={"--out": out}, suffixes={"--out": (".toml",)},
                  inputs={"STAGE": stage, "--auto-notch": auto_notch, "--controller": controller})
    check_input_file(auto_notch, "--auto-notch", "FRD file")
    doc = load_stage(stage, overrides or ())
    st = load(doc)
    spec, _ = resolve_controller(doc, controller)
    fs = spec.fs if fs is None else fs
    notches, notch_source, frd = _tune_notches(spec, no_notches, auto_notch, notch_fmin)
    extra = _split(plants)
    ctrl, results = tune_control(fc, pm, stage=st, spec=spec, on=on, regimes=tuple(_split([regimes])),
                                 plants=[_plant(p) for p in extra], notches=notches, tune_notches=notch_mode == "tune",
                                 fs=fs if discrete else None, delay=delay, integral_ratio=integral_ratio)
    gains, rows = _gains(results)
    gains_table = print_table(f"Tuned PID (Eq. (31)) for fc >= {fc:g} Hz, PM >= {pm:g} deg on {on}",
                              ["channel", "kp [1/s^2]", "kI [1/s^3]", "kd [1/s]", "Tt [s]", "fc min [Hz]", "fc max [Hz]",
                               "PM [deg]", "met"], rows,
                              caption="gains of the unit-mass decoupled channel: force per modal mass and coordinate; "
                                      "fc and PM: the worst case over the loops tuned for")
    a = analyze_loops(ctrl, discrete=discrete, fs=fs, delay=delay)
    loop_table = _print_loop_table(a, "Loop table with the tuned controller")
    _warn_unstable(a)
    others = {}
    for name in extra:
        ao = analyze_loops(build_control(load(name), ctrl.spec), discrete=discrete, fs=fs, delay=delay)
        _print_loop_table(ao, f"Loop table with the tuned controller on {name} (its transforms kept)")
        others[name] = ao.to_json()
    met = all(g.get("met", True) for g in gains.values())
    payload = {"target": {"fc_hz": fc, "phase_margin_deg": pm, "on": on, "regimes": _split([regimes]),
                          "plants": [stage, *extra], "notch_mode": notch_mode, "discrete": discrete,
                          "fs_hz": fs if discrete else None, "delay": delay,
                          "notches": len(ctrl.controllers[0].notches), "notch_source": notch_source},
               "met": met, "gains": gains, "notches": _notch_list(ctrl.controllers[0].notches),
               "loops": a.to_json(), "loop_details": a.details(), "plants": others}
    if any(c.notches != ctrl.controllers[0].notches for c in ctrl.controllers):
        payload["channel_notches"] = {ch: _notch_list(c.notches) for ch, c in zip(ctrl.channels, ctrl.controllers)}
    if frd is not None:
        payload["frd_loop"] = _frd_loop(ctrl, frd, discrete, fs, delay)
    if out is not None:
        payload["controller_file"] = str(write_controller(out, _tuned_spec(ctrl.spec, payload["target"], stage)))
        console.print(f"wrote {out}")
    emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
         figure=lambda: _figure(ctrl, a, discrete, fs, delay),
         report=Report("Tuned controller", stages=[stage], results=[gains_table, loop_table],
                       errata_keys=["pechgraber2025/control"], started=started))
    if not met:
        bad = [f"{ch} (PM {g['worst_phase_margin_deg']:.2f} deg, crossovers {g['crossover_hz_min']:.4g}-"
               f"{g['crossover_hz_max']:.4g} Hz)" for ch, g in gains.items() if not g.get("met", True)]
        err_console.print(f"warning: target fc >= {fc:g} Hz, PM >= {pm:g} deg NOT met on {', '.join(bad)}; "
                          "the best worst case found is reported", soft_wrap=True)
        raise typer.Exit(code=TARGET_NOT_MET)


def _tuned_spec(spec: ControllerSpec, target: dict, stage: str) -> ControllerSpec:
    """The tuned controller with its provenance: every gain ``derived``, with the request in the note."""
    how = (f"stagelab dualstage tune {stage} --fc {target['fc_hz']:g} --pm {target['phase_margin_deg']:g} "
           f"--on {target['on']} --regimes {','.join(target['regimes'])} --notches {target['notch_mode']}"
           + "".join(f" --plants {p}" for p in target["plants"][1:])
           + (f" --discrete --fs {target['fs_hz']:g}" + (" --delay" if target["delay"] else "")
              if target["discrete"] else ""))
    keys = [f"{ch}.{k}" for ch in spec.channel_names for k in ("kp", "kI", "kd", "Tt")]
    return spec.with_channels(spec.channels, name=f"tuned-fc{target['fc_hz']:g}-pm{target['phase_margin_deg']:g}",
                              description=f"tuned for fc >= {target['fc_hz']:g} Hz, PM >= "
                                          f"{target['phase_margin_deg']:g} deg (worst case)", reference="",
                              provenance={k: "derived" for k in keys}, notes={k: how for k in keys[:1]})


@handle_errors
@_os_errors
def export(
    stage: str = _STAGE,
    out: Path = typer.Option(..., "--out", help="Output file (.json or .h)."),
    fmt: str = typer.Option("json", "--format", help="json | c"),
    fs: Optional[float] = typer.Option(None, "--fs", help="Sampling frequency [Hz] (default: the controller's)."),
    delay: bool = typer.Option(False, "--delay", help="Append the one-sample computation delay to each channel."),
    fc: Optional[float] = typer.Option(None, "--fc", help="Export a controller tuned for this crossover [Hz] instead of Table 1's."),
    pm: float = typer.Option(40.0, "--pm", help="Phase margin [deg] with --fc."),
    prefix: str = typer.Option("stagelab_ds", "--prefix", help="C identifier prefix."),
    controller: Optional[str] = ControllerOption,
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Write the discrete controller: per-channel SOS, U^-1 and W_r^-1 U^-T of both regimes, cross-fade, coarse gain."""
    started = time.time()
    _check_fs(fs)  # before any work; None is the controller's own
    if fmt not in ("json", "c"):
        raise StageConfigError(f"expected --format json or c, received {fmt!r}", key="format")
    try:  # before any work: the prefix names every symbol of a C header (and is refused, not ignored, with json)
        check_c_prefix(prefix)
    except StageConfigError as exc:
        raise StageConfigError(exc.message, key="--prefix") from None
    check_outputs(json_path=json_path, files={"--out": out}, suffixes={"--out": (".json",) if fmt == "json" else (".h",)},
                  inputs={"STAGE": stage, "--controller": controller})
    doc = load_stage(stage, overrides or ())
    st = load(doc)
    spec, label = resolve_controller(doc, controller)
    fs = spec.fs if fs is None else fs
    if fc is None:
        ctrl = build_control(st, spec)
        source = label
    else:
        ctrl, _ = tune_control(fc, pm, stage=st, spec=spec, on="unit-mass", fs=fs, delay=delay)
        source = f"tuned: fc = {fc:g} Hz, PM = {pm:g} deg"
    doc = export_document(ctrl, fs, delay=delay)
    doc["meta"]["controller"] = source
    path = write_doc(out, doc) if fmt == "json" else write_c_header(out, doc, prefix=prefix)
    rows = [[ch, c["n_sections"]] for ch, c in doc["channels"].items()]
    export_table = print_table(f"Exported controller ({source}, fs = {fs:g} Hz) -> {path}",
                               ["channel", "SOS sections [-]"], rows, caption="matrices: " + ", ".join(doc["matrices"]))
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
