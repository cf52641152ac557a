"""stagelab.units: unit strings at the edges -> SI floats."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stagelab import units
from stagelab.errors import StageConfigError
from stagelab.units import format_quantity, parse_quantity, to_unit


@pytest.mark.parametrize(
    ("text", "unit", "expected"),
    [
        ("250 kN/mm", "N/m", 2.5e8),
        ("10 N*s/mm", "N*s/m", 1.0e4),
        ("10 N s/mm", "N*s/m", 1.0e4),
        ("1 g", "m/s**2", 9.80665),
        ("9.8 m/s**2", "m/s**2", 9.8),
        ("0.5 m", "m", 0.5),
        ("5 um", "m", 5e-6),
        ("17.8 kg", "kg", 17.8),
        ("80 %", "1", 0.8),
        ("10 mm/s", "m/s", 0.01),
        ("100 us", "s", 1e-4),
        ("2 urad", "rad", 2e-6),
        ("3000 rpm", "revolution/s", 50.0),
    ],
)
def test_parse_quantity_strings(text, unit, expected):
    assert parse_quantity(text, unit) == pytest.approx(expected, rel=1e-12)


def test_bare_numbers_are_si():
    assert parse_quantity(97.5, "kg") == 97.5
    assert parse_quantity(3, "m") == 3.0


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ("3 furlongs_per_fortnight", "unknown unit"),
        ("5 kg", "dimension"),
        (float("nan"), "finite"),
        ("inf m", "finite"),
        (True, "boolean"),
        ([1, 2], "expected a number"),
        ("", "empty"),
    ],
)
def test_parse_quantity_errors_name_key_and_expectation(value, fragment):
    with pytest.raises(StageConfigError) as info:
        parse_quantity(value, "m", key="platform.length")
    assert info.value.key == "platform.length"
    assert fragment in str(info.value)
    assert "platform.length" in str(info.value)


@given(st.floats(min_value=1e-6, max_value=1e6, allow_nan=False))
def test_round_trip_kn_per_mm(x):
    si = parse_quantity(f"{x!r} kN/mm", "N/m")
    assert to_unit(si, "N/m", "kN/mm") == pytest.approx(x, rel=1e-12)


def test_format_quantity():
    assert format_quantity(2.5e8, "N/m", "kN/mm") == "250 kN/mm"
    assert format_quantity(1e-6, "m", "um") == "1 um"
    assert not math.isnan(to_unit(1.0, "m", "mm"))


@pytest.mark.parametrize("written, target", sorted(units._FACTORS))
def test_plain_unit_strings_convert_exactly_as_pint_does(written, target):
    ureg = units._registry()
    source = "standard_gravity" if written == "g" else written
    assert ureg.Quantity(1.0, source).to(target).magnitude == units._FACTORS[written, target]
    for number in ("0", "1", "-0.25", "9.8", "10", "5", "3.7e-3", "1234.5678", ".5"):
        assert units.parse_quantity(f"{number} {written}", target) == units._parse_with_pint(f"{number} {written}", target, "")

