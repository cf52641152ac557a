"""Frequency-response data (FRD): one type for measured and modelled MIMO responses, and its files.

:class:`FRD` holds ``G(f)`` of shape (F, n_out, n_in) (a SISO response is
1x1), optionally with the sample time of a sampled-data measurement, the
standard deviation or full covariance of each line, fixed input/output
transforms and a channel mask.

CSV files (header row required, ``#`` comment lines allowed, columns by name),
in one of two layouts:

- *labelled* (what :func:`write_frd_csv` writes): ``f [Hz]`` and, per
  channel ``Gij`` (output i, input j, 1-based), ``Gij.re [unit]``,
  ``Gij.im [unit]`` and optionally ``Gij.std [unit]``; ``# dt:``,
  ``# periods:``, ``# output_transform:`` and ``# input_transform:`` comment
  lines carry the rest. Numbers in shortest round-trip form (exact).
- *SISO* (what analysers export; read only)::

      f_hz,re,im                 # complex response as real and imaginary part
      f_hz,mag,phase_deg         # or magnitude [-] and phase [deg]
      f_hz,mag_db,phase_deg      # or magnitude [dB] and phase [deg]

netCDF files (:func:`write_frd_netcdf`) also keep the full per-line covariance.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stagelab.config import open_netcdf, read_text_file
from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_write_bytes
from stagelab.units import parse_quantity

__all__ = [
    "FRD",
    "Channels",
    "read_frd_csv",
    "write_frd_csv",
    "is_frd_csv",
    "write_frd_netcdf",
    "read_frd",
    "is_frd_file",
]

_NETCDF_SUFFIXES = (".nc", ".nc4", ".netcdf", ".h5")
_SISO_LAYOUTS = (("re", "im"), ("mag", "phase_deg"), ("mag_db", "phase_deg"))
_FREQ_NAMES = ("f", "freq", "frequency")
_CHANNEL_COL = re.compile(r"^G(\d)(\d)\.(re|im|std)$")


@dataclass(frozen=True, eq=False)
class FRD:
    """Frequency-response data ([Pechgraber2025] Fig. 8).

    One complex response per output/input pair and frequency, with optional
    standard deviations; read and written as CSV or netCDF.

    Parameters
    ----------
    freqs_hz : ndarray, shape (F,)
        Frequencies [Hz], positive, increasing.
    G : ndarray, shape (F, n_out, n_in) or (F,), complex
        Measured response ``T_out G(jw) T_in`` [SI output per SI input]; a 1-D
        array is a SISO response (stored as (F, 1, 1)).
    dt : float or None
        Sample time [s] if the FRF was measured on sampled data with a ZOH
        input (then the ZOH-discrete model is fitted); None: continuous.
    std : ndarray, shape (F, n_out, n_in), optional
        Standard deviation of each complex entry (as ``sqrt(E|dG|^2)``).
    output_transform, input_transform : ndarray, optional
        Fixed ``T_out`` (n_out x n_y) and ``T_in`` (n_u x n_in), e.g. the modal
        decoupling ``U^-1`` and ``W^-1 U^-T`` of Eq. (27); default identity.
    mask : ndarray of bool, shape (n_out, n_in), optional
        Entries to fit (e.g. only the diagonal of a decoupled plant).
    periods : int, optional
        Number of periods (independent repetitions) ``std`` was estimated from;
        the fit then inflates its covariance by (M - 2)/(M - 3), the efficiency
        loss of weighting with sample variances (sample maximum likelihood,
        Pintelon & Schoukens).
    cov : ndarray, shape (F, n_out n_in, n_out n_in), complex, optional
        Full covariance of the row-major ``vec(G)`` at each frequency (the
        entries of an FRF estimated as ``Y U^-1`` are correlated); when given,
        the fit whitens with it instead of weighting entry by entry.

    Raises
    ------
    StageConfigError
        On shapes that disagree, non-positive or non-increasing frequencies,
        non-finite entries.
    """

    freqs_hz: np.ndarray
    G: np.ndarray
    dt: float | None = None
    std: np.ndarray | None = None
    output_transform: np.ndarray | None = None
    input_transform: np.ndarray | None = None
    mask: np.ndarray | None = None
    periods: int | None = None
    cov: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = np.asarray(self.freqs_hz, dtype=float)
        G = np.asarray(self.G, dtype=complex)
        if G.ndim == 1:
            G = G[:, None, None]
        object.__setattr__(self, "freqs_hz", f)
        object.__setattr__(self, "G", G)
        if f.ndim != 1 or G.ndim != 3 or G.shape[0] != f.size:
            raise StageConfigError(f"FRD: G has shape {G.shape}, expected ({f.size}, n_out, n_in)", "G")
        if np.any(f <= 0) or np.any(np.diff(f) <= 0):
            raise StageConfigError("FRD: frequencies must be positive and increasing", "freqs_hz")
        if not np.all(np.isfinite(G)):
            raise StageConfigError("FRD: G has non-finite entries", "G")
        if self.std is not None:
            s = np.asarray(self.std, dtype=float)
            if s.shape != G.shape or np.any(~np.isfinite(s)) or np.any(s <= 0):
                raise StageConfigError(f"FRD: std must be positive with shape {G.shape}", "std")
            object.__setattr__(self, "std", s)
        if self.cov is not None:
            c = np.asarray(self.cov, dtype=complex)
            k = G.shape[1] * G.shape[2]
            if c.shape != (f.size, k, k) or not np.all(np.isfinite(c)):
                raise StageConfigError(f"FRD: cov must be finite with shape {(f.size, k, k)}", "cov")
            object.__setattr__(self, "cov", c)
        if self.mask is not None:
            m = np.asarray(self.mask, dtype=bool)
            if m.shape != G.shape[1:]:
                raise StageConfigError(f"FRD: mask has shape {m.shape}, expected {G.shape[1:]}", "mask")
            object.__setattr__(self, "mask", m)

    @property
    def siso(self) -> np.ndarray:
        """The response of a 1x1 FRD, shape (F,).

        Raises
        ------
        StageConfigError
            If the FRD has more than one channel.
        """
        if self.G.shape[1:] != (1, 1):
            raise StageConfigError(f"expected single-channel frequency-response data, received {self.G.shape[1:]} channels", "frd")
        return self.G[:, 0, 0]

    def to_json(self) -> dict[str, Any]:
        """``{"freqs_hz", "re", "im", "dt"}`` (nested lists)."""
        return {"freqs_hz": self.freqs_hz.tolist(), "re": self.G.real.tolist(), "im": self.G.imag.tolist(), "dt": self.dt}


@dataclass(frozen=True)
class Channels:
    """Names and SI units of the outputs and inputs of FRD files.

    Parameters
    ----------
    output_names, input_names : tuple of str
    output_units, input_units : tuple of str
        SI unit of each output and input (``"m"``, ``"N"``); a channel ``Gij``
        is in ``output_units[i]/input_units[j]``.
    """

    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_units: tuple[str, ...]
    input_units: tuple[str, ...]

    def __post_init__(self) -> None:
        for field_name in ("output_names", "input_names", "output_units", "input_units"):
            object.__setattr__(self, field_name, tuple(getattr(self, field_name)))
        if len(self.output_units) != len(self.output_names) or len(self.input_units) != len(self.input_names):
            raise StageConfigError(
                f"expected one unit per channel, received {len(self.output_units)} units for {len(self.output_names)} "
                f"outputs and {len(self.input_units)} for {len(self.input_names)} inputs", "units")

    @classmethod
    def dimensionless(cls, n_out: int, n_in: int) -> "Channels":
        """Outputs ``y1..``, inputs ``u1..``, all dimensionless."""
        return cls(tuple(f"y{i + 1}" for i in range(n_out)), tuple(f"u{j + 1}" for j in range(n_in)),
                   ("1",) * n_out, ("1",) * n_in)

    def unit(self, i: int, j: int) -> str:
        """SI unit of channel ``G(i+1)(j+1)``."""
        return f"{self.output_units[i]}/{self.input_units[j]}"


# ---------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------
def write_frd_csv(frd: FRD, path: str | Path, channels: Channels | None = None, *, comment: str = "") -> Path:
    """Write an :class:`FRD` as labelled CSV (SI, units in the header, exact numbers).

    Parameters
    ----------
    frd : FRD
    path : str or Path
    channels : Channels, optional
        Names and SI units of the channels (default dimensionless ``y1.., u1..``).
    comment : str
        Written as ``#`` lines at the top.

    Returns
    -------
    Path
    """
    n_out, n_in = frd.G.shape[1:]
    ch = Channels.dimensionless(n_out, n_in) if channels is None else channels
    if (len(ch.output_names), len(ch.input_names)) != (n_out, n_in):
        raise StageConfigError(f"expected channel names for {n_out} outputs and {n_in} inputs, received "
                               f"{len(ch.output_names)} and {len(ch.input_names)}", "channels")
    buf = io.StringIO()
    for line in comment.splitlines():
        buf.write(f"# {line}\n")
    buf.write(f"# dt: {frd.dt!r}\n" if frd.dt else "# dt: none\n")
    if frd.periods:
        buf.write(f"# periods: {int(frd.periods)}\n")
    for key in ("output_transform", "input_transform"):
        T = getattr(frd, key)
        if T is not None:
            buf.write(f"# {key}: {json.dumps(np.asarray(T, dtype=float).tolist())}\n")
    buf.write(f"# outputs: {' '.join(ch.output_names)}\n# inputs: {' '.join(ch.input_names)}\n")
    cols = ["f [Hz]"]
    data = [frd.freqs_hz]
    for i in range(n_out):
        for j in range(n_in):
            unit = ch.unit(i, j)
            cols += [f"G{i + 1}{j + 1}.re [{unit}]", f"G{i + 1}{j + 1}.im [{unit}]"]
            data += [frd.G[:, i, j].real, frd.G[:, i, j].imag]
            if frd.std is not None:
                cols.append(f"G{i + 1}{j + 1}.std [{unit}]")
                data.append(frd.std[:, i, j])
    buf.write(",".join(cols) + "\n")
    for row in np.column_stack(data):
        buf.write(",".join(repr(float(v)) for v in row) + "\n")
    return atomic_write_bytes(path, buf.getvalue().encode("utf-8"))


def is_frd_csv(path: str | Path) -> bool:
    """Whether ``path`` is a CSV of frequency-response data (first column ``f [Hz]`` or ``f_hz``)."""
    if Path(path).suffix.lower() in _NETCDF_SUFFIXES:
        return False
    try:
        with open(path, encoding="utf-8-sig") as fh:
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    return line.split(",")[0].strip().split("[")[0].strip().lower() in (*_FREQ_NAMES, "f_hz")
    except (OSError, UnicodeDecodeError):
        return False
    return False


def _split_csv(path: Path) -> tuple[dict[str, str], list[tuple[int, list[str]]]]:
    """``# key: value`` metadata and the (line number, fields) of the other non-empty lines."""
    try:
        text = read_text_file(path, "FRD file")
    except StageConfigError as exc:
        raise StageConfigError(exc.message, key="frd") from None
    meta: dict[str, str] = {}
    rows = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        if line.lstrip().startswith("#"):
            k, _, v = line.lstrip()[1:].partition(":")
            meta[k.strip()] = v.strip()
            continue
        rows.append((lineno, next(csv.reader([line]))))
    if not rows:
        raise StageConfigError(f"FRD file {str(path)!r} is empty", key="frd")
    return meta, rows


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _numbers(path: Path, rows: list[tuple[int, list[str]]], width: int) -> np.ndarray:
    out = []
    for k, (lineno, fields) in enumerate(rows):
        if len(fields) != width:
            raise StageConfigError(f"{path}, line {lineno} (data row {k}): {len(fields)} fields, the header has {width}", "frd")
        try:
            out.append([float(x) for x in fields])
        except ValueError:
            j, bad = next((j, x) for j, x in enumerate(fields) if not _is_number(x))
            raise StageConfigError(
                f"{path}, line {lineno} (data row {k}): {bad.strip()!r} in field {j + 1} is not a number", "frd") from None
    data = np.array(out, dtype=float).reshape(-1, width)
    if not np.all(np.isfinite(data)):
        r = int(np.flatnonzero(~np.all(np.isfinite(data), axis=1))[0])
        raise StageConfigError(f"{path}, line {rows[r][0]} (data row {r}): NaN or inf in frequency-response data "
                               "(every line needs finite numbers)", "frd")
    return data


def _read_siso(path: Path, header: list[str], rows, min_points: int) -> FRD:
    layout = next((cols for cols in _SISO_LAYOUTS if "f_hz" in header and all(c in header for c in cols)), None)
    if layout is None:
        raise StageConfigError(
            f"FRD file {str(path)!r} has columns {header}; expected f_hz plus re,im or mag,phase_deg or "
            "mag_db,phase_deg (or the labelled layout 'f [Hz],G11.re [unit],G11.im [unit]')", key="frd")
    idx = [header.index(c) for c in ("f_hz", *layout)]
    a = _numbers(path, [(ln, [r[i] if i < len(r) else "" for i in idx]) for ln, r in rows], 3)
    if a.shape[0] < min_points:
        raise StageConfigError(f"FRD file {str(path)!r}: expected >= {min_points} rows, received {a.shape[0]}", key="frd")
    if layout == ("re", "im"):
        H = a[:, 1] + 1j * a[:, 2]
    else:
        mag = a[:, 1] if layout[0] == "mag" else 10.0 ** (a[:, 1] / 20.0)
        H = mag * np.exp(1j * np.radians(a[:, 2]))
    return FRD(a[:, 0], H)


def _column(path: Path, lineno: int, col: str) -> tuple[str, str]:
    name_unit = col.split("[", 1)
    name = name_unit[0].strip()
    unit = name_unit[1].rstrip("] ").strip() if len(name_unit) > 1 else ""
    if not unit:
        raise StageConfigError(f"{path}, line {lineno}: column {name!r} has no units", name)
    return name, unit


def _si_factor(unit: str, si_unit: str, key: str, where: str) -> float:
    try:
        return parse_quantity(f"1 {unit}", si_unit, key)
    except StageConfigError as exc:
        raise StageConfigError(f"{where}: column {key!r} has unit [{unit}], not a unit of {si_unit} ({exc.message})", key) from None


def _metadata(path: Path, meta: dict[str, str], has_std: bool) -> dict[str, Any]:
    dt_text = meta.get("dt", "none")
    out: dict[str, Any] = {"dt": None if dt_text in ("", "none", "None") else float(dt_text)}
    periods = int(meta["periods"]) if meta.get("periods", "").isdigit() else None
    out["periods"] = periods if has_std else None
    for key in ("output_transform", "input_transform"):
        if meta.get(key):
            try:
                out[key] = np.array(json.loads(meta[key]), dtype=float)
            except (ValueError, TypeError):
                raise StageConfigError(f"{path}: cannot read '# {key}:' as a JSON matrix", key) from None
    return out


def read_frd_csv(path: str | Path, channels: Channels | None = None, *, min_points: int = 1) -> FRD:
    """Read frequency-response data from CSV (either layout; units converted to SI).

    Parameters
    ----------
    path : str or Path
    channels : Channels, optional
        Expected channels of a labelled file and their SI units (default: as
        many as the header names, dimensionless).
    min_points : int
        Fewest frequency lines accepted.

    Returns
    -------
    FRD
        Channels missing from a labelled file are masked out of a fit.

    Raises
    ------
    StageConfigError
        Missing file or columns, non-numbers, units that do not fit, frequencies
        not ascending, fewer than ``min_points`` lines.
    """
    path = Path(path)
    meta, rows = _split_csv(path)
    (header_line, header_fields), data_rows = rows[0], rows[1:]
    plain = [h.strip().lower() for h in header_fields]
    if "f_hz" in plain or not any("[" in c for c in header_fields):  # no units: an analyser export
        return _read_siso(path, plain, data_rows, min_points)
    cols = [_column(path, header_line, c) for c in header_fields]
    if ch_missing := [n for n, _ in cols if n not in _FREQ_NAMES and not _CHANNEL_COL.match(n)]:
        raise StageConfigError(f"{path}, line {header_line}: unknown column {ch_missing[0]!r}; expected f, Gij.re, "
                               "Gij.im, Gij.std (or f_hz plus re,im or mag,phase_deg or mag_db,phase_deg)", ch_missing[0])
    if channels is None:
        idx = [_CHANNEL_COL.match(n) for n, _ in cols if _CHANNEL_COL.match(n)]
        channels = Channels.dimensionless(max(int(m.group(1)) for m in idx), max(int(m.group(2)) for m in idx))
    data = _numbers(path, data_rows, len(cols))
    if data.shape[0] < max(min_points, 1):
        raise StageConfigError(f"{path}: no frequency-response data rows", "frd")
    n_out, n_in = len(channels.output_names), len(channels.input_names)
    G = np.zeros((data.shape[0], n_out, n_in), dtype=complex)
    S = np.zeros((data.shape[0], n_out, n_in))
    present = np.zeros((n_out, n_in), dtype=bool)
    has_std = np.zeros((n_out, n_in), dtype=bool)
    f = None
    where = f"{path}, line {header_line}"
    for c, (name, unit) in enumerate(cols):
        if name in _FREQ_NAMES:
            f = data[:, c] * _si_factor(unit, "Hz", name, where)
            continue
        mm = _CHANNEL_COL.match(name)
        i, j, part = int(mm.group(1)) - 1, int(mm.group(2)) - 1, mm.group(3)
        if not (0 <= i < n_out and 0 <= j < n_in):
            raise StageConfigError(f"{where}: unknown column {name!r}; expected f, Gij.re, Gij.im, Gij.std "
                                   f"with i <= {n_out}, j <= {n_in}", name)
        v = data[:, c] * _si_factor(unit, channels.unit(i, j), name, where)
        if part == "re":
            G[:, i, j] += v
            present[i, j] = True
        elif part == "im":
            G[:, i, j] += 1j * v
        else:
            S[:, i, j] = v
            has_std[i, j] = True
    if f is None:
        raise StageConfigError(f"{where}: no frequency column 'f [Hz]'", "f")
    std = S if has_std[present].all() and has_std.any() else None
    if std is not None:
        std = np.where(present[None], std, 1.0)
    return FRD(f, G, std=std, mask=present if not present.all() else None, **_metadata(path, meta, std is not None))


# ---------------------------------------------------------------------------
# netCDF
# ---------------------------------------------------------------------------
def write_frd_netcdf(frd: FRD, path: str | Path) -> Path:
    """Write an FRD as netCDF (SI), including the full per-line covariance when it has one.

    Variables ``G_re``, ``G_im`` (f, output, input), ``std`` and ``cov_re``, ``cov_im``
    (f, k, k) with k = n_out n_in (row-major ``vec(G)``), the transforms, and
    ``dt`` / ``periods`` attributes. Read back with :func:`read_frd`.
    """
    import xarray as xr  # xarray: heavy, only for netCDF files

    dims = ("f", "output", "input")
    data = {"G_re": (dims, frd.G.real), "G_im": (dims, frd.G.imag)}
    if frd.std is not None:
        data["std"] = (dims, frd.std)
    if frd.cov is not None:
        data["cov_re"] = (("f", "k1", "k2"), frd.cov.real)
        data["cov_im"] = (("f", "k1", "k2"), frd.cov.imag)
    if frd.output_transform is not None:
        data["output_transform"] = (("output", "y"), np.asarray(frd.output_transform, dtype=float))
    if frd.input_transform is not None:
        data["input_transform"] = (("u", "input"), np.asarray(frd.input_transform, dtype=float))
    if frd.mask is not None:
        data["mask"] = (("output", "input"), np.asarray(frd.mask, dtype=np.int8))
    attrs = {"kind": "stagelab frequency-response data ([Pechgraber2025] Section 5.3, Fig. 8)",
             "dt": float(frd.dt) if frd.dt else 0.0, "periods": int(frd.periods or 0)}
    ds = xr.Dataset(data, coords={"f": ("f", frd.freqs_hz, {"units": "Hz"})}, attrs=attrs)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    ds.to_netcdf(path, engine="h5netcdf")
    return path


def is_frd_file(path: str | Path) -> bool:
    """Whether ``path`` holds frequency-response data (FRD CSV, or netCDF with ``G_re``)."""
    path = Path(path)
    if path.suffix.lower() in _NETCDF_SUFFIXES:
        try:
            import xarray as xr  # xarray: heavy, only for netCDF files

            with xr.open_dataset(path, engine="h5netcdf") as ds:
                return "G_re" in ds.data_vars
        except (OSError, ValueError):
            return False
    return is_frd_csv(path)


def read_frd(path: str | Path, channels: Channels | None = None) -> FRD:
    """Read frequency-response data from CSV (:func:`read_frd_csv`) or netCDF (:func:`write_frd_netcdf`)."""
    path = Path(path)
    if path.suffix.lower() not in _NETCDF_SUFFIXES:
        return read_frd_csv(path, channels)
    ds = open_netcdf(path, "FRD file")
    with ds:
        if "G_re" not in ds:
            raise StageConfigError(f"{path}: no frequency-response data (variables G_re, G_im)", "G_re")
        kw = {}
        if "std" in ds:
            kw["std"] = ds["std"].values
        if "cov_re" in ds:
            kw["cov"] = ds["cov_re"].values + 1j * ds["cov_im"].values
        for key in ("output_transform", "input_transform"):
            if key in ds:
                kw[key] = ds[key].values
        if "mask" in ds:
            kw["mask"] = ds["mask"].values.astype(bool)
        dt = float(ds.attrs.get("dt", 0.0)) or None
        periods = int(ds.attrs.get("periods", 0)) or None
        return FRD(ds["f"].values, ds["G_re"].values + 1j * ds["G_im"].values, dt=dt, periods=periods, **kw)
