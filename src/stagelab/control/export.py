"""Export discrete controllers for a real-time target: JSON and a C header.

Generic: any number of named SOS channels, named matrices and named scalars.
The C header is self-contained (no includes besides a guard) and documents
the filter form it expects (transposed direct form II, see
:func:`stagelab.control.sos_step`). Numbers are written with 17 significant
digits, so they round-trip to the same doubles.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Mapping

import numpy as np

from stagelab.errors import StageConfigError
from stagelab.fileio import atomic_write_text
from stagelab.control.cascade import DiscreteController
from stagelab.control.sos import as_sos

__all__ = ["controller_document", "write_json", "write_c_header", "read_json", "c_identifier", "check_c_prefix"]

FORMAT = "stagelab.discrete-controller/1"


def c_identifier(name: str) -> str:
    """``name`` as a C identifier (non-alphanumerics -> ``_``)."""
    s = re.sub(r"[^0-9A-Za-z_]", "_", str(name))
    if not s or s[0].isdigit():
        s = "_" + s
    return s


_C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto if inline int long "
    "register restrict return short signed sizeof static struct switch typedef union unsigned void volatile while "
    "_Bool _Complex _Imaginary".split()
)


def check_c_prefix(prefix: str) -> str:
    """Check that ``prefix`` is a valid C identifier and return it.

    Parameters
    ----------
    prefix : str
        Name prefix of the generated C symbols.

    Raises
    ------
    StageConfigError
        (key ``prefix``) when ``prefix`` is empty, starts with a digit, holds a
        character other than ``[A-Za-z0-9_]`` or is a C keyword.
    """
    s = str(prefix)
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", s) or s in _C_KEYWORDS:
        raise StageConfigError(
            f"expected a C identifier (letters, digits and '_', not starting with a digit, not a C keyword), "
            f"got {s!r}",
            key="prefix",
        )
    return s


def controller_document(
    channels: Mapping[str, object],
    fs: float,
    *,
    matrices: Mapping[str, object] | None = None,
    scalars: Mapping[str, float] | None = None,
    meta: Mapping[str, object] | None = None,
    crossfade_T: float | None = None,
) -> dict:
    """The exported document as plain Python data.

    Parameters
    ----------
    channels : mapping of str to DiscreteController or array (n, 6)
        Discrete SOS per channel (``[b0, b1, b2, 1, a1, a2]``).
    fs : float
        Sampling frequency [Hz]; a ``DiscreteController`` with another fs is refused.
    matrices : mapping of str to array_like (2-D)
        Named matrices (e.g. decoupling transforms).
    scalars : mapping of str to float
        Named scalars (e.g. gains), SI.
    meta : mapping
        Free JSON-able metadata (units, provenance, schedules).
    crossfade_T : float, optional
        Transition time [s] of a minimum-jerk cross-fade between two sets of
        matrices ([Pechgraber2025] Eq. (28)); stored as ``"crossfade"`` and
        written to the C header as a weight function and a blend helper.
    """
    fs = float(fs)
    if not (math.isfinite(fs) and fs > 0):
        raise StageConfigError(f"expected a positive sampling frequency [Hz], received {fs!r}", key="fs")
    ch = {}
    for name, c in channels.items():
        if isinstance(c, DiscreteController):
            if not math.isclose(c.fs, fs, rel_tol=1e-12):
                raise StageConfigError(f"channel sampled at {c.fs:g} Hz, expected {fs:g} Hz", key=f"channels.{name}")
            sos = c.sos
        else:
            sos = as_sos(c, discrete=True, name=f"channels.{name}")
        ch[str(name)] = {"n_sections": int(sos.shape[0]), "sos": np.asarray(sos, float).tolist()}
    mats = {}
    for name, m in (matrices or {}).items():
        a = np.atleast_2d(np.asarray(m, dtype=float))
        if a.ndim != 2 or not np.all(np.isfinite(a)):
            raise StageConfigError(f"expected a finite 2-D matrix, received shape {np.shape(m)}", key=f"matrices.{name}")
        mats[str(name)] = a.tolist()
    sc = {}
    for name, v in (scalars or {}).items():
        v = float(v)
        if not math.isfinite(v):
            raise StageConfigError(f"expected a finite scalar, received {v!r}", key=f"scalars.{name}")
        sc[str(name)] = v
    xf = None
    if crossfade_T is not None:
        T = float(crossfade_T)
        if not (math.isfinite(T) and T > 0):
            raise StageConfigError(f"expected a positive cross-fade time [s], received {crossfade_T!r}",
                                   key="crossfade_T")
        xf = {"T_s": T, "kind": "minimum-jerk",
              "formula": "w = 6 tau^5 - 15 tau^4 + 10 tau^3, tau = clip(t/T, 0, 1) ([Pechgraber2025] Eq. (28)); "
                         "X(w) = (1 - w) X_a + w X_b; the reverse transition uses 1 - w"}
    doc = {
        "format": FORMAT,
        "fs_hz": fs,
        "filter_form": "cascade of biquads, transposed direct form II, rows [b0,b1,b2,1,a1,a2] in z^-1",
        "channels": ch,
        "matrices": mats,
        "scalars": sc,
        "meta": dict(meta or {}),
    }
    if xf is not None:
        doc["crossfade"] = xf
    return doc


def write_json(path, document: dict) -> Path:
    """Write a :func:`controller_document` as JSON (atomic, 17 digits)."""
    return atomic_write_text(path, json.dumps(document, indent=1, allow_nan=False) + "\n")


def read_json(path) -> dict:
    """Read an exported JSON document; SOS and matrices come back as arrays."""
    doc = json.loads(Path(path).read_text())
    if doc.get("format") != FORMAT:
        raise StageConfigError(f"expected format {FORMAT!r}, received {doc.get('format')!r}", key="format")
    for c in doc["channels"].values():
        c["sos"] = np.asarray(c["sos"], dtype=float)
    doc["matrices"] = {k: np.asarray(v, dtype=float) for k, v in doc["matrices"].items()}
    return doc



def _c_double(v: float) -> str:
    """A double literal with 17 significant digits that C cannot read as an integer (``1`` -> ``1.0``)."""
    t = f"{float(v):.17g}"
    return t if any(c in t for c in ".eEn") else t + ".0"


def _c_comment(text) -> str:
    """Text safe inside a C block comment (no ``*/``, one line)."""
    return " ".join(str(text).replace("*/", "* /").split())


def _c_array(name: str, a: np.ndarray) -> str:
    rows = ",\n".join("    {" + ", ".join(f"{v:.17g}" for v in row) + "}" for row in a)
    return f"static const double {name}[{a.shape[0]}][{a.shape[1]}] = {{\n{rows}\n}};\n"


def write_c_header(path, document: dict, *, prefix: str = "stagelab") -> Path:
    """Write a :func:`controller_document` as a C header.

    Emits ``PREFIX_FS_HZ``, per channel ``PREFIX_<CH>_NSEC`` and
    ``static const double prefix_<ch>_sos[N][6]``, per matrix
    ``static const double prefix_<name>[R][C]``, per scalar
    ``static const double prefix_<name>``, the string entries of ``meta`` as
    a comment, with a cross-fade ``PREFIX_CROSSFADE_T_S``,
    ``prefix_crossfade_weight(t, forward)`` (Eq. (28)) and
    ``prefix_blend(a, b, w, out, n)``, and a ``static inline`` biquad step
    function equal to :func:`stagelab.control.sos_step`. C99; compiles
    warning-free with ``-std=c99 -Wall -Wextra -pedantic``.
    """
    p = check_c_prefix(prefix).lower()
    P = p.upper()
    guard = f"{P}_{c_identifier(Path(path).stem).upper()}_H"
    out = [
        f"/* Generated by stagelab ({FORMAT}). Do not edit. */",
        "/* Discrete controller: cascades of biquads, rows {b0, b1, b2, 1, a1, a2} in z^-1,",
        "   transposed direct form II (see prefix_sos_step below). SI units. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        f"#define {P}_FS_HZ {_c_double(document['fs_hz'])}",
        "",
    ]
    meta_lines = [f"   {k}: {_c_comment(v)}" for k, v in document.get("meta", {}).items() if isinstance(v, str)]
    if meta_lines:
        out += ["/* Notes", *meta_lines, "*/", ""]
    for name, c in document["channels"].items():
        cid = c_identifier(name)
        sos = np.asarray(c["sos"], dtype=float)
        out.append(f"#define {P}_{cid.upper()}_NSEC {sos.shape[0]}")
        out.append(_c_array(f"{p}_{cid.lower()}_sos", sos))
    for name, m in document["matrices"].items():
        out.append(_c_array(f"{p}_{c_identifier(name).lower()}", np.atleast_2d(np.asarray(m, float))))
    for name, v in document["scalars"].items():
        out.append(f"static const double {p}_{c_identifier(name).lower()} = {_c_double(v)};")
    xf = document.get("crossfade")
    if xf:
        out += [
            "",
            f"/* Cross-fade: {_c_comment(xf['formula'])} */",
            f"#define {P}_CROSSFADE_T_S {_c_double(xf['T_s'])}",
            "",
            "/* Weight w in [0, 1] of the second matrix set t seconds after the transition starts",
            "   (minimum jerk, [Pechgraber2025] Eq. (28)); forward = 0 gives the reverse transition 1 - w. */",
            f"static inline double {p}_crossfade_weight(double t, int forward)",
            "{",
            f"    double tau = t / {P}_CROSSFADE_T_S;",
            "    double w;",
            "    if (tau < 0.0) tau = 0.0;",
            "    if (tau > 1.0) tau = 1.0;",
            "    w = tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau));",
            "    return forward ? w : 1.0 - w;",
            "}",
            "",
            "/* out = (1 - w) a + w b, element-wise over n doubles (e.g. n = 9 for a 3x3 matrix). */",
            f"static inline void {p}_blend(const double *a, const double *b, double w, double *out, int n)",
            "{",
            "    for (int i = 0; i < n; ++i) out[i] = (1.0 - w) * a[i] + w * b[i];",
            "}",
        ]
    out += [
        "",
        "/* One sample through n biquads; state[n][2] starts at zero. */",
        f"static inline double {p}_sos_step(const double sos[][6], double state[][2], int n, double u)",
        "{",
        "    double x = u;",
        "    for (int i = 0; i < n; ++i) {",
        "        double y = sos[i][0] * x + state[i][0];",
        "        state[i][0] = sos[i][1] * x - sos[i][4] * y + state[i][1];",
        "        state[i][1] = sos[i][2] * x - sos[i][5] * y;",
        "        x = y;",
        "    }",
        "    return x;",
        "}",
        "",
        f"#endif /* {guard} */",
        "",
    ]
    return atomic_write_text(path, "\n".join(out))
