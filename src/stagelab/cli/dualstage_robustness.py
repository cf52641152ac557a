"""``stagelab dualstage robustness|sensitivity``: a fixed [Pechgraber2025] controller on uncertain plants.

Registered on the ``dualstage`` Typer group by ``register(group)``. The
commands parse and check every option before any work, call
:func:`stagelab.dualstage.robustness.robustness` and
:func:`stagelab.dualstage.closed_loop.sensitivities`, and print or write the results.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer

from stagelab.cli.common import DualSetOption, JsonOption, PlotOption, console, handle_errors, print_table
from stagelab.cli.controller_option import ControllerOption
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.config import load_stage
from stagelab.dualstage import load
from stagelab.dualstage.closed_loop import sensitivities
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.spec import resolve_controller
from stagelab.dualstage.robustness import parse_uncertainty, robustness
from stagelab.errors import StageConfigError
from stagelab.sweep import write_netcdf
from stagelab.memory import check_allocation
from stagelab.units import parse_quantity

__all__ = ["register", "robustness_cmd", "sensitivity_cmd"]

_STAGE = typer.Argument("pechgraber2025", help="Bundled stage name or path to a stage TOML file.")


def _print_summary(summary: dict, title: str) -> None:
    rows = []
    for reg, chans in summary["margins"].items():
        for ch, m in chans.items():
            rows.append([reg, ch, *(m[k][s] for k in ("phase_margin_deg", "crossover_hz", "gain_margin_db")
                                    for s in ("min", "p05", "median"))])
    cols = ["regime", "channel", *(f"{k} {s}" for k in ("PM [deg]", "fc [Hz]", "GM [dB]") for s in ("min", "p05", "median"))]
    eps = summary["eps_m_rms_um"]
    cap = f"MIMO stable: {100 * summary['stable_fraction']:.1f} % of {summary['samples']} plants"
    if eps is not None:
        cap += (f"; eps_m rms [um] median {eps['median']:.4g}, p95 {eps['p95']:.4g}, max {eps['max']:.4g} "
                f"({summary['failed_simulations']} failed runs)")
    print_table(title, cols, rows, caption=cap)


@handle_errors
def robustness_cmd(
    stage: str = _STAGE,
    uncertainty: List[str] = typer.Option(..., "--uncertainty", metavar="KEY=REL",
                                          help="Relative uncertainty of a parameter, e.g. m_p=10% (repeatable)."),
    samples: int = typer.Option(..., "--samples", help="Number of drawn plants."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the draws (same seed, same numbers)."),
    distribution: str = typer.Option("uniform", "--distribution", help="uniform (REL = half-width) | normal (REL = sd)."),
    out: Optional[Path] = typer.Option(None, "--out", metavar="R.nc", help="Write the Dataset over sample (netCDF)."),
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    simulate_v: Optional[str] = typer.Option(None, "--simulate", metavar="VELOCITY",
                                             help="Also run the 10 kHz traverse at this velocity (e.g. 100mm/s) for eps_m."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", metavar="ADDR",
                                            help="Dask scheduler (tcp://HOST:PORT); in-process without it."),
    chunk_size: Optional[int] = typer.Option(None, "--chunk-size", help="Plants per chunk (default: samples / 16)."),
    progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar."),
    discrete: bool = typer.Option(False, "--discrete", help="Sampled-data loops: ZOH plant, Tustin controller."),
    fs: float = typer.Option(10_000.0, "--fs", help="Sampling frequency [Hz] with --discrete."),
    controller: Optional[str] = ControllerOption,
    overrides: Optional[List[str]] = DualSetOption,
) -> None:
    """Margins and MIMO stability of a controller, kept fixed, on plants drawn around STAGE."""
    started = time.time()
    uncs = [parse_uncertainty(u) for u in uncertainty]
    velocity = None if simulate_v is None else parse_quantity(simulate_v, "m/s", key="--simulate")
    if chunk_size is not None and chunk_size < 1:
        raise StageConfigError(f"expected a chunk size >= 1, received {chunk_size}", key="--chunk-size")
    if samples < 1:
        raise StageConfigError(f"expected at least 1 sample, received {samples}", key="--samples")
    if not fs > 0:
        raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs:g}", key="--fs")
    check_allocation(samples, BYTES_PER_PLANT, "the robustness study", "--samples", noun="plants")
    check_outputs(json_path=json_path, plot_path=plot_path, files={"--out": out}, suffixes={"--out": (".nc",)},
                  inputs={"STAGE": stage, "--controller": controller})
    doc = load_stage(stage, overrides or ())
    st = load(doc)
    spec, label = resolve_controller(doc, controller)
    res = robustness(doc, controller=build_control(st, spec), uncertainty=uncs, samples=samples, seed=seed,
                     distribution=distribution, simulate_velocity=velocity, scheduler=scheduler,
                     chunk_size=chunk_size, discrete=discrete, fs=fs, progress=progress)
    summary = res.summary()
    _print_summary(summary, f"Fixed-controller robustness of {st.name} ({label}): " + ", ".join(
        f"{u.name} ±{100 * u.rel:g} % ({distribution})" for u in uncs) + f", seed {seed}")
    console.print(f"{summary['samples']} plants in {summary['seconds']:.1f} s ({summary['backend']}, "
                  f"{summary['samples_per_second']:.3g} samples/s)")
    if out is not None:
        write_netcdf(res.to_dataset(), out)
        console.print(f"wrote {out}")
    emit(summary, json_path=json_path, plot_path=plot_path, figure=res.plot,
         report=Report(f"Robustness of {st.name}", stages=[stage], results=[("Summary", summary)],
                       errata_keys=["pechgraber2025"], seeds=seed, started=started))


#: Memory a drawn plant holds until the study ends: its parameters, margins, crossovers and stability per
#: channel and regime, and its share of the Dataset written [bytes] (generous: a chunk's work arrays included).
BYTES_PER_PLANT = 4096


@handle_errors
def sensitivity_cmd(
    stage: str = _STAGE,
    regime: str = typer.Option("stiction", "--regime", help="stiction | sliding."),
    overrides: Optional[List[str]] = DualSetOption,
    controller: Optional[str] = ControllerOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
) -> None:
    """Sensitivity S and complementary sensitivity T per channel (one loop at a time), with their peaks."""
    if regime not in ("stiction", "sliding"):
        raise StageConfigError(f"expected --regime stiction or sliding, received {regime!r}", key="--regime")
    check_outputs(json_path=json_path, plot_path=plot_path, inputs={"STAGE": stage, "--controller": controller})
    doc = load_stage(stage, overrides or ())
    st = load(doc)
    spec, label = resolve_controller(doc, controller)
    sens = sensitivities(st, controller=build_control(st, spec), regime=regime)
    payload = sens.to_json()
    rows = [[ch, p["Ms"], p["Ms_hz"], p["Mt"], p["Mt_hz"], p["crossover_hz"], p["phase_margin_deg"]]
            for ch, p in payload.items()]
    print_table(f"Sensitivity peaks of {st.name}, {regime} regime ({label})",
                ["channel", "Ms", "Ms at [Hz]", "Mt", "Mt at [Hz]", "crossover [Hz]", "PM [deg]"], rows,
                caption="Ms = max|S| = 1 / modulus margin, Mt = max|T|")
    emit({"stage": st.name, "regime": regime, "channels": payload}, json_path=json_path, plot_path=plot_path,
         figure=sens.plot)


def register(group: typer.Typer) -> None:
    """Add ``robustness`` and ``sensitivity`` to the ``dualstage`` Typer group."""
    group.command("robustness")(robustness_cmd)
    group.command("sensitivity")(sensitivity_cmd)
