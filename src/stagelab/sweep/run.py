"""Running a sweep: chunks evaluated in-process or on a Dask cluster, assembled into a :class:`SweepResult`.

See :mod:`stagelab.sweep` for the plan, the evaluation function and resume.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

import stagelab  # stagelab.__version__ read when a sweep is assembled, not on import
from stagelab.errors import StageConfigError
from stagelab.memory import check_allocation
from stagelab.progress import Bar
from stagelab.sweep.plan import Plan, RandomDesign, chunk_slices
from stagelab.sweep.store import (Sidecar, SweepError, assemble, differences, fingerprint, read_netcdf, signature,
                                  write_netcdf)

__all__ = [
    "SCHEDULER_ENV",
    "scheduler_address",
    "check_scheduler_address",
    "SweepStats",
    "SweepResult",
    "run_sweep",
    "SyntheticEvaluator",
]

#: Environment variable naming a Dask scheduler address (``tcp://HOST:PORT``).
SCHEDULER_ENV = "STAGELAB_SCHEDULER"


def scheduler_address(scheduler: str | None = None) -> str | None:
    """The Dask scheduler to use: ``scheduler``, else ``$STAGELAB_SCHEDULER``, else None (in-process)."""
    if scheduler:
        return scheduler
    env = os.environ.get(SCHEDULER_ENV, "").strip()
    return env or None


#: Address schemes of dask.distributed's comm layer.
_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")


def check_scheduler_address(address: str) -> str:
    """Check a Dask scheduler address before connecting: ``SCHEME://HOST:PORT`` (or ``HOST:PORT``, tcp).

    Raises
    ------
    StageConfigError
        Naming the address and what is wrong (unknown scheme, no host, no port),
        instead of a traceback from ``dask.distributed`` after its connect timeout.
    """
    key = f"--scheduler / ${SCHEDULER_ENV}"
    scheme, sep, rest = address.strip().partition("://")
    if not sep:
        scheme, rest = "tcp", address.strip()
    if scheme not in _SCHEMES:
        raise StageConfigError(
            f"scheduler address {address!r}: unknown scheme {scheme!r}; expected tcp://HOST:PORT "
            f"(schemes: {', '.join(_SCHEMES)})", key)
    if scheme == "inproc":
        return address
    host, colon, port = rest.rpartition(":")
    if not colon or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise StageConfigError(f"scheduler address {address!r} needs a host and a port, e.g. tcp://10.0.0.5:8786", key)
    return address


def _evaluate_chunk(evaluate: Callable, points: Mapping[str, np.ndarray], metrics: Sequence[str], n: int) -> dict[str, np.ndarray]:
    """Evaluate one chunk and check the result (runs in-process or on a worker)."""
    out = evaluate(points)
    result = {}
    for m in metrics:
        if m not in out:
            raise SweepError(f"the evaluation function returned no metric {m!r}; it returned {sorted(out)}")
        arr = np.asarray(out[m], dtype=np.float64).reshape(-1)
        if arr.shape != (n,):
            raise SweepError(f"metric {m!r} has {arr.size} values for a chunk of {n} points")
        result[m] = arr
    return result


@dataclass
class SweepStats:
    """What a run did: chunks computed now vs loaded from a previous run."""

    n_points: int = 0
    n_chunks: int = 0
    computed_chunks: int = 0
    loaded_chunks: int = 0
    seconds: float = 0.0
    backend: str = "in-process"


@dataclass(frozen=True, repr=False)
class SweepResult:
    """Result of :func:`run_sweep`: the metrics over the plan and what the run did.

    Attributes
    ----------
    dataset : xarray.Dataset
        One dimension per swept parameter (``design`` for a random plan), one
        variable per metric; the plan, the fingerprint and the caller's
        attributes in ``attrs``.
    stats : SweepStats
        Chunks computed now vs loaded from a previous run, backend, seconds.
    """

    dataset: Any
    stats: SweepStats

    @property
    def metrics(self) -> tuple[str, ...]:
        """Names of the metrics."""
        return tuple(self.dataset.data_vars)

    def __repr__(self) -> str:
        dims = ", ".join(f"{k}={v}" for k, v in self.dataset.sizes.items())
        stage = self.dataset.attrs.get("stage")
        where = f"{stage!r}, " if stage else ""
        return (f"SweepResult({where}{dims}: {', '.join(self.metrics)}; {self.stats.computed_chunks} chunks computed, "
                f"{self.stats.loaded_chunks} reused, {self.stats.backend})")

    def to_dataset(self):
        """The swept metrics as an xarray Dataset."""
        return self.dataset

    def plot(self, metric: str | None = None, ax=None):
        """One metric over the swept parameters ([Cho2022] Figs. 18-21 style); returns the Figure.

        Parameters
        ----------
        metric : str, optional
            Metric to draw (default: the first).
        ax : matplotlib.axes.Axes, optional
            Draw into this Axes (default: a new Figure).
        """
        from stagelab.plots.sweep import sweep_figure  # plotting is optional: keeps matplotlib off the import path

        return sweep_figure(self.dataset, metric or self.metrics[0], ax=ax)


def _prepare(plan: Plan, metrics: Sequence[str], scheduler: Any, chunk_size: int | None):
    """Checks before any work: metric names, the memory, the scheduler address; the chunks."""
    if not metrics:
        raise StageConfigError("a sweep needs at least one metric", "--metric")
    random = isinstance(plan, RandomDesign)
    # per cell: each metric twice (the flat results and the Dataset), the random coordinates, chunk bookkeeping
    check_allocation(plan.size, 8 * (2 * len(metrics) + (len(plan.ranges) if random else 0) + 1),
                     f"the sweep ({' x '.join(map(str, plan.shape))})", "--random" if random else "--grid")
    clash = sorted(set(metrics) & set(plan.coords()))
    if clash:
        raise StageConfigError(f"metric name(s) {clash} clash with swept parameter names", "--metric")
    address = scheduler if scheduler is not None and not isinstance(scheduler, str) else scheduler_address(scheduler)
    if isinstance(address, str):
        check_scheduler_address(address)  # before any file is touched
    if chunk_size is None:
        chunk_size = int(min(4096, max(1, math.ceil(plan.size / 16))))
    return address, chunk_size, chunk_slices(plan.size, chunk_size)


def _finished(out_path: Path | None, sig: Mapping[str, Any], fp: str):
    """The complete result of the same sweep in ``out_path``, if it is there; None if there is no file.

    Raises
    ------
    SweepError
        If ``out_path`` is not a sweep file or holds a different sweep (the
        file is left untouched), saying what differs.
    """
    if out_path is None or not out_path.exists():
        return None
    keep = f"{out_path} is left unchanged: run without --resume to replace it, or choose another --out"
    try:
        existing = read_netcdf(out_path)
    except Exception as exc:  # any reader failure: not a file this sweep can resume
        raise SweepError(f"--resume: {out_path} is not a stagelab sweep file (not readable as netCDF: "
                         f"{type(exc).__name__}); {keep}") from None
    stored_fp = existing.attrs.get("fingerprint")
    if stored_fp is None:
        raise SweepError(f"--resume: {out_path} is not a stagelab sweep file (no fingerprint attribute); {keep}")
    if stored_fp != fp:
        try:
            stored = json.loads(existing.attrs["signature"])
        except (KeyError, TypeError, ValueError):
            stored = None
        raise SweepError(f"--resume: {out_path} holds a different sweep ({'; '.join(differences(stored, sig))}); {keep}")
    return existing


def run_sweep(
    evaluate: Callable[[Mapping[str, np.ndarray]], Mapping[str, np.ndarray]],
    plan: Plan,
    metrics: Sequence[str],
    *,
    chunk_size: int | None = None,
    scheduler: Any = None,
    out: str | os.PathLike | None = None,
    resume: bool = False,
    progress: bool = True,
    attrs: Mapping[str, Any] | None = None,
    metric_attrs: Mapping[str, Mapping[str, str]] | None = None,
) -> SweepResult:
    """Evaluate ``plan`` in chunks.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(points) -> {metric: array}``, vectorised over a chunk; must
        be picklable (a module-level function or a dataclass instance) when a
        scheduler is used. An optional ``evaluate.fingerprint()`` (str)
        identifies it for ``resume``; otherwise ``repr(evaluate)`` does.
    plan : Grid or RandomDesign
        What to evaluate.
    metrics : sequence of str
        Metric names to keep (one Dataset variable each).
    chunk_size : int, optional
        Points per chunk (default: about 1/16 of the plan, between 1 and 4096).
    scheduler : str or dask.distributed.Client, optional
        A Dask scheduler address (``tcp://HOST:PORT``) or a ``Client``; without
        it ``$STAGELAB_SCHEDULER`` is used if set, else the sweep runs in-process.
    out : path, optional
        netCDF file written atomically at the end (and sidecar of finished chunks while running).
    resume : bool
        Reuse finished chunks of the same sweep (see :mod:`stagelab.sweep`).
    progress : bool
        Show a rich progress bar for runs lasting over about a second.
    attrs : mapping, optional
        Dataset attributes (stage, formulation, numerics, ...); the stagelab
        version, the plan and the fingerprint are added.
    metric_attrs : mapping, optional
        Per-metric variable attributes (``{"yaw_urad": {"units": "urad"}}``).

    Returns
    -------
    SweepResult
        The Dataset (one dimension per swept parameter, ``design`` for a
        random plan; one variable per metric) and the run's :class:`SweepStats`.
    """
    metrics = list(metrics)
    address, chunk_size, slices = _prepare(plan, metrics, scheduler, chunk_size)
    size = plan.size
    sig = signature(plan, evaluate, metrics, chunk_size)
    fp = fingerprint(plan, evaluate, metrics, chunk_size)
    out_path = Path(out) if out is not None else None
    stats = SweepStats(n_points=size, n_chunks=len(slices))
    t0 = time.perf_counter()
    existing = _finished(out_path, sig, fp) if resume else None
    if existing is not None:
        stats.loaded_chunks = len(slices)
        stats.seconds = time.perf_counter() - t0
        return SweepResult(existing, stats)

    flat = {m: np.full(size, np.nan) for m in metrics}
    sidecar = Sidecar(out_path, sig, len(slices), resume) if out_path is not None else None
    todo = []
    for i, (a, b) in enumerate(slices):
        got = sidecar.load(i, metrics) if (sidecar is not None and resume) else None
        if got is not None and all(got[m].shape == (b - a,) for m in metrics):
            for m in metrics:
                flat[m][a:b] = got[m]
            stats.loaded_chunks += 1
        else:
            todo.append(i)

    bar = Bar(size, f"sweep ({len(todo)} chunks)", progress)
    bar.advance(size - sum(slices[i][1] - slices[i][0] for i in todo))

    def store(i: int, result: Mapping[str, np.ndarray]) -> None:
        a, b = slices[i]
        for m in metrics:
            flat[m][a:b] = result[m]
        if sidecar is not None:
            sidecar.save(i, result)
        stats.computed_chunks += 1
        bar.advance(b - a)

    try:
        if address is None:
            for i in todo:
                a, b = slices[i]
                store(i, _evaluate_chunk(evaluate, plan.points(a, b), metrics, b - a))
        else:
            stats.backend = "dask"
            _run_dask(address, evaluate, plan, slices, todo, metrics, fp, store)
    finally:
        bar.close()

    stats.seconds = time.perf_counter() - t0
    ds = assemble(plan, flat, metrics, attrs or {}, metric_attrs or {}, sig, chunk_size, stagelab.__version__)
    if sidecar is not None:
        try:
            write_netcdf(ds, out_path)
        except StageConfigError as exc:
            raise sidecar.write_failed(exc) from None
        sidecar.remove()
    return SweepResult(ds, stats)


#: Chunks in flight per worker thread of the cluster (:func:`_run_dask`): one running, one queued behind it.
CHUNKS_PER_WORKER_THREAD = 2


def _connect(address):
    """A :class:`dask.distributed.Client` of ``address`` (a Client is used as it is); whether it was opened here."""
    from dask.distributed import Client  # dask is heavy: only for a cluster run

    if not isinstance(address, str):
        return address, False
    try:
        return Client(address, set_as_default=False, timeout="20s"), True
    except (OSError, TimeoutError, ValueError) as exc:
        raise SweepError(
            f"cannot connect to the Dask scheduler {address!r} ({exc}); check --scheduler / ${SCHEDULER_ENV}"
        ) from None


def _run_dask(address, evaluate, plan, slices, todo, metrics, fp, store) -> None:
    """Evaluate the chunks ``todo`` on a Dask cluster, storing each as it finishes.

    At most :data:`CHUNKS_PER_WORKER_THREAD` chunks per worker thread are on
    the cluster at a time: a chunk's points are sent when a place frees, and a
    finished chunk is stored and released at once, so the scheduler, the
    workers and the client hold a few chunks whatever the sweep's size, and
    every worker thread always has its next chunk waiting.
    """
    from dask.distributed import as_completed  # dask is heavy: only for a cluster run

    client, own = _connect(address)
    try:
        ev = client.scatter(evaluate, broadcast=True, hash=False)
        pending = iter(todo)
        live: dict[str, tuple[int, Any]] = {}  # key -> (chunk index, future) of the chunks on the cluster

        def submit_next():
            i = next(pending, None)
            if i is None:
                return None
            a, b = slices[i]
            fut = client.submit(
                _evaluate_chunk, ev, plan.points(a, b), metrics, b - a, key=f"stagelab-sweep-{fp[:16]}-{i}", pure=False
            )
            live[fut.key] = (i, fut)
            return fut

        window = CHUNKS_PER_WORKER_THREAD * max(1, sum(client.nthreads().values()))
        running = as_completed([f for f in (submit_next() for _ in range(window)) if f is not None], loop=client.loop)
        try:
            for fut in running:
                result = fut.result()
                i, _ = live.pop(fut.key)
                fut.release()
                store(i, result)
                nxt = submit_next()
                if nxt is not None:
                    running.add(nxt)
        finally:
            running.clear()
            client.cancel([f for _, f in live.values()])
    finally:
        if own:
            client.close()


@dataclass(frozen=True)
class SyntheticEvaluator:
    """An analytic, vectorised stand-in for a model: ``f = a*x + b*y**2`` per metric.

    Used to test the sweep machinery without a physical model. Parameters
    missing from the points are taken as 0.

    Parameters
    ----------
    a, b : float
        Coefficients.
    fail_after : int, optional
        Raise after this many calls *within one process* (simulates a crash
        part-way through a sweep); it is not part of the fingerprint, so a
        later run without it resumes the same sweep.
    delay : float
        Seconds to sleep per call (lets a test kill a running sweep between
        chunks); not part of the fingerprint either.
    """

    a: float = 1.0
    b: float = 2.0
    fail_after: int | None = None
    delay: float = 0.0

    def fingerprint(self) -> str:
        return f"SyntheticEvaluator(a={self.a!r}, b={self.b!r})"

    def __call__(self, points: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        if self.fail_after is not None:
            calls = _SYNTHETIC_CALLS.setdefault(id(self), 0)
            if calls >= self.fail_after:
                raise RuntimeError(f"synthetic failure after {calls} chunks")
            _SYNTHETIC_CALLS[id(self)] = calls + 1
        if self.delay > 0:
            time.sleep(self.delay)
        n = len(next(iter(points.values()))) if points else 1
        x = np.asarray(points.get("x", np.zeros(n)), dtype=float)
        y = np.asarray(points.get("y", np.zeros(n)), dtype=float)
        f = self.a * x + self.b * y**2
        return {"f": f, "g": np.sin(x) * np.cos(y)}


_SYNTHETIC_CALLS: dict[int, int] = {}
