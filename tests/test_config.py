"""stagelab.config: stage documents, overrides and the validating Reader."""

import textwrap

import pytest

from stagelab.config import Reader, apply_overrides, bundled_stages, load_stage
from stagelab.errors import StageConfigError

DOC = textwrap.dedent(
    """
    kind = "lmstage"
    name = "test"
    [platform]
    length = "0.5 m"
    mass = {value = "97.5 kg", source = "paper", note = "Table 2"}
    [[blocks]]
    x = "0.25 m"
    [[blocks]]
    x = "-0.25 m"
    """
)


@pytest.fixture
def stage_file(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(DOC)
    return path


def test_load_from_path(stage_file):
    doc = load_stage(stage_file)
    assert doc.kind == "lmstage" and doc.name == "test"
    r = doc.reader().sub("platform")
    assert r.quantity("length", "m") == 0.5
    assert r.quantity("mass", "kg", positive=True) == 97.5
    assert r.provenance("mass") == "paper" and r.note("mass") == "Table 2"


def test_overrides_are_validated_like_the_file(stage_file):
    doc = load_stage(stage_file, ["platform.mass=-3", "blocks[1].x=0.1 m"])
    r = doc.reader()
    assert r.items("blocks")[1].quantity("x", "m") == pytest.approx(0.1)
    assert r.sub("platform").provenance("mass") == "override"  # no longer the paper's value
    assert "97.5 kg" in r.sub("platform").note("mass") and "[paper]" in r.sub("platform").note("mass")
    with pytest.raises(StageConfigError, match=r"platform\.mass: expected a positive"):
        r.sub("platform").quantity("mass", "kg", positive=True)


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("nosuch.key=1", "there is no 'nosuch'"),
        ("blocks[5].x=1", "there is no"),
        ("platform.length", "dotted.key=VALUE"),
    ],
)
def test_bad_overrides(stage_file, override, fragment):
    with pytest.raises(StageConfigError, match=fragment):
        load_stage(stage_file, [override])


def test_reader_errors_name_key_path():
    r = Reader({"blocks": [{"x": "1 kg"}, {"y": 1}]})
    blocks = r.items("blocks")
    with pytest.raises(StageConfigError) as info:
        blocks[0].quantity("x", "m")
    assert info.value.key == "blocks[0].x"
    with pytest.raises(StageConfigError, match=r"blocks\[1\]\.x: missing required key"):
        blocks[1].quantity("x", "m")
    with pytest.raises(StageConfigError, match="unknown key"):
        blocks[1].check_unknown({"x"})
    with pytest.raises(StageConfigError, match="one of"):
        Reader({"f": "euler"}).string("f", choices=("newton-euler", "cho2022"))
    with pytest.raises(StageConfigError, match="source"):
        Reader({"k": {"value": 1, "source": "guess"}}).quantity("k", "N/m")


def test_unknown_stage_lists_bundled():
    with pytest.raises(StageConfigError, match="bundled:"):
        load_stage("no-such-stage-xyz")


def test_wrong_kind(tmp_path):
    p = tmp_path / "k.toml"
    p.write_text('kind = "robot"\n')
    with pytest.raises(StageConfigError, match="kind"):
        load_stage(p)


def test_invalid_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("kind = \n")
    with pytest.raises(StageConfigError, match="not valid TOML"):
        load_stage(p)


def test_bundled_stages_load():
    for name in bundled_stages():
        doc = load_stage(name)
        assert doc.name == name
        assert doc.kind in ("lmstage", "dualstage")


def test_apply_overrides_does_not_mutate():
    data = {"a": {"b": 1}}
    out = apply_overrides(data, ["a.b=2"])
    assert data["a"]["b"] == 1 and out["a"]["b"] == 2
