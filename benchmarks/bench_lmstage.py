"""Benchmark: the 36-cell CM x CS grid of [Cho2022] Table 7 (No.4, FO 80 %, 0.3 s of motion).

stagelab (one batched, compiled, parallel call) against scipy ``solve_ivp``
(LSODA, rtol 1e-8) on the same right-hand side, in the same process; the yaw
trajectories are compared on the output grid (about 0.5 ms).

The top-level figures are for stagelab's default formulation (newton-euler,
batch method "exact": exact discretisation of the guide dynamics); the
``cho2022`` entry repeats the benchmark for Eq. (10) as printed (batch method
"exact": the yaw oscillator solved in closed form per step, the slowly moving
pole by Simpson's rule).

Usage::

    python benchmarks/bench_lmstage.py [--json PATH]

Writes ``{"stagelab_s", "solve_ivp_s", "ratio", "max_abs_diff_urad", "warmup_s", ..., "cho2022": {...}}``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from stagelab.lmstage import Packed, load, pack, simulate_batch
from stagelab.lmstage.lsoda import solve_ivp_reference

VALUES = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)
T_END = 0.3
SAMPLE = 0.5e-3


def grid(formulation: str) -> Packed:
    base = load("cho2022-no4")
    return pack([base.with_study(cm=cm, cs=cs) for cm in VALUES for cs in VALUES], formulation)


def run_solve_ivp(design: Packed, j: int, t_eval: np.ndarray, rtol: float = 1e-8) -> np.ndarray:
    """Yaw of design ``j`` by LSODA, piecewise over the profile segments (the drive force jumps at the breakpoints)."""
    atol = np.array([1e-12, 1e-12, 1e-12, 1e-12, 1e-15, 1e-13])
    return solve_ivp_reference(design, T_END, t_eval, rtol=rtol, atol=atol, design=j)[4]


def bench(formulation: str, repeat: int) -> dict:
    params = grid(formulation)
    t0 = time.perf_counter()
    res = simulate_batch(params, T_END, record_every=1)  # includes loading / compiling the kernels
    warmup = time.perf_counter() - t0
    rec = max(1, int(round(SAMPLE / res.dt)))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = simulate_batch(params, T_END, record_every=rec)  # end to end: step choice, matrices, kernel
        best = min(best, time.perf_counter() - t0)
    t0 = time.perf_counter()
    ref = np.stack([run_solve_ivp(params, j, res.t) for j in range(params.n)])
    t_ivp = time.perf_counter() - t0
    return {
        "formulation": formulation,
        "stagelab_s": best,
        "solve_ivp_s": t_ivp,
        "ratio": t_ivp / best,
        "max_abs_diff_urad": float(np.max(np.abs(res.states[:, :, 4] - ref))) * 1e6,
        "warmup_s": warmup,
        "stagelab_method": res.method,
        "stagelab_dt_s": res.dt,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    ap.add_argument("--repeat", type=int, default=5, help="stagelab repetitions (best is reported)")
    args = ap.parse_args()
    main_run = bench("newton-euler", args.repeat)
    cho = bench("cho2022", args.repeat)
    out = {
        "benchmark": "[Cho2022] Table 7 grid, 36 cells (CM x CS), No.4, FO 80 %, 0.3 s of motion",
        **main_run,
        "cho2022": cho,
        "solve_ivp": "LSODA rtol 1e-8 (atol 1e-15 rad on yaw), piecewise over the profile segments, same compiled right-hand side",
        "load_average": os.getloadavg()[0],
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
