"""The dual-stage stage file: Table 1 values, provenance, clear errors; regenerated code is current."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from stagelab.config import load_stage
from stagelab.dualstage import PARAM_NAMES, load
from stagelab.errors import StageConfigError
from stagelab.dualstage.params import FIELD_KEYS
from stagelab.dualstage.model import _generated

#: Outputs of the generated model as it was before its kernels were printed in pose coordinates
#: (the model's own prior output at random states and parameters; the file's ``note`` says which commit).
PRIOR = Path(__file__).resolve().parents[1] / "data" / "dualstage_model_prior_output.npz"


# [Pechgraber2025] Table 1, SI (read off the paper, not the stage file)
TABLE1 = dict(a=0.172, b=0.167, c=0.119, d=0.012, B=0.562, B_ifm=0.570, H_ifm=0.140,
              x_g=-3.8e-3, y_g=-3.4e-3, z_g=0.148, m_p=7.9, m_c=0.22, k1=47200.0, k2=1700.0, k3=92.0,
              d1=-4.7, d2=0.28, d3=1.12, J_xx=0.13, J_yy=0.41, J_zz=0.215, pitch=0.010, k_a=12.7)


def test_provenance_tags_are_exactly_table1(stage):
    """Tagged "paper" = the Table 1 values, nothing more, nothing less; the rest "assumed", each with a note."""
    fields = set(FIELD_KEYS) | {f"friction.{k}" for k in ("r_c", "r_s", "r_v", "v0", "sigma0", "sigma1")} | {"ifm_layout"}
    assert set(stage.provenance) == fields  # every quantity carries a tag
    assert {k for k, v in stage.provenance.items() if v == "paper"} == set(TABLE1)
    for k in fields - set(TABLE1):
        assert stage.source(k) == "assumed", k
        assert len(stage.notes.get(k, "")) > 20, k  # says why the value is plausible


def test_table1_values(stage):
    expected = TABLE1
    for name, value in expected.items():
        assert getattr(stage, name) == pytest.approx(value, rel=1e-12), name
        assert stage.source(name) == "paper", name


def test_assumed_values_are_labelled(stage):
    for name in ("friction.r_c", "friction.r_s", "friction.r_v", "friction.v0", "F_max", "ifm_layout"):
        assert stage.source(name) == "assumed", name
        if name != "ifm_layout":
            assert stage.notes.get(name), name


def test_param_vector_order(stage):
    v = stage.param_vector()
    assert v.shape == (len(PARAM_NAMES),)
    for i, n in enumerate(PARAM_NAMES):
        assert v[i] == getattr(stage, n)


def test_negative_d1_is_flagged(stage):
    assert any("d1" in w for w in stage.warnings)


def test_override(stage):
    s = load("pechgraber2025", ["flexure.k1=50 kN/m", "friction.r_v=40 N*s/m"])
    assert s.k1 == pytest.approx(5e4)
    # an overridden value is not Table 1's any more: it must not be reported as "paper"
    assert s.source("k1") == "override"
    assert "flexure.k1=50 kN/m" in s.notes["k1"] and "paper" in s.notes["k1"]
    assert s.source("friction.r_v") == "override"
    assert s.source("k2") == "paper"  # the others keep their tags


@pytest.mark.parametrize(
    ("override", "key", "words"),
    [
        pytest.param("platform.m_p=-1 kg", "platform.m_p", "positive", id="negative-mass"),
        pytest.param("flexure.k1=12 kg", "flexure.k1", "dimension", id="wrong-dimension"),
        pytest.param("geometry.a=600 mm", "geometry.a", "between the carts", id="cart-geometry"),
        pytest.param("friction.r_s=1 N", "friction.r_s", "Coulomb", id="static-friction"),
        pytest.param("friction.v0=0 m/s", "friction.v0", "Stribeck", id="stribeck-velocity"),
        pytest.param("flexure.d3=-1 N*m*s/rad", "flexure.d3", "non-negative", id="negative-damping"),
        pytest.param("interferometers.layout=ring", "interferometers.layout", "pair-plus-upper", id="unknown-layout"),
        pytest.param("platform.J_xx=abc", "platform.J_xx", "", id="not-a-number"),
    ],
)
def test_bad_values_name_the_key(override, key, words):
    with pytest.raises(StageConfigError) as exc:
        load("pechgraber2025", [override])
    assert exc.value.key == key
    assert key in str(exc.value)
    assert words in str(exc.value)


def test_missing_key_named(tmp_path):
    text = load_stage("pechgraber2025").source.read_text()
    text = re.sub(r"^k2 = .*$", "", text, flags=re.M)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(StageConfigError) as exc:
        load(path)
    assert exc.value.key == "flexure.k2"
    assert "missing" in str(exc.value)


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("[carts]\n", "[carts]\nm_cc = 1\n", "carts.m_cc"),  # unknown key
        ('kind = "dualstage"', 'kind = "lmstage"', "kind"),  # stage file of the other system
    ],
    ids=["unknown-key", "wrong-kind"],
)
def test_edited_stage_file_names_the_key(tmp_path, old, new, key):
    path = tmp_path / "edited.toml"
    path.write_text(load_stage("pechgraber2025").source.read_text().replace(old, new))
    with pytest.raises(StageConfigError) as exc:
        load(path)
    assert exc.value.key == key


def test_direct_construction_validates(stage):
    with pytest.raises(StageConfigError) as exc:
        stage.replace(J_zz=float("nan"))
    assert exc.value.key == "platform.J_zz"


def test_import_does_not_load_sympy_or_numba():
    code = "import sys, stagelab.dualstage as d; d.linear_model('pechgraber2025'); " \
           "print('sympy' in sys.modules, 'numba' in sys.modules)"
    import subprocess

    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "False"]


def test_generated_code_carries_the_stamp_of_the_current_generator():
    """The committed code is as the generator wrote it, and the generator is unchanged since (SymPy not run)."""
    derive = pytest.importorskip("stagelab.dualstage.model.derive")
    assert derive.stamp_problems(Path(_generated.__file__).read_text(encoding="utf-8")) == []


def test_stamp_check_fails_on_a_hand_edit_a_changed_generator_or_no_stamp():
    derive = pytest.importorskip("stagelab.dualstage.model.derive")
    text = Path(_generated.__file__).read_text(encoding="utf-8")
    edited = text.replace("x0 = 1.0/B", "x0 = 2.0/B", 1)
    assert edited != text
    assert derive.stamp_problems(edited) == ["the code differs from what the generator wrote (edited by hand?)"]
    assert derive.stamp_problems(text, derive.generator_source() + "# a change\n") == [
        "the generator changed since the code was generated"]
    unstamped = text[: text.rindex("# stamp:")]
    assert derive.stamp_problems(unstamped)[0].startswith("no stamp line")
    assert derive.stamp_problems(derive.stamped(unstamped)) == []


@pytest.mark.slow  # the whole SymPy derivation (~45 s); the stamp tests above check the committed file in the default run
def test_generated_code_is_current(tmp_path):
    """Run the SymPy generator to a temporary file and compare with the committed code."""
    pytest.importorskip("sympy")
    from stagelab.dualstage.model import _generated, derive

    out = tmp_path / "gen.py"
    assert derive.main(["--out", str(out)]) == 0
    new = out.read_text(encoding="utf-8")
    old = open(_generated.__file__, encoding="utf-8").read()
    if new != old:
        # a different SymPy version may print the same expressions differently: compare numerically
        spec = importlib.util.spec_from_file_location("_gen_new", out)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        same_version = re.search(r"SymPy ([\d.]+)", old).group(1) == re.search(r"SymPy ([\d.]+)", new).group(1)
        assert not same_version, "generated code differs from the committed _generated.py: run " \
                                 "python -m stagelab.dualstage.model.derive and commit"
        _compare_numerically(_generated, mod)


def _compare_numerically(a, b):
    """Every generated function of ``a`` and ``b`` agrees (for a SymPy version that prints differently)."""
    rng = np.random.default_rng(0)
    p = load("pechgraber2025").param_vector()
    for _ in range(3):
        q, qd = rng.normal(0, 1e-2, 5), rng.normal(0, 1e-1, 5)
        for name, args, shape in [("mass_matrix", (p, q), (5, 5)), ("coriolis_vector", (p, q, qd), (5,)),
                                  ("potential_gradient", (p, q), (5,)), ("input_matrix", (p, q), (5, 5)),
                                  ("damping_matrix", (p,), (5, 5))]:
            np.testing.assert_allclose(getattr(a, name)(*args, np.zeros(shape)),
                                       getattr(b, name)(*args, np.zeros(shape)), rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(a.kinetic_energy(p, q, qd), b.kinetic_energy(p, q, qd), rtol=1e-12)
        np.testing.assert_allclose(a.potential_energy(p, q), b.potential_energy(p, q), rtol=1e-12, atol=1e-15)
    for name, extra, n in [("linear_full", (), 5), ("linear_stiction", (), 3), ("linear_sliding", (30.0, 1.0), 3)]:
        outs = [[np.zeros((n, n)) for _ in range(4)] for _ in range(2)]
        getattr(a, name)(p, *extra, *outs[0])
        getattr(b, name)(p, *extra, *outs[1])
        for x, y in zip(*outs):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-14)


def test_numeric_comparison_detects_a_difference():
    """The fallback comparison above is not vacuous: a perturbed generated module fails it."""
    import types

    bad = types.SimpleNamespace(**{k: getattr(_generated, k) for k in dir(_generated) if not k.startswith("__")})

    def mass_matrix(p, q, out):
        _generated.mass_matrix(p, q, out)
        out[4, 4] *= 1 + 1e-9
        return out

    bad.mass_matrix = mass_matrix
    _compare_numerically(_generated, _generated)
    with pytest.raises(AssertionError):
        _compare_numerically(_generated, bad)


def test_generated_model_reproduces_its_prior_output_at_random_states():
    """Every generated function gives the stored prior outputs to 1e-12 relative (small to large deflections)."""
    ref = np.load(PRIOR)
    assert "prior output" in str(ref["note"])
    for i, (p, q, qd) in enumerate(zip(ref["p"], ref["q"], ref["qd"])):
        for name, args, shape in [("mass_matrix", (p, q), (5, 5)), ("coriolis_vector", (p, q, qd), (5,)),
                                  ("potential_gradient", (p, q), (5,)), ("input_matrix", (p, q), (5, 5)),
                                  ("damping_matrix", (p,), (5, 5))]:
            got = getattr(_generated, name)(*args, np.full(shape, np.nan))
            np.testing.assert_allclose(got, ref[name][i], rtol=1e-12, atol=0, err_msg=f"{name}, state {i}")
        np.testing.assert_allclose(_generated.kinetic_energy(p, q, qd), ref["kinetic_energy"][i], rtol=1e-12)
        np.testing.assert_allclose(_generated.potential_energy(p, q), ref["potential_energy"][i], rtol=1e-12)
        for name, extra, n in [("linear_full", (), 5), ("linear_stiction", (), 3), ("linear_sliding", (30.0, 1.0), 3)]:
            mats = [np.full((n, n), np.nan) for _ in range(4)]
            getattr(_generated, name)(p, *extra, *mats)
            np.testing.assert_allclose(np.array(mats), ref[name][i], rtol=1e-12, atol=0, err_msg=f"{name}, state {i}")


def test_pose_form_check_refuses_a_form_that_differs_from_the_derived_model():
    """The generator's exact comparison of the printed kernels with the Euler-Lagrange model is not vacuous."""
    derive = pytest.importorskip("stagelab.dualstage.model.derive")
    p, q, qd = derive.symbols()
    forms = derive._q_forms(p, q, qd)
    model = {key: forms[key].applyfunc(lambda e: derive._expand_defs(e, forms["defs"])) for key in ("M", "c", "dU", "W")}
    model.update(p=p, q=q, qd=qd)
    derive._check_forms(forms, model, points=1)
    model["M"] = model["M"].copy()
    model["M"][4, 4] += p["J_yy"] / 10 ** 20  # far below the kernels' rounding, far above the check's 1e-30
    with pytest.raises(RuntimeError, match="M: the pose-coordinate form differs"):
        derive._check_forms(forms, model, points=1)
