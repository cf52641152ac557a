"""Metrics of a yaw response: the Abbe error at named points and the yaw error of [Cho2022] Fig. 14."""

import math

import numpy as np
import pytest

from stagelab.errors import StageConfigError
from stagelab.lmstage import abbe_error, load, simulate, yaw_error
from stagelab.lmstage.metrics import point_names, point_y, window_settling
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


def test_settling_time_matches_the_integrators_window_settling(no4):
    res = simulate(no4)
    assert settling_time(res.t, res.theta, 0.1e-6, method="envelope", t_end=res.t_conv) == pytest.approx(
        res.settling_time, abs=0.05e-3)


def _stepwise_settling(y, dt, band, unsettled_nan):
    """The envelope settling time read sample by sample, as a stepping integrator would (test reference)."""
    e0 = e1 = t1 = big_amp = big_t = settle = 0.0
    n_ext, pending = 0, False
    for k in range(2, len(y)):
        a, b, c = y[k - 2], y[k - 1], y[k]
        if (b - a) * (c - b) < 0.0:
            den = a - 2.0 * b + c
            if den != 0.0:
                off = 0.5 * (a - c) / den
                e2, t2 = b - 0.25 * (a - c) * off, (k - 1 + off) * dt
            else:
                e2, t2 = b, (k - 1) * dt
            if n_ext >= 2:
                amp = abs(e1 - 0.5 * (e0 + e2)) * 0.5
                if amp > band:
                    big_amp, big_t, pending = amp, t1, True
                elif pending:
                    settle = big_t + (t1 - big_t) * math.log(big_amp / band) / math.log(big_amp / amp) if amp < big_amp else t1
                    pending = False
            e0, e1, t1, n_ext = e1, e2, t2, n_ext + 1
    return math.nan if pending and unsettled_nan else settle


@pytest.mark.parametrize("unsettled_nan", [True, False])
def test_window_settling_equals_the_stepwise_reading_bit_for_bit(unsettled_nan):
    rng = np.random.default_rng(7)
    t = np.arange(400) * 1e-4
    rows = [np.exp(-t / 0.01) * np.cos(2 * np.pi * 300 * t) * 1e-6 + 2e-6 * t,  # settles inside the window
            np.cos(2 * np.pi * 250 * t) * 1e-6,  # still ringing at the end
            np.full(t.size, 3e-7),  # never leaves the band
            np.round(np.exp(-t / 0.02) * np.sin(2 * np.pi * 400 * t) * 40) * 1e-8,  # flat runs and flat extrema
            rng.normal(0.0, 1e-6, t.size) * np.exp(-t / 0.01)]
    yaw = np.array(rows)
    got = window_settling(yaw, 1e-4, 0.1e-6, unsettled_nan=unsettled_nan)
    want = np.array([_stepwise_settling(r.tolist(), 1e-4, 0.1e-6, unsettled_nan) for r in rows])
    assert got.tobytes() == want.tobytes()
    assert got[0] > 0 and got[2] == 0.0 and math.isnan(got[1]) == unsettled_nan
