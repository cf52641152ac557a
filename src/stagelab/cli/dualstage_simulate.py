"""``stagelab dualstage simulate``: the [Pechgraber2025] closed loop at 10 kHz.

Registered on the ``dualstage`` Typer group by ``register(group)``. Parses
arguments, calls :func:`stagelab.dualstage.sim.simulate.simulate`, prints the
measurement-error table, and writes JSON / netCDF / figures on request.
``--seeds`` and ``--velocities`` run several cases (their product) as one
batch through :func:`stagelab.dualstage.sim.batch.simulate_batch`, locally or
on a Dask cluster (``--scheduler``), and print one row per run.
The disturbance magnitudes are calibrated to the paper's figures, so the
matched figures (147 nm static, 7.5 um at 10 mm/s, 12.3 um at 100 mm/s,
38 um spindle-drive) are not predictions; the table says so.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import List, Optional

import typer

from stagelab.cli.common import (JsonOption, PlotOption, DualSetOption, atomic_write_bytes, console, handle_errors,
                                 print_table)
from stagelab.cli.controller_option import ControllerOption
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.report_option import HtmlOption
from stagelab.config import load_stage
from stagelab import dualstage, sweep  # their modules load on use: the batch runner and the scheduler check
from stagelab.dualstage import load
from stagelab.dualstage.control.spec import resolve_controller
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.settings import SimCase, SimSettings
from stagelab.dualstage.sim.simulate import load_disturbances, simulate
from stagelab.dualstage.sim.pack import N_OUT
from stagelab.errors import StageConfigError
from stagelab.memory import check_allocation
from stagelab.units import parse_quantity
from stagelab.plots import dualstage as pdp

__all__ = ["register", "simulate_cmd", "parse_case", "parse_cases", "parse_seeds", "payload", "figure_status",
           "CALIBRATION_CASES"]


#: The runs whose figure the default disturbances were calibrated to ([Pechgraber2025] Sec. 6.3):
#: (trajectory, mode, velocity [mm/s] or None) -> the JSON keys that are matched by calibration.
CALIBRATION_CASES = {
    ("static", "dual", None): ("static_rms_nm", "eps_m_rms_um"),
    ("traverse", "dual", 10.0): ("eps_m_rms_um",),
    ("traverse", "dual", 100.0): ("eps_m_rms_um",),
    ("traverse", "spindle", 10.0): ("spindle_hp_rms_um", "spindle_trend_um"),
}

_FIGURE_KEYS = ("eps_m_rms_um", "eps_m_abs_rms_um", "eps_m_true_rms_um", "peak_error_um", "static_rms_nm",
                "spindle_hp_rms_um", "spindle_trend_um", "step_error_max_pct")


def figure_status(pay: dict, kind: str, mode: str, velocity_mm_s: float | None, calibrated_set: bool) -> dict:
    """``{json key: "calibrated" | "predicted"}`` for the error figures of a payload.

    A figure is ``calibrated`` when the run is one of the paper's calibration
    cases (:data:`CALIBRATION_CASES`: static hold, 10 and 100 mm/s, the spindle
    drive at 10 mm/s) with the calibrated default disturbances: the magnitudes
    were chosen to match it, so it is not a prediction. Every other figure
    (other velocities, ``--no-disturbances``, max |Delta y_m|, the step error)
    is ``predicted``.
    """
    v = None if velocity_mm_s is None else round(float(velocity_mm_s), 6)
    matched = CALIBRATION_CASES.get((kind, mode, v), ()) if calibrated_set else ()
    return {k: ("calibrated" if k in matched else "predicted") for k in _FIGURE_KEYS if k in pay}


def payload(summ: dict, kind: str) -> dict:
    """JSON payload of the command from :func:`stagelab.dualstage.sim.result.summary` (people's units)."""
    out = {
        "eps_m_rms_um": summ["eps_m_rms"] * 1e6,
        "eps_m_abs_rms_um": summ["eps_m_abs_rms"] * 1e6,
        "eps_m_true_rms_um": summ["eps_m_true_rms"] * 1e6,
        "peak_error_um": summ["peak_abs"] * 1e6,
        "steps": summ["steps"],
        "wall_s": summ["wall_s"],
        "seed": summ["seed"],
        "mode": summ["mode"],
        "trajectory": kind,
    }
    if kind == "static":
        out["static_rms_nm"] = summ["eps_m_rms"] * 1e9
    if "hp_rms" in summ:
        out["spindle_hp_rms_um"] = summ["hp_rms"] * 1e6
        out["spindle_trend_um"] = summ["trend"] * 1e6
    if "step_error_rel_max" in summ:
        out["step_error_pct"] = {k: v * 100 for k, v in summ["step_error_rel"].items()}
        out["step_error_max_pct"] = summ["step_error_rel_max"] * 100
    return out


def parse_case(velocity: str | None, static: str | None, steps: bool, mode: str, no_disturbances: bool,
               seed: int) -> SimCase:
    """The run the options ask for, validated once: exactly one of ``--velocity``, ``--static``, ``--steps``."""
    chosen = [x for x in (velocity is not None, static is not None, steps) if x]
    if len(chosen) != 1:
        raise StageConfigError("choose exactly one of --velocity V, --static T, --steps", key="trajectory")
    if velocity is not None:
        return SimCase("traverse", velocity=parse_quantity(velocity, "m/s", key="--velocity"), mode=mode,
                       disturbances=not no_disturbances, seed=seed)
    if static is not None:
        return SimCase("static", duration=parse_quantity(static, "s", key="--static"), mode=mode,
                       disturbances=not no_disturbances, seed=seed)
    return SimCase("steps", mode=mode, disturbances=not no_disturbances, seed=seed)


def parse_seeds(text: str) -> list[int]:
    """``"A:B"`` (A to B-1) or a comma list ``"0,3,5"`` as a list of seeds."""
    try:
        if ":" in text:
            lo, hi = (int(x) for x in text.split(":"))
            seeds = range(lo, hi)
        else:
            seeds = [int(x) for x in text.split(",")]
    except ValueError:
        seeds = []
    if len(seeds) > MAX_RUNS:
        raise StageConfigError(f"{text!r} is {len(seeds):,} runs; a batch takes at most {MAX_RUNS:,}", "--seeds")
    seeds = list(seeds)
    if not seeds or min(seeds) < 0:
        raise StageConfigError(f"expected non-negative seeds as A:B (A < B) or a comma list, received {text!r}",
                               key="--seeds")
    return seeds


def parse_cases(velocity: str | None, velocities: str | None, static: str | None, steps: bool, mode: str,
                no_disturbances: bool, seed: int, seeds: str | None) -> list[SimCase]:
    """The runs of a batch: each velocity of ``--velocities`` (or the one trajectory) times each seed of ``--seeds``."""
    seed_list = parse_seeds(seeds) if seeds is not None else [seed]
    if velocities is None:
        base = parse_case(velocity, static, steps, mode, no_disturbances, seed)
        return [dataclasses.replace(base, seed=s) for s in seed_list]
    if velocity is not None or static is not None or steps:
        raise StageConfigError("--velocities replaces --velocity, --static and --steps; give only one",
                               key="trajectory")
    vs = [parse_quantity(v, "m/s", key="--velocities") for v in velocities.split(",")]
    if len(vs) * len(seed_list) > MAX_RUNS:
        raise StageConfigError(f"{len(vs):,} velocities x {len(seed_list):,} seeds is {len(vs) * len(seed_list):,} "
                               f"runs; a batch takes at most {MAX_RUNS:,}", key="--velocities")
    return [SimCase("traverse", velocity=v, mode=mode, disturbances=not no_disturbances, seed=s)
            for v in vs for s in seed_list]


#: Length of the traverse [m] and the settling time added to a static hold [s] (the trajectories' own);
#: an upper bound of the Fig. 10 steps' duration [s].
_TRAVERSE_M, _SETTLE_S, _STEPS_S = 0.7, 0.2, 2.0
#: Most runs of one batch (``--seeds`` x ``--velocities``).
MAX_RUNS = 100_000


def _seconds(case: SimCase) -> float:
    """Simulated time of one run [s]."""
    if case.trajectory == "steps":
        return _STEPS_S
    return case.duration + _SETTLE_S if case.trajectory == "static" else _TRAVERSE_M / case.velocity


def check_size(cases: SimCase | list[SimCase], settings: SimSettings, key: str | None = None) -> None:
    """Refuse a run (or a batch of runs, held at once) whose time series would not fit in memory, before anything is built."""
    cases = [cases] if isinstance(cases, SimCase) else list(cases)
    seconds = sum(_seconds(c) for c in cases)
    if key is None:
        key = {"static": "--static", "traverse": "--velocity"}.get(cases[0].trajectory, "--steps")
    what = f"{len(cases):,} runs, {seconds:.4g} s" if len(cases) > 1 else f"{seconds:.4g} s"
    # per controller sample: the recorded channels, the reference and the disturbance series
    check_allocation(seconds * settings.fs, 8 * (N_OUT + 32), f"the simulation ({what} at {settings.fs:g} Hz)",
                     key, noun="samples")


@handle_errors
def simulate_cmd(
    stage: str = typer.Argument("pechgraber2025", help="Bundled stage name or path to a stage TOML file."),
    velocity: Optional[str] = typer.Option(None, "--velocity", help="Traverse 0-0.7 m at this velocity, e.g. 10mm/s."),
    velocities: Optional[str] = typer.Option(None, "--velocities",
                                             help="A batch of traverses at these velocities, e.g. 10mm/s,50mm/s."),
    static: Optional[str] = typer.Option(None, "--static", help="Hold still for this long, e.g. 5s."),
    steps: bool = typer.Option(False, "--steps", help="Fast steps of the decoupled coordinates (Fig. 10)."),
    mode: str = typer.Option("dual", "--mode", help="dual (dual stage) or spindle (spindle drive alone)."),
    no_disturbances: bool = typer.Option(False, "--no-disturbances", help="Switch every disturbance off."),
    seed: Optional[int] = typer.Option(None, "--seed", min=0, help="Seed of the random disturbances (default 0)."),
    seeds: Optional[str] = typer.Option(None, "--seeds", help="A batch over these seeds: A:B (A..B-1) or 0,3,5."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler",
                                            help="Dask scheduler address: run a batch's runs on the cluster."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write the time series to this netCDF file.", metavar="FILE.nc"),
    controller: Optional[str] = ControllerOption,
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    html_dir: Optional[Path] = HtmlOption,
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
) -> None:
    """Simulate the sampled-data closed loop at 10 kHz and report the measurement error (Eqs. (34)-(35))."""
    started = time.time()
    check_outputs(json_path=json_path, plot_path=plot_path, files={"--out": out}, suffixes={"--out": (".nc",)},
                  inputs={"STAGE": stage, "--controller": controller})
    if seed is not None and no_disturbances:
        raise StageConfigError(f"{seed} has no effect with --no-disturbances (it seeds the random disturbances)", "--seed")
    seed = 0 if seed is None else seed
    if scheduler is not None:  # before any work: a bad address fails here, not after dask's connect timeout
        sweep.check_scheduler_address(scheduler)
    if seeds is not None or velocities is not None:
        if plot_path is not None or html_dir is not None:
            raise StageConfigError("--plot and --html show one run; a batch (--seeds, --velocities) writes "
                                   "--json and --out", key="--plot")
        cases = parse_cases(velocity, velocities, static, steps, mode, no_disturbances, seed, seeds)
        check_size(cases, SimSettings(), "--seeds" if seeds is not None else "--velocities")
        _batch(load_stage(stage, overrides or ()), cases,
               calibrated=not no_disturbances and not overrides and controller is None, controller=controller,
               scheduler=scheduler, out=out, json_path=json_path, progress=progress)
        return
    if scheduler is not None:
        raise StageConfigError("--scheduler runs a batch: give --seeds or --velocities", key="--scheduler")
    case = parse_case(velocity, static, steps, mode, no_disturbances, seed)
    check_size(case, SimSettings())
    doc = load_stage(stage, overrides or ())
    st = load(doc)
    spec, ctrl_label = resolve_controller(doc, controller)
    ctl = control_setup(st, controller=spec)
    traj = case.build_trajectory(ctl)
    kind, mode, v_mm_s = case.trajectory, case.mode, case.velocity_mm_s
    dset = load_disturbances(doc) if case.disturbances else False
    run = simulate(st, traj, mode=mode, disturbances=dset, seed=case.seed, control=ctl,
                   settings=SimSettings(fs=ctl.fs), progress=progress)
    summ = run.summary()
    pay = payload(summ, kind)
    label = "none" if no_disturbances else "calibrated (matched to the paper's figures, not predicted)"
    pay["disturbances"] = label
    pay["disturbance_sources"] = {} if no_disturbances else dset.sources()
    if velocity is not None:
        pay["velocity_mm_s"] = v_mm_s
    if controller is not None:
        pay["controller"] = ctrl_label
    status = figure_status(pay, kind, mode, v_mm_s,
                           calibrated_set=not no_disturbances and not overrides and controller is None)
    pay["status"] = status
    paper = {("static_rms_nm", None): "paper 147 nm", ("eps_m_rms_um", 10.0): "paper 7.5 um",
             ("eps_m_rms_um", 100.0): "paper 12.3 um", ("spindle_hp_rms_um", 10.0): "paper 38 um",
             ("spindle_trend_um", 10.0): "paper ~1000 um", ("step_error_max_pct", None): "paper < 2.5 %"}

    def frow(label, key, unit):
        ref = paper.get((key, None if v_mm_s is None else round(v_mm_s, 6)), "")
        if key == "eps_m_rms_um" and kind == "static":
            ref = ""
        return [label, pay[key], unit, status[key], ref]

    rows = [frow("eps_m rms, Eq. (35) as printed", "eps_m_rms_um", "um"),
            frow("max_x |Delta y_m| rms", "eps_m_abs_rms_um", "um"),
            frow("eps_m rms, true pose", "eps_m_true_rms_um", "um"),
            frow("peak max_x |Delta y_m|", "peak_error_um", "um")]
    if "static_rms_nm" in pay:
        rows.append(frow("static rms", "static_rms_nm", "nm"))
    if "spindle_hp_rms_um" in pay:
        rows.append(frow("spindle drive, high-passed 0.5 Hz rms", "spindle_hp_rms_um", "um"))
        rows.append(frow("spindle drive, max |eps_m|", "spindle_trend_um", "um"))
    if "step_error_max_pct" in pay:
        rows.append(frow("max step error / step size", "step_error_max_pct", "%"))
    rows.append(["controller samples", pay["steps"], "-", "", ""])
    rows.append(["wall time", pay["wall_s"], "s", "", ""])
    table = print_table(f"dualstage simulate: {kind}, {mode} mode, seed {case.seed}",
                        ["quantity", "value", "unit", "status", "paper"],
                        rows, caption=f"disturbances: {label}; {ctrl_label}; measurement phase of the run")
    if out is not None:
        data = run.to_dataset().to_netcdf(engine="h5netcdf")
        atomic_write_bytes(out, bytes(data))
        console.print(f"wrote {out}")
    plots = {}
    if plot_path is not None and kind == "traverse":  # Fig. 12 beside the Fig. 11 figure
        plots[Path(plot_path).with_name(Path(plot_path).stem + "_fig12.png")] = lambda: _figure(run, "spectra")
    emit(pay, json_path=json_path, plot_path=plot_path, html_dir=html_dir, dpi=110,
         figure=lambda: _figure(run, kind), plots=plots,
         report=Report(f"Dual-stage simulation ({kind}, {mode})", stages=[doc], results=[table],
                       errata_keys=["pechgraber2025/simulation"], seeds=case.seed, started=started))


def _batch(doc, cases: list[SimCase], *, calibrated: bool, controller: str | None, scheduler: str | None,
           out: Path | None, json_path: Path | None, progress: bool) -> None:
    """Run ``cases`` as one batch; print a row per run, write ``--json`` (``runs``: one payload each) and ``--out``."""
    st = load(doc)
    ctl = control_setup(st, controller=resolve_controller(doc, controller)[0])
    dset = load_disturbances(doc) if cases[0].disturbances else False
    batch = dualstage.simulate_batch(st, [c.build_trajectory(ctl) for c in cases], seeds=[c.seed for c in cases],
                                     mode=cases[0].mode, disturbances=dset, control=ctl,
                                     settings=SimSettings(fs=ctl.fs), errors="mark",
                                     progress=progress and scheduler is None, scheduler=scheduler)
    runs, rows = [], []
    for c, run, code, msg in zip(cases, batch, batch.status, batch.messages):
        pay = payload(run.summary(), c.trajectory) if code == 0 else {"seed": c.seed, "trajectory": c.trajectory}
        if c.velocity is not None:
            pay["velocity_mm_s"] = c.velocity_mm_s
        pay["status"] = figure_status(pay, c.trajectory, c.mode, c.velocity_mm_s, calibrated) if code == 0 else {}
        pay["stopped"] = msg
        runs.append(pay)
        rows.append([c.seed, c.velocity_mm_s, pay.get("eps_m_rms_um"), pay.get("eps_m_abs_rms_um"),
                     pay.get("peak_error_um"), pay.get("static_rms_nm"), msg or "completed"])
    print_table(f"dualstage simulate: {len(cases)} runs, {cases[0].trajectory}, {cases[0].mode} mode",
                ["seed", "velocity (mm/s)", "eps_m rms (um)", "max |Delta y_m| rms (um)", "peak (um)",
                 "static rms (nm)", "status"], rows,
                caption=f"one batch, {batch.attrs['wall_s']:.3g} s wall" + (f" on {scheduler}" if scheduler else ""))
    if out is not None:
        atomic_write_bytes(out, bytes(batch.to_dataset().to_netcdf(engine="h5netcdf")))
        console.print(f"wrote {out}")
    label = "calibrated (matched to the paper's figures, not predicted)" if dset else "none"
    emit({"runs": runs, "batch_wall_s": batch.attrs["wall_s"], "batch_cpu_s": batch.attrs["cpu_s"],
          "scheduler": scheduler or "", "disturbances": label,
          "disturbance_sources": dset.sources() if dset else {}}, json_path=json_path)


def _figure(run, kind: str):
    """The figure of a run (:meth:`SimulationResult.plot`), or with ``kind="spectra"`` Fig. 12 of its error."""
    if kind == "spectra":

        return pdp.spectra_figure([run.to_dataset()])
    return run.plot()


def register(group: typer.Typer) -> None:
    """Add ``simulate`` to the ``dualstage`` Typer group."""
    group.command("simulate")(simulate_cmd)
