"""Stage-file validation of the lmstage schema: every bad input fails before any computation,
with a StageConfigError naming the key path."""

import math

import pytest
import tomllib
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from stagelab.config import bundled_stages, load_stage, stage_text
from stagelab.errors import StageConfigError
from stagelab.lmstage import load, read_lmstage
from stagelab.lmstage.params import PointMass

BUNDLED = ["cho2022-no1", "cho2022-no2", "cho2022-no3", "cho2022-no4", "cho2022-xstage"]


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_stages_load(name):
    assert name in bundled_stages()
    s = load(name)
    assert s.mass > 0 and len(s.blocks) == 4


def test_table2_platforms():
    """[Cho2022] Table 2: l = 0.5 m, w and weight per platform, HSR20 (250 kN/mm) on the corners."""
    for name, w, m in [("cho2022-no1", 0.3, 29.3), ("cho2022-no2", 0.5, 48.8), ("cho2022-no3", 0.8, 78.0), ("cho2022-no4", 1.0, 97.5)]:
        s = load(name)
        assert (s.platform.length, s.platform.width, s.mass) == (0.5, w, m)
        assert all(b.stiffness == 250e6 and b.damping == 1e4 for b in s.blocks)
        assert s.fo == pytest.approx(0.8) and s.cs == 0.0 and s.cm == 0.0 and s.mu == 0.02
        assert s.provenance["platform.mass"] == "paper"


def test_xstage_records_assumptions():
    s = load("cho2022-xstage")
    assert s.provenance["platform.mass"] == "assumed"
    assert s.provenance["platform.point_masses[0].mass"] == "paper"
    assert s.cs == 1.0  # rail 2 simply supported
    assert "assumed" in stage_text("cho2022-xstage")


def _doc(tmp_path, overrides=()):
    return load_stage("cho2022-no4", overrides)


def _refused_naming_key(override: str, key: str, words: str) -> None:
    with pytest.raises(StageConfigError) as info:
        load("cho2022-no4", [override])
    assert info.value.key == key, str(info.value)
    assert words in str(info.value)


@pytest.mark.parametrize(
    "override,key,words",
    [
        ("platform.mass='-97.5 kg'", "platform.mass", "positive"),
        ("platform.mass='97.5 furlongs'", "platform.mass", "has dimension [length], expected a quantity in kg"),
        ("platform.mass='97.5 blorgs'", "platform.mass", "unknown unit in '97.5 blorgs'"),
        ("rails[0].guide='HSR99'", "rails[0].guide", "unknown guide model"),
        ("rails[1].blocks[1].x='0.7 m'", "rails[1].blocks[1].x", "outside the platform"),
        ("friction.mu=nan", "friction.mu", "expected a finite number, got nan"),
        ("platform.width='nan m'", "platform.width", "expected a finite quantity in m, got 'nan m'"),
        ("rails[0].damping='10 N/mm'", "rails[0].damping", "expected a quantity in N*s/m"),
    ],
)
def test_bad_values_name_the_key(override, key, words):
    _refused_naming_key(override, key, words)


@pytest.mark.parametrize(
    "override,key,words",
    [
        pytest.param("drive.fo=1.5", "drive.fo", "expected at most 1, got 1.5", id="fo-above-1"),
        pytest.param("drive.mode='closed'", "drive.mode", "open-loop", id="unknown-drive-mode"),
        pytest.param("rails[0].y='0.9 m'", "rails[0].y", "outside", id="rail-outside-platform"),
        pytest.param("rails[0].blocks[0].colour='red'", "rails[0].blocks[0].colour", "unknown key", id="unknown-key"),
    ],
)
def test_out_of_range_choices_and_geometry_name_the_key(override, key, words):
    _refused_naming_key(override, key, words)


@pytest.mark.parametrize("table,key", [("platform", "length"), ("platform", "width"), ("drive", None)])
def test_missing_key(table, key):
    doc = load_stage("cho2022-no4")
    data = dict(doc.data)
    if key is None:
        data.pop(table)
        expect = table
    else:
        data[table] = {k: v for k, v in data[table].items() if k != key}
        expect = f"{table}.{key}"
    with pytest.raises(StageConfigError) as info:
        read_lmstage(type(doc)(doc.name, doc.kind, data))
    assert info.value.key == expect
    assert "missing" in str(info.value)


def test_missing_block_position():
    doc = load_stage("cho2022-no4")
    data = tomllib.loads(stage_text("cho2022-no4"))
    del data["rails"][1]["blocks"][0]["x"]
    with pytest.raises(StageConfigError) as info:
        read_lmstage(type(doc)(doc.name, doc.kind, data))
    assert info.value.key == "rails[1].blocks[0].x"


def test_point_mass_negative():
    with pytest.raises(StageConfigError):
        PointMass("w", -1.0, 0.0, 0.0)


BAD_VALUES = st.one_of(
    st.just("-1 kg"),
    st.just("nan"),
    st.just("1 parsec/fortnight"),
    st.just("banana"),
    st.floats(max_value=-1e-9, allow_nan=False, allow_infinity=False),
    st.just(float("nan")),
    st.just(float("inf")),
)
QUANTITY_KEYS = [
    "platform.mass",
    "platform.length",
    "platform.width",
    "rails[0].damping",
    "rails[1].blocks[0].x",
    "friction.mu",
    "profile.t_acc",
    "profile.acceleration",
]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(key=st.sampled_from(QUANTITY_KEYS), value=BAD_VALUES)
def test_random_bad_files_fail_with_key(key, value):
    data = tomllib.loads(stage_text("cho2022-no4"))
    node = data
    parts = key.replace("]", "").replace("[", ".").split(".")
    for part in parts[:-1]:
        node = node[int(part)] if part.isdigit() else node[part]
    if isinstance(node.get(parts[-1]), dict):
        node[parts[-1]]["value"] = value
    else:
        node[parts[-1]] = value
    doc = load_stage("cho2022-no4")
    if key == "rails[1].blocks[0].x" and isinstance(value, float) and math.isfinite(value) and value > -0.25:
        return  # a small negative x is a valid position
    with pytest.raises(StageConfigError) as info:
        read_lmstage(type(doc)(doc.name, doc.kind, data))
    # the message names the key path, the value received and what was expected
    assert info.value.key == key, str(info.value)
    message = str(info.value)
    assert message.startswith(key + ": ")
    shown = [repr(value)] if isinstance(value, str) else [str(value), f"{value:g}"]
    assert any(v in message for v in shown), message
    assert "expected" in message or "|x| <=" in message, message  # what was expected


def test_with_study_mapping():
    s = load("cho2022-no4")
    t = s.with_study(fo=0.2, cm=0.6, cs=0.6, pa=10e-6)
    assert t.drive.offset == pytest.approx(0.1)
    assert t.cm == pytest.approx(0.6)
    assert t.cs == pytest.approx(0.6)
    k = {b.name: b.stiffness for b in t.blocks}
    assert k["3"] / k["1"] == pytest.approx(0.25)
    e = {b.name: b.rail_offset for b in t.blocks}
    assert e == {"1": 0.0, "2": 0.0, "3": 0.0, "4": -10e-6}
    assert t.mass == s.mass and t.platform.inertia == s.platform.inertia
    u = s.with_study(cs=1.0)
    assert all(b.simply_supported for b in u.blocks if b.name in ("3", "4"))


@pytest.mark.parametrize(
    "kwargs,key,got",
    [
        ({"fo": 5.0}, "fo", "got 5"),
        ({"fo": -3.0}, "fo", "got -3"),
        ({"fo": float("nan")}, "fo", "got nan"),
        ({"cm": 1.2}, "cm", "got 1.2"),
        ({"cs": -1.0}, "cs", "got -1"),
        ({"cs": 1.5}, "cs", "got 1.5"),
        ({"pa": 0.02}, "pa", "got 0.02"),
        ({"mu": -0.1}, "mu", "got -0.1"),
        ({"damping": float("inf")}, "damping", "got inf"),
    ],
)
def test_with_study_rejects_bad_study_parameters(no4, kwargs, key, got):
    """Study parameters are checked before the stage is touched; the error names the parameter and the value."""
    with pytest.raises(StageConfigError) as info:
        no4.with_study(**kwargs)
    assert info.value.key == key
    assert got in str(info.value) and "expected" in str(info.value)


# -- [design] / [repeatability] tables --------------------

_STUDY_TABLES_TEXT = """
[design]
budget = "20 kg"
region_y = ["0.1 m", "0.45 m"]
[design.guides]
rail1 = ["HSR20", "HSR25"]

[repeatability]
cycles = 25
"""


def test_study_tables_pass_through_unchanged(tmp_path):
    path = tmp_path / "with_tables.toml"
    path.write_text(stage_text("cho2022-no4") + _STUDY_TABLES_TEXT)
    st = load(path)
    assert st == load("cho2022-no4")  # the yaw model does not use them
    assert st.study_tables == tomllib.loads(_STUDY_TABLES_TEXT)
    assert "study_tables" not in repr(st)  # sweep fingerprints (repr of the stage) unchanged
    assert load("cho2022-no4").study_tables == {}
    # kept by the modified copies the studies make
    assert st.with_study(fo=0.5).study_tables == st.study_tables


def test_study_tables_overridable_and_checked(tmp_path):
    path = tmp_path / "with_tables.toml"
    path.write_text(stage_text("cho2022-no4") + _STUDY_TABLES_TEXT)
    st = load(path, ["design.budget=30 kg"])
    assert st.study_tables["design"]["budget"] == "30 kg"
    bad = tmp_path / "bad.toml"
    bad.write_text('design = 5\n' + stage_text("cho2022-no4"))
    with pytest.raises(StageConfigError) as exc:
        load(bad)
    assert exc.value.key == "design" and "expected a table" in str(exc.value) and "5" in str(exc.value)
    other = tmp_path / "other.toml"
    other.write_text(stage_text("cho2022-no4") + "\n[studies]\nx = 1\n")
    with pytest.raises(StageConfigError) as exc:
        load(other)
    assert "studies" in str(exc.value)  # any other unknown table is still an error


def test_study_commands_read_their_tables_from_the_loaded_stage(tmp_path):
    path = tmp_path / "with_tables.toml"
    path.write_text(stage_text("cho2022-no4") + _STUDY_TABLES_TEXT)
    st = load(path)
    assert st == load(path) == load("cho2022-no4")
    tables = tomllib.loads(_STUDY_TABLES_TEXT)
    assert {k: dict(v) for k, v in st.study_tables.items()} == {k: tables[k] for k in ("design", "repeatability")}
