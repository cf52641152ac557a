"""Frequency-response data (FRD) files: a measured or modelled SISO response as CSV.

Format (header row required, ``#`` comment lines allowed, columns by name)::

    f_hz,re,im                 # complex response as real and imaginary part
    f_hz,mag,phase_deg         # or magnitude [-] and phase [deg]
    f_hz,mag_db,phase_deg      # or magnitude [dB] and phase [deg]

Frequencies ascending and positive [Hz]. This is what
:func:`stagelab.control.place_notches` and :func:`stagelab.control.tune`
take as ``(f_hz, H)``.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from stagelab.errors import StageConfigError

__all__ = ["read_frd_csv", "write_frd_csv"]

_LAYOUTS = (("re", "im"), ("mag", "phase_deg"), ("mag_db", "phase_deg"))


def read_frd_csv(path) -> tuple[np.ndarray, np.ndarray]:
    """Read an FRD CSV file.

    Parameters
    ----------
    path : str or Path
        CSV with a header ``f_hz`` plus ``re,im`` or ``mag,phase_deg`` or
        ``mag_db,phase_deg``.

    Returns
    -------
    f_hz : ndarray
        Frequencies [Hz], ascending.
    H : ndarray of complex
        Response at ``f_hz``.

    Raises
    ------
    StageConfigError
        Missing file or columns, non-numbers, frequencies not ascending, fewer
        than 16 points.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise StageConfigError(f"cannot read FRD file {str(path)!r}: {exc.strerror or exc}", key="frd") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise StageConfigError(f"FRD file {str(path)!r} is empty", key="frd")
    reader = csv.reader(lines)
    header = [h.strip().lower() for h in next(reader)]
    layout = next((cols for cols in _LAYOUTS if "f_hz" in header and all(c in header for c in cols)), None)
    if layout is None:
        raise StageConfigError(
            f"FRD file {str(path)!r} has columns {header}; expected f_hz plus re,im or mag,phase_deg or "
            "mag_db,phase_deg",
            key="frd",
        )
    idx = [header.index(c) for c in ("f_hz", *layout)]
    rows = []
    for lineno, row in enumerate(reader, start=2):
        try:
            rows.append([float(row[i]) for i in idx])
        except (ValueError, IndexError):
            raise StageConfigError(f"FRD file {str(path)!r}, data row {lineno}: expected numbers, received {row}",
                                   key="frd") from None
    a = np.array(rows, dtype=float).reshape(-1, 3)
    f = a[:, 0]
    if f.size < 16 or not np.all(np.isfinite(a)) or np.any(f <= 0) or np.any(np.diff(f) <= 0):
        raise StageConfigError(
            f"FRD file {str(path)!r}: expected >= 16 finite rows with positive ascending f_hz, received {f.size} rows",
            key="frd",
        )
    if layout == ("re", "im"):
        H = a[:, 1] + 1j * a[:, 2]
    else:
        mag = a[:, 1] if layout[0] == "mag" else 10.0 ** (a[:, 1] / 20.0)
        H = mag * np.exp(1j * np.radians(a[:, 2]))
    return f, H


def write_frd_csv(path, f_hz, H, *, comment: str = "") -> Path:
    """Write ``(f_hz, H)`` as ``f_hz,re,im`` CSV (17 significant digits)."""
    f = np.asarray(f_hz, dtype=float)
    H = np.asarray(H, dtype=complex)
    if f.shape != H.shape or f.ndim != 1:
        raise StageConfigError(f"expected 1-D f_hz and H of one shape, received {f.shape} and {H.shape}", key="frd")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    out = [f"# {line}" for line in comment.splitlines()] + ["f_hz,re,im"]
    out += [f"{a:.17g},{b.real:.17g},{b.imag:.17g}" for a, b in zip(f, H)]
    path.write_text("\n".join(out) + "\n")
    return path
