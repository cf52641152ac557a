"""python-control's published margin cases (tests/data/python_control/margin_reference.toml) as systems.

Each case becomes the python-control object (or data) python-control's own test
analyses, and :func:`stagelab_values` turns a :class:`LoopMargins` into the
numbers python-control reports (rad/s, gain margins as factors).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import control as ct
import numpy as np

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "python_control" / "margin_reference.toml"
CASES = {c["name"]: c for c in tomllib.loads(REFERENCE.read_text())["case"]}
TWO_PI = 2.0 * math.pi


def _poly(factors) -> np.ndarray:
    out = np.array([1.0])
    for p in factors:
        out = np.polymul(out, p)
    return out


def _points(formula: str):
    """The data of test_frd_indexing: (w [rad/s], response)."""
    if formula == "sm":
        w = np.arange(0.9, 2.1, 0.1)
    else:
        w = np.linspace(0.99, 2.01, 11)
    if formula == "pm":
        d = (-(2 * w - 3) ** 4 + 2) * np.exp(-0.5j * np.pi * np.ones_like(w))
    else:
        d = 0.6 * np.exp(1j * np.pi / 180 * (-180 * (2 * w - 1)))
    return w, d


def system(case: dict):
    """The loop of a case: a python-control system, or ``(f_hz, L)`` data."""
    s = case["system"]
    kind = s["kind"]
    if kind == "tf":
        return ct.tf(s["num"], s["den"])
    if kind == "ss":
        return ct.ss(s["A"], s["B"], s["C"], s["D"])
    if kind == "factors":
        return ct.tf(s["gain"] * _poly(s["num_factors"]), _poly(s["den_factors"]))
    if kind == "sampled":
        return ct.tf(s["num"], s["den"]).sample(s["dt"])
    if kind == "dtf":
        return ct.tf(s["num"], s["den"], s["dt"])
    if kind == "frd":
        f = np.asarray(s["f"])
        jw = 1j * TWO_PI * f
        P = 10 ** (np.asarray(s["gain_db"]) / 20) * np.exp(1j * np.radians(s["phase_deg"]))
        return f, P * np.polyval(s["controller_num"], jw) / np.polyval(s["controller_den"], jw)
    if kind == "points":
        w, d = _points(s["formula"])
        return w / TWO_PI, d
    raise ValueError(kind)


def factor(gm_db: float) -> float:
    return math.inf if math.isinf(gm_db) and gm_db > 0 else 10 ** (gm_db / 20)


def stagelab_values(m) -> dict:
    """python-control's outputs from stagelab's margins (rad/s, gain factors)."""
    sm_list = list(m.modulus_margins)
    k = int(np.argmin(sm_list)) if sm_list else None
    return {
        "gm": factor(m.gain_margin_db),
        "pm": m.phase_margin_deg,
        "sm": min(sm_list) if sm_list else math.inf,
        "wpc": TWO_PI * m.gain_margin_hz,
        "wgc": TWO_PI * m.crossover_hz,
        "wms": TWO_PI * m.modulus_margins_hz[k] if sm_list else math.nan,
        "all": {
            "gm": [factor(g) for g in m.gain_margins_db],
            "pm": list(m.phase_margins_deg),
            "sm": sm_list,
            "wpc": [TWO_PI * f for f in m.phase_crossovers_hz],
            "wgc": [TWO_PI * f for f in m.crossovers_hz],
            "wms": [TWO_PI * f for f in m.modulus_margins_hz],
        },
    }


def stability_margins_tuple(v: dict) -> list:
    return [v["gm"], v["pm"], v["sm"], v["wpc"], v["wgc"], v["wms"]]


def margin_tuple(v: dict) -> list:
    return [v["gm"], v["pm"], v["wpc"], v["wgc"]]
