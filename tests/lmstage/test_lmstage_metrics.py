"""Metrics of a yaw response: the Abbe error at named points and the yaw error of [Cho2022] Fig. 14."""

import math

import numpy as np
import pytest

from stagelab.errors import StageConfigError
from stagelab.lmstage import abbe_error, load, simulate, yaw_error
from stagelab.lmstage.metrics import point_names, point_y
from stagelab.signals import settling_time

PROBE = ["platform.points=[{name = 'probe', x = '0.1 m', y = '-0.2 m'}, {name = 'camera', x = 0, y = '0.45 m'}]"]


@pytest.fixture(scope="module")
def stage():
    return load("cho2022-no4", PROBE)


def _rotated_x(x, y, theta):
    """x of body point (x, y) after an exact rotation; theta > 0 moves points by dx = +theta y (clockwise)."""
    phi = -theta
    return x * math.cos(phi) - y * math.sin(phi)


@pytest.mark.parametrize("point,xy", [("probe", (0.1, -0.2)), ("camera", (0.0, 0.45)), ("3", (-0.25, -0.5)),
                                      ((0.2, 0.3), (0.2, 0.3))])
def test_abbe_error_is_the_x_shift_of_the_point_relative_to_the_drive_line(stage, point, xy):
    """Against exact rigid-body geometry: small-angle Abbe error = x shift of the point minus x shift at the drive line."""
    theta = 6e-6
    d = stage.drive.offset
    exact = (_rotated_x(*xy, theta) - xy[0]) - (_rotated_x(0.0, d, theta) - 0.0)
    # small-angle form: the neglected term x (1 - cos theta) is of relative size theta x / (2 dy) ~ 6e-6
    assert abbe_error(stage, theta, point) == pytest.approx(exact, rel=2e-5)
    assert abbe_error(stage, theta, point) == pytest.approx(theta * (xy[1] - 0.4), rel=1e-12)


def test_abbe_error_special_points(stage):
    theta = np.array([1e-6, -2e-6])
    assert np.all(abbe_error(stage, theta, "drive") == 0.0)
    assert np.allclose(abbe_error(stage, theta, "centre"), -0.4 * theta)
    assert np.allclose(abbe_error(stage, theta, "cm", measured_at="cm"), 0.0)
    # Fig. 14's yaw error is the Abbe error of block 2 measured at block 4: w theta
    assert yaw_error(stage, 3e-6) == pytest.approx(abbe_error(stage, 3e-6, "2", measured_at="4")) == pytest.approx(3e-6)


def test_point_masses_are_points():
    st = load("cho2022-xstage")
    assert point_y(st, "balancing weight") == pytest.approx(0.40)


def test_unknown_point_lists_the_known_ones(stage):
    with pytest.raises(StageConfigError) as info:
        abbe_error(stage, 1e-6, "nowhere")
    assert info.value.key == "point"
    for name in ("probe", "camera", "cm", "drive", "4"):
        assert name in str(info.value)
    assert point_names(stage)[:5] == ["cm", "centre", "drive", "probe", "camera"]


@pytest.mark.parametrize(
    "override,key",
    [
        ("platform.points=[{name = 'p', x = 0, y = '0.6 m'}]", "platform.points[0].y"),
        ("platform.points=[{name = 'p', x = '1 m', y = 0}]", "platform.points[0].x"),
        ("platform.points=[{name = 'p', x = 0, y = 'nan m'}]", "platform.points[0].y"),
        ("platform.points=[{name = 'p', x = 0}]", "platform.points[0].y"),
        ("platform.points=[{name = 'cm', x = 0, y = 0}]", "platform.points[0].name"),
        ("platform.points=[{name = 'p', x = 0, y = 0, z = 1}]", "platform.points[0].z"),
    ],
)
def test_bad_points_name_the_key(override, key):
    with pytest.raises(StageConfigError) as info:
        load("cho2022-no4", [override])
    assert info.value.key == key, str(info.value)


def test_settling_time_matches_the_kernels_online_detector(no4):
    res = simulate(no4)
    assert settling_time(res.t, res.theta, 0.1e-6, method="envelope", t_end=res.t_conv) == pytest.approx(
        res.settling_time, abs=0.05e-3)
