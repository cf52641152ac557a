"""A corpus of malformed input files (tests/data/malformed/): each gives one clear error line and exit code 2."""

import errno
import os
from pathlib import Path

import pytest
from typer.testing import CliRunner

from stagelab.cli import app

CORPUS = Path(__file__).resolve().parent / "data" / "malformed"

#: file -> what the error line says (after ``error: ``; the file's path is left out)
EXPECTED = {
    "lmstage-binary.toml": "is a binary file (a NUL byte on line 1); expected a stage file (text)",
    "lmstage-latin1.toml": "is not UTF-8 text (byte 0xe9 on line 2); save the stage file as UTF-8",
    "lmstage-empty.toml": "holds no stage (an empty TOML document)",
    "lmstage-truncated.toml": "is not valid TOML: Unterminated string (at end of document); a quote is missing",
    "lmstage-invalid-toml.toml": "is not valid TOML: Expected ']' at the end of a table declaration (at line 6, column 10)",
    "lmstage-duplicated-key.toml": "is not valid TOML: Cannot overwrite a value (at line 10, column 104); a key is given twice",
    "lmstage-duplicated-table.toml": "Cannot declare ('platform',) twice (at line 51, column 10); a table is declared twice",
    "lmstage-kind-missing.toml": "kind: missing; expected kind = 'lmstage' or kind = 'dualstage'",
    "lmstage-kind-unknown.toml": "kind: expected 'lmstage' or 'dualstage', got 'xstage'",
    "lmstage-missing-table-platform.toml": "platform: missing required table",
    "lmstage-unknown-key.toml": "platform.colour: unknown key(s) 'colour'; expected any of",
    "lmstage-mass-boolean.toml": "platform.mass: expected a quantity in kg, got the boolean true",
    "lmstage-mass-nan.toml": "platform.mass: expected a finite quantity in kg, got nan",
    "lmstage-mass-inf-string.toml": "platform.mass: expected a finite quantity in kg, got 'inf kg'",
    "lmstage-mass-negative.toml": "platform.mass: expected a positive quantity in kg, got '-5 kg'",
    "lmstage-mass-zero.toml": "platform.mass: expected a positive quantity in kg, got '0 kg'",
    "lmstage-mass-unknown-unit.toml": "platform.mass: unknown unit in '97.5 blorbs'",
    "lmstage-mass-1e300.toml": "platform.mass: expected a mass of magnitude at most 1e6 kg (a larger one can only be a "
                               "mistake: check the exponent and the unit), got '1e300 kg'",
    "lmstage-length-implausible.toml": "platform.length: expected a length of magnitude at most 1e4 m",
    "lmstage-key-typo.toml": "rails[0].parallelsim: unknown key(s) 'parallelsim' (did you mean 'parallelism'?)",
    "lmstage-length-in-kg.toml": "platform.length: '5 kg' has dimension [mass], expected a quantity in m",
    "lmstage-damping-negative.toml": "rails[0].damping: expected a non-negative quantity in N*s/m, got '-5 N*s/mm'",
    "lmstage-provenance-unknown.toml": "platform.length.source: source 'guess' is not one of paper, assumed",
    "lmstage-guide-unknown.toml": "rails[0].guide: unknown guide model 'HSR999'",
    "dualstage-k1-in-kg.toml": "flexure.k1: '5 kg' has dimension [mass], expected a quantity in N/m",
    "dualstage-missing-table-flexure.toml": "flexure: missing required table",
    "record-empty.csv": "DATA: ",  # + 'is empty'
    "record-header-only.csv": "0 data row(s); a record needs at least 2 samples",
    "record-one-row.csv": "1 data row(s); a record needs at least 2 samples",
    "record-binary.csv": "is a binary file (a NUL byte on line 1)",
    "record-latin1.csv": "is not UTF-8 text (byte 0xe9 on line 2)",
    "record-truncated-row.csv": "line 22 (data row 19): 6 fields, but the header (line 2) has 7 columns",
    "record-nan-input.csv": "line 4 (data row 1): input F_a is NaN (inputs must be complete)",
    "record-inf-output.csv": "line 4 (data row 1): 'inf' in column 'theta [urad]' is not a finite number",
    "record-time-not-increasing.csv": "line 4 (data row 1): non-monotonic time",
    "record-no-units.csv": "column 't' has no units; write it as 't [s]'",
    "record-unknown-column.csv": "unknown column 'F_q'; expected t, F_a, F_b, F_c",
    "record-length-in-kg.csv": "column 'y1' has unit [kg], not a unit of m",
    "record-semicolons.csv": "the header is separated by ';'",
    "record-duplicated-column.csv": "column 'theta' appears twice",
    "record-text-in-a-cell.csv": "line 4 (data row 1): 'abc' in column 't [s]' is not a number",
    "record-empty.nc": "as netCDF: the file is empty",
    "record-truncated.nc": "as netCDF: it is truncated",
    "record-not-netcdf.nc": "as netCDF: it is not a netCDF-4 file",
    "frd-empty.csv": "is empty; expected a record or frequency-response file",
    "frd-binary.csv": "is a binary file (a NUL byte on line 1)",
    "frd-header-only.csv": "no frequency-response data rows",
    "frd-nan.csv": "line 7 (data row 1): NaN or inf in frequency-response data",
    "frd-text-in-a-cell.csv": "line 7 (data row 1): 'abc' in field 2 is not a number",
    "frd-truncated-row.csv": "line 25 (data row 19): 27 fields, the header has 28",
    "frd-unknown-columns.csv": "unknown column 'G99.re'",
    "frd-truncated.nc": "as netCDF: it is truncated",
}


def _command(path: Path, tmp_path: Path) -> list[str]:
    name = path.name
    if name.startswith("lmstage-"):
        return ["yaw", str(path)]
    if name.startswith("dualstage-"):
        return ["dualstage", "modes", str(path)]
    args = ["dualstage", "identify", str(path), "--free", "m_p", "--stage-out", str(tmp_path / "id.toml")]
    return args + (["--domain", "freq"] if name.startswith("frd-") else [])


def test_every_corpus_file_has_an_expected_message():
    files = {p.name for p in CORPUS.iterdir() if p.suffix in (".toml", ".csv", ".nc")}
    assert files == set(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_malformed_file_gives_one_error_line(name, tmp_path):
    result = CliRunner().invoke(app, _command(CORPUS / name, tmp_path))
    assert result.exit_code == 2, result.output
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert EXPECTED[name] in lines[0], lines[0]
    assert not list(tmp_path.iterdir())  # nothing written


def _deny_reading(monkeypatch, path: Path) -> None:
    """Opening ``path`` fails as it does for a file without read permission (root would read it anyway).

    Python's opens and HDF5's (netCDF files, which h5py reports as the OSError of the errno) are both refused.
    """
    import h5py  # h5py: heavy, only for the netCDF case

    denied, real, real_h5 = path.resolve(), Path.open, h5py.File.__init__

    def open_(self, *args, **kwargs):
        if Path(self).resolve() == denied:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return real(self, *args, **kwargs)

    def h5_open(self, name, *args, **kwargs):
        if isinstance(name, (str, os.PathLike)) and Path(name).resolve() == denied:
            raise PermissionError(errno.EACCES, f"Unable to synchronously open file (unable to open file: name = "
                                  f"'{name}', errno = 13, error message = 'Permission denied')")
        return real_h5(self, name, *args, **kwargs)

    monkeypatch.setattr(Path, "open", open_)
    monkeypatch.setattr(h5py.File, "__init__", h5_open)


#: file -> (command reading it, what the error line starts with after ``error: ``)
UNREADABLE = {
    "stage.toml": (["yaw", "stage.toml"], "cannot read stage file 'stage.toml'"),
    "record.csv": (["dualstage", "identify", "record.csv"], "DATA: cannot read record or frequency-response file 'record.csv'"),
    "record.nc": (["dualstage", "identify", "record.nc"], "DATA: cannot read record or frequency-response file 'record.nc'"),
    "controller.toml": (["dualstage", "loop", "--controller", "controller.toml"],
                        "--controller: cannot read controller file 'controller.toml'"),
}


@pytest.mark.parametrize("name", sorted(UNREADABLE))
def test_an_input_file_without_read_permission_gives_one_error_line(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text("kind = 'lmstage'\n")
    (tmp_path / name).chmod(0o644)
    _deny_reading(monkeypatch, tmp_path / name)
    args, start = UNREADABLE[name]
    result = CliRunner().invoke(app, args)
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert lines[0].startswith(f"error: {start}: permission denied (mode -rw-r--r--); expected a file this user may "
                               "read (chmod u+r, or run as its owner)"), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]  # nothing written


def test_a_stage_file_without_read_permission_names_its_mode(tmp_path):
    path = tmp_path / "stage.toml"
    path.write_text("kind = 'lmstage'\n")
    path.chmod(0o200)
    if os.access(path, os.R_OK):
        pytest.skip("this user reads files without read permission (root)")
    result = CliRunner().invoke(app, ["yaw", str(path)])
    assert result.exit_code == 2
    assert f"cannot read stage file {str(path)!r}: permission denied (mode --w-------)" in result.output
