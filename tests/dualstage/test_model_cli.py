"""`stagelab dualstage modes` and the plant-model section of `stagelab reproduce pechgraber2025`."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.dualstage import linear_model, load
from stagelab.reproduce.pechgraber2025 import model as model_section


def test_modes_json(tmp_path):
    out = tmp_path / "modes.json"
    res = CliRunner().invoke(app, ["dualstage", "modes", "--json", str(out)])
    assert res.exit_code == 0, res.output
    data = json.loads(out.read_text())
    for key in ("M", "K_stiction", "K_sliding", "D_stiction", "D_sliding", "W"):
        assert np.asarray(data[key]).shape == (3, 3), key
    st = linear_model("pechgraber2025", "stiction")
    np.testing.assert_allclose(data["K_stiction"], st.K)
    for regime, n in (("stiction", 3), ("sliding", 3), ("full", 5)):
        f = data["frequencies_hz"][regime]
        assert len(f) == n and f == sorted(f)
        assert len(data["damping_ratio"][regime]) == n
    assert data["frequencies_hz"]["stiction"][0] == pytest.approx(3.745, abs=1e-3)
    assert set(data["frequencies_hz"]) == set(data["damping_ratio"]) == {"stiction", "sliding", "full"}
    for regime in ("stiction", "sliding", "full"):
        f = data["pole_frequencies_hz"][regime]
        assert f == sorted(f) and len(data["pole_damping_ratio"][regime]) == len(f)
    assert "d1" in res.output  # the negative-d1 warning is shown


def test_modes_set_override_and_bad_value(tmp_path):
    out = tmp_path / "m.json"
    res = CliRunner().invoke(app, ["dualstage", "modes", "--set", "flexure.k1=94400 N/m", "--json", str(out)])
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["K_stiction"][0][0] == pytest.approx(94400 + 2 * 1700 / 0.562**2)
    res = CliRunner().invoke(app, ["dualstage", "modes", "--set", "platform.m_p=-3 kg"])
    assert res.exit_code == 2
    assert "platform.m_p" in res.output


def test_derived_expressions_match_the_model():
    s = load("pechgraber2025")
    names = {n: getattr(s, n) for n in ("a", "b", "c", "B", "m_p", "x_g", "y_g", "z_g", "J_xx", "J_zz",
                                         "k1", "k2", "k3", "d1", "d2", "d3", "g")}
    derived = model_section._derived(s)
    for (key, i, j), text in model_section.DERIVED_EXPRESSIONS.items():
        value = eval(text, {"__builtins__": {}}, dict(names))  # noqa: S307 - our own constant strings
        assert value == pytest.approx(derived[key][i, j], rel=1e-12, abs=1e-15), (key, i, j, text)


def test_reproduction_model_section():
    t = {x.key: x for x in model_section.tables(progress=False)}
    rows = t["matrices"].rows
    status = [r["status"] for r in rows]
    assert status.count("agrees") == 35
    assert status.count("missing in print") == 6
    assert status.count("sign erratum") + status.count("erratum") == 4
    assert all(not math.isnan(r["derived"]) for r in rows)
    claims = {r["claim"]: r for r in t["model_claims"].rows}
    assert all(r["status"].startswith(("confirmed", "new")) for r in claims.values())


def test_reproduction_model_figure(tmp_path):
    data = model_section.friction_curve()
    v, F = data["v"], data["F"]
    assert np.all(F[v > 0] > 0) and np.all(F[v < 0] < 0)
    (path,) = model_section.figures(tmp_path)
    assert path.is_file() and path.stat().st_size > 1000


def test_modes_html(tmp_path):
    res = CliRunner().invoke(app, ["dualstage", "modes", "--html", str(tmp_path)])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "index.html").read_text()
    assert "Modes of pechgraber2025" in text and "translation" in text


@pytest.mark.parametrize("args, words", [
    (["--set", "flexure.k1=12 kg"], "flexure.k1"),
    (["--set", "flexure.k1"], "dotted.key=VALUE"),
    (["--set", "nonsense.key=3"], "nonsense"),
    (["/nonexistent/stage.toml"], "does not exist"),
    (["cho2022-no1"], "lmstage"),
    (["no-such-stage"], "bundled"),
])
def test_modes_errors_are_one_line_exit_2(args, words):
    res = CliRunner().invoke(app, ["dualstage", "modes", *args])
    assert res.exit_code == 2, res.output
    text = res.output.strip()
    assert text.startswith("error:") and "\n" not in text, text
    assert words in text
    assert "Traceback" not in res.output
