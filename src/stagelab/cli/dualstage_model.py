"""``stagelab dualstage modes``: the [Pechgraber2025] linear models and their modes."""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import numpy as np
import typer

from stagelab.cli.common import JsonOption, DualSetOption, console, handle_errors, print_table
from stagelab.cli.emit import Report, check_outputs, emit
from stagelab.cli.report_option import HtmlOption
from stagelab.config import load_stage
from stagelab.dualstage import linear_model, load
from stagelab.dualstage.model.analysis import gravity_preload_effect
from stagelab.dualstage.model.analysis import modes as modal_tables
from stagelab.dualstage.model.linear import matrix_entry_unit

__all__ = ["register", "modes", "modes_payload"]


def modes_payload(stage, *, cart_mass: bool = False) -> dict:
    """The numbers of ``stagelab dualstage modes`` (SI, nested lists)."""
    st = linear_model(stage, "stiction")
    sl = linear_model(stage, "sliding", cart_mass=cart_mass)
    res = modal_tables(stage, cart_mass=cart_mass)
    pre = gravity_preload_effect(stage)
    return {
        "stage": stage.name,
        "coords": list(st.coords),
        "inputs": list(st.inputs),
        "M": st.M,
        "M_sliding": sl.M,
        "K_stiction": st.K,
        "K_sliding": sl.K,
        "D_stiction": st.D,
        "D_sliding": sl.D,
        "W": st.W,
        "frequencies_hz": {k: r.frequencies_hz for k, r in res.items()},
        "damping_ratio": {k: r.damping_ratio for k, r in res.items()},
        "mode_names": {k: list(r.names) for k, r in res.items()},
        "pole_frequencies_hz": {k: r.pole_frequencies_hz for k, r in res.items()},
        "pole_damping_ratio": {k: r.pole_damping_ratio for k, r in res.items()},
        "stability": {k: r.stability for k, r in res.items()},
        "gravity_preload": {"torque_Nm": pre["torque"], "f0_N": pre["f0"]},
        "options": {"cart_mass": cart_mass, "r_v": stage.friction.r_v,
                    "r_v_source": stage.source("friction.r_v")},
        "warnings": stage.warnings + [
            f"{k}: the {', '.join(r.negative_stiffness)} mode has negative stiffness (reported as a negative "
            "frequency): statically unstable" for k, r in res.items() if r.negative_stiffness],
    }


def _print_matrix(title: str, X, rows, cols, matrix: str):
    """One matrix of Eq. (23), each entry with its unit (entries of one matrix mix kg, kg m and kg m^2)."""
    if matrix == "W":  # every input is a force: the unit follows the row alone
        cells = [[r, *[float(v) for v in X[i]], matrix_entry_unit("W", r, cols[0])] for i, r in enumerate(rows)]
        return print_table(title, ["", *cols, "unit"], cells)
    cells = [[r, *[f"{float(v):.4g} {matrix_entry_unit(matrix, r, c)}" for c, v in zip(cols, X[i])]]
             for i, r in enumerate(rows)]
    return print_table(title, ["", *cols], cells)


@handle_errors
def _modes(stage_name: str, overrides: List[str], json_path: Optional[Path], cart_mass: bool,
           html_dir: Optional[Path] = None) -> None:
    started = time.time()
    check_outputs(json_path=json_path, inputs={"STAGE": stage_name})
    doc = load_stage(stage_name, overrides)
    stage = load(doc)
    out = modes_payload(stage, cart_mass=cart_mass)
    q, f = out["coords"], out["inputs"]
    matrices = [
        _print_matrix("M (both regimes)", out["M"], q, q, "M"),
        *([_print_matrix("M sliding, with cart mass", out["M_sliding"], q, q, "M")] if cart_mass else []),
        _print_matrix("K stiction", out["K_stiction"], q, q, "K"),
        _print_matrix("K sliding", out["K_sliding"], q, q, "K"),
        _print_matrix("D stiction", out["D_stiction"], q, q, "D"),
        _print_matrix(f"D sliding (r_v = {stage.friction.r_v:g} N s/m, {stage.source('friction.r_v')})",
                      out["D_sliding"], q, q, "D"),
        _print_matrix("W_r (Eq. (24)), generalised force per actuator force", out["W"], q, f, "W"),
    ]
    rows = []
    for regime in ("stiction", "sliding", "full"):
        for name, fr, z in zip(out["mode_names"][regime], out["frequencies_hz"][regime],
                               out["damping_ratio"][regime]):
            rows.append([regime, name, float(fr), float(z)])
    modes_table = print_table(f"modes of {stage.name} ([Pechgraber2025] Eqs. (23)-(27); full = 5 coordinates, "
                              "free carts, no friction)", ["regime", "name", "f [Hz]", "damping ratio [-]"], rows)
    for regime in ("stiction", "sliding", "full"):
        poles = ", ".join(f"{fr:.4g} Hz ({z:.3g})" if np.isfinite(z) else f"{fr:.4g} Hz"
                          for fr, z in zip(out["pole_frequencies_hz"][regime], out["pole_damping_ratio"][regime]))
        console.print(f"damped poles, {regime}: {poles}")
    pre = out["gravity_preload"]
    console.print(f"gravity preload on theta: m_p g y_g = {pre['torque_Nm']:.4g} N m, held by "
                  f"F_a, F_b, F_c = {np.array2string(np.asarray(pre['f0_N']), precision=4)} N")
    for w in out["warnings"]:
        console.print(f"[yellow]warning:[/] {w}")
    emit(out, json_path=json_path, html_dir=html_dir,
         report=Report(f"Modes of {stage.name}", stages=[doc],
                       results=[modes_table, *matrices,
                                ("Gravity preload", {"torque_Nm": pre["torque_Nm"], "f0_N": pre["f0_N"]})],
                       errata_keys=["pechgraber2025/plant model"], started=started))


def modes(
    stage: str = typer.Argument("pechgraber2025", help="Bundled stage name or path of a dualstage TOML file."),
    overrides: Optional[List[str]] = DualSetOption,
    json_path: Optional[Path] = JsonOption,
    cart_mass: bool = typer.Option(False, "--cart-mass/--no-cart-mass",
                                   help="Include the cart mass in the sliding model (the paper neglects it)."),
    html_dir: Optional[Path] = HtmlOption,
) -> None:
    """Print the stiction and sliding matrices ([Pechgraber2025] Eqs. (23)-(25)) and the modal table.

    JSON: M, K_stiction, K_sliding, D_stiction, D_sliding, W (nested lists, SI) and
    frequencies_hz / damping_ratio = {"stiction", "sliding", "full"}, ascending
    (damping null for rigid-body modes at 0 Hz; a negative frequency is a mode of
    negative stiffness, statically unstable): the undamped modes of Eq. (26) with
    modal damping D'_ii / (2 omega_i). pole_frequencies_hz / pole_damping_ratio give
    the damped poles |lambda|/2 pi and -Re(lambda)/|lambda| (as python-control's damp).
    """
    _modes(stage, list(overrides or []), json_path, cart_mass, html_dir)


def register(group: typer.Typer) -> None:
    """Add ``modes`` to the ``stagelab dualstage`` group."""
    group.command("modes")(modes)
