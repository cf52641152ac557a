"""Benchmark: the [Pechgraber2025] 10 kHz closed loop, stagelab vs python-control.

stagelab: the full 10 mm/s traverse (0 -> 0.7 m, ~730,000 controller steps)
with the nonlinear 5-coordinate plant, dynamic LuGre, the 240 Hz mode and the
calibrated disturbances, timed after compilation (one warm-up run first).

Peer: python-control ``input_output_response`` on the same interconnected
sampled-data system in its linear form: the ZOH-sampled stiction model
(Eq. (23)), the three discrete Table 1 controllers (PID + 14 notches as SOS,
Tustin with pre-warped notches), the static decoupling transforms U^-1 and
W_r^-1 U^-T, built with ``control.interconnect``; simulated over a short
horizon (0.5 s of the traverse's acceleration phase) and extrapolated per
step. stagelab runs the identical linear loop over the same horizon for
``max_abs_diff`` (largest |q_stagelab - q_peer| over y1, y2 [m] and theta [rad]).

Batch (``--batch N``): the same traverse for N seeds in one
``stagelab.dualstage.simulate_batch`` call (runs in parallel over the cores),
``batch_wall_s`` against ``traverse_wall_s`` of one; run 0 of the batch is
checked against the single run (``batch_max_abs_diff_vs_single``, 0 = bit for bit).
With ``--dask`` the batch also runs on a Dask cluster (``--scheduler``, else a
2-worker LocalCluster of ``benchmarks/cluster.py``), in turn with the in-process
batch ``--repeat`` times: ``dask_identical`` (every run bit for bit),
``dask_batch_wall_s``, the workers' CPU (``dask_worker_cpu_s``, of their tasks
``dask_task_cpu_s``) and the ratios of runs per worker second (wall) and per
worker CPU second against the in-process batch's per thread and per CPU
second (its kernel call), summed over the rounds.

Usage::

    python benchmarks/bench_dualstage.py [--json PATH] [--horizon 0.5] [--batch N [--dask [--scheduler ADDR]]]
                                         [--no-peer]

No timing assertions anywhere in the tests; the figures go to
docs/performance.md (section ``## dualstage``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import control as ct
import numpy as np
import scipy.linalg

from stagelab.dualstage import load, simulate_batch
from stagelab.dualstage.model import equations as model
from stagelab.dualstage.model.linear import linear_model
from stagelab.dualstage.sim import trajectories as tr
from stagelab.dualstage.sim.controller_setup import control_setup
from stagelab.dualstage.sim.linear_loop import sos_statespace
from stagelab.dualstage.sim.settings import SimSettings
from stagelab.dualstage.sim.simulate import load_disturbances, simulate
from stagelab.dualstage.sim.trajectories import Trajectory
from stagelab.errors import SimulationError
from stagelab.fileio import atomic_write_text
from stagelab.physics.friction import lugre_dzdt, lugre_force

import cluster  # benchmarks/cluster.py: the Dask cluster of the benchmarks


def peer_system(stage, ctl, fs):
    """The linear sampled-data loop (exact ZOH stiction plant) as a python-control interconnected system."""
    dt = 1.0 / fs
    lm = linear_model(stage, "stiction")
    A, B, C, D = lm.state_matrices()
    n, m = A.shape[0], B.shape[1]
    E = scipy.linalg.expm(np.block([[A, B], [np.zeros((m, n + m))]]) * dt)
    plant = ct.ss(E[:n, :n], E[:n, n:], C, D, dt, inputs=[f"F[{i}]" for i in range(3)],
                  outputs=[f"q[{i}]" for i in range(3)], name="plant")
    return _loop(plant, ctl, fs)


def peer_nonlinear_system(stage, ctl, fs, n_sub=1):
    """The same loop around the nonlinear plant: a discrete python-control NonlinearIOSystem.

    Plant update = ``n_sub`` classical RK4 steps of [Pechgraber2025] Eq. (21)
    (``stagelab.dualstage.model.equations.rhs``, plain numpy) with the dynamic LuGre cart
    friction (``stagelab.physics.friction``), inputs held; the gravity preload forces
    are added inside the plant (equivalent to stagelab's preloaded integrators).
    """
    p = stage.param_vector()
    fr = stage.friction
    F0 = model.gravity_preload(p)[0]
    h = 1.0 / fs / n_sub

    def deriv(x, F):
        q, qd, z = x[:5], x[5:10], x[10:12]
        ff = [lugre_force(z[i], qd[1 + 2 * i], fr.r_c, fr.r_s, fr.r_v, fr.v0, fr.sigma0, fr.sigma1) for i in range(2)]
        dz = [lugre_dzdt(z[i], qd[1 + 2 * i], fr.r_c, fr.r_s, fr.v0, fr.sigma0) for i in range(2)]
        return np.concatenate([qd, model.rhs(p, q, qd, F, ff), dz])

    def update(t, x, u, params):
        F = np.asarray(u, dtype=float) + F0
        x = np.asarray(x, dtype=float)
        for _ in range(n_sub):
            k1 = deriv(x, F)
            k2 = deriv(x + 0.5 * h * k1, F)
            k3 = deriv(x + 0.5 * h * k2, F)
            k4 = deriv(x + h * k3, F)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def output(t, x, u, params):
        return np.array([x[0], x[2], x[4]])

    plant = ct.nlsys(update, output, states=12, inputs=[f"F[{i}]" for i in range(3)],
                     outputs=[f"q[{i}]" for i in range(3)], dt=1.0 / fs, name="plant")
    return _loop(plant, ctl, fs)


def _loop(plant, ctl, fs):
    dt = 1.0 / fs
    ctrls = []
    for c in range(3):
        a, b, cc, d = sos_statespace(ctl.sos[c])
        ctrls.append(ct.ss(a, b, cc, d, dt, inputs=[f"e[{c}]"], outputs=[f"u[{c}]"], name=f"C{c}"))
    Tin = ct.ss([], [], [], ctl.Tin[0], dt, inputs=[f"d[{i}]" for i in range(3)], outputs=[f"e[{i}]" for i in range(3)],
                name="Tin")
    Tout = ct.ss([], [], [], ctl.Tout[0], dt, inputs=[f"u[{i}]" for i in range(3)], outputs=[f"F[{i}]" for i in range(3)],
                 name="Tout")
    err = ct.summing_junction(inputs=["r", "-q"], output="d", dimension=3, name="sum", dt=dt)
    return ct.interconnect([plant, *ctrls, Tin, Tout, err], inplist=["r"], outlist=["q"], dt=dt)


def _load() -> float | None:
    try:
        return float(os.getloadavg()[0])
    except (OSError, AttributeError):  # pragma: no cover
        return None


def _traverse(st, ctl, repeat):
    """stagelab's full 10 mm/s traverse, best of ``repeat`` (after a warm-up that compiles / loads the cache)."""
    simulate(st, tr.static(0.01), control=ctl)
    traj = tr.traverse(0.01)
    dist = load_disturbances(None)
    wall = cpu = kernel_cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        run = simulate(st, traj, control=ctl, disturbances=dist)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
        kernel_cpu = min(kernel_cpu, float(run.attrs["cpu_s"]))
    return traj, dist, run, {"traverse_steps": traj.n, "traverse_wall_s": wall, "traverse_n_sub": int(run.attrs["n_sub"]),
                             "traverse_cpu_s": cpu, "traverse_kernel_cpu_s": kernel_cpu, "steps_per_s": traj.n / wall}


def _batch(st, ctl, traj, dist, run, n, repeat):
    """The traverse for seeds 0..n-1 in one simulate_batch call, best of ``repeat``; run 0 against the single run."""
    simulate_batch(st, tr.static(0.01), seeds=[0, 1], control=ctl)  # compiles / loads the batch kernel
    wall = cpu = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        batch = simulate_batch(st, traj, seeds=list(range(n)), control=ctl, disturbances=dist)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    diff = max(float(np.max(np.abs(batch[0][k] - run[k]))) for k in run.names)
    return {"batch_runs": n, "batch_wall_s": wall, "batch_cpu_s": cpu, "batch_threads": len(os.sched_getaffinity(0)),
            "batch_max_abs_diff_vs_single": diff}


def _dask_batch(st, ctl, traj, dist, n, repeat, address):
    """The batch on a Dask cluster and in-process in turn, ``repeat`` rounds: identity, times and throughput ratios."""
    seeds = list(range(n))
    local_wall = local_cpu = wall = worker_cpu = task_cpu = 0.0
    identical = True
    with cluster.connect(address) as client:
        workers = len(client.scheduler_info()["workers"])
        simulate_batch(st, tr.static(0.01), seeds=list(range(workers)), control=ctl, scheduler=client,
                       runs_per_task=1)  # every worker loads the compiled kernel
        for _ in range(repeat):
            local = simulate_batch(st, traj, seeds=seeds, control=ctl, disturbances=dist)
            local_wall, local_cpu = local_wall + local.attrs["wall_s"], local_cpu + local.attrs["cpu_s"]
            cpu0, t0 = cluster.cpu_seconds(client), time.perf_counter()
            remote = simulate_batch(st, traj, seeds=seeds, control=ctl, disturbances=dist, scheduler=client)
            wall += time.perf_counter() - t0
            whole, tasks = cluster.cpu_used(cpu0, cluster.cpu_seconds(client))
            worker_cpu, task_cpu = worker_cpu + whole, task_cpu + tasks
            identical &= all(np.array_equal(a[k], b[k], equal_nan=True) for a, b in zip(local, remote) for k in a.names)
    threads = len(os.sched_getaffinity(0))
    return {"dask_workers": workers, "dask_rounds": repeat, "dask_identical": bool(identical),
            "dask_batch_wall_s": wall / repeat, "dask_worker_cpu_s": worker_cpu / repeat,
            "dask_task_cpu_s": task_cpu / repeat,
            "dask_per_worker_vs_in_process_per_thread": (local_wall * threads) / (wall * workers),
            "dask_per_cpu_vs_in_process_per_cpu": local_cpu / worker_cpu,
            "dask_per_task_cpu_vs_in_process_per_cpu": local_cpu / task_cpu}


def _linear_horizon(st, ctl, fs, horizon):
    """The peer's input over ``horizon`` [s] and the linear loop's settings, checked by a first (warm-up) run.

    The linear loop holds the carts (stiction model), so the flexures alone carry the stage: a horizon
    longer than they can follow the traverse ends here, before any timed work, with what happened.
    """
    short = tr.traverse(0.01, t_pre=0.0)
    n_h = int(round(horizon * fs))
    r = short.q_ref[:n_h]
    lin = SimSettings(plant="linear", linear_regime="stiction", sensor_geometry="linear", structural_modes=(),
                      friction=False, coarse=False)
    sub = Trajectory("traverse", fs, short.t[:n_h], r, short.qd_ref[:n_h], short.qdd_ref[:n_h],
                     np.zeros(n_h), np.ones(n_h, dtype=bool))
    try:
        simulate(st, sub, control=ctl, disturbances=False, settings=lin)
    except SimulationError as err:
        sys.exit(f"--horizon {horizon:g} s is longer than the linear stiction loop can follow the traverse "
                 f"with the carts held ({err}); use a shorter horizon (default 0.5 s)")
    return sub, lin, r, n_h


def _peer(st, ctl, fs, horizon_input, horizon, repeat, steps, wall_traverse, cpu_traverse):
    """The linear and nonlinear loops in python-control over ``horizon`` [s] and stagelab's on the same input."""
    sub, lin, r, n_h = horizon_input
    t0 = time.perf_counter()
    ds_lin = simulate(st, sub, control=ctl, disturbances=False, settings=lin)
    wall_lin = time.perf_counter() - t0
    T = np.arange(n_h) / fs
    # linear loop: identical in both tools (exact ZOH plant in python-control)
    sys_lin = peer_system(st, ctl, fs)
    t0 = time.perf_counter()
    resp = ct.input_output_response(sys_lin, T, r.T)
    wall_peer_lin = time.perf_counter() - t0
    q_peer_lin = np.asarray(resp.outputs).T
    q_sl_lin = np.column_stack([ds_lin["y1"], ds_lin["y2"], ds_lin["theta"]])
    # nonlinear loop: the same sampled-data system as stagelab's (modes and disturbances off)
    nl = SimSettings(structural_modes=(), sensor_geometry="linear", n_sub=1)
    ds_nl = simulate(st, sub, control=ctl, disturbances=False, settings=nl)
    sys_peer = peer_nonlinear_system(st, ctl, fs, n_sub=1)
    wall_peer = cpu_peer = float("inf")
    for _ in range(min(repeat, 2)):
        t0, c0 = time.perf_counter(), time.process_time()
        resp = ct.input_output_response(sys_peer, T, r.T)
        wall_peer = min(wall_peer, time.perf_counter() - t0)
        cpu_peer = min(cpu_peer, time.process_time() - c0)
    q_peer = np.asarray(resp.outputs).T
    q_sl = np.column_stack([ds_nl["y1"], ds_nl["y2"], ds_nl["theta"]])
    return {
        "peer_steps_per_s": n_h / wall_peer,
        "ratio": (steps / wall_traverse) / (n_h / wall_peer),
        "max_abs_diff": float(np.max(np.abs(q_sl - q_peer))),
        "ratio_cpu": (steps / cpu_traverse) / (n_h / cpu_peer),
        "peer_cpu_s": cpu_peer,
        "linear_steps_per_s": n_h / wall_lin,
        "linear_peer_steps_per_s": n_h / wall_peer_lin,
        "linear_ratio": (n_h / wall_lin) / (n_h / wall_peer_lin),
        "linear_max_abs_diff": float(np.max(np.abs(q_sl_lin - q_peer_lin))),
        "peer_horizon_s": horizon,
        "peer_wall_s": wall_peer,
        "peer_traverse_extrapolated_s": steps / (n_h / wall_peer),
        "max_abs_q_peer": float(np.max(np.abs(q_peer))),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    ap.add_argument("--horizon", type=float, default=0.5, help="peer horizon [s]")
    ap.add_argument("--repeat", type=int, default=3, help="best of this many runs (stagelab and peer)")
    ap.add_argument("--batch", type=int, default=0, help="also time N traverses (seeds 0..N-1) in one batched call")
    ap.add_argument("--no-peer", action="store_true", help="skip python-control (stagelab figures only)")
    ap.add_argument("--dask", action="store_true", help="with --batch: also run the batch on a Dask cluster")
    ap.add_argument("--scheduler", help="the Dask cluster (tcp://HOST:PORT) instead of a 2-worker LocalCluster")
    args = ap.parse_args(argv)

    if not args.horizon > 0.0:
        ap.error(f"--horizon must be a positive time in seconds; got {args.horizon:g}")
    if args.repeat < 1 or args.batch < 0:
        ap.error(f"--repeat must be at least 1 and --batch at least 0; got {args.repeat} and {args.batch}")
    fs = 10_000.0
    st = load("pechgraber2025")
    ctl = control_setup(st, fs)
    horizon_input = None if args.no_peer else _linear_horizon(st, ctl, fs, args.horizon)
    traj, dist, run, out = _traverse(st, ctl, args.repeat)
    out["repeat"] = args.repeat
    out["load_average_1min"] = _load()
    if args.batch > 0:
        out.update(_batch(st, ctl, traj, dist, run, args.batch, args.repeat))
        out["batch_over_traverse"] = out["batch_wall_s"] / out["traverse_wall_s"]
        out["batch_over_traverse_cpu"] = out["batch_cpu_s"] / out["traverse_cpu_s"]
        if args.dask:
            out.update(_dask_batch(st, ctl, traj, dist, args.batch, args.repeat, args.scheduler))
    if not args.no_peer:
        out.update(_peer(st, ctl, fs, horizon_input, args.horizon, args.repeat, traj.n, out["traverse_wall_s"],
                         out["traverse_cpu_s"]))
    out.update({
        "python": platform.python_version(),
        "control": ct.__version__,
        "machine": platform.machine(),
        "note": ("steps_per_s: stagelab's full 10 mm/s traverse (nonlinear plant, LuGre, 240 Hz mode, calibrated "
                 "disturbances); peer_steps_per_s: python-control input_output_response on the same sampled-data loop "
                 "around the nonlinear plant (RK4 of Eq. (21) + LuGre in numpy; modes and disturbances off, so the "
                 "peer's system is the lighter one); max_abs_diff: stagelab vs peer on that loop over the horizon "
                 "[m, rad]; linear_*: both tools on the linear (exact ZOH) loop; *_cpu: process CPU time, robust on a "
                 "shared machine; headline figures are wall time; best of --repeat runs (peer: best of 2); batch_*: "
                 "--batch N traverses (seeds 0..N-1) in one simulate_batch call"),
    })
    print(json.dumps(out, indent=2))
    if args.json:
        atomic_write_text(args.json, json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
