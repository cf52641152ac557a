"""Parameter sweeps: grids and seeded random designs -> xarray, in-process or on Dask.

This module is system-independent. A sweep is

* a **plan** -- a :class:`Grid` (the Cartesian product of :class:`Axis`
  values, one dimension each) or a :class:`RandomDesign` (``n`` seeded random
  points along one ``design`` dimension);
* an **evaluation function** ``evaluate(points) -> metrics``: a picklable
  callable taking a dict of 1-D arrays (one per swept parameter, all of the
  same length, SI floats or strings) and returning a dict of 1-D float arrays
  (one per metric). It is called on *chunks* of points, so that it can be
  vectorised over designs;
* a runner, :func:`run_sweep`, that cuts the plan into chunks, evaluates them
  in-process (default) or on a Dask cluster (``scheduler="tcp://HOST:PORT"``,
  or the environment variable ``STAGELAB_SCHEDULER``) through
  :class:`dask.distributed.Client`, and assembles an :class:`xarray.Dataset`
  with one dimension per swept parameter and one variable per metric.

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
same fingerprint, nothing is computed. A sidecar of a different sweep is an
error (it is never silently mixed in).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from stagelab.errors import StageConfigError, StagelabError
from stagelab.fileio import atomic_write, atomic_write_bytes

__all__ = [
    "Parameter",
    "Axis",
    "Grid",
    "RandomRange",
    "RandomDesign",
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
    "SCHEDULER_ENV",
]

#: Environment variable naming a Dask scheduler address (``tcp://HOST:PORT``).
SCHEDULER_ENV = "STAGELAB_SCHEDULER"

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.\[\]-]*$")


class SweepError(StagelabError, RuntimeError):
    """A sweep cannot run or resume (e.g. a sidecar of a different sweep)."""


# ---------------------------------------------------------------------------
# parameters and specifications
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Parameter:
    """A sweepable parameter.

    Parameters
    ----------
    name : str
        Name used in grid specs and as the dimension name (``"cm"``).
    unit : str
        SI unit of its values for :func:`stagelab.units.parse_quantity`
        (``"1"`` for fractions, ``"m"``, ``"kg"`` ...); ignored for categorical ones.
    choices : tuple of str, optional
        Allowed values of a categorical parameter (``None``: numeric).
    description : str
        One line for people (shown in help and error messages).
    minimum, maximum : float, optional
        Inclusive bounds of a numeric parameter [SI].
    """

    name: str
    unit: str = "1"
    choices: tuple[str, ...] | None = None
    description: str = ""
    minimum: float | None = None
    maximum: float | None = None

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise StageConfigError(f"parameter name {self.name!r} is not a valid identifier")
        if self.choices is not None and len(self.choices) == 0:
            raise StageConfigError(f"categorical parameter {self.name!r} needs at least one choice")

    @property
    def categorical(self) -> bool:
        """Whether the parameter takes string choices."""
        return self.choices is not None


@dataclass(frozen=True)
class Axis:
    """One swept dimension of a :class:`Grid`.

    Parameters
    ----------
    name : str
        Parameter name (the dimension name in the Dataset).
    values : tuple of float or tuple of str
        The values along the axis, SI floats or category names.
    unit : str
        SI unit of the values (``""`` for categorical).
    """

    name: str
    values: tuple
    unit: str = "1"

    def __post_init__(self) -> None:
        if len(self.values) == 0:
            raise StageConfigError(f"grid axis {self.name!r} has no values")
        if len(set(self.values)) != len(self.values):
            raise StageConfigError(f"grid axis {self.name!r} repeats a value: {list(self.values)}")

    @property
    def categorical(self) -> bool:
        """Whether the values are category names."""
        return isinstance(self.values[0], str)

    def array(self) -> np.ndarray:
        """The values as an array (float64 or str)."""
        return np.array(self.values, dtype=str if self.categorical else np.float64)


def _lookup(name: str, parameters: Mapping[str, Parameter], spec: str) -> Parameter:
    if name not in parameters:
        known = ", ".join(sorted(parameters)) or "(none)"
        raise StageConfigError(f"unknown sweep parameter {name!r} in {spec!r}; sweepable: {known}", "--grid")
    return parameters[name]


def _split_spec(spec: str) -> tuple[str, str]:
    if not isinstance(spec, str) or "=" not in spec:
        raise StageConfigError(f"grid spec {spec!r} is not of the form NAME=VALUES (e.g. cm=0,0.2,0.4)", "--grid")
    name, _, body = spec.partition("=")
    name, body = name.strip().lower(), body.strip()
    if not name:
        raise StageConfigError(f"grid spec {spec!r} has no parameter name before '='", "--grid")
    if not body:
        raise StageConfigError(f"grid spec {spec!r} has no values after '='", "--grid")
    return name, body


def _value(text: str, param: Parameter, spec: str) -> float:
    from stagelab.units import parse_quantity

    text = text.strip()
    if not text:
        raise StageConfigError(f"grid spec {spec!r} has an empty value", "--grid")
    try:
        try:
            value = float(text)  # a bare number is SI
        except ValueError:
            # unit conversion leaves float noise (10 um -> 9.999999999999999e-06); 15 significant
            # digits give the value the engineer typed, so that ds.sel(pa=10e-6) finds it
            value = float(f"{parse_quantity(text, param.unit, '--grid'):.15g}")
        if not math.isfinite(value):
            raise StageConfigError(f"expected a finite number, got {text!r}", "--grid")
    except StageConfigError as exc:
        raise StageConfigError(
            f"grid spec {spec!r}: cannot read {text!r} as a value of {param.name} ({_unit_words(param.unit)}; {exc.message})",
            "--grid",
        ) from None
    if param.minimum is not None and value < param.minimum - 1e-12 * max(1.0, abs(param.minimum)):
        raise StageConfigError(f"grid spec {spec!r}: {text!r} is below the minimum {param.minimum:g}{_unit_suffix(param.unit)} of {param.name}", "--grid")
    if param.maximum is not None and value > param.maximum + 1e-12 * max(1.0, abs(param.maximum)):
        raise StageConfigError(f"grid spec {spec!r}: {text!r} is above the maximum {param.maximum:g}{_unit_suffix(param.unit)} of {param.name}", "--grid")
    return value


def _unit_words(unit: str) -> str:
    return "a dimensionless number" if unit in ("1", "") else f"a quantity in {unit}"


def _unit_suffix(unit: str) -> str:
    return "" if unit in ("1", "") else f" {unit}"


def _choices(body: str, param: Parameter, spec: str) -> tuple[str, ...]:
    values = tuple(v.strip() for v in body.split(","))
    for v in values:
        if not v:
            raise StageConfigError(f"grid spec {spec!r} has an empty choice", "--grid")
        if v not in param.choices:
            raise StageConfigError(
                f"grid spec {spec!r}: {v!r} is not a choice of {param.name}; choose from {', '.join(param.choices)}",
                "--grid",
            )
    return values


def _inclusive_range(start: float, stop: float, step: float, spec: str) -> tuple[float, ...]:
    if step == 0 or not math.isfinite(step):
        raise StageConfigError(f"grid spec {spec!r}: the step must be non-zero", "--grid")
    span = (stop - start) / step
    if span < -1e-9:
        raise StageConfigError(
            f"grid spec {spec!r} is an empty range (from {start:g} to {stop:g} in steps of {step:g})", "--grid"
        )
    n = int(math.floor(span + 1e-9)) + 1
    if n > 10_000_000:
        raise StageConfigError(f"grid spec {spec!r} has {n} values; that is too many for one axis", "--grid")
    # start + i*step, rounded to kill float noise (0.1*3 -> 0.30000000000000004)
    vals = [start + i * step for i in range(n)]
    scale = max(abs(start), abs(stop), abs(step))
    digits = 12 - int(math.floor(math.log10(scale))) if scale > 0 else 12
    return tuple(float(round(v, digits)) for v in vals)


def parse_grid_spec(spec: str, parameters: Mapping[str, Parameter]) -> Axis:
    """Parse one ``NAME=VALUES`` grid specification into an :class:`Axis`.

    Parameters
    ----------
    spec : str
        ``"cm=0,0.2,0.4"`` (list), ``"cs=0:1:0.2"`` (inclusive range
        start:stop:step), ``"pa=0:20um:5um"`` (units; bare numbers are SI),
        ``"rail2=HSR20,simply_supported"`` (categorical).
    parameters : mapping of str to Parameter
        The sweepable parameters.

    Returns
    -------
    Axis

    Raises
    ------
    StageConfigError
        Naming the spec: unknown parameter, unreadable value (``cm=abc``),
        empty range, zero step, repeated value, value out of bounds.
    """
    name, body = _split_spec(spec)
    param = _lookup(name, parameters, spec)
    if param.categorical:
        return Axis(param.name, _choices(body, param, spec), "")
    if ":" in body:
        parts = body.split(":")
        if len(parts) != 3:
            raise StageConfigError(
                f"grid spec {spec!r}: a range is start:stop:step (inclusive), got {len(parts)} part(s)", "--grid"
            )
        start, stop, step = (_value(p, param, spec) if i < 2 else _step(p, param, spec) for i, p in enumerate(parts))
        values = _inclusive_range(start, stop, step, spec)
        for v in values:  # bounds of the generated values
            _check_bounds(v, param, spec)
    else:
        values = tuple(_value(p, param, spec) for p in body.split(","))
    try:
        return Axis(param.name, values, param.unit)
    except StageConfigError as exc:
        raise StageConfigError(f"grid spec {spec!r}: {exc.message}", "--grid") from None


def _step(text: str, param: Parameter, spec: str) -> float:
    bare = Parameter(param.name, param.unit, None, param.description)  # steps are not bounded
    return _value(text, bare, spec)


def _check_bounds(value: float, param: Parameter, spec: str) -> None:
    tol = 1e-12
    if param.minimum is not None and value < param.minimum - tol:
        raise StageConfigError(f"grid spec {spec!r}: {value:g} is below the minimum {param.minimum:g} of {param.name}", "--grid")
    if param.maximum is not None and value > param.maximum + tol:
        raise StageConfigError(f"grid spec {spec!r}: {value:g} is above the maximum {param.maximum:g} of {param.name}", "--grid")


@dataclass(frozen=True)
class RandomRange:
    """The distribution of one parameter of a :class:`RandomDesign`.

    Parameters
    ----------
    name : str
        Parameter name.
    low, high : float, optional
        Bounds of a uniform distribution [SI] (continuous parameter).
    choices : tuple, optional
        Values drawn with equal probability (numbers or category names).
    unit : str
        SI unit.
    """

    name: str
    low: float | None = None
    high: float | None = None
    choices: tuple | None = None
    unit: str = "1"

    def __post_init__(self) -> None:
        if self.choices is None:
            if self.low is None or self.high is None or not self.high >= self.low:
                raise StageConfigError(f"random range of {self.name!r} needs low <= high, got {self.low}..{self.high}", "--grid")
        elif len(self.choices) == 0:
            raise StageConfigError(f"random range of {self.name!r} has no choices", "--grid")

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Draw ``n`` values."""
        if self.choices is None:
            return rng.uniform(self.low, self.high, n)
        idx = rng.integers(0, len(self.choices), n)
        arr = np.array(self.choices, dtype=str if isinstance(self.choices[0], str) else np.float64)
        return arr[idx]


def parse_random_spec(spec: str, parameters: Mapping[str, Parameter]) -> RandomRange:
    """Parse a ``NAME=...`` spec for a random design.

    ``cm=0:1`` is uniform on [0, 1]; ``cm=0,0.5,1`` and ``cs=0:1:0.2`` draw
    among the listed or generated values; categorical parameters draw among
    their listed choices.
    """
    name, body = _split_spec(spec)
    param = _lookup(name, parameters, spec)
    if param.categorical:
        return RandomRange(param.name, choices=_choices(body, param, spec), unit="")
    parts = body.split(":")
    if ":" in body and len(parts) == 2:
        low, high = (_value(p, param, spec) for p in parts)
        if not high >= low:
            raise StageConfigError(f"grid spec {spec!r} is an empty range ({low:g} > {high:g})", "--grid")
        return RandomRange(param.name, low=low, high=high, unit=param.unit)
    axis = parse_grid_spec(spec, parameters)
    return RandomRange(param.name, choices=axis.values, unit=param.unit)


# ---------------------------------------------------------------------------
# plans
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Grid:
    """The Cartesian product of axes (C order: the last axis varies fastest).

    Parameters
    ----------
    axes : tuple of Axis
        One per swept parameter, names unique.
    """

    axes: tuple[Axis, ...]

    def __post_init__(self) -> None:
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise StageConfigError(f"a parameter is swept twice: {names}", "--grid")

    @property
    def dims(self) -> tuple[str, ...]:
        """Dimension names."""
        return tuple(a.name for a in self.axes)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def size(self) -> int:
        """Number of points."""
        return int(np.prod(self.shape, dtype=np.int64)) if self.axes else 1

    def points(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        """The points with flat indices ``start:stop`` as 1-D arrays per parameter."""
        stop = self.size if stop is None else stop
        flat = np.arange(start, stop, dtype=np.int64)
        if not self.axes:
            return {}
        idx = np.unravel_index(flat, self.shape)
        return {a.name: a.array()[i] for a, i in zip(self.axes, idx)}

    def describe(self) -> dict[str, Any]:
        """A JSON-able description (fingerprint, attrs)."""
        return {"kind": "grid", "axes": [{"name": a.name, "unit": a.unit, "values": list(a.values)} for a in self.axes]}

    def coords(self) -> dict[str, Any]:
        """Dataset coordinates."""
        return {a.name: (a.name, a.array(), {"units": a.unit} if a.unit else {}) for a in self.axes}

    def result_shape(self) -> tuple[int, ...]:
        """Shape of each metric variable."""
        return self.shape


@dataclass(frozen=True)
class RandomDesign:
    """``n`` seeded random designs along one ``design`` dimension.

    The points are drawn once, in parameter order, from
    ``numpy.random.default_rng(seed)``: the same seed gives the same designs,
    independent of the chunking.
    """

    ranges: tuple[RandomRange, ...]
    n: int
    seed: int = 0

    def __post_init__(self) -> None:
        if self.n < 1:
            raise StageConfigError(f"a random sweep needs at least one design, got {self.n}", "--random")
        names = [r.name for r in self.ranges]
        if len(set(names)) != len(names):
            raise StageConfigError(f"a parameter is drawn twice: {names}", "--grid")

    @property
    def dims(self) -> tuple[str, ...]:
        return ("design",)

    @property
    def shape(self) -> tuple[int, ...]:
        return (self.n,)

    @property
    def size(self) -> int:
        return self.n

    def _all(self) -> dict[str, np.ndarray]:
        cached = getattr(self, "_cache", None)
        if cached is None:
            rng = np.random.default_rng(self.seed)
            cached = {r.name: r.draw(rng, self.n) for r in self.ranges}
            object.__setattr__(self, "_cache", cached)
        return cached

    def points(self, start: int = 0, stop: int | None = None) -> dict[str, np.ndarray]:
        stop = self.n if stop is None else stop
        return {k: v[start:stop] for k, v in self._all().items()}

    def describe(self) -> dict[str, Any]:
        return {
            "kind": "random",
            "n": self.n,
            "seed": self.seed,
            "ranges": [
                {"name": r.name, "unit": r.unit, "low": r.low, "high": r.high, "choices": list(r.choices) if r.choices else None}
                for r in self.ranges
            ],
        }

    def coords(self) -> dict[str, Any]:
        out: dict[str, Any] = {"design": ("design", np.arange(self.n))}
        for r in self.ranges:
            out[r.name] = ("design", self._all()[r.name], {"units": r.unit} if r.unit else {})
        return out

    def result_shape(self) -> tuple[int, ...]:
        return (self.n,)

    def __getstate__(self):  # do not ship the cache to workers
        state = dict(self.__dict__)
        state.pop("_cache", None)
        return state

    def __setstate__(self, state):
        for k, v in state.items():
            object.__setattr__(self, k, v)


Plan = Grid | RandomDesign


def chunk_slices(size: int, chunk_size: int) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` cutting ``range(size)`` into chunks."""
    if chunk_size < 1:
        raise StageConfigError(f"chunk size must be >= 1, got {chunk_size}", "--chunk-size")
    return [(s, min(s + chunk_size, size)) for s in range(0, size, chunk_size)]


# ---------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------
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


def _fingerprint(plan: Plan, evaluate: Callable, metrics: Sequence[str], chunk_size: int) -> str:
    ev = evaluate.fingerprint() if hasattr(evaluate, "fingerprint") else repr(evaluate)
    text = json.dumps(
        {"plan": plan.describe(), "evaluate": ev, "metrics": list(metrics), "chunk_size": chunk_size},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(text.encode()).hexdigest()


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


class _Sidecar:
    """Finished chunks of an unfinished sweep (``FILE.nc.parts/``)."""

    def __init__(self, out: Path, fingerprint: str, n_chunks: int, resume: bool) -> None:
        self.dir = out.with_name(out.name + ".parts")
        self.fingerprint = fingerprint
        manifest = self.dir / "manifest.json"
        if self.dir.exists():
            old = None
            try:
                old = json.loads(manifest.read_text())
            except (OSError, ValueError):
                pass
            if resume and old is not None and old.get("fingerprint") != fingerprint:
                raise SweepError(
                    f"{self.dir} holds chunks of a different sweep (other parameters, stage or chunk size); "
                    "run without --resume to start afresh, or delete it"
                )
            if not resume or old is None:
                shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        if not manifest.exists():
            atomic_write_bytes(manifest, json.dumps({"fingerprint": fingerprint, "n_chunks": n_chunks}).encode())

    def path(self, i: int) -> Path:
        return self.dir / f"chunk_{i:06d}.npz"

    def load(self, i: int, metrics: Sequence[str]) -> dict[str, np.ndarray] | None:
        p = self.path(i)
        if not p.exists():
            return None
        try:
            with np.load(p) as z:
                return {m: np.array(z[m]) for m in metrics}
        except Exception:  # a torn file is recomputed
            return None

    def save(self, i: int, result: Mapping[str, np.ndarray]) -> None:
        import io

        buf = io.BytesIO()
        np.savez(buf, **result)
        atomic_write_bytes(self.path(i), buf.getvalue())

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


class _LazyProgress:
    """A rich progress bar that appears only once a run has lasted ``delay`` seconds."""

    def __init__(self, total: int, enabled: bool, description: str, delay: float = 1.0) -> None:
        self.total, self.enabled, self.description, self.delay = total, enabled, description, delay
        self.start = time.perf_counter()
        self.done = 0
        self._bar = None
        self._task = None

    def advance(self, n: int) -> None:
        self.done += n
        if not self.enabled:
            return
        if self._bar is None and time.perf_counter() - self.start > self.delay and self.done < self.total:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(
                TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(), transient=True
            )
            self._bar.start()
            self._task = self._bar.add_task(self.description, total=self.total, completed=self.done)
        elif self._bar is not None:
            self._bar.update(self._task, completed=self.done)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None


@dataclass
class SweepStats:
    """What a run did: chunks computed now vs loaded from a previous run."""

    n_points: int = 0
    n_chunks: int = 0
    computed_chunks: int = 0
    loaded_chunks: int = 0
    seconds: float = 0.0
    backend: str = "in-process"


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
    return_stats: bool = False,
):
    """Evaluate ``plan`` in chunks and return an :class:`xarray.Dataset`.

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
        Reuse finished chunks of the same sweep (see the module docstring).
    progress : bool
        Show a rich progress bar for runs lasting over about a second.
    attrs : mapping, optional
        Dataset attributes (stage, formulation, numerics, ...); the stagelab
        version, the plan and the fingerprint are added.
    metric_attrs : mapping, optional
        Per-metric variable attributes (``{"yaw_urad": {"units": "urad"}}``).
    return_stats : bool
        Also return a :class:`SweepStats` (chunks computed now vs loaded).

    Returns
    -------
    xarray.Dataset or (xarray.Dataset, SweepStats)
        One dimension per swept parameter (``design`` for a random plan), one
        variable per metric.
    """
    from stagelab import __version__

    metrics = list(metrics)
    if not metrics:
        raise StageConfigError("a sweep needs at least one metric", "--metric")
    clash = sorted(set(metrics) & set(plan.coords()))
    if clash:
        raise StageConfigError(f"metric name(s) {clash} clash with swept parameter names", "--metric")
    address = scheduler if scheduler is not None and not isinstance(scheduler, str) else scheduler_address(scheduler)
    if isinstance(address, str):
        check_scheduler_address(address)  # before any file is touched
    size = plan.size
    if chunk_size is None:
        chunk_size = int(min(4096, max(1, math.ceil(size / 16))))
    slices = chunk_slices(size, chunk_size)
    fp = _fingerprint(plan, evaluate, metrics, chunk_size)
    out_path = Path(out) if out is not None else None
    stats = SweepStats(n_points=size, n_chunks=len(slices))
    t0 = time.perf_counter()

    if resume and out_path is not None and out_path.exists():
        try:
            existing = read_netcdf(out_path)
            if existing.attrs.get("fingerprint") == fp:
                stats.loaded_chunks = len(slices)
                stats.seconds = time.perf_counter() - t0
                return (existing, stats) if return_stats else existing
        except Exception:
            pass

    flat = {m: np.full(size, np.nan) for m in metrics}
    sidecar = _Sidecar(out_path, fp, len(slices), resume) if out_path is not None else None
    todo = []
    for i, (a, b) in enumerate(slices):
        got = sidecar.load(i, metrics) if (sidecar is not None and resume) else None
        if got is not None and all(got[m].shape == (b - a,) for m in metrics):
            for m in metrics:
                flat[m][a:b] = got[m]
            stats.loaded_chunks += 1
        else:
            todo.append(i)

    bar = _LazyProgress(size, progress, f"sweep ({len(todo)} chunks)")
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
    ds = _assemble(plan, flat, metrics, attrs or {}, metric_attrs or {}, fp, chunk_size, __version__)
    if out_path is not None:
        write_netcdf(ds, out_path)
        if sidecar is not None:
            sidecar.remove()
    return (ds, stats) if return_stats else ds


def _run_dask(address, evaluate, plan, slices, todo, metrics, fp, store) -> None:
    from dask.distributed import Client, as_completed

    own = isinstance(address, str)
    if own:
        try:
            client = Client(address, set_as_default=False, timeout="20s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(
                f"cannot connect to the Dask scheduler {address!r} ({exc}); check --scheduler / ${SCHEDULER_ENV}"
            ) from None
    else:
        client = address
    try:
        ev = client.scatter(evaluate, broadcast=True, hash=False)
        futures = {}
        for i in todo:
            a, b = slices[i]
            fut = client.submit(
                _evaluate_chunk, ev, plan.points(a, b), metrics, b - a, key=f"stagelab-sweep-{fp[:16]}-{i}", pure=False
            )
            futures[fut.key] = (i, fut)
        index = {fut.key: i for i, fut in futures.values()}
        try:
            for fut in as_completed([f for _, f in futures.values()], loop=client.loop):
                store(index[fut.key], fut.result())
        finally:
            for _, f in futures.values():
                f.cancel()
    finally:
        if own:
            client.close()


def _assemble(plan: Plan, flat, metrics, attrs, metric_attrs, fp, chunk_size, version):
    import xarray as xr

    shape = plan.result_shape()
    data_vars = {m: (plan.dims, flat[m].reshape(shape), dict(metric_attrs.get(m, {}))) for m in metrics}
    ds = xr.Dataset(data_vars=data_vars, coords=plan.coords())
    clean = {}
    for k, v in {**attrs}.items():
        clean[k] = _attr(v)
    clean["stagelab_version"] = version
    clean["plan"] = json.dumps(plan.describe(), default=str)
    clean["fingerprint"] = fp
    clean["chunk_size"] = int(chunk_size)
    ds.attrs.update(clean)
    return ds


def _attr(v: Any) -> Any:
    """netCDF attributes are numbers or strings."""
    if isinstance(v, bool):
        return int(v)
    if isinstance(v, (int, float, str, np.integer, np.floating)):
        return v
    return json.dumps(v, default=str)


def netcdf_engine() -> str:
    """``"h5netcdf"`` (netCDF4/HDF5) when h5py is installed, else ``"scipy"`` (netCDF3)."""
    try:
        import h5netcdf  # noqa: F401
        import h5py  # noqa: F401
    except ImportError:
        return "scipy"
    return "h5netcdf"


def write_netcdf(ds, path: str | os.PathLike) -> Path:
    """Write ``ds`` to ``path`` atomically: temporary file, then rename.

    The engine is h5netcdf (netCDF4); without h5py installed (h5netcdf needs
    it to write) the file is written as netCDF3 by scipy instead, which
    :func:`read_netcdf` reads the same way.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    clean = ds.copy()
    clean.attrs = {k: _attr(v) for k, v in ds.attrs.items() if not k.startswith("_")}
    return atomic_write(path, lambda tmp: clean.to_netcdf(tmp, engine=netcdf_engine()))


def read_netcdf(path: str | os.PathLike):
    """Read a sweep written by :func:`write_netcdf` into memory (file closed)."""
    import xarray as xr

    engine = netcdf_engine()
    with open(path, "rb") as fh:
        if not fh.read(4).startswith(b"\x89HDF"):
            engine = "scipy"  # a netCDF3 file
    with xr.open_dataset(path, engine=engine) as ds:
        return ds.load()


# ---------------------------------------------------------------------------
# a synthetic evaluation function (tests, benchmarks, examples)
# ---------------------------------------------------------------------------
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
