"""Data whose interpolant crosses the negative real axis, or dips towards -1, between two samples."""

import numpy as np

from stagelab.control import loop_margins
from stagelab.control.loopdata import FrdInterpolant

F = np.geomspace(1.0, 100.0, 5)
# |L| = 0.9; the phase spline through -179 deg at two neighbouring samples passes -180 deg twice between them
L = 0.9 * np.exp(1j * np.radians([-100.0, -179.0, -179.0, -100.0, -50.0]))


def test_two_phase_crossovers_of_the_interpolant_inside_one_data_interval_are_both_found():
    fi = np.geomspace(F[0], F[-1], 200_001)
    a = np.angle(-FrdInterpolant(F, L)(fi))
    want = fi[1:][(np.sign(a[:-1]) * np.sign(a[1:]) < 0) & (np.abs(np.diff(a)) < 1)]
    m = loop_margins((F, L))
    assert want.size == 2 and F[1] < want[0] < want[1] < F[2]
    np.testing.assert_allclose(m.phase_crossovers_hz, want, rtol=1e-4)
    np.testing.assert_allclose(m.gain_margins_db, -20 * np.log10(0.9), atol=1e-9)
    np.testing.assert_allclose(m.modulus_margins, 0.1, atol=1e-9)
