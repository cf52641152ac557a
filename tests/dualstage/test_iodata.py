"""I/O records of the dual-stage identification: CSV/netCDF with units, validation naming the row."""

from __future__ import annotations

import numpy as np
import pytest

from stagelab.dualstage import iodata
from stagelab.dualstage.iodata import IORecord, read_csv, read_record, write_csv
from stagelab.errors import StageConfigError
from stagelab.linear.frd import FRD, is_frd_csv, read_frd_csv, write_frd_csv

HEADER = "t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta [urad]\n"


def _write(tmp_path, text, name="d.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def _rows(n=5, dt=0.001):
    return "".join(f"{k * dt:.6f},0.1,0.2,0.3,{k},{2 * k},{3 * k}\n" for k in range(n))


def test_csv_units_converted_to_si(tmp_path):
    rec = read_csv(_write(tmp_path, "# source: test rig\n" + HEADER + _rows()))
    assert rec.n_samples == 5
    assert rec.dt == pytest.approx(1e-3)
    assert rec.outputs[2, 0] == pytest.approx(2e-6)  # 2 um
    assert rec.outputs[2, 2] == pytest.approx(6e-6)  # 6 urad
    assert rec.inputs[0].tolist() == [0.1, 0.2, 0.3]
    assert rec.metadata["source"] == "test rig"


def test_csv_round_trip_and_netcdf(tmp_path):
    rng = np.random.default_rng(0)
    t = 1e-3 * np.arange(50)
    rec = IORecord(t, rng.normal(size=(50, 3)), rng.normal(size=(50, 3)) * 1e-6, rng.normal(size=(50, 2)) * 1e-6, {"stage": "x"})
    back = read_csv(write_csv(rec, tmp_path / "r.csv"))
    np.testing.assert_allclose(back.outputs, rec.outputs, rtol=1e-10)
    np.testing.assert_allclose(back.carts, rec.carts, rtol=1e-10)
    np.testing.assert_allclose(back.t, rec.t, atol=1e-12)
    nc = read_record(iodata.write_netcdf(rec, tmp_path / "r.nc"))
    np.testing.assert_allclose(nc.outputs, rec.outputs)
    assert nc.metadata["stage"] == "x"


def test_input_file_without_outputs(tmp_path):
    rec = read_csv(_write(tmp_path, "t [ms],F_a [N],F_b [N],F_c [N]\n0,1,2,3\n1,1,2,3\n2,0,0,0\n"))
    assert not rec.has_outputs and rec.dt == pytest.approx(1e-3)
    with pytest.raises(StageConfigError, match="no output columns"):
        read_csv(_write(tmp_path, "t [ms],F_a [N],F_b [N],F_c [N]\n0,1,2,3\n1,1,2,3\n"), require_outputs=True)


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ("0,0,0,0,0,0,0\n0.001,0,0,0,0,0,0\n0.0005,0,0,0,0,0,0\n", r"line 4 \(data row 2\): non-monotonic time"),
        ("0,0,0,0,0,0,0\n0.001,0,0,0,0,0\n", r"line 3 \(data row 1\): 6 fields, but the header \(line 1\) has 7 columns"),
        ("0,0,0,0,0,0,0\n0.001,0,nan,0,0,0,0\n0.002,0,0,0,0,0,0\n", r"line 3 \(data row 1\): input F_b is NaN"),
    ],
    ids=["non-monotonic-time", "wrong-column-count", "nan-in-inputs"],
)
def test_bad_rows_are_named(tmp_path, rows, message):
    with pytest.raises(StageConfigError, match=message):
        read_csv(_write(tmp_path, HEADER + rows))


def test_missing_units_names_the_column(tmp_path):
    text = "t [s],F_a [N],F_b [N],F_c [N],y1,y2 [um],theta [urad]\n" + _rows(3)
    with pytest.raises(StageConfigError, match=r"column 'y1' has no units; write it as 'y1 \[um\]'"):
        read_csv(_write(tmp_path, text))


def test_wrong_unit_dimension(tmp_path):
    text = "t [s],F_a [N],F_b [N],F_c [N],y1 [N],y2 [um],theta [urad]\n" + _rows(3)
    with pytest.raises(StageConfigError, match="y1"):
        read_csv(_write(tmp_path, text))


def test_unknown_column(tmp_path):
    with pytest.raises(StageConfigError, match="unknown column 'y3'"):
        read_csv(_write(tmp_path, "t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],y3 [urad]\n" + _rows(3)))


def test_nan_gap_in_outputs_reported_with_rows(tmp_path):
    rows = _rows(10).splitlines()
    for k in (4, 5, 6):
        f = rows[k].split(",")
        f[4] = "nan" if k != 5 else ""
        rows[k] = ",".join(f)
    text = HEADER + "\n".join(rows) + "\n"
    with pytest.raises(StageConfigError, match=r"NaN gap.*y1: NaN in data rows 4-6"):
        read_csv(_write(tmp_path, text))
    rec = read_csv(_write(tmp_path, text), allow_gaps=True)
    assert len(rec.gaps) == 1
    g = rec.gaps[0]
    assert (g.channel, g.start, g.stop) == ("y1", 4, 6)
    assert rec.output_mask().sum() == 30 - 3


def test_non_uniform_sampling_needs_resampling(tmp_path):
    text = HEADER + "0,1,0,0,0,0,0\n0.001,1,0,0,1,1,1\n0.003,2,0,0,3,3,3\n0.004,2,0,0,4,4,4\n"
    with pytest.raises(StageConfigError, match="non-uniform sampling at data row 2"):
        read_csv(_write(tmp_path, text))
    rec = read_csv(_write(tmp_path, text), resample=1e-3)
    assert rec.n_samples == 5 and rec.is_uniform()
    assert rec.inputs[:, 0].tolist() == [1, 1, 1, 2, 2]  # held (ZOH)
    assert rec.outputs[2, 0] == pytest.approx(2e-6)  # interpolated


def test_record_validation_in_python():
    with pytest.raises(StageConfigError, match="not increasing at data row 1"):
        IORecord([0.0, 0.0, 1.0], np.zeros((3, 3)))
    with pytest.raises(StageConfigError, match="inputs have shape"):
        IORecord([0.0, 1.0], np.zeros((2, 2)))


def test_frd_csv_round_trip(tmp_path):
    f = np.array([1.0, 2.0, 5.0])
    G = (np.arange(27).reshape(3, 3, 3) + 1j) * 1e-6
    frd = FRD(f, G, dt=1e-3, std=np.full((3, 3, 3), 1e-9))
    back = read_frd_csv(write_frd_csv(frd, tmp_path / "f.csv", iodata.FRD_CHANNELS), iodata.FRD_CHANNELS)
    np.testing.assert_allclose(back.G, G)
    np.testing.assert_allclose(back.std, frd.std)
    assert back.dt == 1e-3 and is_frd_csv(tmp_path / "f.csv")


def test_spreadsheet_exports(tmp_path):
    """A UTF-8 byte-order mark and CRLF line ends (spreadsheet exports) are read; ';'-separated files get a clear error."""
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbf" + (HEADER + _rows(3)).replace("\n", "\r\n").encode())
    rec = read_csv(p)
    assert rec.n_samples == 3 and rec.outputs[1, 0] == pytest.approx(1e-6)
    q = tmp_path / "semi.csv"
    q.write_text(HEADER.replace(",", ";") + "0;0;0;0;0;0;0\n")
    with pytest.raises(StageConfigError, match=r"line 1: the header is separated by ';'"):
        read_csv(q)


def test_absolute_time_stamps_are_uniform(tmp_path):
    """Rig logs with UNIX time stamps (1.7e9 s, ms resolution): float64 jitter of 2e-7 s is not non-uniform sampling,
    a real 10 % irregular step still is."""
    lines = [f"{1765500000 + k * 1e-3:.3f},0,0,0,{k},0,0\n" for k in range(500)]
    rec = read_csv(_write(tmp_path, HEADER + "".join(lines)))
    assert rec.dt == pytest.approx(1e-3, rel=1e-6) and rec.is_uniform()
    lines[300] = f"{1765500000 + 300.1e-3:.4f},0,0,0,300,0,0\n"
    with pytest.raises(StageConfigError, match="non-uniform sampling at data row 300"):
        read_csv(_write(tmp_path, HEADER + "".join(lines)))


def test_write_keeps_absolute_time_stamps(tmp_path):
    t = 1765500000 + 1e-3 * np.arange(100)
    rec = IORecord(t, np.zeros((100, 3)), np.zeros((100, 3)))
    back = read_csv(write_csv(rec, tmp_path / "abs.csv"))
    assert back.t[0] == pytest.approx(t[0], abs=1e-6) and back.dt == pytest.approx(rec.dt, rel=1e-6)
    np.testing.assert_allclose(back.t - t[0], t - t[0], atol=1e-6)
