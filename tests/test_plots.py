"""stagelab.plots: one figure factory, ax=/axes= on every plot, no backend switching."""

from __future__ import annotations

import ast
import inspect
import subprocess
import sys
from pathlib import Path

import matplotlib
import numpy as np
import pytest
import xarray as xr
from matplotlib.figure import Figure

from stagelab.errors import StageConfigError
from stagelab.plots import control, dualstage, lmstage, sweep, sysid
from stagelab.plots.figure import new_figure

SRC = Path(__file__).resolve().parents[1] / "src" / "stagelab"
PLOT_MODULES = (lmstage, dualstage, control, sysid)


def test_every_public_plot_function_takes_ax_or_axes_and_is_named_figure():
    for module in PLOT_MODULES:
        for name in module.__all__:
            obj = getattr(module, name)
            if not callable(obj):
                continue
            params = inspect.signature(obj).parameters
            assert name.endswith("_figure"), f"{module.__name__}.{name}"
            assert ("ax" in params) != ("axes" in params), f"{module.__name__}.{name}"
            assert (params.get("ax") or params.get("axes")).default is None


def test_no_library_module_switches_the_backend_or_saves_past_fileio():
    offenders = []
    for path in SRC.rglob("*.py"):
        text = path.read_text(encoding="utf-8")
        if "matplotlib.use(" in text:
            offenders.append(f"{path}: matplotlib.use")
        if ".savefig(" in text and path.name != "fileio.py" and "report" not in path.parts:
            offenders.append(f"{path}: savefig")
    assert offenders == []


def test_every_legend_of_the_plots_has_a_fixed_place():
    # loc="best", matplotlib's default, searches the positions against every data point at each draw
    offenders = []
    for path in sorted((SRC / "plots").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "legend":
                loc = next((k.value for k in node.keywords if k.arg == "loc"), None)
                if loc is None or (isinstance(loc, ast.Constant) and loc.value == "best"):
                    offenders.append(f"{path.name}:{node.lineno}")
    assert offenders == []


def test_family_legend_stands_beside_the_last_panel_and_lists_each_label_once():
    x = [0.0, 1.0, 2.0]
    curves = {"No.1": [0.0, 1.0, 2.0], "No.2": [0.0, 2.0, 4.0]}
    fig = lmstage.family_figure(x, {}, panels={"left": curves, "right": curves}, paper={"No.2": [0.0, 2.1, 3.9]},
                                xlabel="x [-]", ylabel="y [-]", title="t")
    fig.draw_without_rendering()
    first, last = fig.axes
    legend = last.get_legend()
    assert first.get_legend() is None
    assert [t.get_text() for t in legend.get_texts()] == ["No.1", "No.2", "No.2 (paper)"]
    assert legend.get_window_extent().x0 >= last.get_window_extent().x1


def _pyplot_figures() -> list[int]:
    pyplot = sys.modules.get("matplotlib.pyplot")
    return pyplot.get_fignums() if pyplot is not None else []


def test_drawing_keeps_the_backend_and_pyplot_state():
    before, open_figures = matplotlib.get_backend(), _pyplot_figures()
    fig = lmstage.waveforms_figure(np.linspace(0, 0.01, 5), {"a": np.ones(5) * 1e-6}, title="t")
    assert isinstance(fig, Figure)
    assert matplotlib.get_backend() == before
    assert _pyplot_figures() == open_figures


def test_systems_do_not_import_matplotlib():
    code = "import sys, stagelab.lmstage, stagelab.dualstage; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_new_figure_reuses_the_axes_given():
    fig = Figure()
    axes = fig.subplots(2, 2)
    got, grid = new_figure(axes, nrows=2, ncols=2)
    assert got is fig and grid.shape == (2, 2) and grid[1, 0] is axes[1, 0]
    with pytest.raises(StageConfigError, match="expected 4 axes"):
        new_figure(axes[0], nrows=2, ncols=2)
    own, grid = new_figure(nrows=3)
    assert isinstance(own, Figure) and grid.shape == (3, 1)


def _sweep_dataset():
    cs = np.array([0.0, 0.4, 0.8])
    cm = np.array([0.2, 0.6])
    yaw = xr.DataArray(np.arange(6.0).reshape(3, 2), dims=("cs", "cm"), coords={"cs": cs, "cm": cm})
    return xr.Dataset({"yaw_urad": yaw}, attrs={"stage": "s", "formulation": "f", "numerics": "n", "fixed": '{"fo": 0.8}'})


def test_plots_draw_into_the_callers_axes_and_leave_its_title():
    fig = Figure()
    ax = fig.subplots(1, 3)
    assert sweep.sweep_figure(_sweep_dataset(), ax=ax[0]) is fig
    assert ax[0].get_title().startswith("sweep of s") and "FO = 80 %" in ax[0].get_title()
    x = [0.0, 1.0, 2.0]
    got = lmstage.family_figure(x, {}, xlabel="x", ylabel="y", title="T",
                                panels={"p": {"a": [1, 2, 3]}, "q": {"a": [3, 2, 1]}}, axes=ax[1:])
    assert got is fig and fig.get_suptitle() == ""
    own = lmstage.family_figure(x, {}, xlabel="x", ylabel="y", title="T", panels={"p": {"a": [1, 2, 3]}})
    assert own is not fig and own.get_suptitle() == "T"


def test_friction_and_decoupled_plant_figures_into_given_axes():
    fig = Figure()
    ax = fig.subplots(3, 2)
    v = np.linspace(-0.01, 0.01, 21)
    data = {"v": v, "F": np.sign(v) * 2.0, "params": {"r_c": 2.0, "r_s": 3.0, "r_v": 10.0, "v0": 1e-3},
            "source": "assumed"}
    assert dualstage.friction_figure(data, ax=ax[0, 0]) is fig
    f = np.logspace(0, 3, 20)
    G = np.ones((f.size, 3, 3), complex) / (1j * f[:, None, None]) ** 2
    bode = {"f_hz": f, "channels": ["yaw", "pitch", "translation"], "stiction": {"G": G}, "sliding": {"G": G}}
    assert control.decoupled_plant_figure(bode, axes=ax[1:, :]) is fig
    assert ax[1, 0].get_title() == "stiction regime" and fig.get_suptitle() == ""
