"""Many closed-loop runs in one compiled call: :func:`simulate_batch`.

Seeds, trajectories (e.g. traverse velocities), stages (e.g. the perturbed
plants of a robustness Monte Carlo, around one fixed controller) or
controllers are broadcast to ``runs``; every run is set up exactly as by
:func:`~stagelab.dualstage.sim.simulate.simulate`, the inputs are stacked
(:func:`~stagelab.dualstage.sim.pack.stack`) and
:func:`~stagelab.dualstage.sim._kernel.run_batch` advances all of them,
parallel over runs (one thread per core on the GIL-free kernel, the threads
taking chunks of the least advanced runs), each through the single-run kernel:
run ``r`` of a batch equals ``simulate(...)`` with run ``r``'s arguments bit
for bit. With ``scheduler`` the runs go to a Dask cluster in chunks of runs,
with the same results.

The :class:`BatchResult` holds one
:class:`~stagelab.dualstage.sim.result.SimulationResult` per run and gives the
:class:`xarray.Dataset` over ``run`` and ``t``.
"""

from __future__ import annotations

import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, Sequence

import numpy as np

from stagelab.dualstage.params import DualStage
from stagelab.dualstage.sim.controller_setup import ControlSetup, control_setup
from stagelab.dualstage.sim.metrics import InspectionArea
from stagelab.dualstage.sim.pack import N_OUT, BatchInputs, scratch, stack
from stagelab.dualstage.sim.result import SimulationResult
from stagelab.dualstage.sim.settings import SimSettings
from stagelab.dualstage.sim.simulate import RunSetup, assemble, failure_message, prepare
from stagelab.dualstage.sim.trajectories import Trajectory
from stagelab.dualstage.loader import load
from stagelab.config import load_stage
from stagelab.errors import SimulationError, StageConfigError
from stagelab.progress import Bar

__all__ = ["simulate_batch", "BatchResult", "run_kernels"]

_ERRORS = ("raise", "mark")


@dataclass(frozen=True, eq=False, repr=False)
class BatchResult:
    """The runs of one :func:`simulate_batch` call.

    Attributes
    ----------
    runs : tuple of SimulationResult
        One per run, in order (a run that stopped early holds the samples up to the stop).
    status : ndarray of int, shape (runs,)
        0 completed; else the code of :data:`~stagelab.dualstage.sim.simulate.STATUS`.
    messages : tuple of str
        Per run ``""`` or what stopped it, where.
    attrs : mapping
        ``runs``, ``wall_s`` and ``cpu_s`` [s] of the whole batch, ``scheduler``.
    """

    runs: tuple
    status: np.ndarray
    messages: tuple
    attrs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", tuple(self.runs))
        object.__setattr__(self, "messages", tuple(self.messages))
        object.__setattr__(self, "attrs", MappingProxyType(dict(self.attrs)))

    def __len__(self) -> int:
        return len(self.runs)

    def __getitem__(self, r: int) -> SimulationResult:
        return self.runs[r]

    def __iter__(self):
        return iter(self.runs)

    def __repr__(self) -> str:
        failed = int(np.count_nonzero(self.status))
        return f"<BatchResult {len(self.runs)} runs, {failed} stopped early, {self.attrs.get('wall_s', float('nan')):.3g} s>"

    @property
    def ok(self) -> np.ndarray:
        """True for the runs that completed."""
        return self.status == 0

    def summary(self) -> list[dict]:
        """:meth:`SimulationResult.summary` of every run, with its ``status`` and ``message``."""
        return [dict(r.summary(), status=int(s), message=m) for r, s, m in zip(self.runs, self.status, self.messages)]

    def to_dataset(self):
        """The runs as one :class:`xarray.Dataset` over ``run`` and ``t``.

        Runs of different length (e.g. velocities) share the longest time axis,
        the shorter ones padded with NaN. Coordinates along ``run``: ``seed``,
        ``stage``, ``trajectory_info``, ``n_sub``, ``steps``; variables
        ``status`` and ``message``. Attributes common to all runs are kept.
        """
        import xarray as xr  # xarray is heavy and only needed for datasets: kept off the import path

        ds = xr.concat([r.to_dataset() for r in self.runs], dim="run", join="outer", combine_attrs="drop_conflicts",
                       data_vars="all", coords="minimal", compat="override")
        per_run = {k: ("run", [r.attrs[k] for r in self.runs]) for k in ("seed", "stage", "trajectory_info", "n_sub",
                                                                          "steps")}
        ds = ds.assign_coords(run=np.arange(len(self.runs)), **per_run)
        ds["status"] = ("run", np.asarray(self.status, dtype=np.int8), {"long_name": "0 completed, else stop code"})
        ds["message"] = ("run", list(self.messages))
        for k in ("seed", "stage", "trajectory_info", "n_sub", "steps"):
            ds.attrs.pop(k, None)
        ds.attrs.update({f"batch_{k}": v for k, v in self.attrs.items()})
        return ds


def _per_run(name: str, value, runs: int) -> list:
    """``value`` as a list of ``runs`` entries: a sequence of that length, or one value for all."""
    if isinstance(value, (list, tuple)):
        if len(value) not in (1, runs):
            raise StageConfigError(f"expected 1 or {runs} values for {name}, received {len(value)}", key=name)
        return list(value) * (runs if len(value) == 1 else 1)
    return [value] * runs


def _n_runs(**values) -> int:
    lengths = {len(v) for v in values.values() if isinstance(v, (list, tuple))}
    lengths.discard(1)
    if len(lengths) > 1:
        given = {k: len(v) for k, v in values.items() if isinstance(v, (list, tuple))}
        raise StageConfigError(f"the per-run sequences must have one length (or 1); received {given}", key="runs")
    return lengths.pop() if lengths else 1


def simulate_batch(
    stage: Any = "pechgraber2025",
    trajectory: Trajectory | Sequence[Trajectory | None] | None = None,
    *,
    seeds: int | Sequence[int] = 0,
    mode: str = "dual",
    disturbances: Any = None,
    settings: SimSettings = SimSettings(),
    control: ControlSetup | Sequence[ControlSetup] | None = None,
    area: InspectionArea | None = None,
    errors: str = "raise",
    progress: bool = False,
    scheduler: Any = None,
    runs_per_task: int | None = None,
) -> BatchResult:
    """Run many closed loops of Fig. 7 in one compiled call, parallel over runs.

    ``stage``, ``trajectory``, ``seeds`` and ``control`` are each one value
    for every run or a list/tuple with one entry per run; the sequences that
    are given set the number of runs (all of one length). Run ``r`` equals
    ``simulate(stage[r], trajectory[r], seed=seeds[r], control=control[r], ...)``
    bit for bit.

    Parameters
    ----------
    stage : stage or sequence of stages
        Bundled name, file, document or :class:`DualStage` (see :func:`stagelab.dualstage.load`);
        a sequence runs each plant (e.g. perturbed parameter sets).
    trajectory : Trajectory or sequence of Trajectory
        References (e.g. ``[traverse(v) for v in velocities]``); a 1 s static hold if None.
    seeds : int or sequence of int
        Seeds of the random disturbances.
    mode : {"dual", "spindle"}
        Operating mode of every run.
    disturbances : DisturbanceSet, None or False
        As for :func:`simulate` (None: each stage file's calibrated set).
    settings : SimSettings
        Numerics and structure of every run (``chunk`` is the number of samples per kernel call).
    control : ControlSetup or sequence of ControlSetup, optional
        Controller(s). None designs one per distinct stage (its own nominal
        controller); a robustness study passes the nominal design here so that
        every perturbed plant runs under the same controller.
    area : InspectionArea, optional
        Inspection area for Eqs. (34)-(35) (default: the paper's with each stage's B).
    errors : {"raise", "mark"}
        A run that stops (saturation, divergence, ...): raise
        :class:`~stagelab.errors.SimulationError` naming the run, or mark it
        in ``status``/``messages`` and keep its samples up to the stop.
    progress : bool
        A progress bar over the samples of all runs on a terminal's stderr (local runs only;
        :class:`stagelab.progress.Bar`).
    scheduler : str or distributed.Client, optional
        Dask scheduler address (or client): run chunks of ``runs_per_task``
        runs as tasks on the cluster; results identical to the local run.
    runs_per_task : int, optional
        Runs per Dask task (default: the runs spread evenly over the workers' threads).

    Returns
    -------
    BatchResult
        ``.runs`` (one :class:`SimulationResult` each), ``.status``, ``.messages``,
        ``.to_dataset()`` over ``run`` and ``t``.

    Raises
    ------
    SimulationError
        With ``errors="raise"``: the first run (by index) that stopped.
    StageConfigError
        Sequences of different lengths, runs whose arrays do not stack
        (different numbers of structural modes or controller sections).
    """
    if errors not in _ERRORS:
        raise StageConfigError(f"expected errors 'raise' or 'mark', received {errors!r}", key="errors")
    setups = _setups(stage, trajectory, seeds, control, mode=mode, disturbances=disturbances, settings=settings,
                     area=area)
    rec = int(settings.record_every)
    batch = stack([s.inputs for s in setups])
    t0, c0 = time.perf_counter(), time.process_time()
    if scheduler is None:
        out, status, kstop = run_kernels(batch, rec, int(settings.chunk), progress)
    else:
        out, status, kstop = _run_on_dask(setups, rec, int(settings.chunk), scheduler, runs_per_task)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return _collect(setups, out, status, kstop, rec, wall, cpu, errors, scheduler)


def _setups(stage, trajectory, seeds, control, *, mode, disturbances, settings, area) -> list[RunSetup]:
    """Every run set up by :func:`~stagelab.dualstage.sim.simulate.prepare` (stages loaded, controllers designed once)."""
    runs = _n_runs(stage=stage, trajectory=trajectory, seeds=seeds, control=control)
    stages = _per_run("stage", stage, runs)
    loaded: dict[int, tuple] = {}
    for s in stages:
        if id(s) not in loaded:
            doc = None if isinstance(s, DualStage) else load_stage(s if s is not None else "pechgraber2025")
            st = s if doc is None else load(doc)
            ctl = None
            if control is None:
                ctl = control_setup(st, settings.fs, delay=settings.delay, coarse_gain=settings.coarse_gain)
            loaded[id(s)] = (doc if doc is not None else st, ctl)
    controls = _per_run("control", control, runs)
    trajs = _per_run("trajectory", trajectory, runs)
    seed_list = _per_run("seeds", seeds, runs)
    out = []
    for r in range(runs):
        src, own_ctl = loaded[id(stages[r])]
        out.append(prepare(src, trajs[r], mode=mode, disturbances=disturbances, seed=int(seed_list[r]),
                           settings=settings, control=controls[r] if controls[r] is not None else own_ctl,
                           area=area))
    return out


def _threads() -> int:
    """Threads for the runs: the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class _Schedule:
    """Hands out one chunk of one run at a time, the least advanced free run first (thread-safe).

    No thread waits for another between chunks: a thread slowed down by the
    machine's load advances fewer chunks and the others take over its runs.
    """

    def __init__(self, n: np.ndarray, chunk: int, status: np.ndarray) -> None:
        self.n, self.chunk, self.status = n, chunk, status
        self.pos = np.zeros(len(n), dtype=np.int64)
        self.busy = np.zeros(len(n), dtype=bool)
        self.lock = threading.Lock()

    def take(self) -> tuple[int, int, int] | None:
        """``(run, k0, k1)`` of the next chunk, or None when every run is finished or taken."""
        with self.lock:
            free = np.flatnonzero(~self.busy & (self.pos < self.n) & (self.status == 0))
            if free.size == 0:
                return None
            r = int(free[np.argmin(self.pos[free])])
            self.busy[r] = True
            k0 = int(self.pos[r])
            return r, k0, min(int(self.n[r]), k0 + self.chunk)

    def release(self, r: int, k1: int) -> None:
        with self.lock:
            self.pos[r] = k1
            self.busy[r] = False

    def completed(self) -> int:
        """Samples advanced so far, over all runs."""
        return int(np.sum(np.where(self.status == 0, self.pos, self.n)))


def run_kernels(batch: BatchInputs, rec: int, chunk: int, progress: bool = False, threads: int | None = None):
    """Advance every run of ``batch`` to its end; returns (recorded rows per run, status, stop sample).

    ``threads`` (default: the usable cores) threads share the runs chunk by
    chunk (:class:`_Schedule`), each chunk one call of the GIL-free kernel;
    ``status``/``kstop`` per run as returned by the kernel.
    """
    from stagelab.dualstage.sim import _kernel  # numba: the compiled loop; keeps numba off the import path

    n = batch.n.astype(np.int64)
    rows = (n + rec - 1) // rec
    out_off = np.concatenate([[0], np.cumsum(rows)]).astype(np.int64)
    out = np.empty((int(out_off[-1]), N_OUT))
    x, zi = batch.x.copy(), batch.zi.copy()
    status = np.zeros(len(n), dtype=np.int64)
    kstop = n.copy()
    sched = _Schedule(n, max(chunk // rec * rec, rec), status)
    groups = (x, zi, batch.cf, batch.ci, batch.p, batch.modes, batch.sos, batch.series, batch.off, batch.lin,
              batch.contact, out, out_off, rec, status, kstop)

    def work() -> None:
        arrays = scratch(x.shape[1])
        while (item := sched.take()) is not None:
            r, k0, k1 = item
            _kernel.run_batch(np.array([r], dtype=np.int64), k0, k1, *groups, *arrays)
            sched.release(r, k1)

    n_threads = max(1, min(len(n), threads or _threads()))
    bar = Bar(int(n.sum()), "simulate", enabled=progress)
    try:
        with ThreadPoolExecutor(n_threads) as pool:
            pending = {pool.submit(work) for _ in range(n_threads)}
            while pending:
                done, pending = wait(pending, timeout=0.25)
                for fut in done:
                    fut.result()
                bar.advance(sched.completed() - bar.done)
    finally:
        bar.close()
    return [out[out_off[r]:out_off[r + 1]] for r in range(len(n))], status, kstop


def _dask_task(inputs: list, rec: int, chunk: int):
    """One Dask task: a chunk of runs through the local kernel, on one thread (the worker owns its threads)."""
    return run_kernels(stack(inputs), rec, chunk, threads=1)


def _run_on_dask(setups: list[RunSetup], rec: int, chunk: int, scheduler, runs_per_task: int | None):
    """The runs as Dask tasks of ``runs_per_task`` runs each; results gathered in run order."""
    from dask.distributed import Client  # dask is heavy and only needed with a scheduler: kept off the import path

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        if runs_per_task is None:
            threads = max(1, sum(client.nthreads().values()))
            runs_per_task = math.ceil(len(setups) / threads)
        if int(runs_per_task) < 1:
            raise StageConfigError(f"expected a positive number of runs per task, received {runs_per_task!r}",
                                   key="runs_per_task")
        step = int(runs_per_task)
        # the inputs (references and disturbance draws: about 100 bytes a sample) go to the workers directly,
        # spread over them, rather than inside the task graph through the scheduler
        data = client.scatter([[s.inputs for s in setups[a:a + step]] for a in range(0, len(setups), step)], hash=False)
        parts = client.gather([client.submit(_dask_task, d, rec, chunk, pure=False) for d in data])
    finally:
        if client is not scheduler:
            client.close()
    out = [o for p in parts for o in p[0]]
    return out, np.concatenate([p[1] for p in parts]), np.concatenate([p[2] for p in parts])


def _collect(setups, out, status, kstop, rec, wall, cpu, errors, scheduler) -> BatchResult:
    """Per run: the message of a stop (raised with ``errors="raise"``), the rows up to it, the result."""
    runs, messages = [], []
    status = np.asarray(status, dtype=np.int64)
    for r, (s, o) in enumerate(zip(setups, out)):
        msg = ""
        if status[r] == 0 and not np.all(np.isfinite(o)):
            status[r] = 3
        if status[r] != 0:
            c = s.inputs.const
            msg = f"run {r}: " + failure_message(int(status[r]), int(kstop[r]), c.fs, c.f_max)
            if errors == "raise":
                raise SimulationError(msg)
            good = np.all(np.isfinite(o), axis=1)
            o = o[:min(int(kstop[r]) // rec + 1, int(np.argmin(good)) if not good.all() else o.shape[0])]
        messages.append(msg)
        runs.append(assemble(o, s, rec, wall, cpu, batch_runs=len(setups)))
    sched = "" if scheduler is None else (scheduler if isinstance(scheduler, str) else "client")
    return BatchResult(runs, status, messages, {"runs": len(setups), "wall_s": wall, "cpu_s": cpu,
                                                "scheduler": sched})
