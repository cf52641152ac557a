"""The CLI foundation: stage listing, errors as one line with exit code 2."""

import json

from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.cli.common import to_jsonable, write_json

runner = CliRunner()


def test_version():
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0 and "stagelab" in result.stdout


def test_stage_list_and_unknown_show():
    result = runner.invoke(app, ["stage", "list"])
    assert result.exit_code == 0
    bad = runner.invoke(app, ["stage", "show", "no-such-stage"])
    assert bad.exit_code == 2
    assert "unknown stage 'no-such-stage'" in bad.output


def test_reproduce_unknown_paper():
    result = runner.invoke(app, ["reproduce", "nobody2099"])
    assert result.exit_code == 2
    assert "unknown paper" in result.output


def test_write_json_atomic_and_nan(tmp_path):
    import numpy as np

    path = write_json(tmp_path / "sub" / "x.json", {"a": np.arange(3), "b": float("nan"), "c": np.float64(2.5)})
    assert json.loads(path.read_text()) == {"a": [0, 1, 2], "b": None, "c": 2.5}
    assert not list((tmp_path / "sub").glob("*.tmp"))
    assert to_jsonable((1, 2)) == [1, 2]


def test_stage_show_is_an_exact_copy(tmp_path):
    """`stagelab stage show NAME > my.toml` gives the bundled file byte for byte, and it loads as a path."""
    from stagelab.config import bundled_stages
    from stagelab.lmstage import load

    result = runner.invoke(app, ["stage", "show", "cho2022-no4"])
    assert result.exit_code == 0
    assert result.stdout == bundled_stages()["cho2022-no4"].read_text(encoding="utf-8")
    path = tmp_path / "my.toml"
    path.write_text(result.stdout)
    assert load(str(path)) == load("cho2022-no4")


def test_emit_writes_json_figure_and_report_drawing_the_figure_once(tmp_path):
    from matplotlib.figure import Figure

    from stagelab.cli.emit import Report, emit

    drawn = []

    def figure():
        fig = Figure()
        fig.add_subplot().plot([0, 1], [1, 0])
        drawn.append(fig)
        return fig

    fig = emit({"a": 1.5, "b": float("nan")}, json_path=tmp_path / "out.json", plot_path=tmp_path / "p" / "f.svg",
               html_dir=tmp_path / "html", figure=figure, report=Report("t", results=[("R", {"a": 1.5})]))
    assert drawn == [fig]
    assert json.loads((tmp_path / "out.json").read_text()) == {"a": 1.5, "b": None}
    assert (tmp_path / "p" / "f.svg").read_text().lstrip().startswith("<?xml")
    assert 'data:image/png;base64,' in (tmp_path / "html" / "index.html").read_text()


def test_emit_draws_nothing_without_plot_or_report(tmp_path):
    from stagelab.cli.emit import Report, emit

    def figure():
        raise AssertionError("drawn although no file needs it")

    assert emit({"a": 1}, json_path=tmp_path / "a.json", figure=figure, report=Report("t")) is None
    assert emit(figure=figure) is None
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_check_outputs_refuses_a_plot_suffix_that_is_no_figure_format(tmp_path):
    import pytest

    from stagelab.cli.emit import check_outputs
    from stagelab.errors import StageConfigError

    check_outputs(json_path=tmp_path / "a.json", plot_path=tmp_path / "f.pdf", files={"--out": tmp_path / "x.toml"})
    with pytest.raises(StageConfigError, match=r"expected a file ending in .*\.png.*received '\.dat'") as err:
        check_outputs(plot_path=tmp_path / "f.dat")
    assert err.value.key == "--plot"
    with pytest.raises(StageConfigError, match="is a directory") as err:
        check_outputs(files={"--stage-out": tmp_path})
    assert err.value.key == "--stage-out"


def test_yaw_with_a_bad_plot_suffix_fails_before_the_run(tmp_path):
    result = runner.invoke(app, ["yaw", "cho2022-no4", "--plot", str(tmp_path / "yaw.dat")])
    assert result.exit_code == 2
    assert "--plot: cannot write a figure" in result.output and "converged yaw" not in result.output


def test_python_dash_m_stagelab_runs_the_command_line_as_the_stagelab_script():
    import subprocess
    import sys

    from stagelab import __version__

    def run(*args, module=True):
        how = ["-m", "stagelab"] if module else ["-c", "import sys; from stagelab.cli import main; sys.exit(main())"]
        return subprocess.run([sys.executable, *how, *args], capture_output=True, text=True)

    version = run("--version")
    assert (version.returncode, version.stdout.strip()) == (0, f"stagelab {__version__}")
    for args in (["stage", "list"], ["nosuch"]):
        by_module, by_script = run(*args), run(*args, module=False)  # the console script calls main()
        assert (by_module.returncode, by_module.stdout, by_module.stderr) == \
            (by_script.returncode, by_script.stdout, by_script.stderr), args
    assert by_module.returncode == 2 and by_module.stderr.startswith("error: no such command 'nosuch'")


def test_collection_pauses_while_the_command_line_starts_and_resumes_as_a_command_runs():
    import gc

    from stagelab.cli import collection

    try:
        collection.pause()
        assert not gc.isenabled()
        assert runner.invoke(app, ["stage", "--help"]).exit_code == 0  # help: no command's work, still paused
        assert not gc.isenabled()
        assert runner.invoke(app, ["stage", "list"]).exit_code == 0
        assert gc.isenabled() and gc.get_freeze_count() > 0  # the start-up objects frozen, collection on
        collection.finish()
        assert gc.isenabled()
    finally:
        collection.resume()
        gc.unfreeze()
        gc.enable()
