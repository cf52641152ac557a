"""Grey-box machinery on a small parametrised two-mass model (independent of the dual-stage plant).

M(p) q'' + D(p) q' + K(p) q = W u with q = [x1, x2]: masses m1 + mx and m2,
springs k1 (ground-x1) and k2 (x1-x2), dampers c1, c2; ``unused`` enters
nothing and ``mx`` enters only in the sum m1 + mx, so the Jacobian alone
must flag both.
"""

from __future__ import annotations

import numpy as np
import pytest

from stagelab import sysid
from stagelab.dualstage.iodata import IORecord
from stagelab.linear.discretize import zoh_sensitivities
from stagelab.linear.frd import FRD
from stagelab.linear.state_space import second_order_sensitivities
from stagelab.sysid.model import derivatives
from stagelab.sysid._lsim import lsim_sens

NAMES = ("m1", "m2", "k1", "k2", "c1", "c2", "unused", "mx")
TRUE = np.array([1.0, 0.5, 4.0e3, 2.0e3, 0.8, 0.3, 7.0, 0.1])


def matrices(p):
    m1, m2, k1, k2, c1, c2, _unused, mx = p
    dt = np.result_type(p, float)
    M = np.array([[m1 + mx, 0], [0, m2]], dtype=dt)
    K = np.array([[k1 + k2, -k2], [-k2, k2]], dtype=dt)
    D = np.array([[c1 + c2, -c2], [-c2, c2]], dtype=dt)
    W = np.eye(2, dtype=dt)
    return M, D, K, W


def model(C=None):
    return sysid.GreyBoxModel(
        names=NAMES, nominal=TRUE, matrices=matrices,
        output_matrix=np.eye(2) if C is None else C,
        input_names=("u1", "u2"), output_names=("o1", "o2"),
        units={"m1": "kg", "m2": "kg", "mx": "kg", "k1": "N/m", "k2": "N/m", "c1": "N*s/m", "c2": "N*s/m"},
        positive=frozenset({"m1", "m2", "k1", "k2", "mx"}), label="two-mass test model",
    )


def steps(dt=2e-3, hold=0.6):
    n = int(hold / dt)
    seq = [np.zeros((50, 2))]
    for j in range(2):
        for lv in (1.0, 0.0, -1.0, 0.0):
            u = np.zeros(2)
            u[j] = lv
            seq.append(np.tile(u, (n, 1)))
    u = np.vstack(seq)
    return IORecord(dt * np.arange(u.shape[0]), u, input_names=("u1", "u2"), output_names=("o1", "o2"))


def data(mod, noise=0.0, seed=0):
    rec = steps()
    y = sysid.simulate_outputs(mod, rec.inputs, rec.dt)
    if noise:
        y = y + np.random.default_rng(seed).normal(size=y.shape) * noise
    return rec.with_outputs(y)


def test_zoh_sensitivities_match_finite_differences():
    """The analytic (complex-step + Van Loan) output sensitivities equal central differences."""
    mod = model()
    rec = steps()
    p = TRUE.copy()
    idx = [0, 2, 4]
    mats, dmats = derivatives(mod, p, idx)
    A, B, dA, dB = second_order_sensitivities(mats, dmats)
    Ad, Bd, dAd, dBd = zoh_sensitivities(A, B, dA, dB, rec.dt)
    # as the fit calls it (contiguous matrices, every = 1): the kernel's one compiled signature
    _, S = lsim_sens(np.ascontiguousarray(Ad), np.ascontiguousarray(Bd), dAd, dBd, rec.inputs, np.zeros(4),
                     np.zeros((3, 4)), 1)
    for k, j in enumerate(idx):
        h = 1e-6 * p[j]
        pp, pm = p.copy(), p.copy()
        pp[j] += h
        pm[j] -= h
        fd = (sysid.simulate_outputs(mod, rec.inputs, rec.dt, pp) - sysid.simulate_outputs(mod, rec.inputs, rec.dt, pm)) / (2 * h)
        np.testing.assert_allclose(S[k][:, :2], fd, rtol=1e-5, atol=1e-7 * np.abs(fd).max())


def test_zoh_equals_exact_step_response():
    """ZOH simulation of a single mass-spring equals the analytic step response at the samples."""
    m, k, c = 1.0, 100.0, 0.0
    one = sysid.GreyBoxModel(("m", "k", "c"), np.array([m, k, c]),
                           lambda p: (np.array([[p[0]]]), np.array([[p[2]]]), np.array([[p[1]]]), np.array([[1.0 + 0 * p[0]]])),
                           np.eye(1), ("u",), ("x",))
    t = 1e-3 * np.arange(500)
    y = sysid.simulate_outputs(one, np.ones((500, 1)), 1e-3)[:, 0]
    np.testing.assert_allclose(y, (1 - np.cos(np.sqrt(k / m) * t)) / k, atol=1e-14)


def test_noise_free_recovery_and_flags():
    mod = model()
    d = data(mod)
    init = dict(zip(NAMES, TRUE * np.array([1.3, 0.7, 0.7, 1.3, 1.3, 0.7, 1.3, 1.3])))
    res = sysid.fit_time_domain(mod, d, free=list(NAMES), initial=init)
    assert set(res.unidentifiable) == {"unused", "mx"}
    assert "zero Jacobian column" in res.reasons["unused"]
    # mx held at 0.13 kg, m1 estimated 0.97 kg: +1 % of mx (0.0013 kg) is compensated by -0.134 % of m1
    pct = -0.01 * res.value("mx") / res.value("m1") * 100
    assert f"compensated by m1 ({pct:+.3g} %) (at the estimate)" in res.reasons["mx"], (pct, res.reasons["mx"])
    assert res.conditional == {"m1": ("mx",)}
    # the identifiable combination m1 + mx and the rest, to 1e-6
    m1_total = res.value("m1") + res.value("mx")
    assert m1_total == pytest.approx(TRUE[0] + TRUE[7], rel=1e-6)
    for n in ("m2", "k1", "k2", "c1", "c2"):
        assert res.value(n) == pytest.approx(TRUE[NAMES.index(n)], rel=1e-6), n
    assert max(res.nrmse.values()) < 1e-6


def test_non_identity_output_matrix_and_noise():
    C = np.array([[1.0, 0.0], [1.0, -1.0]])  # x1 and the spring stretch
    mod = model(C)
    d = data(mod, noise=1e-7, seed=3)
    free = ["m1", "m2", "k1", "k2", "c1", "c2"]
    res = sysid.fit_time_domain(mod, d, free=free, initial={n: TRUE[NAMES.index(n)] * 1.2 for n in free})
    assert res.unidentifiable == ()
    for e in res.parameters:
        assert abs(e.value - TRUE[NAMES.index(e.name)]) < 4 * e.std, e
    assert res.noise_std["o1"] == pytest.approx(1e-7, rel=0.1)


def test_gaps_are_skipped():
    mod = model()
    d = data(mod, noise=1e-7)
    y = d.outputs.copy()
    y[300:360, 0] = np.nan
    d2 = d.with_outputs(y)
    assert d2.gaps and d2.gaps[0].start == 300
    free = ["m1", "m2", "k1", "k2", "c1", "c2"]
    res = sysid.fit_time_domain(mod, d2, free=free)
    for e in res.parameters:
        assert abs(e.value - TRUE[NAMES.index(e.name)]) < 4 * e.std


def test_frequency_domain_on_generic_model():
    mod = model()
    f = np.geomspace(1, 100, 60)
    true_G = sysid.frequency_response(mod, f)
    frd = FRD(f, true_G)
    free = ["m1", "m2", "k1", "k2", "c1", "c2", "mx"]
    res = sysid.fit_frequency_domain(mod, frd, free=free, initial={n: TRUE[NAMES.index(n)] * 0.8 for n in free})
    assert res.unidentifiable == ("mx",)
    for n in ("m2", "k1", "k2", "c1", "c2"):
        assert res.value(n) == pytest.approx(TRUE[NAMES.index(n)], rel=1e-6)


def test_result_json_and_repr():
    mod = model()
    res = sysid.fit_time_domain(mod, data(mod, 1e-7), free=["k1", "k2"])
    js = res.to_json()
    assert set(js["parameters"]["k1"]) >= {"value", "std", "unit", "initial"}
    assert js["parameters"]["k1"]["unit"] == "N/m"
    assert "k1" in repr(res) and "nrmse" in repr(res)
    assert js["correlation"]["names"] == ["k1", "k2"]


def test_bad_arguments():
    mod = model()
    with pytest.raises(Exception, match="unknown parameter 'kk'"):
        sysid.fit_time_domain(mod, data(mod), free=["kk"])
    with pytest.raises(Exception, match="no outputs"):
        sysid.fit_time_domain(mod, steps(), free=["k1"])


def test_fit_every_kth_sample():
    """Long records: simulate every sample, fit every k-th; estimates stay consistent."""
    mod = model()
    d = data(mod, noise=1e-7, seed=5)
    free = ["m1", "m2", "k1", "k2", "c1", "c2"]
    full = sysid.fit_time_domain(mod, d, free=free)
    sub = sysid.fit_time_domain(mod, d, free=free, every=3)
    for n in free:
        t = TRUE[NAMES.index(n)]
        assert abs(sub.value(n) - t) < 4 * sub[n].std
        assert sub[n].std > full[n].std  # fewer samples, larger standard errors


def test_frequency_response_against_scipy_state_space():
    """The model FRF (continuous, and ZOH-discrete with dt) against scipy.signal's own discretisation and
    C (sI - A)^-1 B evaluated directly: an independent path to the fitted model of the frequency domain."""
    from scipy import signal

    mod = model()
    f = np.geomspace(1, 200, 25)
    A, B, C = mod.state_space()
    s = 2j * np.pi * f
    G_ss = np.array([C @ np.linalg.solve(si * np.eye(4) - A, B) for si in s])
    np.testing.assert_allclose(sysid.frequency_response(mod, f), G_ss, rtol=1e-10, atol=1e-16)
    dt = 2e-3
    Ad, Bd, Cd, _, _ = signal.cont2discrete((A, B, C, np.zeros((2, 2))), dt, method="zoh")
    z = np.exp(s * dt)
    G_zoh = np.array([Cd @ np.linalg.solve(zi * np.eye(4) - Ad, Bd) for zi in z])
    np.testing.assert_allclose(sysid.frequency_response(mod, f, dt=dt), G_zoh, rtol=1e-9, atol=1e-16)
