"""Controller files: reading, writing back identically, errors naming the key, a fixed controller on another plant."""

import tomllib
from pathlib import Path

import control as ct
import numpy as np
import pytest

from stagelab.config import load_stage
from stagelab.config.toml_writer import dumps
from stagelab.control import PID, Controller, Notch, to_control
from stagelab.dualstage import load
from stagelab.dualstage.control.controller import build_control
from stagelab.dualstage.control.loops import analyze_loops, coupled_loop
from stagelab.dualstage.control.modal import TransformedPlant, modal_decoupling
from stagelab.dualstage.control.spec import (Decoupling, controller_table, read_controller, stage_controller,
                                             write_controller)
from stagelab.dualstage.model.linear import linear_model
from stagelab.errors import StageConfigError

REF = tomllib.loads((Path(__file__).parent.parent / "data" / "pechgraber2025_values.toml").read_text())


@pytest.fixture(scope="module")
def table1():
    return read_controller("pechgraber2025")


def test_bundled_controller_is_table1_with_its_provenance(table1):
    ref = REF["table1_controller"]
    for c in table1.channels:
        assert (c.pid.kp, c.pid.ki, c.pid.kd, c.pid.tf) == (ref["kp"], ref["ki"], ref["kd"], ref["tt_s"])
        assert len(c.notches) == 14 and c.notches[0] == Notch(245.0, 0.006, 0.25)
    assert table1.fs == REF["control"]["sampling_rate_hz"]
    assert (table1.crossfade_T, table1.coarse_kp, table1.feedforward) == (1.0, 1350.0, 1.0)
    assert table1.decoupling.rule == "modal" and table1.decoupling.stage == "pechgraber2025"
    assert table1.provenance["yaw.kp"] == "paper" and "Table 1" in table1.notes["notches.D"]


def _same(a, b):
    assert controller_table(a) == controller_table(b)
    assert a.channels == b.channels
    for reg, (tm, tf) in a.decoupling.transforms().items():
        tm2, tf2 = b.decoupling.transforms()[reg]
        assert np.array_equal(tm, tm2) and np.array_equal(tf, tf2)


def test_written_controller_loads_back_identically(table1, tmp_path):
    path = write_controller(tmp_path / "c.toml", table1)
    back = read_controller(path)
    _same(back, table1)
    assert write_controller(tmp_path / "c2.toml", back).read_text() == path.read_text()


def test_matrices_and_per_channel_notches_round_trip(table1, tmp_path):
    trans = table1.decoupling.transforms()
    chans = (Controller(PID(1e4, 2e5, 50.0, 1e-4), (Notch(300.0, 0.1, 0.2),)),
             Controller(PID(2e4, 3e5, 60.0, 2e-4), ()),
             table1.channels[2])
    spec = table1.with_channels(chans, decoupling=Decoupling("matrices", matrices=trans, stage="pechgraber2025"),
                                name="custom", provenance={"yaw.kp": "derived"}, notes={"yaw.kp": "by hand"})
    back = read_controller(write_controller(tmp_path / "m.toml", spec))
    _same(back, spec)
    assert back.provenance == {"fs": "paper", "crossfade_T": "paper", "coarse.kp": "paper",
                               "coarse.feedforward": "paper", "yaw.kp": "derived"}
    assert back.channels[1].notches == ()


def _table(table1, **edits):
    t = controller_table(table1)
    t["decoupling"] = {"rule": "modal", "stage": "pechgraber2025"}
    for path, value in edits.items():
        node = t
        *head, last = path.split(".")
        for k in head:
            node = node[k]
        if value is None:
            del node[last]
        else:
            node[last] = value
    return t


@pytest.mark.parametrize("edits,key,words", [
    ({"yaw.kp": None}, "controller.yaw.kp", "missing"),
    ({"yaw.kp": "5 m"}, "controller.yaw.kp", "1/s**2"),
    ({"pitch.kd": "-3 1/s"}, "controller.pitch.kd", "non-negative"),
    ({"yaw.Kp": 1.0}, "controller.yaw.Kp", "unknown"),
    ({"fs": "0 Hz"}, "controller.fs", "positive"),
    ({"coarse.kp": "1 N"}, "controller.coarse.kp", "rev/(s*m)"),
    ({"notches.D": [0.1]}, "controller.notches.D", "14 values"),
    ({"decoupling.rule": "svd"}, "controller.decoupling.rule", "'modal'"),
    ({"decoupling.stage": None}, "controller.decoupling.stage", "design stage"),
])
def test_errors_name_the_key(table1, tmp_path, edits, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(dumps({"controller": _table(table1, **edits)}))
    with pytest.raises(StageConfigError) as exc:
        read_controller(path)
    assert exc.value.key == key and words in str(exc.value)


def test_stage_without_controller_table_says_so(tmp_path):
    doc = load_stage("pechgraber2025")
    data = {k: v for k, v in doc.data.items() if k != "controller"}
    path = tmp_path / "plain.toml"
    path.write_text(dumps(data))
    with pytest.raises(StageConfigError, match="no \\[controller\\] table"):
        read_controller(path)


def test_own_controller_of_a_perturbed_stage_is_decoupled_on_it(table1):
    heavy = load("pechgraber2025").replace(m_p=7.9 * 1.44)
    own = build_control(heavy, stage_controller(heavy))
    fixed = build_control(heavy, table1)
    md = modal_decoupling(linear_model(heavy, "stiction"))
    assert not own.fixed and np.array_equal(own.stiction.U_inv, md.U_inv)
    assert fixed.fixed and np.array_equal(fixed.stiction.U_inv, table1.decoupling.transforms()["stiction"][0])


def test_fixed_controller_on_its_nominal_plant_equals_the_nominal_loop_table(table1, table1_loops, tmp_path):
    nominal = table1_loops().to_json()
    spec = table1.with_channels(table1.channels, decoupling=Decoupling(
        "matrices", matrices=table1.decoupling.transforms()))
    written = read_controller(write_controller(tmp_path / "m.toml", spec))
    ctrl = build_control("pechgraber2025", written)
    assert not ctrl.fixed
    assert analyze_loops(ctrl).to_json() == nominal


def test_transformed_plant_is_eq27_for_the_nominal_transforms():
    """The plant seen through its own transforms, computed the long way, is Eq. (27): M~ = I, D~ = D', K~ = diag w^2."""
    model = linear_model("pechgraber2025", "sliding")
    md = modal_decoupling(model)
    U = np.linalg.inv(md.U_inv)
    left = np.linalg.inv(model.W @ md.force_transform)
    tp = TransformedPlant("sliding", md.names, left @ model.M @ U, left @ model.D @ U, left @ model.K @ U,
                          md.U_inv, md.force_transform, U, model.M)
    assert np.allclose(tp.M_tilde, np.eye(3), atol=1e-12)
    assert np.allclose(tp.D_prime, md.D_prime, rtol=1e-10, atol=1e-10)
    f = np.geomspace(1, 1000, 50)
    assert np.allclose(tp.channel_response(1, f), md.channel_response(1, f), rtol=1e-9)
    assert np.allclose(tp.plant_matrix(f), md.plant_matrix(f), rtol=1e-8, atol=1e-15)


def test_fixed_controller_on_a_heavier_plant_loses_crossover(table1, table1_loops):
    heavy = load("pechgraber2025").replace(m_p=7.9 * 1.44)
    fixed = analyze_loops(build_control(heavy, table1))
    nominal = table1_loops()
    # the translation channel carries m_p: 44 % more mass, about 1/sqrt(1.44) of the crossover gain
    assert fixed.margins["stiction"]["translation"].crossover_hz < 0.92 * nominal.margins["stiction"][
        "translation"].crossover_hz
    assert fixed.all_mimo_stable


def test_coupled_loop_at_a_time_agrees_with_python_control(table1):
    """Channel i broken with the other two closed: 1/S_ii - 1 of python-control's closed loop crosses 0 dB there."""
    heavy = load("pechgraber2025").replace(m_p=7.9 * 1.44)
    ctrl = build_control(heavy, table1)
    got = coupled_loop(ctrl, n=3000)
    md = ctrl.regime("stiction")
    A, B, C, D = md.statespace()
    L = ct.series(ct.append(*(to_control(c) for c in ctrl.controllers)), ct.ss(A, B, C, D))
    S = ct.feedback(ct.ss([], [], [], np.eye(3)), L)
    for i, ch in enumerate(ctrl.channels):
        m = got["stiction"]["loop_at_a_time"][ch]
        li = 1.0 / S(2j * np.pi * m["crossover_hz"])[i, i] - 1.0
        assert abs(li) == pytest.approx(1.0, rel=1e-4)
        assert 180.0 + np.degrees(np.angle(li)) == pytest.approx(m["phase_margin_deg"], abs=0.05)
    s = [np.linalg.svd(S(2j * np.pi * f), compute_uv=False)[0] for f in np.geomspace(50, 300, 400)]
    assert got["stiction"]["modulus_margin"] == pytest.approx(1.0 / max(s), rel=2e-3)
