"""Tune the dual-stage position controller for a target crossover and export it as C.

[Pechgraber2025] Secs. 5.2-5.3: the three decoupled channels (yaw, pitch,
translation) share one PID + notch controller, tuned on the unit-mass line
that the modal normalisation U^T M U = I gives every channel. Here it is tuned
for 80 Hz crossover and 45 deg phase margin, checked in the sampled-data loop
at 10 kHz (both friction regimes, with the full coupled damping), then written
as a JSON document and a C header a real-time target can include.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from stagelab.control import write_c_header
from stagelab.control import write_json as write_controller_json
from stagelab.dualstage.control.export import export_document
from stagelab.dualstage.control.loops import analyze_loops
from stagelab.dualstage.control.spec import read_controller
from stagelab.dualstage.control.tuning import tune_control

FC_HZ, PM_DEG, FS_HZ = 80.0, 45.0, 10_000.0
TABLE1 = read_controller("pechgraber2025")  # Table 1's controller: the notches, fs, cross-fade and coarse gain kept

# design in the sampled-data loop (ZOH unit mass, Tustin controller at 10 kHz)
ctrl, tuning = tune_control(FC_HZ, PM_DEG, stage="pechgraber2025", spec=TABLE1, on="unit-mass", fs=FS_HZ)
result = tuning["all"]
pid = result.pid
print(f"tuned PID: kp = {pid.kp:.4g}, ki = {pid.ki:.4g}, kd = {pid.kd:.4g} (per unit modal mass)")
print(f"unit-mass loop: crossover_hz = {result.margins.crossover_hz:.2f}, phase_margin_deg = {result.margins.phase_margin_deg:.2f}")

loops = analyze_loops(ctrl, discrete=True, fs=FS_HZ)
for regime, channels in loops.margins.items():
    for channel, m in channels.items():
        print(
            f"{regime} {channel}: crossover_hz = {m.crossover_hz:.2f}, phase_margin_deg = {m.phase_margin_deg:.2f},"
            f" gain_margin_db = {m.gain_margin_db:.2f}, modulus_margin = {m.modulus_margin:.3f}"
        )
print(f"mimo_stable = {loops.all_mimo_stable}")

document = export_document(ctrl, FS_HZ)
with tempfile.TemporaryDirectory() as tmp:
    header = write_c_header(Path(tmp) / "dualstage_controller.h", document)
    write_controller_json(Path(tmp) / "dualstage_controller.json", document)
    text = header.read_text()
    sections = {ch: len(doc["sos"]) for ch, doc in document["channels"].items()}
    print(f"C header: {len(text.splitlines())} lines, {text.count('#define')} defines, sections per channel {sections}")
