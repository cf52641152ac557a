"""Yaw of my own stage, described in a TOML file.

Describe the stage as engineers write it (units in the strings; any value may
carry its provenance), read it, and simulate the yaw during one acceleration
phase (1 g for 0.1 s) in both formulations. Prints the converged yaw [urad],
the settling time into 0.1 urad [ms] and the yaw-induced position error of
[Cho2022] Fig. 14 [um]. A bundled stage is a good template:
``stagelab stage show cho2022-no4 > my.toml``.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

from stagelab.lmstage import load, simulate, yaw_error

MY_STAGE = """
kind = "lmstage"
name = "my-stage"
description = "0.5 m x 0.8 m plate on four HSR20 blocks, drive 0.3 m off centre, 10 kg balancing weight"

[platform]
length = "0.5 m"
width = "0.8 m"
mass = {value = "78 kg", source = "assumed", note = "aluminium plate, weighed"}
[[platform.point_masses]]
name = "balancing weight"
mass = "10 kg"
x = "0 m"
y = "0.3 m"

[drive]
offset = "0.3 m"
mode = "open-loop"

[friction]
mu = 0.02

[profile]
acceleration = "1 g"
t_acc = "0.1 s"
t_cruise = "0.1 s"
t_dec = "0.1 s"
t_dwell = "0 s"

[[rails]]
name = "left"
y = "0.4 m"
guide = "HSR20"
damping = "10 N*s/mm"
[[rails.blocks]]
name = "1"
x = "-0.25 m"
[[rails.blocks]]
name = "2"
x = "0.25 m"

[[rails]]
name = "right"
y = "-0.4 m"
guide = "HSR20"
damping = "10 N*s/mm"
# inline tables: the same as two [[rails.blocks]] tables
blocks = [{name = "3", x = "-0.25 m"}, {name = "4", x = "0.25 m"}]
"""

with tempfile.TemporaryDirectory() as tmp:
    path = Path(tmp) / "my_stage.toml"
    path.write_text(MY_STAGE, encoding="utf-8")
    stage = load(path)  # validated; SI floats inside

x_c, y_c = stage.platform.centre_of_mass
print(f"stage: {stage.name}, mass {stage.mass:.1f} kg, centre of mass y_c = {y_c * 1e3:.1f} mm")
for formulation in ("newton-euler", "cho2022"):
    result = simulate(stage, formulation)
    settling_ms = result.settling_time * 1e3 if math.isfinite(result.settling_time) else float("nan")
    error_um = float(yaw_error(stage, result.yaw)) * 1e6
    print(f"{formulation}: yaw_urad = {result.yaw * 1e6:.3f}, settling_ms = {settling_ms:.1f}, yaw_error_um = {error_um:.3f}")
