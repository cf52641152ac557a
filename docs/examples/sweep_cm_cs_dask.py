"""A CM x CS design sweep on a Dask cluster ([Cho2022] Table 7 / Fig. 18).

Sweeps the centre of mass CM and the centre of stiffness CS of the No.4
platform at FO 80 % and evaluates the chunks on a Dask cluster. Here the
cluster is a ``LocalCluster`` started by the script (2 worker processes,
scheduler on loopback); on a real cluster pass its address instead
(``scheduler="tcp://HOST:8786"`` or ``STAGELAB_SCHEDULER``; the CLI equivalent
is ``stagelab sweep cho2022-no4 --grid cm=0:1:0.2 --grid cs=0:1:0.2 --fo 0.8
--scheduler tcp://HOST:8786 --out sweep.nc``). The result is an xarray Dataset
with one dimension per swept parameter and one variable per metric; the same
sweep in-process gives identical numbers.
"""

from __future__ import annotations

import numpy as np
from dask.distributed import LocalCluster

from stagelab.lmstage.studies import run_study

GRID = ["cm=0:1:0.2", "cs=0:1:0.2"]

if __name__ == "__main__":  # Dask worker processes import this module
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        ds = run_study("cho2022-no4", GRID, fixed={"fo": 0.8}, scheduler=cluster.scheduler_address, progress=False).to_dataset()
    local = run_study("cho2022-no4", GRID, fixed={"fo": 0.8}, progress=False).to_dataset()

    yaw = ds["yaw_urad"]
    print(f"grid: {dict(ds.sizes)}, metrics: {sorted(ds.data_vars)}")
    for cm in (0.0, 0.8):
        row = ", ".join(f"{v:.3f}" for v in yaw.sel(cm=cm).values)
        print(f"yaw_urad at CM {cm:.1f} over CS 0..1: {row}")
    best = yaw.where(np.abs(yaw) == np.abs(yaw).min(), drop=True)
    print(f"smallest |yaw|: {abs(float(best.values.ravel()[0])):.4f} urad at CM {float(best.cm[0]):.1f}, CS {float(best.cs[0]):.1f}")
    print(f"cluster vs in-process: max |difference| = {float(np.abs(ds['yaw_urad'] - local['yaw_urad']).max()):.3g} urad")
