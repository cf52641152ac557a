"""Benchmark: a 10,000-design random sweep of the yaw model (yaw and settling time).

The same seeded random design of [Cho2022] platform No.4 (FO, CM, CS, mu and
PA drawn uniformly) is evaluated

1. in-process (:func:`stagelab.lmstage.studies.run_study`, chunked, compiled
   and parallel over the machine's cores), and
2. through a :class:`dask.distributed.LocalCluster` with 2 worker processes
   (``benchmarks/cluster.py``: one thread each, one kernel and BLAS thread in
   the workers, no profiler and slower background checks),

and compared with the cost of one scipy ``solve_ivp`` run (LSODA, rtol 1e-8,
atol 1e-14) of the same right-hand side over the acceleration phase. The
sweep's ``chunk`` policy is checked against the ``design`` policy (the
integrator and step of ``stagelab yaw``) on a subset.

Usage::

    python benchmarks/bench_sweep.py [--json PATH] [--designs N] [--no-dask | --dask-only]
                                     [--scheduler tcp://HOST:PORT] [--rounds N] [--chunk-size N] [--out PATH.nc]

Writes ``{"n_designs", "in_process": {"seconds", "cpu_seconds", "designs_per_cpu_s", "kernel_seconds",
"end_to_end_vs_kernel", "designs_per_s"}, "dask": {...}, "peak_rss_mb",
"solve_ivp_s_per_design", "per_design_vs_solve_ivp", "accuracy": {...}, ...}``.
``kernel_seconds`` is the wall time spent in
:func:`stagelab.lmstage.simulate.run_kernel` (discretisation matrices and the
compiled integration); the rest of ``seconds`` is drawing the designs, mapping
them onto kernel inputs (:func:`stagelab.lmstage.studies.study_inputs`) and the
Dataset. ``peak_rss_mb`` is the largest resident set of the process. With
``--scheduler`` the Dask run uses that cluster instead of a 2-worker
``LocalCluster``; every worker first evaluates a small chunk (compiled kernels
loaded). The Dask figures: designs per second per worker, the workers'
CPU seconds (``designs_per_cpu_s``) and those of their tasks alone
(``designs_per_task_cpu_s``: the rest is the worker's event loop, the heartbeat
to the scheduler and the checks, which cost CPU per second of wall time however
little the worker computes), their peak resident set, and the throughput
ratios against in-process, per thread (wall), per CPU second
(``per_cpu_vs_in_process_per_cpu``) and per task CPU second. A design's CPU
cost moves with the machine's load, so with ``--rounds N`` the in-process and
the Dask sweeps run in turn N times (``dask.rounds``: each round's ratios and
load; ``dask.over_rounds``: the ratios of the CPU seconds summed over the
rounds), and ``--pairs`` chunks of other designs are evaluated in-process and
on the workers in turn, chunk by chunk (``dask.paired_chunks``: the CPU ratios
of the evaluation alone, both sides meeting the same load).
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
from stagelab.lmstage.lsoda import rhs_function
from stagelab.lmstage.pack import initial_state
from stagelab.lmstage.simulate import kernel_threads, run_kernel
from stagelab.lmstage.studies import apply_point, evaluate_stages, run_study

import cluster  # benchmarks/cluster.py: the Dask cluster of the benchmarks

SPECS = ["fo=0:1", "cm=0:1", "cs=0:1", "mu=0.002:0.2", "pa=0:20um"]
METRICS = ["yaw_urad", "settling_ms"]


def solve_ivp_one(stage) -> float:
    """Seconds for one LSODA run of the acceleration phase of ``stage`` (newton-euler)."""
    design = pack(stage)
    z0 = initial_state(design)[0]
    a_ref = float(stage.profile.acceleration)
    f = rhs_function(design)
    f(0.0, z0, a_ref)  # compile
    t0 = time.perf_counter()
    solve_ivp(f, (0.0, stage.profile.t_acc), z0, method="LSODA", rtol=1e-8, atol=1e-14, args=(a_ref,))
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


def warm_workers(client, stage) -> None:
    """Load the compiled kernels on every worker: one small chunk pinned to each, through the sweep's evaluator."""
    points = studies.make_plan(SPECS, studies.sweep_parameters(stage), 16, 1).points()
    evaluator = studies.StudyEvaluator(stage, dt_policy="chunk")
    client.gather([client.submit(evaluator, points, workers=[w], pure=False) for w in client.scheduler_info()["workers"]])


def paired_chunks(client, stage, pairs: int, size: int) -> dict:
    """The same chunks in-process (the kernel's threads) and on the workers (a part each, at once), in turn.

    Chunk by chunk the two meet the same load, which a whole sweep's minutes do
    not: the CPU seconds of each side summed over ``pairs`` chunks of ``size``
    designs, and their ratios (in-process over the workers' whole and task CPU).
    """
    plan = studies.make_plan(SPECS, studies.sweep_parameters(stage), pairs * size, 2)
    evaluator = studies.StudyEvaluator(stage, dt_policy="chunk")
    workers = list(client.scheduler_info()["workers"])
    local = whole = tasks = 0.0
    for i in range(pairs):
        c0 = time.process_time()
        evaluator(plan.points(i * size, (i + 1) * size))
        local += time.process_time() - c0
        edges = np.linspace(i * size, (i + 1) * size, len(workers) + 1).astype(int)
        cpu0 = cluster.cpu_seconds(client)
        client.gather([client.submit(evaluator, plan.points(a, b), workers=[w], pure=False)
                       for a, b, w in zip(edges[:-1], edges[1:], workers)])
        used = cluster.cpu_used(cpu0, cluster.cpu_seconds(client))
        whole, tasks = whole + used[0], tasks + used[1]
    return {"pairs": pairs, "designs_per_chunk": size, "in_process_cpu_s": local, "worker_cpu_s": whole,
            "worker_task_cpu_s": tasks, "per_cpu_vs_in_process_per_cpu": local / whole,
            "per_task_cpu_vs_in_process_per_cpu": local / tasks, "load_avg_1min": os.getloadavg()[0]}


def dask_run(client, stage, n: int, chunk: int, out: str | None) -> dict:
    """The sweep on the (warm) cluster of ``client``: the figures and the Dataset.

    With ``out`` the finished chunks stream to that file's sidecar as they arrive
    (the resumable store) and the result is written there at the end.
    """
    workers = len(client.scheduler_info()["workers"])
    cpu0 = cluster.cpu_seconds(client)
    t0, load0 = time.perf_counter(), os.getloadavg()[0]
    ds = run_study(stage, SPECS, random=n, seed=0, metrics=METRICS, progress=False, chunk_size=chunk,
                   scheduler=client, out=out).to_dataset()
    seconds = time.perf_counter() - t0
    worker_cpu, task_cpu = cluster.cpu_used(cpu0, cluster.cpu_seconds(client))
    return {"seconds": seconds, "designs_per_s": n / seconds, "workers": workers,
            "designs_per_s_per_worker": n / seconds / workers, "worker_cpu_seconds": worker_cpu,
            "designs_per_cpu_s": n / worker_cpu, "worker_task_cpu_seconds": task_cpu,
            "designs_per_task_cpu_s": n / task_cpu if task_cpu > 0 else None, "chunk_size": chunk,
            "load_avg_1min": [load0, os.getloadavg()[0]], "store": out, "dataset": ds}


def in_process_sweep(stage, n: int, chunk: int) -> tuple[dict, object]:
    """The timed in-process sweep (compiled kernels already loaded): the figures and the Dataset."""
    clock = KernelClock()
    studies.run_kernel = clock
    t0, c0, load0 = time.perf_counter(), time.process_time(), os.getloadavg()[0]
    ds = run_study(stage, SPECS, random=n, seed=0, metrics=METRICS, progress=False, chunk_size=chunk).to_dataset()
    t_local, cpu_local = time.perf_counter() - t0, time.process_time() - c0
    studies.run_kernel = clock._run
    figures = {"seconds": t_local, "cpu_seconds": cpu_local, "designs_per_cpu_s": n / cpu_local,
               "kernel_seconds": clock.seconds, "end_to_end_vs_kernel": t_local / clock.seconds,
               "designs_per_s": n / t_local, "chunk_size": chunk, "threads": kernel_threads(),
               "n_nan_settling": int(np.isnan(ds.settling_ms.values).sum()),
               "load_avg_1min": [load0, os.getloadavg()[0]]}
    return figures, ds


def in_process_run(stage, n: int, chunk: int) -> tuple[dict, object]:
    """The in-process sweep, the chunk policy's accuracy and one solve_ivp run: the figures and the Dataset."""
    t0 = time.perf_counter()
    run_study(stage, SPECS, random=16, seed=1, metrics=METRICS, progress=False).to_dataset()  # JIT warm-up / cache load
    warmup = time.perf_counter() - t0

    figures, ds = in_process_sweep(stage, n, chunk)
    result = {
        "warmup_s": warmup,
        "in_process": figures,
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
    result["stagelab_s_per_design"] = figures["seconds"] / n
    result["per_design_vs_solve_ivp"] = t_ivp / result["stagelab_s_per_design"]
    return result, ds


def compare(dask: dict, dsd, local: dict, ds) -> dict:
    """One round's Dask run against its in-process run: identical metrics, throughput per worker and per CPU second."""
    out = {"identical_to_in_process": all(
        bool(np.array_equal(dsd[m].values, ds[m].values, equal_nan=True)) for m in METRICS)}
    out["per_worker_vs_in_process_per_thread"] = dask["designs_per_s_per_worker"] / (
        local["designs_per_s"] / local["threads"])
    # the same ratio in CPU time (designs per CPU second), which a loaded machine skews less
    out["per_cpu_vs_in_process_per_cpu"] = dask["designs_per_cpu_s"] / local["designs_per_cpu_s"]
    if dask["designs_per_task_cpu_s"]:
        out["per_task_cpu_vs_in_process_per_cpu"] = dask["designs_per_task_cpu_s"] / local["designs_per_cpu_s"]
    return out


def over_rounds(pairs: list[tuple[dict, dict]]) -> dict:
    """The rounds' CPU ratios taken together (CPU seconds summed over the rounds, the same designs in each)."""
    local = sum(p[0]["cpu_seconds"] for p in pairs)
    return {"rounds": len(pairs),
            "per_cpu_vs_in_process_per_cpu": local / sum(p[1]["worker_cpu_seconds"] for p in pairs),
            "per_task_cpu_vs_in_process_per_cpu": local / sum(p[1]["worker_task_cpu_seconds"] for p in pairs),
            # designs per worker second over designs per thread second: (s_local * threads) / (s_dask * workers)
            "per_worker_vs_in_process_per_thread": sum(p[0]["seconds"] * p[0]["threads"] for p in pairs) / sum(
                p[1]["seconds"] * p[1]["workers"] for p in pairs)}


def cluster_runs(stage, n: int, chunk: int, args, first: tuple[dict, object] | None) -> dict:
    """The Dask run, and with an in-process run to compare with, ``args.rounds`` rounds of both in turn.

    Each round runs the in-process sweep and then the Dask sweep, so that both
    meet about the same load; the first round's in-process run is ``first``.
    """
    with cluster.connect(args.scheduler) as client:
        warm_workers(client, stage)
        dask = dask_run(client, stage, n, chunk, args.out)
        dsd = dask.pop("dataset")
        dask.update(worker_profiler=cluster.profiler_on(client))
        if first is None:
            dask["worker_peak_rss_mb"] = cluster.peak_rss_mb(client)
            return dask
        pairs = [(first[0], dask)]
        rounds = [{**compare(dask, dsd, *first), "load_avg_1min": first[0]["load_avg_1min"] + dask["load_avg_1min"]}]
        for _ in range(1, args.rounds):
            local, ds = in_process_sweep(stage, n, chunk)
            other = dask_run(client, stage, n, chunk, None)
            pairs.append((local, other))
            rounds.append({**compare(other, other.pop("dataset"), local, ds),
                           "load_avg_1min": local["load_avg_1min"] + other["load_avg_1min"]})
        if args.pairs > 0:
            dask["paired_chunks"] = paired_chunks(client, stage, args.pairs, min(chunk, 1000))
        dask["worker_peak_rss_mb"] = cluster.peak_rss_mb(client)
    dask.update(rounds[0])
    dask["identical_to_in_process"] = all(r["identical_to_in_process"] for r in rounds)
    dask["rounds"] = rounds
    dask["over_rounds"] = over_rounds(pairs)
    return dask


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this JSON file")
    ap.add_argument("--designs", type=int, default=10_000)
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask run")
    ap.add_argument("--dask-only", action="store_true", help="only the Dask run (no in-process run to compare with)")
    ap.add_argument("--scheduler", help="run the Dask part on this cluster (tcp://HOST:PORT) instead of a LocalCluster")
    ap.add_argument("--rounds", type=int, default=1,
                    help="in-process and Dask sweeps in turn this many times (CPU ratios over all of them)")
    ap.add_argument("--pairs", type=int, default=8,
                    help="chunks evaluated in-process and on the workers in turn (dask.paired_chunks; 0: none)")
    ap.add_argument("--chunk-size", type=int, help="designs per chunk (default: n/8, at most 4096)")
    ap.add_argument("--out", help="the Dask run streams its chunks to this netCDF file's sidecar and writes it at the end")
    args = ap.parse_args()

    stage = load("cho2022-no4")
    n = args.designs
    chunk = args.chunk_size or max(1, min(4096, n // 8))
    result: dict = {"n_designs": n, "specs": SPECS, "metrics": METRICS}
    first = None
    if not args.dask_only:
        local, ds = in_process_run(stage, n, chunk)
        result.update(local)
        first = (local["in_process"], ds)
    if not args.no_dask:
        result["dask"] = cluster_runs(stage, n, chunk, args, first)

    result["machine"] = {"cpus": os.cpu_count(), "python": platform.python_version(),
                         "load_avg_1min": os.getloadavg()[0]}
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")


if __name__ == "__main__":
    main()
