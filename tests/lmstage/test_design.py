"""Balancing-weight and guide design ([Cho2022] Section 4, Table 11)."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stagelab.cli import app
from stagelab.errors import StageConfigError
from stagelab.lmstage import load, read_lmstage
from stagelab.lmstage.design import DesignSpace, optimise, space_from_table, stage_with_design, worst_case_error
from stagelab.lmstage.stagefile import stage_to_toml
from stagelab.config import StageDocument
from stagelab.reproduce.cho2022.design import xstage_space


@pytest.fixture(scope="module")
def frictionless():
    """No.4 at FO 20 % without friction: the analytic optimum puts the CM on the drive line."""
    st = load("cho2022-no4").with_study(fo=0.2).replace(mu=0.0)
    return st


def test_optimiser_finds_the_analytic_balancing_mass(frictionless):
    st = frictionless
    d, yb = st.drive.offset, 0.45
    # CM on the drive line: m_b y_b / (m + m_b) = d  ->  m_b = m d / (y_b - d)
    analytic = st.mass * d / (yb - d)
    space = DesignSpace(budget=60.0, region_y=(yb, yb))
    res = optimise(st, space, "newton-euler")
    # minimize_scalar's xatol is 1e-4 of the 60 kg budget (6 g = 2e-4 of the 27.9 kg optimum)
    assert res.balancing_mass == pytest.approx(analytic, rel=5e-4)
    assert res.yaw_error < 1e-3 * res.baseline_yaw_error
    assert res.stage.cm == pytest.approx(st.fo, abs=1e-4)


def test_optimiser_with_free_position_goes_to_the_edge(frictionless):
    """For a fixed budget too small to reach the drive line, the weight goes as far out as allowed."""
    space = DesignSpace(budget=10.0, region_y=(0.2, 0.5))
    res = optimise(frictionless, space, "newton-euler", n_grid=5, maxiter=40)
    assert res.balancing_mass == pytest.approx(10.0, rel=1e-3)
    assert res.balancing_y == pytest.approx(0.5, abs=2e-3)


def test_guides_are_enumerated_and_simply_supported_wins_under_parallelism():
    st = load("cho2022-no4").with_study(fo=0.8)
    space = DesignSpace(budget=0.0, region_y=(0.0, 0.0), guides=(("HSR20",), ("HSR20", "simply_supported")), pa=10e-6)
    res = optimise(st, space, "newton-euler")
    assert len(res.candidates) == 2
    assert res.guides == ("HSR20", "simply_supported")
    assert repr(res).startswith("DesignResult('cho2022-no4', newton-euler: balancing 0 kg")
    ds = res.to_dataset()
    assert list(ds.candidate.values) == ["HSR20, HSR20", "HSR20, simply_supported"]
    assert ds.yaw_error.attrs["units"] == "um" and ds.attrs["guides"] == "HSR20, simply_supported"
    fig = res.plot()
    assert fig.axes and len(fig.axes[0].patches) == 2


def test_stroke_makes_the_worst_case_larger():
    st = load("cho2022-xstage")
    still = DesignSpace(budget=20.0, region_y=(0.4, 0.4))
    moving = DesignSpace(budget=20.0, region_y=(0.4, 0.4), moving_mass=13.5, stroke=(-0.15, 0.15))
    a = worst_case_error(st, still, 17.8, 0.4)
    b = worst_case_error(st, moving, 17.8, 0.4)
    assert b["worst"] > a["worst"]
    assert b["cm"].max() - b["cm"].min() == pytest.approx(13.5 * 0.3 / st.mass / (st.platform.width / 2), rel=1e-9)


def test_stage_toml_round_trips():
    st = load("cho2022-xstage")
    space = DesignSpace(budget=30.0, region_y=(0.4475, 0.4475), pa=5e-6)
    designed = stage_with_design(st, space, 25.0, 0.4475, ("HSR30L", "HSR20L"))
    back = read_lmstage(StageDocument("x", "lmstage", tomllib.loads(stage_to_toml(designed))))
    assert back.blocks == designed.blocks
    assert back.platform == designed.platform
    assert back.drive == designed.drive and back.profile == designed.profile and back.mu == designed.mu


def test_cli_design_json_and_the_written_file_evaluates_to_the_same_figure(tmp_path):
    out, js, yj = tmp_path / "d.toml", tmp_path / "d.json", tmp_path / "y.json"
    runner = CliRunner()
    r = runner.invoke(app, ["design", "cho2022-xstage", "--budget", "30 kg", "--region-y", "0.4475 m",
                            "--guides", "rail1=HSR35L", "--guides", "rail2=simply_supported",
                            "--out", str(out), "--json", str(js)])
    assert r.exit_code == 0, r.output
    payload = json.loads(js.read_text())
    for key in ("yaw_error_um", "baseline_yaw_error_um", "balancing_mass_kg", "guides", "design_file"):
        assert key in payload
    assert payload["design_file"] == str(out)
    assert payload["guides"] == {"rail 1": "HSR35L", "rail 2": "simply_supported"}
    r = runner.invoke(app, ["yaw", str(out), "--json", str(yj)])
    assert r.exit_code == 0, r.output
    yaw = json.loads(yj.read_text())
    if payload["worst_phase"] == "acceleration":
        assert abs(yaw["yaw_error_um"]) == pytest.approx(payload["yaw_error_um"], rel=1e-12)
    else:  # the file places the y stage at the worst position; yaw reports the acceleration phase
        assert abs(yaw["yaw_error_um"]) <= payload["yaw_error_um"] * (1 + 1e-6)


def test_bad_design_inputs():
    with pytest.raises(StageConfigError, match="budget"):
        DesignSpace(budget=-1.0, region_y=(0.0, 0.0))
    with pytest.raises(StageConfigError, match="region"):
        DesignSpace(budget=1.0, region_y=(0.3, 0.1))


@pytest.mark.parametrize("formulation", ["newton-euler", "cho2022"])
def test_table11_analysis_of_the_xstage(formulation):
    """[Cho2022] Table 11 scenario (docs/errata.md, erratum 16): the two models disagree on the weight."""
    st = load("cho2022-xstage")
    space = xstage_space(st, guides=(("HSR35L",), ("simply_supported",)))
    assert space.moving_mass == pytest.approx(13.52, abs=0.01)
    res = optimise(st, space, formulation, n_grid=5, maxiter=40)
    if formulation == "newton-euler":
        # the optimum centres the CM range on the drive line; the y-stage's first moment remains
        assert 0.5 * sum(res.cm_range) == pytest.approx(0.8, abs=0.01)
        assert 0.45 < res.yaw_error * 1e6 < 0.6
        assert res.yaw_error < 0.3 * res.baseline_yaw_error
    else:
        # Eq. (10) hardly depends on CM: a balancing weight only adds mass
        assert res.balancing_mass == pytest.approx(0.0, abs=0.5)
        assert res.yaw_error < res.baseline_yaw_error


def _rail(name: str, y: str, guide: str, damping: str) -> str:
    blocks = "".join(f'[[rails.blocks]]\nx = "{x}"\n' for x in ("-0.4 m", "0 m", "0.4 m"))
    return f'\n[[rails]]\nname = "{name}"\ny = "{y}"\nguide = "{guide}"\ndamping = "{damping}"{{note}}\n{blocks}'


USER_STAGE = ("""# my own stage: 1 m x 2 m, three blocks per rail
kind = "lmstage"
name = "mine"

[platform]
length = {value = "1 m", source = "assumed"}
width = "2 m"   # measured
mass = "430 kg"
{extra}
[drive]
fo = 0.8
""" + _rail("left", "0.9 m", "HSR35L", "10 N*s/mm").replace("{note}", "  # per rail")
              + _rail("right", "-0.9 m", "HSR20", "8 N*s/mm").replace("{note}", ""))

WEIGHT = """
[[platform.point_masses]]
name = "balancing weight"
mass = {value = "5 kg", source = "assumed", note = "a first guess"}
x = "0 m"
y = "500 mm"
"""


@pytest.mark.parametrize("extra", [WEIGHT, ""], ids=["with-weight", "without-weight"])
def test_designed_stage_file_is_the_input_with_the_designed_values(tmp_path, extra):
    from stagelab.config import load_stage
    from stagelab.lmstage.stagefile import stage_as_edit

    path = tmp_path / "mine.toml"
    path.write_text(USER_STAGE.replace("{extra}", extra), encoding="utf-8")
    doc = load_stage(path)
    st = read_lmstage(doc)
    space = DesignSpace(budget=20.0, region_y=(0.6, 0.6), pa=5e-6)
    designed = stage_with_design(st, space, 7.25, 0.6, ("HSR35L", "simply_supported"))
    text = stage_as_edit(doc, designed, source="designed", header=["designed"], name="mine-design")
    assert text is not None, "the edit reads back to the designed stage"
    assert text.startswith("# designed\n# my own stage") and "# measured" in text and "# per rail" in text
    assert "fo = 0.8" in text and "offset" not in text and 'damping = "10 N*s/mm"' in text
    assert 'value = "7.25 kg", source = "designed"' in text and 'value = "600 mm", source = "designed"' in text
    assert 'parallelism = {value = "5 um", source = "designed"' in text and "e-0" not in text
    assert text.count('source = "designed"') == (3 if extra else 4)  # weight mass, y (and x when added), PA
    assert 'simply_supported = true # designed' in text  # the guide choice of the right rail
    if extra:
        assert 'note = "was 5 kg (assumed)"' in text
    back = read_lmstage(StageDocument("mine-design", "lmstage", tomllib.loads(text)))
    assert [b.simply_supported for b in back.blocks] == [b.simply_supported for b in designed.blocks]
    assert back.platform.point_masses[-1].mass == pytest.approx(7.25)


USER = Path(__file__).resolve().parent.parent / "data" / "user-1x2m-430kg.toml"


@pytest.mark.parametrize("given, key, expected", [
    (dict(region_y=(0.5, 1.2)), "--region-y", r"'3 m:4 m' lies outside the platform: .*-1 m <= y <= 1 m \(platform width 2 m\)"),
    (dict(stroke=(-0.15, 0.15)), "--stroke", r"'3 m:4 m' has no effect without a travelling mass: give --moving-mass"),
    (dict(moving_mass=13.5), "--moving-mass", r"has no effect without its travel: give --stroke"),
    (dict(moving="balancing weight"), "--moving", r"has no effect without --moving-mass and --stroke"),
    (dict(moving="x stage", moving_mass=5.0, stroke=(-0.1, 0.1)), "--moving", r"no point mass of that name"),
    (dict(moving="balancing weight", moving_mass=5.0, stroke=(0.0, 0.3)), "--stroke",
     r"moves 'balancing weight' from y = 0.8 m to y = 1.1 m, outside the platform \(\|y\| <= 1 m\)"),
])
def test_design_space_checked_against_the_platform_before_any_work(given, key, expected):
    st = load(USER)
    written = {k: "3 m:4 m" for k in given}
    with pytest.raises(StageConfigError, match=expected) as err:
        space_from_table(st, None, written=written, **given)
    assert err.value.key == key


def test_design_table_entries_are_checked_like_the_options():
    st = load(USER)
    with pytest.raises(StageConfigError, match=r"design.region_x: '0.6 m' lies outside the platform: .*length 1 m"):
        space_from_table(st, {"region_x": "0.6 m"})
    with pytest.raises(StageConfigError, match=r"design.stroke: \['-1 cm', '1 cm'\] has no effect without a travelling"):
        space_from_table(st, {"stroke": ["-1 cm", "1 cm"]})
    space = space_from_table(st, {"moving_mass": "5 kg", "stroke": ["-1 cm", "1 cm"]}, region_y=(-1.0, 1.0))
    assert space.stroke_positions().size == 3


def test_cli_design_refuses_an_impossible_space_before_any_work(tmp_path):
    out = tmp_path / "d.toml"
    for args, expected in [
        (["--region-y", "3 m:4 m"], "error: --region-y: '3 m:4 m' lies outside the platform: the balancing mass must "
                                    "sit within -0.5 m <= y <= 0.5 m (platform width 1 m)"),
        (["--stroke", "-150 mm:150 mm"], "error: --stroke: '-150 mm:150 mm' has no effect without a travelling mass"),
        (["--moving-mass", "13.5 kg"], "error: --moving-mass: '13.5 kg' has no effect without its travel"),
    ]:
        res = CliRunner().invoke(app, ["design", "cho2022-no4", "--out", str(out), *args])
        assert res.exit_code == 2, res.output
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert lines == [expected + lines[0][len(expected):]] and lines[0].startswith(expected), res.output
        assert not out.exists()

    default = tmp_path / "cho2022-no4-design.toml"
    default.write_text("# an earlier design\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path)
        res = CliRunner().invoke(app, ["design", "cho2022-no4"])
    assert res.exit_code == 2 and res.output.strip() == (
        "error: --out: 'cho2022-no4-design.toml' exists (an earlier design); pass --force to replace it, "
        "or --out FILE.toml to write elsewhere"), res.output
    assert default.read_text() == "# an earlier design\n"
