"""Grey-box identification of the [Pechgraber2025] stiction model (Section 4, Fig. 6; Section 5.3, Fig. 8).

Round trips on data simulated from the bundled stage (the paper's measured
data is not available): noise-free recovery from initial values 30 % off,
nm-level noise within 3 standard errors, the frequency-domain fit against the
time-domain one, the parameters the data cannot determine flagged from the
Jacobian (J_yy does not enter the linear model; y_g enters only as m_p y_g^2
added to J_xx and J_zz).
"""

from __future__ import annotations

import numpy as np
import pytest

from stagelab import sysid
from stagelab.dualstage import identify as idf
from stagelab.dualstage import load
from stagelab.dualstage.params import IDENT_PARAM_NAMES
from stagelab.dualstage.identify_experiment import cart_forces, step_experiment
from stagelab.errors import StageConfigError
from stagelab.linear.frd import FRD
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.params import DualStage
from stagelab.dualstage.identify_nonlinear import simulate_record_nonlinear, static_equilibrium
from stagelab.dualstage.model.equations import potential_gradient
from stagelab.linear.frd import is_frd_file, read_frd, write_frd_netcdf

STAGE = "pechgraber2025"
ALL = list(IDENT_PARAM_NAMES)
FREE = [n for n in ALL if n != "y_g"]  # y_g held at its stage value (see test_y_g_and_J_yy_flagged)


@pytest.fixture(scope="module")
def model():
    return idf.stiction_model(STAGE)


@pytest.fixture(scope="module")
def truth(model):
    return model.values()


@pytest.fixture(scope="module")
def experiment():
    # Fig. 6 sequence, sampled at 500 Hz (modes <= 36 Hz) to keep the tests fast
    return step_experiment(STAGE, dt=2e-3, step_duration=1.5)


def perturbed(truth, names, frac=0.3, seed=1):
    rng = np.random.default_rng(seed)
    return {n: truth[n] * (1 + frac * rng.choice([-1.0, 1.0])) for n in names}


@pytest.fixture(scope="module")
def noisy_fit(model, truth, experiment):
    data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=11)
    return sysid.fit_time_domain(model, data, FREE, perturbed(truth, FREE))


def _holding_forces(u, dt):
    """Force the friction must supply to hold each cart, from the cart rows of the derived 5-coordinate model
    (free carts, 'full') along the stiction trajectory -- simulated with scipy's ZOH and dlsim, independent of
    stagelab's identification code."""
    from scipy import signal

    full, st = linear_model(STAGE, "full"), linear_model(STAGE, "stiction")
    Mi = np.linalg.inv(st.M)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Mi @ st.K, -Mi @ st.D]])
    B = np.vstack([np.zeros((3, 3)), Mi @ st.W])
    sysd = signal.cont2discrete((A, B, np.eye(6), np.zeros((6, 3))), dt, method="zoh")
    _, x, _ = signal.dlsim(sysd[:4] + (dt,), u)
    q, qd = x[:, :3], x[:, 3:]
    qdd = (Mi @ (st.W @ u.T - st.K @ q.T - st.D @ qd.T)).T
    cols = [full.coords.index(c) for c in ("y1", "y2", "theta")]
    rows = [full.coords.index(c) for c in ("yc1", "yc2")]
    return np.array([full.W[r] @ u.T - full.M[r, cols] @ qdd.T - full.D[r, cols] @ qd.T - full.K[r, cols] @ q.T
                     for r in rows]).T


def test_experiment_keeps_carts_in_stiction(experiment):
    st = experiment
    assert st.peak_cart_force <= 0.5 * st.stiction_force * (1 + 1e-9)
    hold = _holding_forces(st.record.inputs, st.record.dt)
    assert np.max(np.abs(hold)) == pytest.approx(st.peak_cart_force, rel=1e-9)
    assert np.max(np.abs(hold)) <= 0.5 * st.stiction_force * (1 + 1e-9)
    np.testing.assert_allclose(np.abs(cart_forces(STAGE, st.record.inputs, st.record.dt)), np.abs(hold), atol=1e-12)
    assert st.peak_actuator_force <= st.F_max
    # each generalised force in turn: +A, 0, -A, 0 (Fig. 6)
    assert st.record.n_samples == int(0.5 / 2e-3) + 12 * int(1.5 / 2e-3) + 1


def test_experiment_rejects_amplitudes_beyond_stiction():
    with pytest.raises(StageConfigError, match="leave the stiction regime"):
        step_experiment(STAGE, dt=2e-3, step_duration=1.0, amplitudes=[10.0, 10.0, 1.0])


def test_noise_free_recovery_from_30_percent(model, truth, experiment):
    """[Pechgraber2025] Section 4 round trip: every identifiable parameter to 1e-4 relative."""
    data = idf.simulate_record(STAGE, experiment.record, noise=0.0)
    init = perturbed(truth, ALL + ["J_yy"])
    res = sysid.fit_time_domain(model, data, ALL + ["J_yy"], init)
    assert set(res.unidentifiable) == {"J_yy", "y_g"}
    for n in ("m_p", "x_g", "z_g", "k1", "k2", "k3", "d1", "d2", "d3"):
        assert res.value(n) == pytest.approx(truth[n], rel=1e-4), n
    # y_g is held at its (wrong) initial value; what the data determine is J + m_p y_g^2
    m, yg = res.value("m_p"), res.value("y_g")
    assert yg == pytest.approx(init["y_g"])
    for J in ("J_xx", "J_zz"):
        true_c = truth[J] + truth["m_p"] * truth["y_g"] ** 2
        assert res.value(J) + m * yg**2 == pytest.approx(true_c, rel=1e-4), J
        # the result reports that combination itself, and that J is only determined given the held y_g
        assert res.combinations[f"{J} + m_p*y_g**2"]["value"] == pytest.approx(true_c, rel=1e-4), J
        assert res.conditional[J] == ("y_g",) and res.status(J) == "estimated given y_g (held)"
        assert res.to_json()["parameters"][J]["conditional_on"] == ["y_g"]
    assert res.to_json()["parameters"]["k1"]["conditional_on"] == []
    assert set(res.conditional) == {"J_xx", "J_zz"}
    assert max(res.nrmse.values()) < 1e-6
    assert res.success


def test_y_g_enters_only_as_m_p_y_g_squared(model):
    """From the derived matrices (central differences, independent of the fit's complex step): K, D, W do not
    contain y_g -- the gravity torque m_p g y_g is a constant preload, not a stiffness -- and
    dM/dy_g = 2 m_p y_g (dM/dJ_xx + dM/dJ_zz): y_g, J_xx and J_zz share one null direction."""
    p = model.nominal

    def d(name, h):
        pp, pm = p.copy(), p.copy()
        pp[model.index(name)] += h
        pm[model.index(name)] -= h
        return [(np.asarray(a) - np.asarray(b)) / (2 * h) for a, b in zip(model.matrices(pp), model.matrices(pm))]

    dMy, dDy, dKy, dWy = d("y_g", 1e-6)
    for arr in (dDy, dKy, dWy):
        assert np.max(np.abs(arr)) == 0.0
    dMx, dMz = d("J_xx", 1e-6)[0], d("J_zz", 1e-6)[0]
    m_p, y_g = p[model.index("m_p")], p[model.index("y_g")]
    np.testing.assert_allclose(dMy, 2 * m_p * y_g * (dMx + dMz), rtol=1e-6, atol=1e-12)
    # J_xx only in M33, J_zz only in the y1/y2 block: the two combinations are independent
    assert np.count_nonzero(np.abs(dMx) > 1e-12) == 1 and np.abs(dMz[2]).max() < 1e-12


def test_flags_come_from_the_jacobian_not_the_names(model, truth, experiment):
    """The same parameter names with y_g also in K33 (a made-up stiffness term; k3, the other K33 term, held):
    y_g is then identifiable and nothing is flagged, so the detection cannot be by name."""
    iy = model.index("y_g")

    def matrices(p):
        M, D, K, W = model.matrices(p)
        K = K.copy()
        K[2, 2] = K[2, 2] + 2e4 * p[iy]
        return M, D, K, W

    other = sysid.GreyBoxModel(model.names, model.nominal, matrices, model.output_matrix, model.input_names,
                             model.output_names, model.units, model.positive, "K33 with y_g", model.combinations)
    data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=3)
    rec = data.with_outputs(sysid.simulate_outputs(other, data.inputs, data.dt) + (data.outputs - sysid.simulate_outputs(model, data.inputs, data.dt)))
    res = sysid.fit_time_domain(other, rec, ["y_g", "J_xx", "J_zz", "k1"], start="initial", horizons=(), max_nfev=10)
    assert res.unidentifiable == () and res.conditional == {} and res.combinations == {}
    assert abs(res.value("y_g") - truth["y_g"]) < 3 * res["y_g"].std


def test_sign_of_y_g_is_not_in_the_data(model, truth, experiment):
    """With J_xx, J_zz held, |y_g| is determined but not its sign (only y_g^2 enters): the fit converges to
    the mirror value from a start of the wrong sign, and says so."""
    data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=3)
    res = sysid.fit_time_domain(model, data, ["y_g", "k1"], {"y_g": -truth["y_g"]}, start="initial", horizons=(), max_nfev=20)
    assert abs(res.value("y_g") + truth["y_g"]) < 3 * res["y_g"].std
    assert any("sign of y_g is not determined" in w for w in res.warnings), res.warnings
    assert not any("sign of k1" in w for w in res.warnings)


def test_unidentifiable_reason_gives_the_compensating_change(model, truth, experiment):
    """'a +1 % change of y_g is compensated by J (+x %)': x = -2 m_p y_g |y_g| / J * 1 % (from M, Eq. (25))."""
    import re

    data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=3)
    # y_g held 30 % off: J_xx, J_zz move to absorb it; the reason is given at the estimate
    res = sysid.fit_time_domain(model, data, ["y_g", "J_xx", "J_zz", "m_p"], {"y_g": 1.3 * truth["y_g"]},
                              start="initial", horizons=(), max_nfev=20)
    why = res.reasons["y_g"]
    assert why.endswith("(at the estimate)")
    m_p, y_g = res.value("m_p"), res.value("y_g")
    assert y_g == 1.3 * truth["y_g"]
    for J in ("J_xx", "J_zz"):
        x = float(re.search(rf"{J} \(([-+0-9.e]+) %\)", why).group(1))
        expected = -2 * m_p * y_g * abs(y_g) / res.value(J) * 1.0
        assert x == pytest.approx(expected, rel=5e-3), (J, why)  # printed to 3 digits


def test_y_g_and_J_yy_flagged(model, truth, experiment):
    """Detected from the Jacobian, not by name: J_yy has a zero column, y_g a null direction with J_xx, J_zz."""
    data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=3)
    res = sysid.fit_time_domain(model, data, ["J_yy", "k1", "y_g", "J_xx", "J_zz"], max_nfev=10)
    assert "zero Jacobian column" in res.reasons["J_yy"]
    assert "null direction" in res.reasons["y_g"] and "J_xx" in res.reasons["y_g"] and "J_zz" in res.reasons["y_g"]
    js = res.to_json()
    assert js["parameters"]["J_yy"]["std"] is None and "J_yy" in js["unidentifiable"]


def test_noisy_estimates_within_three_standard_errors(noisy_fit, truth):
    res = noisy_fit
    assert res.unidentifiable == ()
    for e in res.parameters:
        assert e.std is not None and e.std > 0
        assert abs(e.value - truth[e.name]) < 3 * e.std, (e.name, (e.value - truth[e.name]) / e.std)
    # the noise estimate matches the simulated beam noise
    sig = idf.sensor_noise_std(STAGE, 1e-9)
    for i, name in enumerate(("y1", "y2", "theta")):
        assert res.noise_std[name] == pytest.approx(sig[i], rel=0.05)
    assert np.allclose(np.diag(res.correlation), 1.0)


def _monte_carlo(model, truth, experiment, seeds):
    est, std = [], []
    for s in seeds:
        data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=100 + s)
        r = sysid.fit_time_domain(model, data, FREE, start="initial", horizons=())  # start at the truth: fast
        est.append([r.value(n) for n in FREE])
        std.append([r[n].std for n in FREE])
    return np.array(est), np.array(std)


def test_standard_errors_consistent_with_monte_carlo(model, truth, experiment):
    """Small Monte Carlo over noise seeds: the scatter of the estimates matches the reported std."""
    est, std = _monte_carlo(model, truth, experiment, range(8))
    ratio = est.std(axis=0, ddof=1) / std.mean(axis=0)
    # 8 samples: the sample std is uncertain by ~25 %; check each loosely and the average tightly
    assert np.all((ratio > 0.35) & (ratio < 2.2)), dict(zip(FREE, ratio.round(2)))
    assert 0.7 < np.exp(np.mean(np.log(ratio))) < 1.4, dict(zip(FREE, ratio.round(2)))
    bias = (est.mean(axis=0) - np.array([truth[n] for n in FREE])) / (std.mean(axis=0) / np.sqrt(len(est)))
    assert np.all(np.abs(bias) < 4.0), dict(zip(FREE, bias.round(2)))


@pytest.mark.slow
def test_standard_errors_monte_carlo_large(model, truth, experiment):
    est, std = _monte_carlo(model, truth, experiment, range(40))
    ratio = est.std(axis=0, ddof=1) / std.mean(axis=0)
    assert np.all((ratio > 0.7) & (ratio < 1.4)), dict(zip(FREE, ratio.round(2)))


def test_closed_loop_frf_equals_the_model_without_noise(model):
    """Section 5.3 measurement simulated: G = T_yr T_ur^-1 recovers the sampled plant exactly."""
    frd, info = sysid.simulate_closed_loop_frf(model, periods=2, transient_periods=2)
    G = sysid.frequency_response(model, frd.freqs_hz, dt=frd.dt)
    assert np.max(np.abs(G - frd.G)) < 1e-9 * np.max(np.abs(G))
    assert info["lines"] > 50 and frd.dt == 1e-3


def test_frequency_domain_noise_free_recovery(model, truth):
    frd, _ = sysid.simulate_closed_loop_frf(model, periods=2, transient_periods=2)
    res = sysid.fit_frequency_domain(model, frd, FREE, perturbed(truth, FREE))
    for n in FREE:
        assert res.value(n) == pytest.approx(truth[n], rel=1e-4), n


def test_frequency_domain_agrees_with_time_domain(model, truth, noisy_fit):
    frd, _ = sysid.simulate_closed_loop_frf(model, noise=idf.sensor_noise_cov(STAGE, 1e-9), seed=5)
    res = sysid.fit_frequency_domain(model, frd, FREE, perturbed(truth, FREE, seed=2))
    for n in FREE:
        f, t = res[n], noisy_fit[n]
        assert abs(f.value - truth[n]) < 3 * f.std, (n, (f.value - truth[n]) / f.std)
        assert abs(f.value - t.value) < 3 * np.hypot(f.std, t.std), n
        assert f.value == pytest.approx(t.value, rel=1e-3), n


def test_continuous_frd_and_channel_mask(model, truth):
    """Continuous FRD (dt None), only the diagonal of the decoupled plant of Eq. (27) fitted."""
    M, D, K, W = (np.asarray(a) for a in model.matrices(model.nominal))
    from scipy.linalg import eigh

    _, U = eigh(K, M)  # U^T M U = I (Eq. (26))
    Tout, Tin = np.linalg.inv(U), np.linalg.solve(W, np.linalg.inv(U).T)
    f = np.geomspace(0.5, 150, 120)
    G = Tout @ sysid.frequency_response(model, f) @ Tin
    frd = FRD(f, G, output_transform=Tout, input_transform=Tin, mask=np.eye(3, dtype=bool))
    res = sysid.fit_frequency_domain(model, frd, ["k1", "k2", "k3", "d3"], {"k1": truth["k1"] * 1.05, "k3": truth["k3"] * 0.95})
    for n in ("k1", "k2", "k3", "d3"):
        assert res.value(n) == pytest.approx(truth[n], rel=1e-6)
    assert set(res.nrmse) == {"G11", "G22", "G33"}


def test_identified_stage_file_loads(tmp_path, noisy_fit):
    text = idf.identified_stage_toml(STAGE, noisy_fit)
    p = tmp_path / "identified.toml"
    p.write_text(text, encoding="utf-8")
    st = load(p)
    assert st.k1 == pytest.approx(noisy_fit.value("k1"), rel=1e-9)
    assert st.source("k1") == "identified" and st.source("y_g") == "paper"
    assert st.a == pytest.approx(0.172)


def test_identified_stage_file_keeps_the_comments_and_units(noisy_fit):
    text = idf.identified_stage_toml(STAGE, noisy_fit)
    assert text.startswith("# [Pechgraber2025]") and "# Attack points of the actuators" in text
    assert 'a = {value = "172 mm", source = "paper"' in text  # untouched entries as the file wrote them
    k1 = next(line for line in text.splitlines() if line.startswith("k1 = "))
    assert 'source = "identified"' in k1 and " N/m" in k1 and "e-" not in k1.split('"')[1]


def test_result_repr_and_html(noisy_fit):
    text = repr(noisy_fit)
    assert text.startswith("<IdentificationResult time-domain fit") and "k1" in text and "nrmse" in text
    html = noisy_fit._repr_html_()
    assert html.count("<tr>") == 1 + len(noisy_fit.parameters) and "<th>std</th>" in html
    assert "J_xx" in html and "&" not in html.replace("&lt;", "").replace("&gt;", "").replace("&amp;", "")


def test_result_json_shape(noisy_fit):
    js = noisy_fit.to_json()
    assert set(js) >= {"parameters", "nrmse", "unidentifiable"}
    assert list(js["parameters"]) == FREE
    k1 = js["parameters"]["k1"]
    assert set(k1) >= {"value", "std", "unit", "initial"} and k1["unit"] == "N/m"
    assert set(js["nrmse"]) == {"y1", "y2", "theta"}
    # MATLAB's FitPercent: 100 (1 - ||y - y_sim|| / ||y - mean(y)||), here from the stored data
    y, sim = noisy_fit.measured[:, 0], noisy_fit.simulated[:, 0]
    assert js["fit_percent"]["y1"] == pytest.approx(100 * (1 - np.linalg.norm(y - sim) / np.linalg.norm(y - y.mean())))


def test_gaps_in_outputs_from_30_percent(model, truth, experiment):
    """NaN gaps (reported by iodata with allow_gaps) are skipped; the fit still converges from 30 % off."""
    data = idf.simulate_record(STAGE, experiment.record, noise=1e-9, seed=21)
    y = data.outputs.copy()
    y[1000:1100, 0] = np.nan
    y[5000:5030, 2] = np.nan
    gappy = data.with_outputs(y)
    assert len(gappy.gaps) == 2
    res = sysid.fit_time_domain(model, gappy, FREE, perturbed(truth, FREE, seed=4))
    for e in res.parameters:
        assert abs(e.value - truth[e.name]) < 3.5 * e.std, (e.name, (e.value - truth[e.name]) / e.std)


def test_nonlinear_stand_in_rig(model, truth):
    """Eq. (21) open loop with dynamic LuGre carts: rest state, the data format, and what the linear fit sees."""
    st = load(STAGE)
    x0 = static_equilibrium(st)
    dU = potential_gradient(st.param_vector(), x0[:5])
    assert np.max(np.abs(dU[[0, 2, 4]])) < 1e-9
    # the platform sags under m_p g y_g; the flexure (2 k3 - m_p g z_g) holds it
    K33 = 2 * st.k3 - st.m_p * st.g * st.z_g
    assert x0[4] == pytest.approx(-st.m_p * st.g * st.y_g / K33, rel=1e-3)
    exp = step_experiment(STAGE, dt=2e-3, step_duration=1.0)
    data = simulate_record_nonlinear(st, exp.record, noise=1e-9, seed=1)
    assert data.carts is not None and data.outputs.shape == (exp.record.n_samples, 3)
    lin = sysid.simulate_outputs(model, exp.record.inputs, exp.record.dt)
    # theta follows the stiction model closely; y1, y2 do not (the carts move on the bristles)
    rel = np.abs(data.outputs - lin).max(axis=0) / np.abs(lin).max(axis=0)
    assert rel[2] < 0.05
    assert np.abs(data.carts).max() > 1e-7
    res = sysid.fit_time_domain(model, data, ["k1", "k3"], max_nfev=5, horizons=())
    assert any("carts moved" in w for w in res.warnings)


def test_frequency_domain_standard_errors_monte_carlo(model, truth):
    """With the per-line covariance of the closed-loop FRF estimate, the std match the scatter."""
    cov = idf.sensor_noise_cov(STAGE, 1e-9)
    est, std = [], []
    for s in range(8):
        frd, _ = sysid.simulate_closed_loop_frf(model, noise=cov, seed=200 + s, periods=4)
        assert frd.cov is not None
        r = sysid.fit_frequency_domain(model, frd, FREE, start="initial")
        est.append([r.value(n) for n in FREE])
        std.append([r[n].std for n in FREE])
    est, std = np.array(est), np.array(std)
    ratio = est.std(axis=0, ddof=1) / std.mean(axis=0)
    assert np.all((ratio > 0.35) & (ratio < 2.2)), dict(zip(FREE, ratio.round(2)))
    assert 0.7 < np.exp(np.mean(np.log(ratio))) < 1.4, dict(zip(FREE, ratio.round(2)))


def test_frd_netcdf_keeps_covariance(model, tmp_path):
    frd, _ = sysid.simulate_closed_loop_frf(model, noise=idf.sensor_noise_cov(STAGE, 1e-9), periods=2, seed=1)
    p = write_frd_netcdf(frd, tmp_path / "frf.nc")
    back = read_frd(p)
    assert is_frd_file(p)
    np.testing.assert_allclose(back.G, frd.G)
    np.testing.assert_allclose(back.cov, frd.cov)
    assert back.dt == frd.dt
