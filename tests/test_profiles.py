"""stagelab.physics.profiles: the trapezoidal profile of [Cho2022] (1 g for 0.1 s)."""

import numpy as np
import pytest

from stagelab.errors import StageConfigError
from stagelab.physics.profiles import Trapezoidal


def test_default_is_cho2022_profile():
    p = Trapezoidal()
    assert p.acceleration == 9.8 and p.t_acc == 0.1
    a, v, x = p([0.05, 0.1, 0.15])
    assert a[0] == 9.8 and a[2] == 0.0
    assert v[1] == pytest.approx(0.98)
    assert x[1] == pytest.approx(0.049)


def test_profile_is_consistent():
    p = Trapezoidal(5.0, 0.1, 0.2, 0.05, 0.1)
    t = np.linspace(0, p.duration, 20001)
    a, v, x = p(t)
    assert np.allclose(np.gradient(x, t)[1:-1], v[1:-1], atol=5e-3)
    assert v[-1] == 0.0 and x[-1] == pytest.approx(0.5 * 5 * 0.01 + 0.5 * 0.2 + 0.5 * 0.5 * 0.05)
    assert p.duration == pytest.approx(0.45)


def test_bad_profile():
    with pytest.raises(StageConfigError):
        Trapezoidal(-1.0)
    with pytest.raises(StageConfigError):
        Trapezoidal(9.8, 0.1, -0.1)
