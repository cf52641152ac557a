"""stagelab.config.toml_writer and stagelab.config.spec."""

from __future__ import annotations

import math
import tomllib

import pytest

from stagelab.config import toml_writer
from stagelab.config.spec import ParameterSpec, ParameterTable
from stagelab.errors import StageConfigError


def test_dumps_reads_back_with_tables_arrays_and_provenance():
    data = {
        "kind": "lmstage",
        "name": 'a "quoted"\nname',
        "flag": True,
        "n": 3,
        "platform": {"mass": toml_writer.quantity(0.1 + 0.2, "kg"), "sub": {"x": [1.0, 2.5]}},
        "flexure": {"k1": toml_writer.tagged(toml_writer.quantity(47213.187345678, "N/m"), "identified", "+- 3 N/m")},
        "rails": [{"name": "A", "blocks": [{"x": "0.1 m"}, {"x": "0.2 m"}]}, {"name": "B"}],
    }
    text = toml_writer.dumps(data, header=["generated"])
    assert text.startswith("# generated\n") and 'k1 = {value = "47213.187345678 N/m", source = "identified"' in text
    back = tomllib.loads(text)
    assert back["name"] == data["name"] and back["platform"]["mass"] == "0.30000000000000004 kg"
    assert back["rails"][0]["blocks"][1]["x"] == "0.2 m" and back["rails"][1] == {"name": "B"}
    assert back["platform"]["sub"]["x"] == [1.0, 2.5] and back["flexure"]["k1"]["note"] == "+- 3 N/m"


def test_quantity_is_shortest_round_trip_and_rejects_non_finite():
    assert toml_writer.quantity(0.012, "m") == "0.012 m" and toml_writer.quantity(2.0, "1") == "2.0"
    with pytest.raises(StageConfigError, match="finite"):
        toml_writer.quantity(math.nan, "m")
    with pytest.raises(StageConfigError, match="cannot write"):
        toml_writer.dumps({"x": object()})


def test_parameter_table_views_and_checks():
    table = ParameterTable([ParameterSpec("k", "spring.k", "N/m", 0.0, positive=True),
                            ParameterSpec("d", "geometry.d", "m", 0.0), ParameterSpec("x", "geometry.x", "m")])
    assert table.keys() == {"k": "spring.k", "d": "geometry.d", "x": "geometry.x"}
    assert table.positive() == {"k"} and table.nonnegative() == {"d"}
    assert table.tables() == {"spring": ("k",), "geometry": ("d", "x")}
    assert table["d"].check(0.0) == 0.0
    with pytest.raises(StageConfigError, match="positive quantity"):
        table["k"].check(0.0)
    with pytest.raises(StageConfigError, match="non-negative"):
        table["d"].check(-1e-3)
    with pytest.raises(StageConfigError, match="unknown parameter"):
        table["q"]
    with pytest.raises(StageConfigError, match="repeat"):
        ParameterTable([ParameterSpec("k", "a.k", "m"), ParameterSpec("k", "b.k", "m")])
