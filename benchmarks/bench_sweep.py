"""Benchmark: a 10,000-design random sweep of the yaw model (yaw and settling time).

The same seeded random design of [Cho2022] platform No.4 (FO, CM, CS, mu and
PA drawn uniformly) is evaluated

1. in-process (:func:`stagelab.lmstage.studies.run_study`, chunked, compiled
   and parallel over the machine's cores), and
2. through a :class:`dask.distributed.LocalCluster` with 2 worker processes
   (one thread each, ``NUMBA_NUM_THREADS=1`` in the workers),

and compared with the cost of one scipy ``solve_ivp`` run (LSODA, rtol 1e-8,
atol 1e-14) of the same right-hand side over the acceleration phase. The
sweep's ``chunk`` policy is checked against the ``design`` policy (the
integrator and step of ``stagelab yaw``) on a subset.

Usage::

    python benchmarks/bench_sweep.py [--json PATH] [--designs N]

Writes ``{"n_designs", "in_process": {"seconds", "designs_per_s"}, "dask": {...},
"solve_ivp_s_per_design", "per_design_vs_solve_ivp", "accuracy": {...}, ...}``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from scipy.integrate import solve_ivp

from stagelab.lmstage import load, pack
from stagelab.lmstage.model import rhs
from stagelab.lmstage.pack import initial_state
from stagelab.lmstage.studies import apply_point, evaluate_stages, run_study

SPECS = ["fo=0:1", "cm=0:1", "cs=0:1", "mu=0.002:0.2", "pa=0:20um"]
METRICS = ["yaw_urad", "settling_ms"]


def solve_ivp_one(stage) -> float:
    """Seconds for one LSODA run of the acceleration phase of ``stage`` (newton-euler)."""
    design = pack(stage)
    p, flags = design.params[0], design.flags[0]
    z0 = initial_state(design)[0]
    out = np.empty(6)
    a_ref = float(stage.profile.acceleration)

    def f(t, z):
        rhs(p, flags, t, z, a_ref, out)
        return out.copy()

    f(0.0, z0)  # compile
    t0 = time.perf_counter()
    solve_ivp(f, (0.0, stage.profile.t_acc), z0, method="LSODA", rtol=1e-8, atol=1e-14)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this JSON file")
    ap.add_argument("--designs", type=int, default=10_000)
    ap.add_argument("--no-dask", action="store_true", help="skip the LocalCluster run")
    args = ap.parse_args()

    stage = load("cho2022-no4")
    n = args.designs
    chunk = max(1, n // 8)

    t0 = time.perf_counter()
    run_study(stage, SPECS, random=16, seed=1, metrics=METRICS, progress=False).to_dataset()  # JIT warm-up / cache load
    warmup = time.perf_counter() - t0

    t0 = time.perf_counter()
    ds = run_study(stage, SPECS, random=n, seed=0, metrics=METRICS, progress=False, chunk_size=chunk).to_dataset()
    t_local = time.perf_counter() - t0

    result = {
        "n_designs": n,
        "specs": SPECS,
        "metrics": METRICS,
        "warmup_s": warmup,
        "in_process": {"seconds": t_local, "designs_per_s": n / t_local, "chunk_size": chunk,
                       "n_nan_settling": int(np.isnan(ds.settling_ms.values).sum())},
    }

    # accuracy of the chunk policy against the integrator of `stagelab yaw` on a subset
    m = min(200, n)
    sub = ds.isel(design=slice(0, m))
    stages = [apply_point(stage, {k: float(sub[k].values[i]) for k in ("fo", "cm", "cs", "mu", "pa")}) for i in range(m)]
    ref = evaluate_stages(stages, dt_policy="design")
    dyaw = np.abs(sub.yaw_urad.values - ref["yaw_urad"])
    dset = np.abs(sub.settling_ms.values - ref["settling_ms"])
    result["accuracy"] = {
        "n_checked": m,
        "max_abs_diff_yaw_urad": float(np.nanmax(dyaw)),
        "max_abs_diff_settling_ms": float(np.nanmax(dset)) if np.isfinite(dset).any() else None,
        "reference": "dt_policy='design': stagelab yaw's integrator, step and step-halving refinement (bit for bit)",
    }

    # one solve_ivp run
    t_ivp = float(np.median([solve_ivp_one(s) for s in stages[:3]]))
    result["solve_ivp_s_per_design"] = t_ivp
    result["stagelab_s_per_design"] = t_local / n
    result["per_design_vs_solve_ivp"] = t_ivp / (t_local / n)

    if not args.no_dask:
        from dask.distributed import LocalCluster  # dask is heavy: only for the cluster run

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, env={"NUMBA_NUM_THREADS": "1"}) as cluster:
            run_study(stage, SPECS, random=64, seed=1, metrics=METRICS, progress=False, chunk_size=32,
                      scheduler=cluster.scheduler_address).to_dataset()  # warm the workers
            t0 = time.perf_counter()
            dsd = run_study(stage, SPECS, random=n, seed=0, metrics=METRICS, progress=False, chunk_size=chunk,
                            scheduler=cluster.scheduler_address).to_dataset()
            t_dask = time.perf_counter() - t0
        same = all(bool(np.array_equal(dsd[m].values, ds[m].values, equal_nan=True)) for m in METRICS)
        result["dask"] = {"seconds": t_dask, "designs_per_s": n / t_dask, "workers": 2, "threads_per_worker": 1,
                          "chunk_size": chunk, "identical_to_in_process": same}

    result["goal"] = {"target_s": 10.0, "met": t_local < 10.0}
    result["machine"] = {"cpus": os.cpu_count(), "python": platform.python_version(),
                         "load_avg_1min": os.getloadavg()[0]}
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
