"""Input/output records of the dual-stage platform: what a rig records.

A record holds the sample times, the three actuator forces ``F_a, F_b, F_c``
(the inputs of the stiction-regime model, [Pechgraber2025] Eq. (23)), the
measured platform coordinates ``y1, y2, theta`` and, optionally, the cart
positions ``yc1, yc2``. It is read from

- **CSV** with the unit of every column in the header, e.g.
  ``t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta [urad]``
  (lines starting with ``#`` are comments; ``# key: value`` lines are kept as
  metadata), or
- **netCDF** (``.nc``): one variable per column along the dimension ``t``
  (or ``time``), each with a ``units`` attribute,

and converted to SI floats at this edge ([s], [N], [m], [rad]). Validation
names the problem and the row: non-monotonic time, a row with the wrong
number of fields, a column without units, NaN in the time or the inputs, NaN
gaps in the outputs (an error unless ``allow_gaps=True``, then reported in
:attr:`IORecord.gaps`), non-uniform sampling (an error unless
``resample=True``).

A record without outputs is an *input file* (an experiment to play on the rig,
see :mod:`stagelab.dualstage.identify_experiment`).
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from stagelab.config import open_netcdf, read_text_file
from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_write_bytes
from stagelab.linear.frd import Channels
from stagelab.sysid.records import Gap, find_gaps, is_uniform, require_uniform, sample_time
from stagelab.units import parse_quantity

__all__ = [
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "CART_NAMES",
    "SI_UNITS",
    "DISPLAY_UNITS",
    "IORecord",
    "resample_warning",
    "read_record",
    "read_csv",
    "read_netcdf",
    "write_csv",
    "write_netcdf",
    "FRD_CHANNELS",
    "FRD_COMMENT",
]

#: Inputs: actuator forces [N] ([Pechgraber2025] Eq. (23), f_r^e).
INPUT_NAMES: tuple[str, ...] = ("F_a", "F_b", "F_c")
#: Measured outputs: platform coordinates q_r = [y1, y2, theta] [m, m, rad].
OUTPUT_NAMES: tuple[str, ...] = ("y1", "y2", "theta")
#: Optional cart positions [m].
CART_NAMES: tuple[str, ...] = ("yc1", "yc2")
_TIME_NAMES = ("t", "time")

#: SI unit of every column.
SI_UNITS: dict[str, str] = {
    "t": "s",
    "F_a": "N",
    "F_b": "N",
    "F_c": "N",
    "y1": "m",
    "y2": "m",
    "theta": "rad",
    "yc1": "m",
    "yc2": "m",
}
#: Units used when writing files for people.
DISPLAY_UNITS: dict[str, str] = {
    "t": "s",
    "F_a": "N",
    "F_b": "N",
    "F_c": "N",
    "y1": "um",
    "y2": "um",
    "theta": "urad",
    "yc1": "um",
    "yc2": "um",
}

#: The channels of dual-stage frequency-response data files ([Pechgraber2025] Fig. 8): G_ij = y_i / F_j.
FRD_CHANNELS = Channels(OUTPUT_NAMES, INPUT_NAMES, tuple(SI_UNITS[n] for n in OUTPUT_NAMES),
                        tuple(SI_UNITS[n] for n in INPUT_NAMES))

#: First line of the dual-stage frequency-response data files.
FRD_COMMENT = "stagelab frequency-response data ([Pechgraber2025] Section 5.3, Fig. 8)"

_HEADER = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(?:\[\s*([^\]]*?)\s*\])?\s*$")


@dataclass(frozen=True, eq=False)
class IORecord:
    """One input/output record of the platform, SI units.

    Read by :func:`read_csv` or :func:`read_netcdf`, or built from a
    simulation; every array shares the time axis ``t``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times [s], strictly increasing.
    inputs : ndarray, shape (N, 3)
        Actuator forces F_a, F_b, F_c [N], held between samples (zero-order hold).
    outputs : ndarray, shape (N, 3) or None
        Measured y1, y2 [m] and theta [rad]; None for an input file. NaN marks
        missing samples (see ``gaps``).
    carts : ndarray, shape (N, 2) or None
        Cart positions yc1, yc2 [m], if recorded.
    metadata : dict of str to str
        Free-form provenance (``source``, ``stage``, ``noise`` ...).
    gaps : tuple of Gap
        NaN runs in the outputs (empty when complete).
    input_names, output_names : tuple of str
        Channel names (default: the dual-stage ``F_a, F_b, F_c`` and ``y1, y2, theta``;
        other models may use other channels).
    warnings : tuple of str
        How the record was changed on reading (samples filled in by
        :meth:`resampled`); a fit reports them. Not written to files.

    Raises
    ------
    StageConfigError
        If shapes disagree, time is not strictly increasing or the time or the
        inputs are not finite.
    """

    t: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray | None = None
    carts: np.ndarray | None = None
    metadata: Mapping[str, str] = field(default_factory=dict)
    gaps: tuple[Gap, ...] = ()
    input_names: tuple[str, ...] = INPUT_NAMES
    output_names: tuple[str, ...] = OUTPUT_NAMES
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        u = np.asarray(self.inputs, dtype=float)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "inputs", u)
        if t.ndim != 1 or t.size < 2:
            raise StageConfigError(f"expected at least 2 sample times in a 1-D array, got shape {t.shape}", "t")
        n = t.size
        object.__setattr__(self, "input_names", tuple(self.input_names))
        object.__setattr__(self, "output_names", tuple(self.output_names))
        if u.shape != (n, len(self.input_names)):
            raise StageConfigError(f"inputs have shape {u.shape}, expected ({n}, {len(self.input_names)}) for {self.input_names}", "inputs")
        for name, arr, width in (("outputs", self.outputs, len(self.output_names)), ("carts", self.carts, len(CART_NAMES))):
            if arr is not None:
                arr = np.asarray(arr, dtype=float)
                object.__setattr__(self, name, arr)
                if arr.shape != (n, width):
                    raise StageConfigError(f"{name} have shape {arr.shape}, expected ({n}, {width})", name)
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise StageConfigError(f"time is not a finite number in data row {bad[0]}", "t")
        dt = np.diff(t)
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise StageConfigError(
                f"time is not increasing at data row {i}: t = {t[i]:.9g} s after {t[i - 1]:.9g} s (time must increase strictly)",
                "t",
            )
        bad_rows = np.flatnonzero(~np.all(np.isfinite(u), axis=1))
        if bad_rows.size:
            i = int(bad_rows[0])
            col = self.input_names[int(np.flatnonzero(~np.isfinite(u[i]))[0])]
            raise StageConfigError(
                f"input {col} is NaN or infinite in data row {i} (t = {t[i]:.6g} s); inputs must be complete", col
            )
        object.__setattr__(self, "metadata", dict(self.metadata))

    # -- properties --------------------------------------------------------
    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.size)

    @property
    def has_outputs(self) -> bool:
        """Whether the record holds measured outputs (else it is an input file)."""
        return self.outputs is not None

    @property
    def dt(self) -> float:
        """Sample time [s] (mean spacing; see :meth:`is_uniform`)."""
        return sample_time(self.t)

    def is_uniform(self, rtol: float = 1e-4) -> bool:
        """Whether the samples are equally spaced to ``rtol`` of the sample time (or the times' float resolution)."""
        return is_uniform(self.t, rtol)

    def require_uniform(self, rtol: float = 1e-4) -> None:
        """Raise naming the first irregular row unless the sampling is uniform."""
        require_uniform(self.t, rtol)

    def output_mask(self) -> np.ndarray:
        """Boolean (N, 3): True where an output sample is present."""
        if self.outputs is None:
            raise StageConfigError("the record has no outputs (it is an input file)", "outputs")
        return np.isfinite(self.outputs)

    def with_outputs(self, outputs: np.ndarray, carts: np.ndarray | None = None, **metadata: str) -> "IORecord":
        """A copy with ``outputs`` (and ``carts``) set and ``metadata`` added."""
        meta = {**self.metadata, **{k: str(v) for k, v in metadata.items()}}
        return IORecord(self.t, self.inputs, outputs, carts, meta, find_gaps(self.t, outputs, self.output_names),
                        self.input_names, self.output_names, self.warnings)

    def resampled(self, dt: float | None = None, *, gaps: bool = False) -> "IORecord":
        """Resample onto a uniform grid of step ``dt`` [s] (default: the median step).

        Inputs are held (previous sample, zero-order hold, as played by the rig);
        outputs and carts are interpolated linearly. With ``gaps`` (a record
        to fit), grid points with no sample of the file within 1 % of the step
        get NaN outputs instead (gaps a fit goes around: it sees measured
        outputs only), and a record whose inputs change inside such a stretch
        is refused (when they change is not in the file). With the median step a record with missing
        samples keeps the samples it has; :attr:`warnings` then says how many
        grid points have no sample of the file (:func:`resample_warning`).
        """
        dt = float(np.median(np.diff(self.t))) if dt is None else float(dt)
        if not dt > 0:
            raise StageConfigError(f"expected a positive sample time, got {dt!r} s", "dt")
        n = int(math.floor((self.t[-1] - self.t[0]) / dt * (1 + 1e-12))) + 1
        t = self.t[0] + dt * np.arange(n)
        idx = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 1)
        u = self.inputs[idx]

        def interp(arr: np.ndarray | None) -> np.ndarray | None:
            if arr is None:
                return None
            return np.column_stack([np.interp(t, self.t, arr[:, j]) for j in range(arr.shape[1])])

        out = interp(self.outputs)
        gaps = gaps and out is not None
        if gaps:
            missing = _unmatched(self.t, t)
            _check_inputs_known(t, missing, u, self.inputs[np.clip(idx + 1, 0, self.t.size - 1)])
            out[missing] = np.nan  # no measurement there: a gap, not an interpolated value
        meta = {**self.metadata, "resampled": f"dt = {dt:.9g} s"}
        note = resample_warning(self.t, t, gaps=gaps)
        return IORecord(t, u, out, interp(self.carts), meta, find_gaps(t, out, self.output_names),
                        self.input_names, self.output_names, self.warnings + ((note,) if note else ()))

    def __repr__(self) -> str:
        kind = "I/O record" if self.has_outputs else "input record"
        extra = f", {len(self.gaps)} NaN gap(s)" if self.gaps else ""
        return f"<IORecord {kind}: {self.n_samples} samples, dt = {self.dt:.6g} s, T = {self.t[-1] - self.t[0]:.6g} s{extra}>"


def _check_inputs_known(t: np.ndarray, missing: np.ndarray, held: np.ndarray, following: np.ndarray) -> None:
    """Refuse a fit record whose inputs change inside a stretch of missing samples (when is not in the file).

    A step played one sample late is a force impulse that rings through every
    output after it: a fit of such a record is biased, however many samples it
    skips. Where the sample before and the sample after a missing stretch hold
    the same inputs, holding them is exact.
    """
    unknown = missing & np.any(held != following, axis=1)
    if unknown.any():
        times = ", ".join(f"{x:.6g} s" for x in t[unknown][:3]) + (", ..." if unknown.sum() > 3 else "")
        raise StageConfigError(
            f"the inputs change inside {int(unknown.sum())} stretch(es) of missing samples (at t = {times}): when "
            "they change is not in the file, and a step played one sample off biases the fit; add those samples "
            "(the rig's input file has them) or cut the record where no step falls in a missing stretch", "resample")


def _unmatched(t_file: np.ndarray, t_grid: np.ndarray) -> np.ndarray:
    """Which points of ``t_grid`` have no time of ``t_file`` within 1 % of the grid step."""
    dt = float(t_grid[1] - t_grid[0]) if t_grid.size > 1 else float("nan")
    j = np.clip(np.searchsorted(t_file, t_grid), 1, t_file.size - 1)
    nearest = np.minimum(np.abs(t_grid - t_file[j - 1]), np.abs(t_file[j] - t_grid))
    return nearest > 0.01 * dt


def resample_warning(t_file: np.ndarray, t_grid: np.ndarray, *, gaps: bool = False) -> str | None:
    """What resampling from the times ``t_file`` onto ``t_grid`` changes for a fit, in one line; None if nothing.

    Counts the grid points without a sample of the file within 1 % of the step
    (filled in; with ``gaps`` their outputs are left out of the fit) and quotes the file's steps.
    """
    dt = float(t_grid[1] - t_grid[0]) if t_grid.size > 1 else float("nan")
    filled = int(np.count_nonzero(_unmatched(t_file, t_grid)))
    if not filled and t_file.size == t_grid.size:
        return None
    steps = np.diff(t_file)
    there = ("have no sample in the file: inputs held there, outputs left out of the fit (NaN gaps, not interpolated)"
             if gaps else "have no sample in the file and are filled in (outputs interpolated, inputs held)")
    return (f"resampling changes what the fit sees: {filled} of {t_grid.size} samples on the {dt * 1e3:.6g} ms grid "
            f"{there}; the file has {t_file.size} samples with steps of {steps.min() * 1e3:.6g} to "
            f"{steps.max() * 1e3:.6g} ms")


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
def _factor(unit: str, si_unit: str, key: str, where: str = "") -> float:
    """SI factor of ``unit`` (e.g. 'um' -> 1e-6 for 'm'); errors name ``where`` and the column."""
    unit = str(unit).strip()
    if " since " in unit:  # CF time units, 'seconds since 2026-01-01': only the step unit matters (t is relative)
        unit = unit.split(" since ", 1)[0].strip()
    try:
        return parse_quantity(f"1 {unit}", si_unit, key)
    except StageConfigError as exc:
        prefix = f"{where}: " if where else ""
        raise StageConfigError(f"{prefix}column {key!r} has unit [{unit}], not a unit of {si_unit} ({exc.message})", key) from None


def _assemble(
    columns: Mapping[str, np.ndarray],
    source: str,
    metadata: Mapping[str, str],
    allow_gaps: bool,
    resample: bool | float,
    require_outputs: bool,
) -> IORecord:
    tname = next((n for n in _TIME_NAMES if n in columns), None)
    if tname is None:
        raise StageConfigError(f"{source}: no time column; expected 't [s]' (or 'time [s]')", "t")
    missing = [n for n in INPUT_NAMES if n not in columns]
    if missing:
        raise StageConfigError(f"{source}: missing input column(s) {', '.join(missing)}; expected {', '.join(INPUT_NAMES)}", missing[0])
    present = [n for n in OUTPUT_NAMES if n in columns]
    if present and len(present) != len(OUTPUT_NAMES):
        lack = [n for n in OUTPUT_NAMES if n not in columns]
        raise StageConfigError(f"{source}: output column(s) {', '.join(lack)} missing; a record has all of {', '.join(OUTPUT_NAMES)} or none", lack[0])
    if require_outputs and not present:
        raise StageConfigError(f"{source}: no output columns; identification needs {', '.join(OUTPUT_NAMES)}", "y1")
    carts_present = [n for n in CART_NAMES if n in columns]
    if carts_present and len(carts_present) != len(CART_NAMES):
        raise StageConfigError(f"{source}: give both cart columns {', '.join(CART_NAMES)} or none", carts_present[0])
    t = columns[tname]
    u = np.column_stack([columns[n] for n in INPUT_NAMES])
    y = np.column_stack([columns[n] for n in OUTPUT_NAMES]) if present else None
    yc = np.column_stack([columns[n] for n in CART_NAMES]) if carts_present else None
    try:
        rec = IORecord(t, u, y, yc, dict(metadata, file=source), find_gaps(t, y, OUTPUT_NAMES))
    except StageConfigError as exc:
        raise StageConfigError(f"{source}: {exc.message}", exc.key) from None
    if rec.gaps and not allow_gaps:
        shown = "; ".join(str(g) for g in rec.gaps[:5]) + (" ..." if len(rec.gaps) > 5 else "")
        raise StageConfigError(
            f"{source}: {len(rec.gaps)} NaN gap(s) in the outputs: {shown}; pass allow_gaps=True (--allow-gaps) "
            "to identify from the samples that are present",
            rec.gaps[0].channel,
        )
    if resample is not False and resample is not None:
        # a record to fit keeps only measured outputs (gaps where the file has none)
        rec = rec.resampled(None if resample is True else float(resample), gaps=require_outputs)
    else:
        try:
            rec.require_uniform()
        except StageConfigError as exc:
            raise StageConfigError(f"{source}: {exc.message}", exc.key) from None
        # snap rounding errors of printed times onto the exact grid
        t_exact = rec.t[0] + rec.dt * np.arange(rec.n_samples)
        rec = IORecord(t_exact, rec.inputs, rec.outputs, rec.carts, rec.metadata, rec.gaps, rec.input_names, rec.output_names)
    return rec


def read_csv(
    path: str | Path,
    *,
    allow_gaps: bool = False,
    resample: bool | float = False,
    require_outputs: bool = False,
) -> IORecord:
    """Read a record from CSV with units in the header.

    Parameters
    ----------
    path : str or Path
        CSV file; header like ``t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta [urad]``.
        Lines starting with ``#`` are comments (``# key: value`` becomes metadata).
    allow_gaps : bool
        Accept NaN (empty field or ``nan``) in the outputs and report them in
        :attr:`IORecord.gaps`; otherwise they are an error naming the rows.
    resample : bool or float
        Resample non-uniform data (True: onto the mean step; a float: onto that
        step [s]); otherwise non-uniform sampling is an error.
    require_outputs : bool
        Raise if the file has no output columns.

    Returns
    -------
    IORecord

    Raises
    ------
    StageConfigError
        Naming the file, the line and data row, and the problem.
    """
    path = Path(path)
    text = read_text_file(path, "CSV record")  # a byte-order mark (spreadsheet exports) is dropped
    return _read_csv_text(text, str(path), allow_gaps, resample, require_outputs)


def _read_csv_text(text: str, source: str, allow_gaps: bool, resample: bool | float, require_outputs: bool) -> IORecord:
    metadata: dict[str, str] = {}
    header: list[str] | None = None
    header_line = 0
    rows: list[list[float]] = []
    row_lines: list[int] = []
    reader = csv.reader(io.StringIO(text))
    for lineno, fields in enumerate(reader, start=1):
        if not fields or all(not f.strip() for f in fields):
            continue
        first = fields[0].lstrip()
        if first.startswith("#"):
            comment = ",".join(fields).lstrip()[1:].strip()
            if ":" in comment:
                k, _, v = comment.partition(":")
                if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_ ]*", k.strip()):
                    metadata[k.strip()] = v.strip()
            continue
        if header is None:
            if len(fields) == 1 and fields[0].count(";") >= 3:
                raise StageConfigError(
                    f"{source}, line {lineno}: the header is separated by ';'; stagelab reads comma-separated values "
                    "with '.' as the decimal point (export the CSV with ',' separators)")
            header, header_line = fields, lineno
            continue
        if len(fields) != len(header):
            raise StageConfigError(
                f"{source}, line {lineno} (data row {len(rows)}): {len(fields)} fields, but the header (line {header_line}) "
                f"has {len(header)} columns",
            )
        values = []
        for col, f in zip(header, fields):
            s = f.strip()
            if s == "" or s.lower() in ("nan", "na", "null"):
                values.append(math.nan)
                continue
            try:
                values.append(float(s))
            except ValueError:
                raise StageConfigError(
                    f"{source}, line {lineno} (data row {len(rows)}): {s!r} in column {col.strip()!r} is not a number"
                ) from None
            if math.isinf(values[-1]):
                raise StageConfigError(
                    f"{source}, line {lineno} (data row {len(rows)}): {s!r} in column {col.strip()!r} is not a finite "
                    "number (a missing sample is an empty field or nan)")
        rows.append(values)
        row_lines.append(lineno)
    if header is None:
        raise StageConfigError(f"{source}: empty file; expected a header like 't [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta [urad]'")
    names, factors = _parse_header(header, f"{source}, line {header_line}")
    if len(rows) < 2:
        raise StageConfigError(f"{source}: {len(rows)} data row(s); a record needs at least 2 samples")
    data = np.array(rows, dtype=float)
    columns = {n: data[:, j] * factors[j] for j, n in enumerate(names)}
    # Report bad time/inputs with the file line, which is what an engineer opens.
    t = columns.get("t", columns.get("time"))
    if t is not None:
        for i in range(1, t.size):
            if not np.isfinite(t[i]) or not t[i] > t[i - 1]:
                what = "not a number" if not np.isfinite(t[i]) else f"{t[i]:.9g} s, not after the previous {t[i - 1]:.9g} s"
                raise StageConfigError(
                    f"{source}, line {row_lines[i]} (data row {i}): non-monotonic time: t = {what} (time must increase strictly)",
                    "t",
                )
        for n in INPUT_NAMES:
            if n in columns:
                bad = np.flatnonzero(~np.isfinite(columns[n]))
                if bad.size:
                    i = int(bad[0])
                    raise StageConfigError(
                        f"{source}, line {row_lines[i]} (data row {i}): input {n} is NaN (inputs must be complete)", n
                    )
    return _assemble(columns, source, metadata, allow_gaps, resample, require_outputs)


def _parse_header(header: Sequence[str], where: str) -> tuple[list[str], list[float]]:
    known = set(SI_UNITS) | set(_TIME_NAMES)
    names, factors = [], []
    for j, raw in enumerate(header):
        m = _HEADER.match(raw)
        if not m:
            raise StageConfigError(f"{where}: cannot read column {j + 1} header {raw.strip()!r}; expected 'name [unit]', e.g. 'y1 [um]'")
        name, unit = m.group(1), m.group(2)
        if name not in known:
            raise StageConfigError(
                f"{where}: unknown column {name!r}; expected t, {', '.join(INPUT_NAMES)}, {', '.join(OUTPUT_NAMES)}"
                f" and optionally {', '.join(CART_NAMES)}",
                name,
            )
        if name in names:
            raise StageConfigError(f"{where}: column {name!r} appears twice", name)
        if unit is None or unit == "":
            si = SI_UNITS.get(name, "s")
            raise StageConfigError(f"{where}: column {name!r} has no units; write it as '{name} [{DISPLAY_UNITS.get(name, si)}]'", name)
        factors.append(_factor(unit, SI_UNITS.get(name, "s"), name, where))
        names.append("t" if name == "time" else name)
    return names, factors


def read_netcdf(path: str | Path, *, allow_gaps: bool = False, resample: bool | float = False,
                require_outputs: bool = False) -> IORecord:
    """Read a record from netCDF: variables named like the CSV columns, ``units`` attributes.

    The time is the coordinate (or variable) ``t`` or ``time``; every variable
    needs a ``units`` attribute. Parameters as :func:`read_csv`.
    """
    path = Path(path)
    ds = open_netcdf(path, "netCDF record", decode_times=False)
    with ds:
        columns: dict[str, np.ndarray] = {}
        names = [n for n in list(ds.coords) + list(ds.data_vars) if n in set(SI_UNITS) | set(_TIME_NAMES)]
        for n in names:
            var = ds[n]
            unit = var.attrs.get("units")
            if not unit:
                raise StageConfigError(f"{path}: variable {n!r} has no 'units' attribute", n)
            key = "t" if n == "time" else n
            if var.ndim != 1:
                raise StageConfigError(f"{path}: variable {n!r} has dimensions {var.dims}; expected one dimension (t)", n)
            columns[key] = np.asarray(var.values, dtype=float).ravel() * _factor(str(unit), SI_UNITS.get(key, "s"), n, str(path))
        metadata = {str(k): str(v) for k, v in ds.attrs.items()}
    sizes = {n: a.size for n, a in columns.items()}
    if len(set(sizes.values())) > 1:
        raise StageConfigError(f"{path}: variables have different lengths {sizes}")
    return _assemble(columns, str(path), metadata, allow_gaps, resample, require_outputs)


def read_record(path: str | Path, **kwargs) -> IORecord:
    """Read a record from ``.csv`` or ``.nc`` (by suffix); see :func:`read_csv`."""
    path = Path(path)
    if path.suffix.lower() in (".nc", ".nc4", ".netcdf", ".h5"):
        return read_netcdf(path, **kwargs)
    return read_csv(path, **kwargs)


# ---------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------
def _columns_of(record: IORecord) -> list[tuple[str, np.ndarray]]:
    cols = [("t", record.t)] + [(n, record.inputs[:, j]) for j, n in enumerate(record.input_names)]
    if record.outputs is not None:
        cols += [(n, record.outputs[:, j]) for j, n in enumerate(record.output_names)]
    if record.carts is not None:
        cols += [(n, record.carts[:, j]) for j, n in enumerate(CART_NAMES)]
    return cols


def write_csv(record: IORecord, path: str | Path, units: Mapping[str, str] | None = None, precision: int = 12) -> Path:
    """Write ``record`` as CSV with units in the header (default: s, N, um, urad).

    Parameters
    ----------
    record : IORecord
    path : str or Path
    units : mapping, optional
        Display unit per column, overriding :data:`DISPLAY_UNITS`.
    precision : int
        Significant digits.

    Returns
    -------
    Path
    """
    units = {**DISPLAY_UNITS, **(units or {})}
    cols = _columns_of(record)
    scales = [1.0 / _factor(units[n], SI_UNITS[n], n) for n, _ in cols]
    buf = io.StringIO()
    buf.write("# stagelab dual-stage I/O record ([Pechgraber2025] Section 4)\n")
    for k, v in record.metadata.items():
        if k == "file":
            continue
        buf.write(f"# {k}: {str(v).replace(chr(10), ' ')}\n")
    buf.write(",".join(f"{n} [{units[n]}]" for n, _ in cols) + "\n")
    data = np.column_stack([a * s for (_, a), s in zip(cols, scales)])
    # the time column with the digits its spacing needs (absolute time stamps: 1.7e9 s at 1 ms need 13)
    span = max(abs(float(record.t[0])), abs(float(record.t[-1])), 1e-300) / max(record.dt, 1e-300)
    fmts = [f"%.{max(precision, int(math.ceil(math.log10(span))) + 6)}g"] + [f"%.{precision}g"] * (len(cols) - 1)
    for row in data:
        buf.write(",".join("" if not math.isfinite(v) else f % v for f, v in zip(fmts, row)) + "\n")
    return atomic_write_bytes(path, buf.getvalue().encode("utf-8"))


def write_netcdf(record: IORecord, path: str | Path) -> Path:
    """Write ``record`` as netCDF (SI, ``units`` attributes, dimension ``t``)."""
    import xarray as xr  # xarray: heavy, only for netCDF files

    cols = _columns_of(record)
    data_vars = {n: ("t", a, {"units": SI_UNITS[n]}) for n, a in cols[1:]}
    ds = xr.Dataset(data_vars, coords={"t": ("t", record.t, {"units": "s"})}, attrs={k: str(v) for k, v in record.metadata.items()})
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(path, engine="h5netcdf")
    return path
