"""stagelab.linear: state space, exact ZOH (single and stacked), modes, FRD files."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import linalg

from stagelab.errors import StageConfigError
from stagelab import fileio
from stagelab.linear import modes as modes_module
from stagelab.linear import (FRD, Channels, modal_damping, natural_frequencies, read_frd_csv, second_order_state_space,
                             undamped_modes, write_frd_csv, zoh)

M = np.array([[2.0, 0.1], [0.1, 1.0]])
D = np.array([[3.0, -1.0], [-1.0, 2.0]])
K = np.array([[400.0, -100.0], [-100.0, 300.0]])
W = np.array([[1.0, 0.0], [0.5, 1.0]])


def test_state_space_solves_the_second_order_equation():
    A, B = second_order_state_space(M, D, K, W)
    x = np.array([0.1, -0.2, 0.3, 0.4])
    u = np.array([1.0, -2.0])
    qdd = np.linalg.solve(M, W @ u - D @ x[2:] - K @ x[:2])
    np.testing.assert_allclose(A @ x + B @ u, np.concatenate([x[2:], qdd]), rtol=1e-14)


def test_state_space_of_a_stack_equals_each_system():
    Ms = np.stack([M, 2 * M])
    A, B = second_order_state_space(None, np.stack([D, D]), np.stack([K, K]), np.stack([W, W]), M_inv=np.linalg.inv(Ms))
    A1, B1 = second_order_state_space(2 * M, D, K, W)
    np.testing.assert_allclose(A[1], A1, rtol=1e-14)
    np.testing.assert_allclose(B[1], B1, rtol=1e-14)


def test_zoh_of_a_stack_agrees_with_the_single_system_path():
    A, B = second_order_state_space(M, D, K, W)
    Ad, Bd = zoh(A, B, 1e-3)
    Ads, Bds = zoh(np.stack([A, A]), np.stack([B, B]), 1e-3)
    assert Ads.shape == (2, 4, 4) and Bds.shape == (2, 4, 2)
    np.testing.assert_allclose(Ads[1], Ad, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(Bds[0], Bd, rtol=1e-13, atol=1e-18)
    np.testing.assert_allclose(Ad, linalg.expm(A * 1e-3), rtol=1e-14)


def test_zoh_rejects_bad_input():
    with pytest.raises(StageConfigError, match="positive sampling period"):
        zoh(np.eye(2), np.ones((2, 1)), 0.0)
    with pytest.raises(StageConfigError, match="expected A"):
        zoh(np.eye(2), np.ones((3, 1)), 1e-3)


def test_modes_are_mass_normalised_and_signed():
    lam, U = undamped_modes(M, K)
    np.testing.assert_allclose(U.T @ M @ U, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(U.T @ K @ U, np.diag(lam), atol=1e-9)
    w = natural_frequencies(np.array([-4.0, 1e-14, 9.0]))
    assert w.tolist() == [-2.0, 0.0, 3.0]
    Dm, zeta = modal_damping(U, D, natural_frequencies(lam))
    np.testing.assert_allclose(np.diag(Dm) / (2 * np.sqrt(lam)), zeta)


def test_frd_csv_round_trip_is_exact_with_units(tmp_path):
    f = np.geomspace(1.0, 100.0, 7)
    G = (np.arange(7 * 2 * 1).reshape(7, 2, 1) + 1j / 3) * 1e-6
    ch = Channels(("y", "theta"), ("F",), ("m", "rad"), ("N",))
    frd = FRD(f, G, dt=1e-3, std=np.full(G.shape, 1e-9), periods=5)
    p = write_frd_csv(frd, tmp_path / "g.csv", ch, comment="two outputs")
    text = p.read_text()
    assert "G21.re [rad/N]" in text and text.startswith("# two outputs")
    back = read_frd_csv(p, ch)
    assert np.array_equal(back.G, G) and np.array_equal(back.std, frd.std) and back.periods == 5 and back.dt == 1e-3
    p.write_text(text.replace("G11.re [m/N]", "G11.re [um/N]"))
    assert read_frd_csv(p, ch).G[0, 0, 0].real == pytest.approx(G[0, 0, 0].real * 1e-6)


def test_frd_siso_layouts_and_errors(tmp_path):
    f = np.geomspace(1.0, 100.0, 20)
    H = 1.0 / (2j * np.pi * f + 1.0)
    q = tmp_path / "mag.csv"
    q.write_text("f_hz,mag,phase_deg\n" + "\n".join(f"{a:.17g},{abs(b):.17g},{np.degrees(np.angle(b)):.17g}" for a, b in zip(f, H)))
    np.testing.assert_allclose(read_frd_csv(q).siso, H, rtol=1e-12)
    with pytest.raises(StageConfigError, match=">= 30 rows"):
        read_frd_csv(q, min_points=30)
    with pytest.raises(StageConfigError, match="single-channel"):
        _ = FRD(f, np.ones((20, 2, 1))).siso


def test_modes_are_stored_and_read_back_bit_for_bit_without_solving_again(monkeypatch, tmp_path):
    monkeypatch.setenv("STAGELAB_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    Ms = np.array([[2.0, 0.3], [0.3, 1.0]])
    Ks = np.array([[50.0, -4.0], [-4.0, 30.0]])
    lam, U = undamped_modes(Ms, Ks)
    lam0, U0 = linalg.eigh(Ks, Ms)
    assert np.array_equal(lam, lam0) and np.array_equal(U, U0)

    def refuse(*args, **kwargs):
        raise AssertionError("solved again")

    monkeypatch.setattr(linalg, "eigh", refuse)
    lam1, U1 = undamped_modes(Ms, Ks)
    assert np.array_equal(lam1, lam) and np.array_equal(U1, U)
    with pytest.raises(AssertionError, match="solved again"):
        undamped_modes(Ms, 2.0 * Ks)


def test_modes_stored_on_disk_stop_at_the_limit_and_are_still_solved_past_it(monkeypatch, tmp_path):
    monkeypatch.setenv("STAGELAB_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setattr(modes_module, "MAX_STORED_MODES", 3)
    Ms = np.array([[2.0, 0.3], [0.3, 1.0]])
    Ks = np.array([[50.0, -4.0], [-4.0, 30.0]])
    for k in range(1, 6):
        lam, U = undamped_modes(Ms, k * Ks)
        lam0, U0 = linalg.eigh(k * Ks, Ms)
        assert np.array_equal(lam, lam0) and np.array_equal(U, U0)
    assert len(list(tmp_path.rglob("modes/*.npy"))) == 3


def test_modes_are_solved_when_the_store_cannot_be_written(monkeypatch, tmp_path):
    monkeypatch.setenv("STAGELAB_CACHE_DIR", str(tmp_path))
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)

    def full_disk(tmp):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(modes_module, "atomic_write_bytes", lambda path, data: fileio.atomic_write(path, full_disk))
    Ms = np.array([[2.0, 0.3], [0.3, 1.0]])
    Ks = np.array([[50.0, -4.0], [-4.0, 30.0]])
    lam, U = undamped_modes(Ms, 3.0 * Ks)
    lam0, U0 = linalg.eigh(3.0 * Ks, Ms)
    assert np.array_equal(lam, lam0) and np.array_equal(U, U0)
