"""Identify the plant, check the nominal controller on it, then retune for both ([Pechgraber2025] Secs. 4-5).

The question after every identification: does the controller designed on the
nominal model still meet its margins on the plant that was measured? Here the
flexures of the "rig" have settled 10 % softer than the nominal model (k1, k2, k3);
its step record (Fig. 6 sequence, 1 nm interferometer noise) is simulated and
the stiction model fitted from the nominal values. Table 1's controller is
then applied to the identified plant with its own transforms and gains (no
re-decoupling, as the real-time target runs it), and finally one controller
is tuned so that the worst case over both plants and both friction regimes
has PM >= 40 deg with every crossover at or above 80 Hz. The tuned
controller is written as a controller file and read back.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from stagelab.dualstage import load
from stagelab.dualstage.control.loops import loop_table
from stagelab.dualstage.control.spec import read_controller, write_controller
from stagelab.dualstage.control.tuning import tune_control
from stagelab.dualstage.identify import simulate_record, stage_parameters, stiction_model
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.sysid import fit_time_domain

STAGE = "pechgraber2025"
RIG = load(STAGE, ["flexure.k1=42480 N/m", "flexure.k2=1530 N*m/rad", "flexure.k3=82.8 N*m/rad"])  # on the bench
FREE = ["m_p", "J_xx", "J_zz", "k1", "k2", "k3"]
FC_HZ, PM_DEG = 80.0, 40.0


def show(title: str, table) -> None:
    print(title)
    for regime, channels in table.margins.items():
        for channel, m in channels.items():
            print(f"  {regime} {channel}: crossover_hz = {m.crossover_hz:.2f}, phase_margin_deg = "
                  f"{m.phase_margin_deg:.2f}, gain_margin_db = {m.gain_margin_db:.2f}")
    print(f"  mimo_stable = {table.all_mimo_stable}")


# 1. identify: the step record of the rig, fitted from the nominal values
experiment = step_experiment(STAGE, dt=1e-3, step_duration=1.0)
record = simulate_record(RIG, experiment.record, noise=1e-9, seed=1)
nominal = stage_parameters(STAGE)
fit = fit_time_domain(stiction_model(STAGE), record, free=FREE, initial={k: nominal[k] for k in FREE})
estimates = {p.name: p.value for p in fit.parameters if p.estimated}
truth = stage_parameters(RIG)
for name in ("m_p", "k1", "k2", "k3"):
    print(f"identified {name} = {estimates[name]:.6g} (rig {truth[name]:.6g}, nominal {nominal[name]:.6g})")
identified = load(STAGE).replace(name="identified", **estimates)

# 2. the nominal controller (Table 1, its own transforms and gains) on the identified plant
table1 = read_controller(STAGE)
show("nominal controller on the nominal plant:", loop_table(STAGE, table1))
show("nominal controller on the identified plant:", loop_table(identified, table1))

# 3. retune: worst case over both plants and both regimes, the transforms of the nominal design kept
ctrl, tuning = tune_control(FC_HZ, PM_DEG, stage=STAGE, spec=table1, plants=[identified])
print(f"target met: {all(r.met for r in tuning.values())}")
with tempfile.TemporaryDirectory() as tmp:
    path = write_controller(Path(tmp) / "tuned.toml", ctrl.spec)
    tuned = read_controller(path)
show("tuned controller on the nominal plant:", loop_table(STAGE, tuned))
show("tuned controller on the identified plant:", loop_table(identified, tuned))
