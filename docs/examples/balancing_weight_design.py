"""Balancing-weight and guide design of an offset-driven x stage ([Cho2022] Section 4, Table 11).

The x stage of the paper's PCB tester is driven at FO 80 % and carries a y
stage whose travel moves the centre of mass. Find the balancing weight (mass
up to 30 kg, mounted between y = 0.30 m and 0.44 m) and the guide of each rail
that minimise the worst-case yaw-induced position error over acceleration,
deceleration and the y stroke; write the optimum as a stage file and check it
with a plain simulation of that file.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from stagelab.lmstage import load, simulate, yaw_error
from stagelab.lmstage.design import DesignSpace, optimise, write_design

stage = load("cho2022-xstage")
space = DesignSpace(
    budget=30.0,  # kg
    region_y=(0.30, 0.44),  # m
    guides=(("HSR25", "HSR35L"), ("HSR20L", "simply_supported")),  # allowed per rail
    moving_mass=8.0,  # kg, the y stage
    stroke=(-0.05, 0.05),  # m, its travel
    n_stroke=3,
)
result = optimise(stage, space)  # newton-euler, accurate integrator
row = result.table11_row()
print(f"baseline_yaw_error_um = {result.baseline_yaw_error * 1e6:.4f}")
print(f"yaw_error_um = {result.yaw_error * 1e6:.4f} ({result.worst_phase}, stroke {result.worst_stroke * 1e3:+.0f} mm)")
print(f"balancing_mass_kg = {result.balancing_mass:.3f} at y = {result.balancing_y * 1e3:.1f} mm")
print(f"guides = {', '.join(result.guides)}")
print(f"CM over the stroke: {result.cm_range[0] * 100:.1f} % .. {result.cm_range[1] * 100:.1f} %")
print(f"Table 11 row: l/w = {row['l_w']:.2f}, FO = {row['fo_pct']:.0f} %")

with tempfile.TemporaryDirectory() as tmp:
    path = write_design(result, Path(tmp) / "xstage-design.toml", source="cho2022-xstage")
    designed = load(path)
    check = simulate(designed)
    print(f"stagelab yaw on the written design: yaw_error_um = {abs(float(yaw_error(designed, check.yaw))) * 1e6:.4f}")
