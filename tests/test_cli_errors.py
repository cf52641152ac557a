"""The command line's own conventions: usage errors as one line, --version everywhere, help as written."""

import re

import pytest
import typer
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.cli.group import walk_commands
from stagelab.cli.lazy import LazyCommand, load_command

runner = CliRunner()


def _tree():
    """(path of names, click command) of every command and group, the root first (every command imported)."""
    root = typer.main.get_command(app)

    def resolve(group):
        for name, command in list(getattr(group, "commands", {}).items()):
            if isinstance(command, LazyCommand):
                group.commands[name] = command = load_command(name, command.module)
                root.adopt(command)
            resolve(command)

    resolve(root)
    return list(walk_commands(root))


def _one_error_line(result) -> str:
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    return lines[0]


@pytest.mark.parametrize("args,expected", [
    (["dualstage", "tune", "--fc", "abc"], "error: --fc: expected a number, got 'abc'"),
    (["dualstage", "tune", "--fc=1e"], "error: --fc: expected a number, got '1e'"),
    (["repeatability", "cho2022-no4", "--cycles", "1.5"], "error: --cycles: expected an integer, got '1.5'"),
    (["dualstage", "tune", "--fc"], "error: --fc: expects a value, none given"),
    (["yaw"], "error: STAGE: missing (a required argument)"),
    (["sweep", "cho2022-no4", "--grid", "fo=0.8"], "error: --out: missing (a required option)"),
    (["yaw", "cho2022-no4", "--foo"], "error: --foo: no such option; did you mean --fo?"),
    (["yaw", "cho2022-no4", "extra"], "error: unexpected extra argument 'extra'"),
    (["nosuch"], "error: no such command 'nosuch'"),
    (["dualstage", "nosuch"], "error: no such command 'nosuch'"),
    (["yaw", "cho2022-no4", "--html", "report.html"], "error: --html: expected a directory for index.html"),
])
def test_usage_errors_are_one_line_in_the_style_of_stagelab_errors(args, expected):
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    line = _one_error_line(result)
    assert line.startswith(expected), line


@pytest.mark.parametrize("flag", ["--version", "-V"])
def test_every_command_and_group_prints_the_version(flag):
    from stagelab import __version__

    for path, _command in _tree():
        result = runner.invoke(app, [*path, flag])
        assert result.exit_code == 0, (path, result.output)
        assert result.output.strip() == f"stagelab {__version__}", path


def _source_help(command) -> list[str]:
    """The help strings of a command and its parameters as written in the source (Rich escapes undone)."""
    texts = [command.help or "", command.epilog or ""]
    texts += [getattr(p, "help", None) or "" for p in command.params]
    return [t.replace("\\[", "[") for t in texts]


def _flat(text: str) -> str:
    """Text without the help panel's box drawing, runs of white space as one space."""
    return " ".join(re.sub(r"[│╭╮╰╯─┃━]", " ", text).split())


def test_every_bracket_of_every_help_text_is_shown():
    seen = 0
    for path, command in _tree():
        result = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "400"})
        assert result.exit_code == 0, (path, result.output)
        shown = _flat(result.output)
        for text in _source_help(command):
            for token in re.findall(r"\[+[^\[\]]*\]+", text):
                seen += 1
                assert _flat(token) in shown, (path, token)
    assert seen >= 10  # [deg], [s], [Hz], [[platform.points]], [Cho2022], ...


def test_help_of_tune_keeps_units_and_yaw_keeps_the_points_table():
    tune = _flat(runner.invoke(app, ["dualstage", "tune", "--help"], env={"COLUMNS": "400"}).output)
    assert "Target phase margin [deg]" in tune
    yaw = _flat(runner.invoke(app, ["yaw", "--help"], env={"COLUMNS": "400"}).output)
    assert "a [[platform.points]] name" in yaw
    experiment = _flat(runner.invoke(app, ["dualstage", "experiment", "--help"], env={"COLUMNS": "400"}).output)
    assert "(t [s], F_a, F_b, F_c [N])" in experiment


def _examples(command, pattern: str) -> list[str]:
    return [m for text in _source_help(command) for m in re.findall(pattern, text)]


def test_every_set_example_in_the_help_names_a_key_of_the_commands_stage():
    from stagelab.dualstage import load as load_dualstage
    from stagelab.lmstage import load as load_lmstage

    checked = 0
    for path, command in _tree():
        for key, value in _examples(command, r"--set ([\w.\[\]]+)='([^']*)'"):
            load = load_dualstage if path[:1] == ("dualstage",) else load_lmstage
            stage = "pechgraber2025" if path[:1] == ("dualstage",) else "cho2022-no4"
            load(stage, [f"{key}={value}"])  # a key the stage does not have is an error
            checked += 1
    assert checked >= 10


def test_the_grid_examples_of_the_sweep_help_are_valid_grids():
    from stagelab.lmstage import load
    from stagelab.lmstage.studies import make_plan, sweep_parameters

    sweep = dict((path, c) for path, c in _tree())[("sweep",)]
    grid_help = next(p.help for p in sweep.params if "--grid" in getattr(p, "opts", ()))
    examples = [e.split(" (")[0].strip() for e in grid_help.split(":", 1)[1].split("|")]
    params = sweep_parameters(load("cho2022-no4"))
    assert len(examples) == 4
    for spec in examples:
        make_plan([re.sub(r"\.\s*Repeatable\.?$", "", spec)], params)
