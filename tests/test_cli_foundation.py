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
