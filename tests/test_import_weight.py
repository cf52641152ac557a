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


def test_help_loads_no_command_module_nor_numba_or_scipy():
    code = ("import sys\nfrom stagelab.cli import main\nsys.argv = ['stagelab', '--help']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass")
    modules = HEAVY + ("numba", "scipy", "stagelab.lmstage", "stagelab.dualstage", "stagelab.control")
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
