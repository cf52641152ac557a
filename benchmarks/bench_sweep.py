"""Benchmark: a 10,000-design random sweep of the yaw model (yaw and settling time).

The same seeded random design of [Cho2022] platform No.4 (FO, CM, CS, mu and
PA drawn uniformly) is evaluated

1. in-process (:func:`stagelab.lmstage.studies.run_study`, chunked, compiled
   and parallel over the machine's cores), and
2. through a :class:`dask.distributed.LocalCluster` with 2 worker processes
   (one thread each, one kernel and BLAS thread in the workers, :data:`WORKER_ENV`;
   no profiler and slower background checks, :data:`WORKER_CONFIG`),

and compared with the cost of one scipy ``solve_ivp`` run (LSODA, rtol 1e-8,
atol 1e-14) of the same right-hand side over the acceleration phase. The
sweep's ``chunk`` policy is checked against the ``design`` policy (the
integrator and step of ``stagelab yaw``) on a subset.

Usage::

    python benchmarks/bench_sweep.py [--json PATH] [--designs N] [--no-dask | --dask-only]
                                     [--scheduler tcp://HOST:PORT] [--chunk-size N] [--out PATH.nc]

Writes ``{"n_designs", "in_process": {"seconds", "cpu_seconds", "designs_per_cpu_s", "kernel_seconds",
"end_to_end_vs_kernel", "designs_per_s"}, "dask": {...}, "peak_rss_mb",
"solve_ivp_s_per_design", "per_design_vs_solve_ivp", "accuracy": {...}, ...}``.
``kernel_seconds`` is the wall time spent in
:func:`stagelab.lmstage.simulate.run_kernel` (discretisation matrices and the
compiled integration); the rest of ``seconds`` is drawing the designs, mapping
them onto kernel inputs (:func:`stagelab.lmstage.studies.study_inputs`) and the
Dataset. ``peak_rss_mb`` is the largest resident set of the process. With
``--scheduler`` the Dask run uses that cluster instead of a 2-worker
``LocalCluster``. The Dask figures: designs per second per worker, the workers'
CPU seconds (``designs_per_cpu_s``) and those of their task threads alone
(``designs_per_task_cpu_s``: the rest is the worker's event loop, heartbeats
and checks, which cost CPU per second of wall time however little the worker
computes), their peak resident set, and the throughput ratios against
in-process, per thread (wall), per CPU second (``per_cpu_vs_in_process_per_cpu``,
the one a loaded machine does not skew) and per task CPU second.
``--dask-only`` runs the Dask part alone (no ratios).
With ``--out`` the Dask run streams each finished chunk to the file's sidecar
(:mod:`stagelab.sweep`, resumable) and writes the netCDF file at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time

import numpy as np
from scipy.integrate import solve_ivp

from stagelab.lmstage import load, pack, studies
from stagelab.lmstage.simulate import kernel_threads, run_kernel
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


class KernelClock:
    """Wall seconds spent inside ``run_kernel`` (wraps it where the studies call it)."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._run = run_kernel

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self._run(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0


#: Environment of the LocalCluster's workers: one thread each for the kernel and BLAS (the in-process run's
#: threads are the kernel's).
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
#: Dask configuration of the LocalCluster, set in this process before the cluster starts (a worker reads its
#: configuration from its nanny at start; ``DASK_*`` variables in the workers' environment come too late): no
#: statistical profiler sampling the worker's threads, and the event-loop health check, the memory check and the
#: system monitor at 1 s, 1 s and 5 s instead of 20 ms, 100 ms and 500 ms.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                 "distributed.worker.memory.monitor-interval": "1s", "distributed.admin.system-monitor.interval": "5s"}


def _worker_cpu() -> dict:
    """CPU seconds of this worker process: all of it, and its task threads' (run on every worker through ``Client.run``)."""
    import threading

    import psutil  # a dependency of dask.distributed

    names = {t.native_id: t.name for t in threading.enumerate()}
    tasks = sum(t.user_time + t.system_time for t in psutil.Process().threads()
                if "Dask-Default-Threads" in names.get(t.id, ""))
    return {"process": time.process_time(), "tasks": tasks}


def _worker_rss_mb() -> float:
    """Peak resident set of this worker process [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _worker_profiler() -> bool:
    """Whether this worker samples its threads (``distributed.worker.profile.enabled``)."""
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


def dask_run(stage, n: int, chunk: int, address: str | None, out: str | None) -> dict:
    """The same sweep on a Dask cluster: ``address``, or a 2-worker LocalCluster (1 thread each).

    With ``out`` the finished chunks stream to that file's sidecar as they arrive
    (the resumable store) and the result is written there at the end.
    """
    import dask
    from dask.distributed import Client, LocalCluster  # dask is heavy: only for the cluster run

    cluster = None
    if address is None:
        with dask.config.set(WORKER_CONFIG):
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                   dashboard_address=None, env=WORKER_ENV)
        address = cluster.scheduler_address
    try:
        with Client(address, set_as_default=False) as client:
            workers = len(client.scheduler_info()["workers"])
            profiler = any(client.run(_worker_profiler).values())
            run_study(stage, SPECS, random=64, seed=1, metrics=METRICS, progress=False, chunk_size=32,
                      scheduler=client).to_dataset()  # warm the workers
            cpu0 = client.run(_worker_cpu)
            t0, load0 = time.perf_counter(), os.getloadavg()[0]
            ds = run_study(stage, SPECS, random=n, seed=0, metrics=METRICS, progress=False, chunk_size=chunk,
                           scheduler=client, out=out).to_dataset()
            seconds = time.perf_counter() - t0
            cpu1 = client.run(_worker_cpu)
            rss = client.run(_worker_rss_mb)
    finally:
        if cluster is not None:
            cluster.close()
    worker_cpu = sum(cpu1[w]["process"] - cpu0[w]["process"] for w in cpu1)
    task_cpu = sum(cpu1[w]["tasks"] - cpu0[w]["tasks"] for w in cpu1)
    return {"seconds": seconds, "designs_per_s": n / seconds, "workers": workers,
            "designs_per_s_per_worker": n / seconds / workers, "worker_cpu_seconds": worker_cpu,
            "designs_per_cpu_s": n / worker_cpu, "worker_task_cpu_seconds": task_cpu,
            "designs_per_task_cpu_s": n / task_cpu if task_cpu > 0 else None,
            "worker_peak_rss_mb": max(rss.values()), "chunk_size": chunk, "worker_profiler": profiler,
            "load_avg_1min": [load0, os.getloadavg()[0]], "store": out, "dataset": ds}


def in_process_run(stage, n: int, chunk: int) -> tuple[dict, object]:
    """The in-process sweep, the chunk policy's accuracy and one solve_ivp run: the figures and the Dataset."""
    t0 = time.perf_counter()
    run_study(stage, SPECS, random=16, seed=1, metrics=METRICS, progress=False).to_dataset()  # JIT warm-up / cache load
    warmup = time.perf_counter() - t0

    clock = KernelClock()
    studies.run_kernel = clock
    t0, c0 = time.perf_counter(), time.process_time()
    ds = run_study(stage, SPECS, random=n, seed=0, metrics=METRICS, progress=False, chunk_size=chunk).to_dataset()
    t_local, cpu_local = time.perf_counter() - t0, time.process_time() - c0
    studies.run_kernel = clock._run

    result = {
        "warmup_s": warmup,
        "in_process": {"seconds": t_local, "cpu_seconds": cpu_local, "designs_per_cpu_s": n / cpu_local,
                       "kernel_seconds": clock.seconds,
                       "end_to_end_vs_kernel": t_local / clock.seconds, "designs_per_s": n / t_local,
                       "chunk_size": chunk, "threads": kernel_threads(),
                       "n_nan_settling": int(np.isnan(ds.settling_ms.values).sum())},
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,  # in-process sweep, before Dask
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
    return result, ds


def compare(dask: dict, dsd, local: dict, ds) -> None:
    """The Dask run against the in-process one: identical metrics, throughput per worker and per CPU second."""
    dask["identical_to_in_process"] = all(
        bool(np.array_equal(dsd[m].values, ds[m].values, equal_nan=True)) for m in METRICS)
    dask["per_worker_vs_in_process_per_thread"] = dask["designs_per_s_per_worker"] / (
        local["designs_per_s"] / local["threads"])
    # the same ratio in CPU time (designs per CPU second), which a loaded machine does not skew
    dask["per_cpu_vs_in_process_per_cpu"] = dask["designs_per_cpu_s"] / local["designs_per_cpu_s"]
    if dask["designs_per_task_cpu_s"]:
        dask["per_task_cpu_vs_in_process_per_cpu"] = dask["designs_per_task_cpu_s"] / local["designs_per_cpu_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this JSON file")
    ap.add_argument("--designs", type=int, default=10_000)
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask run")
    ap.add_argument("--dask-only", action="store_true", help="only the Dask run (no in-process run to compare with)")
    ap.add_argument("--scheduler", help="run the Dask part on this cluster (tcp://HOST:PORT) instead of a LocalCluster")
    ap.add_argument("--chunk-size", type=int, help="designs per chunk (default: n/8, at most 4096)")
    ap.add_argument("--out", help="the Dask run streams its chunks to this netCDF file's sidecar and writes it at the end")
    args = ap.parse_args()

    stage = load("cho2022-no4")
    n = args.designs
    chunk = args.chunk_size or max(1, min(4096, n // 8))
    result: dict = {"n_designs": n, "specs": SPECS, "metrics": METRICS}
    ds = None
    if not args.dask_only:
        local, ds = in_process_run(stage, n, chunk)
        result.update(local)
    if not args.no_dask:
        dask = dask_run(stage, n, chunk, args.scheduler, args.out)
        dsd = dask.pop("dataset")
        if ds is not None:
            compare(dask, dsd, result["in_process"], ds)
        result["dask"] = dask

    result["machine"] = {"cpus": os.cpu_count(), "python": platform.python_version(),
                         "load_avg_1min": os.getloadavg()[0]}
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
