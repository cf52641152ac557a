"""Grey-box identification of the dual-stage parameters from a CSV record ([Pechgraber2025] Section 4).

The workflow of Fig. 6 with a stand-in for the rig: design the step sequence
(each generalised force in turn, cart forces kept below stiction), "measure"
it -- here simulated from the bundled stage with 1 nm interferometer noise and
written to CSV with units in the header, as a rig would log it -- then read the
CSV back and fit the physical parameters of the stiction model from initial
values 30 % off. Prints each estimate against the truth with its standard
error, the fit quality and what the data cannot determine.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from stagelab.dualstage.identify import simulate_record, stage_parameters, stiction_model
from stagelab.sysid import fit_time_domain
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.dualstage.iodata import read_csv, write_csv

STAGE = "pechgraber2025"
FREE = ["m_p", "J_xx", "J_zz", "k1", "k2", "k3", "d2", "d3", "J_yy"]

experiment = step_experiment(STAGE, dt=1e-3, step_duration=1.0)
with tempfile.TemporaryDirectory() as tmp:
    csv = write_csv(simulate_record(STAGE, experiment.record, noise=1e-9, seed=1), Path(tmp) / "steps.csv")
    columns = next(line for line in csv.read_text().splitlines() if not line.startswith("#"))
    print(f"record: {csv.name}, columns: {columns}")
    data = read_csv(csv, require_outputs=True)

truth = stage_parameters(STAGE)
initial = {name: 1.3 * truth[name] for name in FREE}
result = fit_time_domain(stiction_model(STAGE), data, free=FREE, initial=initial)

print(f"samples: {data.n_samples}, fit time {result.elapsed_s:.2f} s, success {result.success}")
for est in result.parameters:
    if not est.estimated:
        continue
    error = (est.value - truth[est.name]) / abs(truth[est.name])
    print(f"{est.name}: estimate {est.value:.6g} {est.unit}, truth {truth[est.name]:.6g}, relative error {error:+.2e}, std/|value| {est.relative_std:.1e}")
print("nrmse: " + ", ".join(f"{k} = {v:.4f}" for k, v in result.nrmse.items()))
print(f"unidentifiable: {', '.join(result.unidentifiable) or 'none'}")
