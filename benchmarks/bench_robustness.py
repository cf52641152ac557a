"""Benchmark: the fixed-controller robustness run of [Pechgraber2025], in-process and on a Dask LocalCluster.

Plants are drawn around the bundled stage (m_p ±10 %, k1 ±20 %, uniform,
seed 0) and the controller is kept fixed; for each plant the margins of the
six channel loops and the MIMO stability of both regimes are computed
(:func:`stagelab.dualstage.robustness.robustness`). The run is timed

1. in-process, and
2. through a :class:`dask.distributed.LocalCluster` with 2 worker processes
   (``benchmarks/cluster.py``: one thread each, one kernel and BLAS thread,
   no statistical profiler, slower background checks),

for Table 1's controller, with ``--tuned`` also for the controller tuned for
fc = 80 Hz, PM = 40 deg, and for every ``--controller NAME=FILE``; the two
backends' numbers are compared. Each run records its wall time, its CPU time
(the client's, plus the workers' on the cluster) and the load average, the
figures that mean something on a shared machine.

Usage::

    python benchmarks/bench_robustness.py [--json PATH] [--samples N] [--tuned] [--controller NAME=FILE ...]
        [--no-dask]

Writes ``{"samples", "uncertainty", "controllers": {name: {"in_process": {"seconds", "cpu_seconds",
"samples_per_s", "cpu_seconds_per_sample", "load_average"}, "dask": {...}, "identical": bool, "summary": {...}}},
"machine": {...}}``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import time

# one BLAS thread per process: the 96-state closed-loop eigenvalues are small, and threads spinning on a
# shared machine cost ten times the work (set before numpy is imported; the workers get the same)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from stagelab.dualstage import load  # noqa: E402
from stagelab.dualstage.control.controller import build_control  # noqa: E402
from stagelab.dualstage.control.spec import read_controller, stage_controller  # noqa: E402
from stagelab.dualstage.control.tuning import tune_control  # noqa: E402
from stagelab.dualstage.robustness import MARGINS, robustness  # noqa: E402

import cluster  # noqa: E402  benchmarks/cluster.py: the Dask cluster of the benchmarks

UNCERTAINTY = ["m_p=10%", "k1=20%"]


def controllers(tuned: bool, files=()) -> dict:
    """The controllers to judge: Table 1's, optionally the tuned one, and ``NAME=FILE`` controller files."""
    st = load()
    table1 = stage_controller(st)
    out = {"table1": build_control(st, table1)}
    if tuned:
        out["tuned_fc80_pm40"] = tune_control(80.0, 40.0, stage=st, spec=table1)[0]
    for item in files:
        name, _, path = item.partition("=")
        out[name] = build_control(st, read_controller(path))
    return out


def timed(ctrl, samples: int, client=None, address: str | None = None) -> tuple[dict, object]:
    """Wall and CPU seconds (client plus workers), load average, and the result of one robustness run."""
    load0, cpu0 = os.getloadavg(), time.process_time()
    work0 = None if client is None else cluster.cpu_seconds(client)
    t0 = time.perf_counter()
    res = robustness("pechgraber2025", ctrl, uncertainty=UNCERTAINTY, samples=samples, seed=0,
                     scheduler=address, progress=False)
    sec = time.perf_counter() - t0
    cpu = time.process_time() - cpu0 + (0.0 if client is None else cluster.cpu_used(work0, cluster.cpu_seconds(client))[0])
    figures = {"seconds": sec, "cpu_seconds": cpu, "samples_per_s": samples / sec,
               "cpu_seconds_per_sample": cpu / samples, "load_average": [load0[0], os.getloadavg()[0]]}
    return figures, res


def identical(a, b) -> bool:
    """The two runs' margins and stability are the same numbers."""
    return all(np.array_equal(a[m].values, b[m].values, equal_nan=True) for m in (*MARGINS, "mimo_stable"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the figures to this JSON file")
    ap.add_argument("--samples", type=int, default=1000, help="number of plants (default 1000)")
    ap.add_argument("--tuned", action="store_true", help="also the controller tuned for fc 80 Hz, PM 40 deg")
    ap.add_argument("--controller", action="append", default=[], metavar="NAME=FILE",
                    help="also this controller file (repeatable)")
    ap.add_argument("--no-dask", action="store_true", help="skip the LocalCluster run")
    args = ap.parse_args()
    result = {"samples": args.samples, "uncertainty": UNCERTAINTY, "distribution": "uniform", "seed": 0,
              "controllers": {}, "machine": {"cpus": os.cpu_count(), "python": platform.python_version()}}
    with contextlib.ExitStack() as stack:
        client = None if args.no_dask else stack.enter_context(cluster.connect())
        for name, ctrl in controllers(args.tuned, args.controller).items():
            figures, res = timed(ctrl, args.samples)
            entry = {"in_process": figures, "summary": res.summary()}
            if client is not None:
                figures_d, res_d = timed(ctrl, args.samples, client, client.scheduler.address)
                entry["dask"] = {**figures_d, "workers": len(client.scheduler_info()["workers"])}
                entry["identical"] = identical(res.to_dataset(), res_d.to_dataset())
            result["controllers"][name] = entry
            print(f"{name}: {res}", flush=True)
    text = json.dumps(result, indent=2, default=float)
    print(text)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
