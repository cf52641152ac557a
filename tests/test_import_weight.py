"""Heavy dependencies load only when used: ``stagelab --help``, ``stagelab yaw`` and ``import stagelab.lmstage`` stay light.

Each check runs a fresh interpreter and reads ``sys.modules`` at the end.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import typer.main

from stagelab.cli import COMMANDS, app
from stagelab.cli import dualstage as dualstage_cli
from stagelab.cli.lazy import LazyCommand, load_command

#: Loaded only by the commands and functions that use them.
HEAVY = ("xarray", "dask", "distributed", "matplotlib", "pint", "jinja2", "sympy", "control", "pandas")


def _loaded_after(code: str, modules) -> dict[str, bool]:
    probe = f"{code}\nimport json, sys\nprint(json.dumps({{m: m in sys.modules for m in {list(modules)!r}}}))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_lmstage_and_load_a_stage_loads_no_heavy_dependency_nor_numba():
    loaded = _loaded_after("import stagelab.lmstage\nstagelab.lmstage.load('cho2022-no4')", HEAVY + ("numba",))
    assert not any(loaded.values()), loaded


def test_help_loads_no_command_module_nor_numpy_numba_or_scipy():
    code = ("import sys\nfrom stagelab.cli import main\nsys.argv = ['stagelab', '--help']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    modules = HEAVY + ("numpy", "numba", "scipy", "stagelab.lmstage", "stagelab.dualstage", "stagelab.control")
    loaded = _loaded_after(code, modules)
    assert not any(loaded.values()), loaded


def test_yaw_command_module_loads_neither_scipy_signal_nor_the_dual_stage_side():
    modules = HEAVY + ("scipy.signal", "scipy.optimize", "scipy.stats", "stagelab.dualstage", "stagelab.control")
    loaded = _loaded_after("import stagelab.cli.lmstage", modules)
    assert not any(loaded.values()), loaded


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_command_table_names_each_command_with_its_own_help(name):
    module, text = COMMANDS[name]
    command = load_command(name, module)
    assert not isinstance(command, LazyCommand)
    assert (command.help or "").split("\n\n")[0].strip() == text


def test_root_group_lists_exactly_the_command_table():
    group = typer.main.get_group(app)
    assert list(group.commands) == list(COMMANDS)


def test_dualstage_simulate_command_module_loads_no_loop_shaping_signal_or_unit_library():
    modules = HEAVY + ("scipy.signal", "scipy.optimize", "scipy.interpolate", "scipy.stats", "stagelab.plots.control",
                       "stagelab.cli.dualstage_control", "markdown_it", "tomlkit")
    loaded = _loaded_after("import stagelab.cli.dualstage_simulate", modules)
    assert not any(loaded.values()), loaded


def test_parsing_string_options_and_defaults_loads_no_pydantic():
    code = ("import sys\nfrom stagelab.cli import main\n"
            "sys.argv = ['stagelab', 'dualstage', 'simulate', '--static', '1s', '--mode', 'bogus']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    assert _loaded_after(code, ("pydantic",)) == {"pydantic": False}


def test_parsing_typed_numbers_and_flags_loads_no_pydantic():
    code = ("import sys\nfrom stagelab.cli import main\n"
            "sys.argv = ['stagelab', 'repeatability', 'cho2022-no4', '--cycles', '3', '--points', '4', '--no-balancing',"
            " '--quiet', '--formulation', 'bogus']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    assert _loaded_after(code, ("pydantic",)) == {"pydantic": False}


def test_dualstage_help_loads_no_command_module():
    code = ("import sys\nfrom stagelab.cli import main\nsys.argv = ['stagelab', 'dualstage', '--help']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    modules = HEAVY + ("numba", "scipy", "stagelab.control", *sorted({m for m, _ in dualstage_cli.COMMANDS.values()}))
    loaded = _loaded_after(code, modules)
    assert not any(loaded.values()), loaded


@pytest.mark.parametrize("name", sorted(dualstage_cli.COMMANDS))
def test_dualstage_command_table_names_each_command_with_its_own_help(name):
    module, text = dualstage_cli.COMMANDS[name]
    command = load_command(name, module)
    assert not isinstance(command, LazyCommand)
    assert " ".join((command.help or "").split("\n\n")[0].split()) == text


def test_dualstage_group_lists_exactly_its_command_table():
    group = typer.main.get_group(dualstage_cli.app)
    assert list(group.commands) == list(dualstage_cli.COMMANDS)


#: Package -> modules its bare import must not load (each public name loads its own module on first use).
LAZY_PACKAGES = {
    "stagelab.control": ("numba", "stagelab.control.sos", "stagelab.control.cascade", "stagelab.control.margins",
                         "stagelab.control.tuning", "stagelab.control.interop", "stagelab.control.loopdata",
                         "stagelab.control.export"),
    "stagelab.linear": ("numpy", "stagelab.linear.frd", "stagelab.linear.modes", "stagelab.linear.discretize",
                        "stagelab.linear.state_space"),
    "stagelab.sweep": ("numpy", "stagelab.sweep.run", "stagelab.sweep.plan", "stagelab.sweep.spec",
                       "stagelab.sweep.store", "stagelab.progress"),
    "stagelab.report": ("numpy", "stagelab.report.render", "stagelab.report.model", "stagelab.report.errata",
                        "stagelab.report.provenance", "stagelab.results"),
    "stagelab.dualstage": ("numpy", "stagelab.dualstage.params", "stagelab.dualstage.loader",
                           "stagelab.dualstage.model.linear", "stagelab.dualstage.model.analysis",
                           "stagelab.dualstage.sim.batch", "stagelab.control"),
}


@pytest.mark.parametrize("package", sorted(LAZY_PACKAGES))
def test_importing_a_package_loads_none_of_its_modules(package):
    loaded = _loaded_after(f"import {package}", LAZY_PACKAGES[package])
    assert not any(loaded.values()), loaded


@pytest.mark.parametrize("package", sorted(LAZY_PACKAGES))
def test_every_public_name_of_a_lazy_package_is_its_module_object_and_listed_by_dir(package):
    import importlib
    import pkgutil

    from stagelab._lazy import deferred_imports

    pkg = importlib.import_module(package)
    table = deferred_imports(package)
    assert sorted(table) == sorted(pkg.__all__)
    # a public name that is also a module's would be shadowed by that module once something imports it
    assert not set(table) & {m.name for m in pkgutil.iter_modules(pkg.__path__)}
    assert set(pkg.__all__) <= set(dir(pkg))
    for name, (module, attr) in table.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(module), attr), name
    with pytest.raises(AttributeError, match="has no attribute 'not_a_name'"):
        pkg.not_a_name  # noqa: B018


def test_from_import_of_one_name_loads_only_its_module_and_submodules_still_import():
    code = ("from stagelab.control import PID\nfrom stagelab.report import errata\n"
            "assert PID.__module__ == 'stagelab.control.pid' and errata.__name__ == 'stagelab.report.errata'")
    loaded = _loaded_after(code, ("stagelab.control.pid", "stagelab.control.margins", "stagelab.report.render"))
    assert loaded == {"stagelab.control.pid": True, "stagelab.control.margins": False, "stagelab.report.render": False}


def test_dualstage_simulate_command_module_loads_no_loop_analysis_sweep_runner_report_or_batch_runner():
    modules = ("stagelab.control.margins", "stagelab.control.tuning", "stagelab.control.interop",
               "stagelab.linear.frd", "stagelab.sweep.run", "stagelab.report.render",
               "stagelab.dualstage.sim.batch", "stagelab.dualstage.model.analysis")
    loaded = _loaded_after("import stagelab.cli.dualstage_simulate", modules)
    assert not any(loaded.values()), loaded
