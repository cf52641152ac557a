"""Parameter sweeps: grids and seeded random designs -> xarray, in-process or on Dask.

This module is system-independent. A sweep is

* a **plan** -- a :class:`Grid` (the Cartesian product of :class:`Axis`
  values, one dimension each), a :class:`RandomDesign` (``n`` seeded random
  points along one ``design`` dimension) or :class:`Samples` (points the
  caller has drawn, along one named dimension);
* an **evaluation function** ``evaluate(points) -> metrics``: a picklable
  callable taking a dict of 1-D arrays (one per swept parameter, all of the
  same length, SI floats or strings) and returning a dict of 1-D float arrays
  (one per metric). It is called on *chunks* of points, so that it can be
  vectorised over designs;
* a runner, :func:`run_sweep`, that cuts the plan into chunks, evaluates them
  in-process (default) or on a Dask cluster (``scheduler="tcp://HOST:PORT"``,
  or the environment variable ``STAGELAB_SCHEDULER``) through
  :class:`dask.distributed.Client`, and assembles a :class:`SweepResult`: an
  :class:`xarray.Dataset` with one dimension per swept parameter and one
  variable per metric (``.to_dataset()``), and what the run did (``.stats``).

Modules: :mod:`~stagelab.sweep.spec` (parameters, specifications),
:mod:`~stagelab.sweep.plan` (grid, random design, chunks),
:mod:`~stagelab.sweep.run` (in-process / Dask runner),
:mod:`~stagelab.sweep.store` (netCDF file, resume sidecar).

Grid specifications are the strings engineers type on the command line
(:func:`parse_grid_spec`)::

    cm=0,0.2,0.4          a list
    cs=0:1:0.2            an inclusive range start:stop:step
    pa=0:20um:5um         units allowed (bare numbers are SI)
    cm=0:100%:20%         percentages for fractions
    rail2=HSR20,simply_supported   choices for a categorical parameter

Results are saved as netCDF (h5netcdf engine) written atomically: a temporary
file in the same directory, then :func:`os.replace`.

Resume
------
While a sweep with an output file runs, every finished chunk is stored
atomically in a sidecar directory ``FILE.nc.parts/`` (``chunk_000012.npz``)
beside a ``manifest.json`` that holds the sweep's fingerprint (a hash of the
plan, the evaluation function, the metrics and the chunk size). When the
sweep completes, the netCDF file is written and the sidecar removed. Re-running
the same sweep with ``resume=True`` loads the finished chunks and computes only
the missing ones; if the output file already holds the complete sweep with the
same fingerprint, nothing is computed. With ``resume=True`` an output file of
a different sweep (or one that is no sweep file) is an error saying what
differs (:func:`~stagelab.sweep.store.differences` of the stored and requested
:func:`~stagelab.sweep.store.signature`), and the file is left untouched; a
sidecar of a different sweep is an error too (it is never silently mixed in).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from stagelab._lazy import lazy_exports

if TYPE_CHECKING:  # imported on first use (stagelab._lazy); listed here for type checkers and the API pages
    from stagelab.sweep.plan import Grid, Plan, RandomDesign, Samples, chunk_slices
    from stagelab.sweep.run import (
        SCHEDULER_ENV,
        SweepResult,
        SweepStats,
        SyntheticEvaluator,
        check_scheduler_address,
        run_sweep,
        scheduler_address,
    )
    from stagelab.sweep.spec import Axis, Parameter, RandomRange, parse_grid_spec, parse_random_spec
    from stagelab.sweep.store import SweepError, netcdf_engine, read_netcdf, write_netcdf

__all__ = [
    "Parameter",
    "Axis",
    "Grid",
    "Plan",
    "RandomRange",
    "RandomDesign",
    "Samples",
    "parse_grid_spec",
    "parse_random_spec",
    "run_sweep",
    "chunk_slices",
    "write_netcdf",
    "read_netcdf",
    "netcdf_engine",
    "scheduler_address",
    "check_scheduler_address",
    "SyntheticEvaluator",
    "SweepError",
    "SweepStats",
    "SweepResult",
    "SCHEDULER_ENV",
]

__getattr__, __dir__ = lazy_exports(__name__, __all__)
