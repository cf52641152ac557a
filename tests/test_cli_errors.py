"""The command line's own conventions: usage errors as one line, --version everywhere, help as written."""

import re

import pytest
import typer
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.cli.group import _refuse_repeated_flag, walk_commands
from stagelab.cli.lazy import LazyCommand, load_command
from stagelab.config import load_stage
from stagelab.dualstage.sim.disturbances import from_stage_document
from stagelab.errors import StageConfigError, StagelabWarning
from stagelab.units import parse_quantity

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


def test_flags_are_listed_in_the_help_without_a_type_and_options_with_theirs():
    shown = {}
    for args in ([], ["stage"], ["sweep"]):
        shown[args[0] if args else ""] = text = _flat(runner.invoke(app, [*args, "--help"], env={"COLUMNS": "400"}).output)
        assert "<bool>" not in text, args
        assert "--version -V Print the version and exit." in text and "--help Show this message and exit." in text, args
    assert "--progress --no-progress Progress bar" in shown["sweep"] and "--quiet -q No progress bars" in shown["sweep"]
    assert "--random <int>" in shown["sweep"]


def test_a_command_adopted_twice_keeps_its_help_escaped_once_and_each_check_wrapped_once():
    root = typer.main.get_command(app)
    command = load_command("sweep", "stagelab.cli.lmstage_studies")
    root.adopt(command)
    before = (command.help, [(p.help, p.process_value) for p in command.params])
    root.adopt(command)
    assert (command.help, [(p.help, p.process_value) for p in command.params]) == before
    flag = next(p for p in command.params if "--progress" in p.opts)
    checked = flag.process_value
    _refuse_repeated_flag(flag)
    assert flag.process_value is checked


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


# --- bad values of every option, found from the command table -----------------------------------------
def _value_options():
    """(command path, option, is a float option) of every value-taking option of every command."""
    out = []
    for path, command in _tree():
        if hasattr(command, "commands"):
            continue
        for param in command.params:
            opts = [o for o in getattr(param, "opts", ()) if o.startswith("--")]
            if getattr(param, "param_type_name", "") != "option" or getattr(param, "is_flag", False) or not opts \
                    or opts[0] in ("--version", "--help"):
                continue
            annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
            out.append((path, opts[0], annotation is float))
    return out


def test_an_empty_value_of_any_option_is_refused_naming_the_option():
    options = _value_options()
    assert len(options) > 100  # every command's options, not a sample
    for path, option, _ in options:
        res = runner.invoke(app, [*path, option, ""])
        line = _one_error_line(res)
        assert res.exit_code == 2 and line.startswith(f"error: {option}: expected a value, got an empty string"), \
            (path, option, line)


@pytest.mark.parametrize("value,expected", [
    ("nan", "expected a finite number (got 'nan')"),
    ("inf", "expected a finite number (got 'inf')"),
    ("-inf", "expected a finite number (got '-inf')"),
    ("1e300", "expected a number of magnitude at most 1e9 (a larger one can only be a mistake"),
])
def test_number_options_refuse_non_finite_and_implausible_values(value, expected):
    floats = [(p, o) for p, o, is_float in _value_options() if is_float]
    assert len(floats) >= 15
    for path, option in floats:
        res = runner.invoke(app, [*path, f"{option}={value}"])
        assert res.exit_code == 2 and f"error: {option}: {expected}" in _one_error_line(res), (path, option)


def test_a_pasted_blob_is_cut_in_the_message_and_the_key_stays_in_front():
    blob = "x" * 5000
    line = _one_error_line(runner.invoke(app, ["yaw", "cho2022-no4", "--pa", blob]))
    assert line.startswith("error: --pa: unknown unit in 'xxxx") and "... (5000 characters)" in line
    assert len(line) < 400
    line = _one_error_line(runner.invoke(app, ["yaw", "cho2022-no4", "--json", blob + ".json"]))
    assert line.startswith("error: --json: the path is too long (5005 characters")


@pytest.mark.parametrize("args,expected", [
    (["sweep", "cho2022-no4", "--grid", "cm=0,0.5", "--out", "s.nc", "--fo", "nan"], "--fo: expected a finite number, got 'nan'"),
    (["sweep", "cho2022-no4", "--grid", "cm=0,0.5", "--out", "s.nc", "--cs", "-1"], "--cs: expected a centre of stiffness"),
    (["sweep", "cho2022-no4", "--grid", "cm=0,0.5", "--out", "s.nc", "--random", "2", "--seed", "-1"],
     "--seed: expected an integer >= 0, got '-1'"),
    (["dualstage", "identify", "r.csv", "--seed", "-1"], "--seed: expected an integer >= 0, got '-1'"),
    (["dualstage", "robustness", "--uncertainty", "m_p=10%", "--seed=-3"], "--seed: expected an integer >= 0, got '-3'"),
    (["repeatability", "cho2022-no4", "--cycles", "0"], "--cycles: expected a positive integer, got 0"),
    (["repeatability", "cho2022-no4", "--moving-mass", "1e300"], "--moving-mass: expected a mass of magnitude at most 1e6 kg"),
    (["yaw", "cho2022-no4", "--set", "abc"], "--set: override 'abc' is not of the form dotted.key=VALUE"),
    (["yaw", "cho2022-no4", "--set", "platform.mass=1e300 kg"],
     "platform.mass: expected a mass of magnitude at most 1e6 kg (a larger one can only be a mistake: check the "
     "exponent and the unit), got '1e300 kg'"),
    (["yaw", "no-such-stage"], "stage: unknown stage 'no-such-stage'"),
    (["dualstage", "loop", "--discrete", "--fs", "-1"], "--fs: expected a positive sampling frequency"),
    (["dualstage", "tune", "--pm", "100"], "--pm: expected a phase margin in (0, 90) deg"),
    (["dualstage", "tune", "--on", "abc"], "--on: expected on = 'worst-case'"),
    (["dualstage", "export", "--out", "c.json", "--prefix", "5 kg"], "--prefix: expected a C identifier"),
    (["dualstage", "robustness", "--uncertainty", "m_p=10%", "--samples", "0"], "--samples: expected at least 1 sample"),
    (["dualstage", "robustness", "--uncertainty", "m_p=10%", "--samples", "1000000000000000"],
     "--samples: the robustness study has 1,000,000,000,000,000 plants and needs about"),
    (["dualstage", "simulate-frf", "--out", "f.csv", "--periods", "0"], "--periods: expected at least 1 multisine period"),
    (["dualstage", "simulate-frf", "--out", "f.csv", "--periods", "100000000000"], "--periods: the multisine record"),
    (["dualstage", "simulate-frf", "--out", "f.csv", "--dt", "1 ns"], "--dt: no excited line between"),
    (["dualstage", "simulate", "--seeds", "-1"], "--seeds: expected non-negative seeds as A:B"),
    (["dualstage", "tune", "--plants", "no-such-stage"], "--plants: unknown stage 'no-such-stage'"),
    (["dualstage", "loop", "--controller", "."], "--controller: '.' is a directory; expected a controller file"),
])
def test_option_values_once_accepted_or_keyless_are_refused_naming_the_option(args, expected, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and expected in _one_error_line(res), res.output
    assert not any(tmp_path.iterdir())  # nothing written


def test_an_unusual_value_warns_after_the_run_and_a_failing_run_shows_only_its_error():
    with pytest.warns(StagelabWarning, match=r"platform.mass = '2e4 kg' is an unusually large mass for a stage"):
        assert parse_quantity("2e4 kg", "kg", "platform.mass") == 2e4
    res = runner.invoke(app, ["yaw", "cho2022-no4", "--set", "platform.mass=2e4 kg", "--point", "nosuch"])
    assert "--point: " in _one_error_line(res)  # the warning is not shown: the run failed


def test_a_typo_of_a_stage_file_key_suggests_the_key():
    doc = load_stage("pechgraber2025", ["disturbances.spindle.amplitud='1 N'"])
    with pytest.raises(StageConfigError, match=r"disturbances.spindle.amplitud: unknown key\(s\) 'amplitud' "
                                               r"\(did you mean 'amplitude'\?\)"):
        from_stage_document(doc)
