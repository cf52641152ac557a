"""stagelab.physics.guides: [Cho2022] Table 1 catalogue, Eq. (16), CS <-> k3/k1."""

import pytest

from stagelab.errors import StageConfigError
from stagelab.physics.guides import catalog, centre_of_stiffness, cs_from_ratio, guide, ratio_from_cs


def test_cho2022_table1_catalog():
    cat = catalog()
    assert list(cat) == ["HSR20", "HSR20L", "HSR25L", "HSR30L", "HSR35L"]
    assert cat["HSR20"].horizontal_stiffness == 250e6
    assert cat["HSR35L"].vertical_stiffness == 681e6
    assert cat["HSR30L"].effective_load == 3.8e3


def test_unknown_guide_lists_catalog():
    with pytest.raises(StageConfigError, match="HSR20L"):
        guide("HSR99", "rails[0].guide")


def test_centre_of_stiffness_eq16():
    x, y = centre_of_stiffness([-0.25, 0.25, -0.25, 0.25], [0.5, 0.5, -0.5, -0.5], [1.0, 1.0, 0.25, 0.25])
    assert x == 0.0
    assert y == pytest.approx(0.5 * 0.75 / 1.25)


def test_cho2022_table6_cs_from_ratio():
    # Table 6 rounds these: r = 0.7 -> 17.6 % (printed 20 %), 0.4 -> 42.9 %, 0.3 -> 53.8 % (60 %), 0.1 -> 81.8 %
    for r, printed, exact in [(1.0, 0.0, 0.0), (0.7, 0.2, 0.1765), (0.4, 0.4, 0.4286), (0.3, 0.6, 0.5385), (0.1, 0.8, 0.8182), (0.0, 1.0, 1.0)]:
        assert cs_from_ratio(r) == pytest.approx(exact, abs=1e-4)
        assert abs(cs_from_ratio(r) - printed) < 0.07


def test_ratio_roundtrip():
    for cs in (0.0, 0.2, 0.5, 0.8, 1.0):
        assert cs_from_ratio(ratio_from_cs(cs)) == pytest.approx(cs)
    with pytest.raises(StageConfigError):
        ratio_from_cs(1.5)
