"""Every script in docs/examples/ runs (non-interactive backend) and prints the right numbers.

Each example is run in a subprocess, as a user would run it, with
``MPLBACKEND=Agg``; its printed numbers are parsed with regular expressions
and checked against independent figures (static limits, the targets the
example asks for) or, where there is no closed form, against the value with a
stated tolerance. An example without a check here fails the suite.
"""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "docs" / "examples"


def run_example(name: str, tmp_path: Path, *args: str, timeout: int = 300) -> str:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONHASHSEED="0")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / name), *args],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def number(pattern: str, text: str) -> float:
    m = re.search(pattern, text, re.M)
    assert m, f"{pattern!r} not found in:\n{text}"
    return float(m.group(1))


NUM = r"([-+]?[0-9.]+(?:e[-+]?\d+)?)"


def check_yaw_from_toml(out: str) -> None:
    m, a, d, k, x = 88.0, 9.80665, 0.3, 2.5e8, 0.25
    y_c = 10.0 * 0.3 / m
    assert number(rf"centre of mass y_c = {NUM} mm", out) == pytest.approx(y_c * 1e3, abs=0.05)
    # Newton-Euler static limit, symmetric stage: theta = m a (d - y_c) / sum(k_n x_n^2)
    static_urad = m * a * (d - y_c) / (4 * k * x**2) * 1e6
    ne = number(rf"newton-euler: yaw_urad = {NUM}", out)
    assert ne == pytest.approx(static_urad, rel=0.02)
    # Fig. 14: e = w theta (w = 0.8 m)
    assert number(rf"newton-euler: .*yaw_error_um = {NUM}", out) == pytest.approx(0.8 * ne, rel=1e-3)
    settling = number(rf"newton-euler: .*settling_ms = {NUM}", out)
    assert 0 < settling < 100
    # Eq. (10) as printed has no d'Alembert moment about the centre of mass: larger yaw here
    cho = number(rf"cho2022: yaw_urad = {NUM}", out)
    assert cho == pytest.approx(4.04, rel=0.05) and cho > ne


def check_dualstage_tuning_export(out: str) -> None:
    assert number(rf"unit-mass loop: crossover_hz = {NUM}", out) == pytest.approx(80.0, rel=0.02)
    assert number(rf"unit-mass loop: .*phase_margin_deg = {NUM}", out) == pytest.approx(45.0, abs=1.0)
    rows = re.findall(rf"^(stiction|sliding) (yaw|pitch|translation): crossover_hz = {NUM}, phase_margin_deg = {NUM}", out, re.M)
    assert len(rows) == 6, out
    for regime, channel, fc, pm in rows:
        assert 60 < float(fc) < 110 and float(pm) > 35, (regime, channel, fc, pm)
    assert "mimo_stable = True" in out
    assert number(rf"C header: {NUM} lines", out) > 50
    sections = [int(n) for n in re.findall(r"'(?:yaw|pitch|translation)': (\d+)", out)]
    assert len(sections) == 3 and all(n >= 14 for n in sections)  # Table 1's 14 notches, PID, filters


def check_sweep_cm_cs_dask(out: str) -> None:
    assert "grid: {'cm': 6, 'cs': 6}" in out
    row0 = [float(v) for v in re.search(r"yaw_urad at CM 0.0 over CS 0..1: (.*)", out).group(1).split(",")]
    row8 = [float(v) for v in re.search(r"yaw_urad at CM 0.8 over CS 0..1: (.*)", out).group(1).split(",")]
    # CM 0, CS 0 is the symmetric static limit m a d / sum(k x^2) of No.4 (97.5 kg, 9.8 m/s^2, d = 0.4 m)
    assert row0[0] == pytest.approx(97.5 * 9.8 * 0.4 / (4 * 2.5e8 * 0.25**2) * 1e6, rel=0.01)
    assert all(b > a for a, b in zip(row0, row0[1:]))  # softer lower rail: more yaw (Table 7, newton-euler)
    # newton-euler: no yaw when the drive line passes through the centre of mass (CM = FO = 80 %)
    assert max(abs(v) for v in row8) < 0.01
    assert number(rf"max \|difference\| = {NUM}", out) == 0.0


def check_balancing_weight_design(out: str) -> None:
    baseline = number(rf"baseline_yaw_error_um = {NUM}", out)
    optimum = number(rf"^yaw_error_um = {NUM}", out)
    assert 0 < optimum < baseline
    # the CM stays below the drive line (FO 80 %) over the whole stroke, so in the newton-euler
    # model every kilogram at the outer edge reduces the yaw: the optimum is the bound
    cm_hi = number(rf"CM over the stroke: .* \.\. {NUM} %", out)
    assert cm_hi < 80
    assert number(rf"balancing_mass_kg = {NUM}", out) == pytest.approx(30.0, abs=0.05)
    assert number(rf"balancing_mass_kg = .* at y = {NUM} mm", out) == pytest.approx(440.0, abs=1.0)
    guides = re.search(r"guides = (\S+), (\S+)", out).groups()
    assert guides[0] in ("HSR25", "HSR35L") and guides[1] in ("HSR20L", "simply_supported")
    # the written stage file, simulated on its own, gives the acceleration-phase error at the worst
    # stroke position: at most the worst case, and close to it
    check = number(rf"written design: yaw_error_um = {NUM}", out)
    assert check <= optimum * (1 + 1e-6) and check == pytest.approx(optimum, rel=0.05)


def check_identify_from_csv(out: str) -> None:
    assert "columns: t [s],F_a [N],F_b [N],F_c [N],y1 [um],y2 [um],theta [urad]" in out
    assert re.search(r"success True", out)
    rows = re.findall(rf"^(\w+): estimate .* relative error {NUM}, std/\|value\| {NUM}$", out, re.M)
    names = {r[0] for r in rows}
    assert names == {"m_p", "J_xx", "J_zz", "k1", "k2", "k3", "d2", "d3"}, rows
    for name, err, rel_std in rows:
        # 1 nm noise, initial values 30 % off: the truth within 4 standard errors, and close
        assert abs(float(err)) <= 4 * float(rel_std) + 1e-12 and abs(float(err)) < 1e-4, (name, err, rel_std)
    nrmse = [float(v) for v in re.findall(rf"(?:y1|y2|theta) = {NUM}", out)]
    assert len(nrmse) == 3 and max(nrmse) < 0.01
    # J_yy does not enter the linear stiction model: it must be reported, not estimated
    assert re.search(r"unidentifiable: .*J_yy", out)


def check_traverse_error_spectrum(out: str, cwd: Path) -> None:
    # 0.7 m at 10 mm/s plus 10 mm ramps and holds, at 10 kHz: about 730,000 controller steps
    assert number(rf"steps = {NUM}", out) == pytest.approx(730_000, rel=0.01)
    # the disturbance set is calibrated to the paper's 7.5 um rms: the calibration must still hold
    assert number(rf"eps_m_rms_um = {NUM}", out) == pytest.approx(7.5, rel=0.03)
    assert number(rf"eps_m_abs_rms_um = {NUM}", out) >= number(rf"eps_m_rms_um = {NUM}", out) * 0.9
    # Parseval: the last value of the cumulative amplitude spectrum is the rms of the mean-removed error
    cas = number(rf"CAS at .* Hz = {NUM} um", out)
    assert cas == pytest.approx(number(rf"rms of the mean-removed error: {NUM} um", out), rel=0.05)
    # the spindle disturbance is periodic in the spindle angle: its peak sits at a harmonic of 1/(10 mm)
    peak = number(rf"spatial PSD peak above 20 1/m: {NUM} 1/m", out)
    harmonic = round(peak / 100.0)
    assert harmonic >= 1 and peak == pytest.approx(100.0 * harmonic, rel=0.03)
    png = cwd / "traverse_error_spectrum.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _loop_tables(out: str) -> dict:
    """``{title: [(regime, channel, crossover_hz, phase_margin_deg), ...]}`` of the printed loop tables."""
    tables, title = {}, None
    for line in out.splitlines():
        if line.endswith(":") and " on the " in line:
            title = line[:-1]
            tables[title] = []
        m = re.match(rf"^  (\w+) (\w+): crossover_hz = {NUM}, phase_margin_deg = {NUM}", line)
        if m and title:
            tables[title].append((m.group(1), m.group(2), float(m.group(3)), float(m.group(4))))
    return tables


def check_identify_check_retune(out: str) -> None:
    # the rig's flexures are 10 % softer than nominal; the mass is unchanged
    truth = {"m_p": 7.9, "k1": 42480.0, "k2": 1530.0, "k3": 82.8}
    for name, value in truth.items():
        assert number(rf"identified {name} = {NUM}", out) == pytest.approx(value, rel=1e-3), name
    tables = _loop_tables(out)
    assert len(tables) == 4 and all(len(t) == 6 for t in tables.values()), tables
    # Table 1's controller on its own plant: the nominal loop table (docs/control.md)
    nominal = {(r, c): (f, pm) for r, c, f, pm in tables["nominal controller on the nominal plant"]}
    assert nominal[("stiction", "yaw")] == pytest.approx((86.21, 26.98), abs=0.01)
    assert nominal[("sliding", "translation")] == pytest.approx((73.08, 33.52), abs=0.01)
    # softer flexures: the stiction channels lose crossover with the fixed controller, sliding ones hardly change
    on_rig = {(r, c): (f, pm) for r, c, f, pm in tables["nominal controller on the identified plant"]}
    assert on_rig[("stiction", "translation")][0] < nominal[("stiction", "translation")][0]
    assert on_rig[("sliding", "yaw")][0] == pytest.approx(nominal[("sliding", "yaw")][0], rel=0.01)
    # the retuned controller meets the target on both plants, in both regimes
    assert "target met: True" in out
    for title in ("tuned controller on the nominal plant", "tuned controller on the identified plant"):
        for regime, channel, fc, pm in tables[title]:
            assert pm >= 40.0 - 0.005 and fc >= 80.0 - 0.005, (title, regime, channel, fc, pm)
    assert out.count("mimo_stable = True") == 4


CHECKS = {
    "identify_check_retune.py": check_identify_check_retune,
    "yaw_from_toml.py": check_yaw_from_toml,
    "dualstage_tuning_export.py": check_dualstage_tuning_export,
    "sweep_cm_cs_dask.py": check_sweep_cm_cs_dask,
    "balancing_weight_design.py": check_balancing_weight_design,
    "identify_from_csv.py": check_identify_from_csv,
    "traverse_error_spectrum.py": check_traverse_error_spectrum,
}


def test_every_example_is_checked():
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    assert scripts, "docs/examples/ has no example"
    assert sorted(CHECKS) == scripts


@pytest.mark.integration  # each example runs in a subprocess, as a user runs it
@pytest.mark.parametrize("name", sorted(CHECKS))
def test_example(name, tmp_path):
    import inspect

    check = CHECKS[name]
    out = run_example(name, tmp_path)
    if len(inspect.signature(check).parameters) == 2:
        check(out, tmp_path)
    else:
        check(out)
