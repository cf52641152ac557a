"""Export to JSON and C header: the exported SOS reproduce the controller."""

import re
import shutil
import subprocess

import numpy as np
import pytest

from stagelab.control import (PID, Controller, Notch, controller_document, freqresp_discrete, read_json,
                              write_c_header, write_json)
from stagelab.errors import StageConfigError

FS = 10_000.0


def _ctrl():
    pid = PID(kp=5.6e4, ki=1.76e6, kd=4.45e2, tf=4.97e-4)
    return Controller(pid, [Notch(245, 0.006, 0.25), Notch(930, 0.1, 0.25), Notch(2375, 0.003, 0.8)])


def _doc():
    d = _ctrl().discretize(FS, delay=True)
    T = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 1e-7], [3.0, 0.0, 1.0]])
    return d, controller_document({"yaw": d, "pitch": d.sos}, FS, matrices={"U_inv": T}, scalars={"k_cp": 1350.0},
                                  meta={"note": "test"})


def _independent_reference(controller, f, fs, delay):
    """Discrete response from python-control: each section sampled by its own Tustin map
    (``sample_system(..., 'tustin', prewarp_frequency=w0)`` for a notch, plain for the PID), not stagelab's."""
    import control as ct

    out = np.exp(-2j * np.pi * f / fs) if delay else np.ones(f.shape, complex)
    z = np.exp(2j * np.pi * f / fs)
    for i, row in enumerate(controller.sos()):
        b, a = np.trim_zeros(row[:3], "f"), np.trim_zeros(row[3:], "f")
        wp = None if i == 0 else 2 * np.pi * controller.notches[i - 1].f0
        sec = ct.sample_system(ct.tf(b, a), 1 / fs, "tustin", prewarp_frequency=wp)
        out = out * np.asarray(sec(z)).ravel()
    return out


def test_json_roundtrip_reproduces_frequency_response(tmp_path):
    d, doc = _doc()
    p = write_json(tmp_path / "c.json", doc)
    back = read_json(p)
    f = np.geomspace(0.1, 4999, 500)
    ref = _independent_reference(_ctrl(), f, FS, delay=True)
    assert np.max(np.abs(d.frequency_response(f) / ref - 1)) < 1e-9
    for name in ("yaw", "pitch"):
        got = freqresp_discrete(back["channels"][name]["sos"], f, back["fs_hz"])
        assert np.max(np.abs(got / ref - 1)) < 1e-9
    assert np.array_equal(back["matrices"]["U_inv"][1], [0.5, -1.0, 1e-7])
    assert back["scalars"]["k_cp"] == 1350.0


def _parse_c_array(text, name):
    m = re.search(rf"{name}\[(\d+)\]\[(\d+)\] = \{{(.*?)\n\}};", text, re.S)
    r, c = int(m.group(1)), int(m.group(2))
    vals = [float(v) for v in re.findall(r"[-+0-9.eE]+(?=[,}])", m.group(3))]
    return np.array(vals).reshape(r, c)


def test_c_header_numbers_round_trip(tmp_path):
    d, doc = _doc()
    p = write_c_header(tmp_path / "ctrl.h", doc, prefix="ds")
    text = p.read_text()
    assert "#define DS_FS_HZ 10000" in text and "#define DS_YAW_NSEC 5" in text
    sos = _parse_c_array(text, "ds_yaw_sos")
    assert np.array_equal(sos, d.sos)  # 17 significant digits: bit exact
    f = np.geomspace(0.1, 4999, 200)
    assert np.max(np.abs(freqresp_discrete(sos, f, FS) / d.frequency_response(f) - 1)) < 1e-9
    assert np.array_equal(_parse_c_array(text, "ds_u_inv"), doc["matrices"]["U_inv"])


GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not installed: the C header cannot be compiled here")
C_FLAGS = ["-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffp-contract=off", "-O0"]


def _doc_with_crossfade():
    d = _ctrl().discretize(FS, delay=True)
    A = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 1e-7], [3.0, 0.0, 1.0]])
    B = np.array([[2.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.5, 4.0]])
    doc = controller_document({"yaw": d}, FS, matrices={"A": A, "B": B}, scalars={"k_cp": 1350.0, "one": 1.0},
                              meta={"note": "a */ comment breaker"}, crossfade_T=0.5)
    return d, A, B, doc


@needs_gcc
def test_c_header_passes_gcc_syntax_check_warning_free(tmp_path):
    _, _, _, doc = _doc_with_crossfade()
    h = write_c_header(tmp_path / "ctrl.h", doc, prefix="ds")
    r = subprocess.run([GCC, *C_FLAGS, "-fsyntax-only", "-x", "c", str(h)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = h.read_text()
    assert "#define DS_FS_HZ 10000.0" in text and "ds_one = 1.0;" in text  # doubles, never int literals
    assert "a * / comment breaker" in text


@needs_gcc
def test_c_program_filters_and_blends_like_python(tmp_path):
    from scipy import signal as sps

    from stagelab.control import sos_filter
    from stagelab.dualstage.control.modal import gamma

    d, A, B, doc = _doc_with_crossfade()
    write_c_header(tmp_path / "ctrl.h", doc, prefix="ds")
    n = 64
    u = np.sin(2 * np.pi * 300.0 * np.arange(n) / FS) + (np.arange(n) == 0)  # impulse + 300 Hz sine
    times = [-0.1, 0.0, 0.1, 0.25, 0.4, 0.5, 0.7]
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include <math.h>\n#include "ctrl.h"\n'
        "int main(void) {\n"
        "    double st[DS_YAW_NSEC][2] = {{0}};\n"
        f"    const double t[{len(times)}] = {{{', '.join(repr(x) for x in times)}}};\n"
        "    double out[3][3];\n"
        f"    for (int k = 0; k < {n}; ++k) {{\n"
        "        double x = sin(2.0 * 3.14159265358979323846 * 300.0 * k / DS_FS_HZ) + (k == 0 ? 1.0 : 0.0);\n"
        "        printf(\"%.17g\\n\", ds_sos_step(ds_yaw_sos, st, DS_YAW_NSEC, x));\n"
        "    }\n"
        f"    for (int i = 0; i < {len(times)}; ++i)\n"
        "        printf(\"%.17g %.17g\\n\", ds_crossfade_weight(t[i], 1), ds_crossfade_weight(t[i], 0));\n"
        "    ds_blend(&ds_a[0][0], &ds_b[0][0], ds_crossfade_weight(0.1, 1), &out[0][0], 9);\n"
        "    for (int i = 0; i < 9; ++i) printf(\"%.17g\\n\", out[i / 3][i % 3]);\n"
        "    return 0;\n}\n"
    )
    exe = tmp_path / "main"
    r = subprocess.run([GCC, *C_FLAGS, "-o", str(exe), str(tmp_path / "main.c"), "-lm"], capture_output=True,
                       text=True)
    assert r.returncode == 0, r.stderr
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split("\n")
    y_c = np.array([float(x) for x in lines[:n]])
    # scipy's sosfilt is an independent implementation of the same cascade
    ref = sps.sosfilt(np.array(d.sos), u)
    assert np.allclose(y_c, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    assert np.allclose(y_c, sos_filter(d.sos, u), rtol=1e-13, atol=1e-15 * np.abs(ref).max())
    w = np.array([[float(v) for v in ln.split()] for ln in lines[n:n + len(times)]])
    assert np.allclose(w[:, 0], gamma(np.array(times), 0.5), rtol=0, atol=1e-15)  # Eq. (28)
    assert np.allclose(w[:, 1], 1 - gamma(np.array(times), 0.5), rtol=0, atol=1e-15)
    blended = np.array([float(v) for v in lines[n + len(times):n + len(times) + 9]]).reshape(3, 3)
    g = gamma(0.1, 0.5)
    assert np.allclose(blended, (1 - g) * A + g * B, rtol=1e-15, atol=1e-15)


def test_export_refuses_bad_inputs():
    d, _ = _doc()
    with pytest.raises(StageConfigError, match="Hz"):
        controller_document({"yaw": d}, 5000.0)
    with pytest.raises(StageConfigError, match="shape"):
        controller_document({"yaw": np.ones((2, 4))}, FS)
    with pytest.raises(StageConfigError, match="finite"):
        controller_document({"yaw": d}, FS, scalars={"g": float("nan")})
