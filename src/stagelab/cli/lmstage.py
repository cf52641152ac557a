"""``stagelab yaw STAGE``: yaw of an offset-driven LM-guide stage ([Cho2022])."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import List, Optional

import typer

from stagelab.config import bundled_stages, load_stage
from stagelab.errors import StageConfigError
from stagelab.cli.common import JsonOption, PlotOption, SetOption, console, handle_errors, option_error, print_table
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.report_option import HtmlOption
from stagelab.lmstage import Numerics, YawModel, load, simulate
from stagelab.lmstage.metrics import error_blocks, point_y
from stagelab.lmstage.yaw_summary import yaw_rows
from stagelab.units import parse_quantity
from stagelab.plots.lmstage import yaw_response_figure

__all__ = ["yaw", "register", "STUDY_OPTIONS"]


def _quantity(value: str | None, unit: str, key: str) -> float | None:
    """A CLI quantity: a string with units, or a bare number in SI ``unit``.

    A string with units is converted and rounded to 15 significant digits,
    which removes the float noise of the unit conversion (``"5um"`` ->
    5e-06, not 4.9999999999999996e-06), so that ``--pa 5um`` and ``--pa 5e-6``
    are the same input (and equal a sweep cell ``pa=5um``, whose grid values
    are rounded the same way). Bare numbers are taken as given.
    """
    if value is None:
        return None
    try:
        number = float(value)
    except ValueError:
        converted = parse_quantity(value, unit, key)
        return float(f"{converted:.15g}") if math.isfinite(converted) else converted
    return parse_quantity(number, unit, key)


#: option field -> CLI option, for error messages.
_OPTION_FLAGS = {"formulation": "--formulation", "numerics": "--numerics", "pa_model": "--pa-model", "method": "--method"}


def yaw_options(formulation: str, numerics: str, pa_model: str | None) -> tuple[YawModel, Numerics]:
    """The yaw model options of the command line, validated once (errors name the CLI option)."""
    try:
        return YawModel.coerce(formulation, pa_model=pa_model), Numerics.coerce(numerics)
    except StageConfigError as exc:
        if exc.key in _OPTION_FLAGS:
            message = exc.message
            if exc.key == "pa_model":
                message = ("'paper' (k4 PA on the moment arm w, Table 9) is a reading of [Cho2022] Eq. (10): "
                           "add --formulation cho2022, or use --pa-model physical") if "formulation" in message else message
            raise StageConfigError(message, _OPTION_FLAGS[exc.key]) from None
        raise


#: with_study parameter -> CLI option, for error messages.
STUDY_OPTIONS = {"fo": "--fo", "cm": "--cm", "cs": "--cs", "pa": "--pa", "mu": "--mu", "damping": "--damping"}


def _study_stage(base, fo, cm, cs, pa, mu, damping):
    """``base`` with the study options of the command line (errors name the CLI option)."""
    pa_m = _quantity(pa, "m", "--pa")
    if pa_m is not None and not abs(pa_m) <= 0.01:
        raise StageConfigError(
            f"expected a parallelism error |PA| <= 10 mm, got {pa!r} (= {pa_m:g} m; bare numbers are in m)", "--pa"
        )
    c = _quantity(damping, "N*s/m", "--damping")
    try:
        return base.with_study(fo=fo, cm=cm, cs=cs, pa=pa_m, mu=mu, damping=c)
    except StageConfigError as exc:
        if exc.key in STUDY_OPTIONS:
            typed = {"pa": pa, "damping": damping}.get(exc.key)  # as written, not in SI
            raise option_error(exc, STUDY_OPTIONS[exc.key], typed) from None
        raise


@handle_errors
def yaw(
    stage: str = typer.Argument(..., help="Bundled stage name (stagelab stage list) or path of a TOML file."),
    fo: Optional[float] = typer.Option(None, "--fo", help="Force offset FO as a fraction (0.8 = 80 %), Eq. (13)."),
    cm: Optional[float] = typer.Option(None, "--cm", help="Centre of mass CM as a fraction, Eq. (17)."),
    cs: Optional[float] = typer.Option(None, "--cs", help="Centre of stiffness CS as a fraction, Eq. (18) (sets k3/k1)."),
    pa: Optional[str] = typer.Option(None, "--pa", help="Parallelism error PA, a length ('10 um'; bare numbers in m)."),
    mu: Optional[float] = typer.Option(None, "--mu", help="Friction coefficient."),
    damping: Optional[str] = typer.Option(None, "--damping", help="Lateral damping of every block ('10 N*s/mm'; bare numbers in N s/m)."),
    formulation: str = typer.Option("newton-euler", "--formulation", help="newton-euler (default) or cho2022 (Eq. (10) as printed)."),
    numerics: str = typer.Option("accurate", "--numerics", help="accurate (default) or cho2022 (implicit Euler 40 us, damping read as N s/m)."),
    pa_model: str = typer.Option(
        "physical", "--pa-model",
        help="Parallelism reading: physical (default; k4 PA on its block's lever arm) or paper "
        "(k4 PA on the moment arm w, the reading that reproduces Table 9; --formulation cho2022 only).",
    ),
    points: Optional[List[str]] = typer.Option(
        None, "--point", metavar="NAME",
        help="Also report the Abbe error (x, vs the drive line) at this point: a [[platform.points]] name, "
        "a point mass, a block, cm or centre (repeatable).",
    ),
    overrides: Optional[List[str]] = SetOption,
    json_path: Optional[Path] = JsonOption,
    plot_path: Optional[Path] = PlotOption,
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Simulate the yaw of a stage: converged yaw, settling time, yaw-induced position error."""
    started = time.time()
    check_outputs(json_path=json_path, plot_path=plot_path, inputs={"STAGE": stage})
    model, num = yaw_options(formulation, numerics, pa_model)
    base = load(stage, tuple(overrides or ()))
    st = _study_stage(base, fo, cm, cs, pa, mu, damping)
    points = list(points or ())
    for name in points:  # unknown names fail before the simulation
        try:
            point_y(st, name)
        except StageConfigError as exc:
            raise StageConfigError(exc.message, "--point") from None
    arm = model.lever_arm(st)
    res = simulate(st, model, num)
    res.motion.check()  # a platform standing still has no yaw to report
    if res.motion.lags:
        console.print(f"[yellow]warning:[/] {res.motion.message()}", soft_wrap=True)
    b2, b4 = error_blocks(st)
    rows = yaw_rows(st, res, model, num, points, base.study_tables)
    value = {r.key: r.value for r in rows if r.key is not None}
    payload = {
        "stage": base.name,
        "formulation": formulation,
        "numerics": numerics,
        # how PA acts: "physical" (its block's lever arm) or "paper" (moment arm w, Table 9's reading)
        "pa_model": pa_model,
        "pa_lever_arm_m": arm,
        "inputs": {
            "fo": st.fo,
            "cm": st.cm,
            "cs": st.cs,
            # PA as the stage has it (--pa or the file's parallelism): rail offset -PA at block 4 (Fig. 15)
            "pa_um": -max((b.rail_offset for b in st.blocks), key=abs) * 1e6,
            "mu": st.mu,
            "damping_Nspmm": [b.damping * 1e-3 for b in st.blocks],
            # numerics "cho2022" simulates the damping given in N s/mm as N s/m (docs/errata.md, erratum 6)
            "damping_simulated_Nspm": [b.damping * num.damping_scale for b in st.blocks],
            "mass_kg": st.mass,
            "drive_mode": st.drive.mode,
            "servo_bandwidth_Hz": st.drive.bandwidth / (2 * math.pi) if st.drive.mode == "servo" else None,
            "overrides": list(overrides or ()),
        },
        "yaw_urad": value["yaw_urad"],
        "settling_ms": value["settling_ms"],
        "yaw_error_um": value["yaw_error_um"],
        "yaw_error_blocks": [b2, b4],
        "abbe_error_cm_um": value["abbe_cm_um"],
        "abbe_error_um": {name: value[f"abbe_{name}_um"] for name in points},
        "peak_yaw_urad": value["peak_yaw_urad"],
        "t_conv_s": res.t_conv,
        "band_urad": res.band * 1e6,
        "dt_s": res.dt,
        "convergence": res.convergence,
        "travel_fraction": res.motion.fraction,
        # [design] / [repeatability] of the stage file: read by stagelab design / repeatability, not by this model
        "study_tables_not_used": sorted(base.study_tables),
    }
    table = print_table(f"stagelab yaw {base.name}", ["quantity", "value", "unit"],
                        [[r.quantity, r.value, r.unit] for r in rows])
    doc = load_stage(stage, tuple(overrides or ()))
    emit(payload, json_path=json_path, plot_path=plot_path, html_dir=html_dir,
         figure=lambda: _figure(res),  # drawn for --plot and for the report
         report=Report(f"Yaw of {base.name}", stages=[doc], results=[("Yaw", table)],
                       errata_keys=errata_keys(model, num, doc), started=started))


def errata_keys(model: YawModel, numerics: Numerics, doc) -> list[str]:
    """The [Cho2022] errata of what was run: the equations the formulation uses, the numerics, the stage's tables.

    Every run uses the drive force and read-out time, Eq. (2) (inertia about
    the pole) and the centre of stiffness; the printed formulation adds
    Eq. (10) and, with the paper's parallelism reading, Table 9; the paper's
    numerics add the settling-time erratum; a bundled [Cho2022] platform adds
    the entries of its own tables.
    """
    keys = ["cho2022/drive force", "cho2022/eq. (2)", "cho2022/cs = (1 - r)"]
    if model.formulation == "cho2022":
        keys += ["cho2022/eq. (10)"]
        if model.pa_model == "paper":
            keys.append("cho2022/table 9")
    if numerics.scheme == "cho2022":
        keys.append("cho2022/settling times")
    bundled = doc.name in bundled_stages()
    if bundled and doc.name.startswith("cho2022-no"):
        keys.append("cho2022/table 2")
    elif bundled and doc.name == "cho2022-xstage":
        keys.append("cho2022/table 11")
    return keys


def _figure(res):
    """[Cho2022] Figs. 10/12-style yaw response of the run."""

    return yaw_response_figure(res)


def register(root: typer.Typer) -> None:
    """Add ``yaw`` to the root ``stagelab`` app."""
    root.command("yaw")(yaw)
