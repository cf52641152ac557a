"""The benchmarks' Dask cluster: a 2-worker LocalCluster configured for measuring, and the workers' CPU.

:func:`local_cluster` starts the workers with one thread each, one kernel
and BLAS thread (:data:`WORKER_ENV`), no statistical profiler and slower
background checks (:data:`WORKER_CONFIG`). A worker takes its Dask
configuration from its nanny when it starts, so the configuration is set
with ``dask.config.set`` around the cluster's start; ``DASK_*`` variables in
the cluster's ``env`` come too late (``env`` does carry plain variables such
as ``NUMBA_NUM_THREADS``). :func:`cpu_seconds` reads every worker's CPU time,
whole and for its task threads alone (the rest is the worker's event loop:
the heartbeat to the scheduler twice a second, the checks).

A ``dask worker`` started by hand runs the same way with the variables of
:func:`worker_shell_env` in its environment::

    eval "$(python benchmarks/cluster.py)" && dask worker tcp://HOST:PORT --nthreads 1
"""

from __future__ import annotations

import contextlib
import resource
import sys
import threading
import time

#: Environment of the workers: one thread each for the kernels and BLAS (a cluster's parallelism is its worker threads).
WORKER_ENV = {"NUMBA_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
#: Dask configuration of the workers: no statistical profiler sampling their threads, and the event-loop health
#: check, the memory check and the system monitor at 1 s, 1 s and 5 s instead of 20 ms, 100 ms and 500 ms.
WORKER_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                 "distributed.worker.memory.monitor-interval": "1s", "distributed.admin.system-monitor.interval": "5s"}


def worker_shell_env() -> dict[str, str]:
    """:data:`WORKER_ENV` and :data:`WORKER_CONFIG` as the environment of a ``dask worker`` started by hand."""
    dask_vars = {"DASK_" + key.upper().replace(".", "__").replace("-", "_"): str(value)
                 for key, value in WORKER_CONFIG.items()}
    return {**WORKER_ENV, **dask_vars}


def local_cluster(n_workers: int = 2):
    """A LocalCluster of ``n_workers`` processes of one thread each, configured as :data:`WORKER_CONFIG` says."""
    import dask  # dask is heavy: only for the cluster runs
    from dask.distributed import LocalCluster

    with dask.config.set(WORKER_CONFIG):
        return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address=None, env=WORKER_ENV)


@contextlib.contextmanager
def connect(address: str | None = None):
    """A Client of the cluster at ``address``, else of a :func:`local_cluster` started here and closed after."""
    import cloudpickle  # a dependency of dask
    from dask.distributed import Client  # dask is heavy: only for the cluster runs

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # a worker started by hand cannot import this file
    local = local_cluster() if address is None else None
    try:
        with Client(address or local.scheduler_address, set_as_default=False) as client:
            yield client
    finally:
        if local is not None:
            local.close()


def _worker_cpu() -> dict:
    """CPU seconds of this worker process: all of it, and its event loop's (the rest is its tasks, in whatever thread)."""
    import psutil  # a dependency of dask.distributed

    # the event loop runs in the main thread, deserialising large messages in the offload thread
    event_loop = {t.native_id for t in threading.enumerate()
                  if t is threading.main_thread() or t.name.startswith("Dask-Offload")}
    loop = sum(t.user_time + t.system_time for t in psutil.Process().threads() if t.id in event_loop)
    return {"process": time.process_time(), "event_loop": loop}


def cpu_seconds(client) -> dict[str, dict]:
    """Per worker address: ``process`` and ``event_loop`` CPU seconds so far (:func:`cpu_used` takes differences)."""
    return client.run(_worker_cpu)


def cpu_used(before: dict, after: dict) -> tuple[float, float]:
    """The workers' CPU seconds between two :func:`cpu_seconds` readings: whole, and in their tasks."""
    whole = sum(after[w]["process"] - before[w]["process"] for w in after)
    loop = sum(after[w]["event_loop"] - before[w]["event_loop"] for w in after)
    return whole, whole - loop


def _worker_rss_mb() -> float:
    """Peak resident set of this worker process [MB]."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def peak_rss_mb(client) -> float:
    """The largest peak resident set of the cluster's workers [MB]."""
    return max(client.run(_worker_rss_mb).values())


def _worker_profiler() -> bool:
    """Whether this worker samples its threads (``distributed.worker.profile.enabled``)."""
    import dask

    return bool(dask.config.get("distributed.worker.profile.enabled"))


def profiler_on(client) -> bool:
    """Whether any worker of the cluster samples its threads (the configuration reached them if not)."""
    return any(client.run(_worker_profiler).values())


if __name__ == "__main__":
    print("\n".join(f"export {k}={v}" for k, v in worker_shell_env().items()))
