"""Benchmark: grey-box identification of the [Pechgraber2025] stiction model, stagelab vs a plain scipy fit.

Data: the Fig. 6 step experiment of the bundled stage at 1 kHz (24.5 s,
24,501 samples), 1 nm noise per interferometer beam, seed 7.

1. **Full workflow** (stagelab only; Python has no greyest): 11 parameters from
   initial values 30 % off (random signs, seed 1): equation-error start,
   predictor-horizon continuation, output error with the initial state.
   The same 11 parameters from the simulated closed-loop FRF of Section 5.3
   (1 nm, seed 7, 10 periods, 72 lines), from the same initial values.
2. **Output-error stage side by side**, both from the truth perturbed by 1 %
   (inside the convergence basin), initial state at rest, the same residual
   weighting: stagelab (exact ZOH + analytic sensitivities, numba recursion)
   against scipy ``least_squares`` with a ``'2-point'`` finite-difference
   Jacobian around ``scipy.signal.cont2discrete`` (ZOH) + ``scipy.signal.dlsim``
   -- what one writes with scipy alone.

Usage::

    python benchmarks/bench_identify.py [--json PATH]

Wall time and CPU time (``time.process_time``, this process) are both given:
the machine is shared, and wall time depends on the other jobs.

No timing assertions anywhere in the tests; the figures go to
docs/performance.md (section ``## identification``).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time

import numpy as np
from scipy import optimize, signal

from stagelab import sysid
from stagelab.dualstage import identify as idf
from stagelab.dualstage.identify_experiment import step_experiment
from stagelab.dualstage.params import IDENT_PARAM_NAMES


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    model = idf.stiction_model("pechgraber2025")
    truth = model.values()
    free = [n for n in IDENT_PARAM_NAMES if n != "y_g"]
    exp = step_experiment("pechgraber2025", dt=1e-3)
    data = idf.simulate_record("pechgraber2025", exp.record, noise=1e-9, seed=7)
    rng = np.random.default_rng(1)
    init30 = {n: truth[n] * (1 + 0.3 * rng.choice([-1.0, 1.0])) for n in free}
    sysid.fit_time_domain(model, data, ["k1"], max_nfev=2)  # warm-up: load the cached kernels

    def worst(values):
        return max(abs(values[n] / truth[n] - 1) for n in free)

    t0, c0 = time.perf_counter(), time.process_time()
    full = sysid.fit_time_domain(model, data, free, init30)
    t_full, c_full = time.perf_counter() - t0, time.process_time() - c0

    frd, info = sysid.simulate_closed_loop_frf(model, noise=idf.sensor_noise_cov("pechgraber2025", 1e-9), seed=7, dt=1e-3)
    t0, c0 = time.perf_counter(), time.process_time()
    freq = sysid.fit_frequency_domain(model, frd, free, init30)
    t_freq, c_freq = time.perf_counter() - t0, time.process_time() - c0

    def within(res):
        return max(abs(res.value(n) - truth[n]) / res[n].std for n in free)

    # --- output-error stage, side by side -------------------------------------------
    rng = np.random.default_rng(2)
    init1 = {n: truth[n] * (1 + 0.01 * rng.choice([-1.0, 1.0])) for n in free}
    w = 1.0 / idf.sensor_noise_std("pechgraber2025", 1e-9)
    t0, c0 = time.perf_counter(), time.process_time()
    ours = sysid.fit_time_domain(model, data, free, init1, initial_state="zero", start="initial", horizons=(),
                               noise=1.0 / w)
    t_ours, c_ours = time.perf_counter() - t0, time.process_time() - c0

    idx = [model.index(n) for n in free]
    p_init = model.vector(init1)
    scales = np.abs(p_init[idx])
    u, y, dt = data.inputs, data.outputs, data.dt
    n_eval = [0]

    def residual(z):
        n_eval[0] += 1
        p = p_init.copy()
        p[idx] = z * scales
        A, B, C = model.state_space(p)
        sysd = signal.cont2discrete((A, B, C, np.zeros((3, 3))), dt, method="zoh")
        _, ysim, _ = signal.dlsim(sysd[:4] + (dt,), u)
        return ((ysim - y) * w).ravel()

    t0, c0 = time.perf_counter(), time.process_time()
    peer = optimize.least_squares(residual, p_init[idx] / scales, jac="2-point", method="trf",
                                  x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=60)
    t_peer, c_peer = time.perf_counter() - t0, time.process_time() - c0
    peer_vals = dict(zip(free, peer.x * scales))
    ours_vals = {n: ours.value(n) for n in free}
    diff = max(abs(peer_vals[n] / ours_vals[n] - 1) for n in free)
    out = {
        "machine": {"python": sys.version.split()[0], "platform": platform.platform(), "processor": platform.processor()},
        "data": {"samples": data.n_samples, "dt_s": dt, "noise_m_per_beam": 1e-9, "free": free},
        "full_workflow_30pct": {"time_s": t_full, "cpu_s": c_full, "evaluations": full.nfev,
                                "worst_rel_error": worst({n: full.value(n) for n in free}),
                                "worst_error_over_std": within(full), "success": full.success},
        "frequency_domain_30pct": {"time_s": t_freq, "cpu_s": c_freq, "evaluations": freq.nfev, "lines": info["lines"],
                                   "periods": info["periods"], "worst_rel_error": worst({n: freq.value(n) for n in free}),
                                   "worst_error_over_std": within(freq), "success": freq.success,
                                   "max_rel_diff_to_time_domain": max(abs(freq.value(n) / full.value(n) - 1) for n in free)},
        "output_error_stage_1pct": {
            "stagelab": {"time_s": t_ours, "cpu_s": c_ours, "evaluations": ours.nfev, "worst_rel_error": worst(ours_vals)},
            "scipy_fd_dlsim": {"time_s": t_peer, "cpu_s": c_peer, "residual_evaluations": n_eval[0],
                               "worst_rel_error": worst(peer_vals), "status": int(peer.status)},
            "ratio": t_peer / t_ours,
            "ratio_cpu": c_peer / c_ours,
            "max_rel_diff_estimates": diff,
        },
    }
    print(json.dumps(out, indent=2))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=2)
    return out


if __name__ == "__main__":
    main()
