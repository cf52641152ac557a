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


def test_json_roundtrip_reproduces_frequency_response(tmp_path):
    d, doc = _doc()
    p = write_json(tmp_path / "c.json", doc)
    back = read_json(p)
    f = np.geomspace(0.1, 4999, 500)
    ref = d.frequency_response(f)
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


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_c_header_compiles_and_filters_like_python(tmp_path):
    d, doc = _doc()
    write_c_header(tmp_path / "ctrl.h", doc, prefix="ds")
    (tmp_path / "main.c").write_text(
        '#include <stdio.h>\n#include "ctrl.h"\n'
        "int main(void){ double st[DS_YAW_NSEC][2] = {{0}}; for (int k = 0; k < 20; ++k) "
        "printf(\"%.17g\\n\", ds_sos_step(ds_yaw_sos, st, DS_YAW_NSEC, k == 0 ? 1.0 : 0.0)); return 0; }\n"
    )
    exe = tmp_path / "main"
    subprocess.run(["cc", "-std=c99", "-O0", "-o", str(exe), str(tmp_path / "main.c")], check=True)
    out = np.array([float(x) for x in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()])
    from stagelab.control import sos_filter

    ref = sos_filter(d.sos, np.r_[1.0, np.zeros(19)])
    assert np.allclose(out, ref, rtol=1e-13, atol=1e-9)


def test_export_refuses_bad_inputs():
    d, _ = _doc()
    with pytest.raises(StageConfigError, match="Hz"):
        controller_document({"yaw": d}, 5000.0)
    with pytest.raises(StageConfigError, match="shape"):
        controller_document({"yaw": np.ones((2, 4))}, FS)
    with pytest.raises(StageConfigError, match="finite"):
        controller_document({"yaw": d}, FS, scalars={"g": float("nan")})
