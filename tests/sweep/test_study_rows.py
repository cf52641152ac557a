"""A chunk of sweep points mapped onto kernel inputs at once equals the point-by-point mapping, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from stagelab.errors import StageConfigError
from stagelab.lmstage import load, pack
from stagelab.lmstage.metrics import yaw_error
from stagelab.lmstage.options import Numerics, YawModel
from stagelab.lmstage.studies import apply_point, study_inputs
from stagelab.lmstage.study_rows import STUDY_KEYS, pack_study

RANGES = {"fo": (-1.0, 1.0), "cm": (-1.0, 1.0), "cs": (-0.99, 1.0), "pa": (-20e-6, 20e-6), "mu": (0.0, 0.2),
          "damping": (0.0, 5000.0)}


def _draw(rng, keys, n):
    points = {k: rng.uniform(*RANGES[k], n) for k in keys}
    if "cs" in points:  # the ends of the range: CS = 1 makes the lower rail simply supported
        points["cs"][: max(1, n // 8)] = 1.0
    return points


def _one_by_one(stage, points, fixed, model, numerics):
    n = len(next(iter(points.values())))
    stages = [apply_point(stage, {**dict(fixed), **{k: v[i] for k, v in points.items()}}) for i in range(n)]
    return pack(stages, model, numerics), stages


@pytest.mark.parametrize("name", ["cho2022-no4", "cho2022-xstage", "cho2022-no1"])
def test_random_study_points_pack_equal_to_stage_by_stage(name):
    stage = load(name)
    rng = np.random.default_rng(7)
    for trial in range(6):
        keys = [k for k in STUDY_KEYS if rng.random() < 0.6] or ["cm"]
        points = _draw(rng, keys, 40)
        model = YawModel("cho2022") if trial % 3 == 2 else YawModel()
        numerics = Numerics("cho2022") if trial % 2 else Numerics()
        expected, stages = _one_by_one(stage, points, (), model, numerics)
        got = pack_study(stage, points, model, numerics)
        np.testing.assert_array_equal(got.params, expected.params)
        np.testing.assert_array_equal(got.flags, expected.flags)


def test_chunk_with_geometry_guide_and_profile_keys_equals_stage_by_stage():
    stage = load("cho2022-no4")
    rng = np.random.default_rng(3)
    n = 30
    points = _draw(rng, ["fo", "cs", "pa", "mu"], n)
    points["width"] = rng.choice([0.4, 0.5, 0.6], n)
    points["acceleration"] = rng.choice([4.9, 9.8], n)
    points["rail2_guide"] = rng.choice(np.array(["simply_supported", "HSR20"], dtype=object), n)
    fixed = (("cm", 0.3), ("damping", 1200.0))
    rows, profiles, arms = study_inputs(stage, points, fixed, YawModel(), Numerics())
    expected, stages = _one_by_one(stage, points, fixed, YawModel(), Numerics())
    np.testing.assert_array_equal(rows.params, expected.params)
    np.testing.assert_array_equal(rows.flags, expected.flags)
    assert profiles == [s.profile for s in stages]
    np.testing.assert_array_equal(arms, [yaw_error(s, 1.0) for s in stages])


def test_study_point_out_of_range_is_refused_with_its_key():
    stage = load("cho2022-no4")
    with pytest.raises(StageConfigError) as err:
        pack_study(stage, {"fo": np.array([0.2, 1.5])})
    assert err.value.key == "fo" and "1.5" in str(err.value)
    with pytest.raises(StageConfigError):
        pack_study(stage, {"pa": np.array([0.0, np.nan])})
    with pytest.raises(StageConfigError):
        pack_study(stage, {"width": np.array([0.5])})
